//! The key table as text: `triax config` (a list, or one key explained), the commented default
//! file (`triax config --toml`, which is configs/paper.toml) and the reference page
//! (`triax config --markdown`, which is docs/config.md).

use super::keys::{self, in_sections, number, Key, Kind, KEYS};
use super::validate::lookup;
use super::Config;
use anyhow::Result;

/// The built-in defaults as TOML (`table_of` the default config).
pub(super) fn defaults() -> toml::Table {
    table_of(&Config::default())
}

/// `cfg` as TOML, also the keys its TOML leaves out at their default (`sample.aspect`,
/// `prepare.friction`, `MaterialConfig::left_out`); keys without a value are absent.
fn table_of(cfg: &Config) -> toml::Table {
    let mut t = toml::Table::try_from(cfg).expect("a config serialises");
    if let Some(toml::Value::Table(s)) = t.get_mut("sample") {
        s.insert("aspect".into(), cfg.sample.aspect.clone().into());
    }
    if let Some(toml::Value::Table(p)) = t.get_mut("prepare") {
        p.insert("friction".into(), toml::Value::Float(cfg.prepare.friction));
    }
    if let Some(toml::Value::Table(t)) = t.get_mut("material") {
        for (key, value) in cfg.material.left_out() {
            t.insert(key.into(), value);
        }
    }
    t
}

/// `text` as comment lines of at most `COMMENT_WIDTH` characters.
fn comment(text: &str) -> String {
    const COMMENT_WIDTH: usize = 100;
    let mut out = String::new();
    let mut line = String::from("#");
    for word in text.split(' ') {
        if line.chars().count() + 1 + word.chars().count() > COMMENT_WIDTH && line != "#" {
            out += &line;
            out += "\n";
            line = String::from("#");
        }
        line += " ";
        line += word;
    }
    out + &line + "\n"
}

/// A key's default as a person reads it ("none" for a key without one).
fn default_text(defaults: &toml::Table, key: &Key) -> String {
    match lookup(defaults, key.name) {
        None => "none".into(),
        Some(toml::Value::Float(x)) => number(*x),
        Some(toml::Value::Array(a)) => {
            let items: Vec<String> = a
                .iter()
                .map(|v| v.as_float().map_or_else(|| v.to_string(), number))
                .collect();
            format!("[{}]", items.join(", "))
        }
        Some(toml::Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
    }
}

/// A value as a TOML file writes it: floats in Rust's shortest form (1e-6, 100000.0).
fn toml_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => format!("{x:?}"),
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(toml_text).collect();
            format!("[{}]", items.join(", "))
        }
        v => v.to_string(),
    }
}

/// "[1, 1e9]", or the choices of a name.
fn range_text(key: &Key) -> String {
    match key.kind {
        Kind::Choice(choices) => choices().join(" | "),
        _ => key.range.to_string(),
    }
}

/// The units a value of `key` may be written in, if any ("Pa, kPa, MPa, GPa").
fn units_text(key: &Key) -> Option<String> {
    Some(key.quantity.accepted()).filter(|u| !u.is_empty())
}

/// `triax config`: every key, its default, unit, range and meaning, section by section.
pub fn list() -> String {
    let d = defaults();
    let rows: Vec<[String; 5]> = in_sections()
        .into_iter()
        .map(|k| {
            // A name's choices go with its meaning, to keep the range column narrow.
            let (range, meaning) = match k.kind {
                Kind::Choice(c) => (
                    "a name".to_string(),
                    format!("{} Choices: {}.", k.meaning, c().join(", ")),
                ),
                _ => (range_text(k), k.meaning.to_string()),
            };
            [
                k.name.to_string(),
                default_text(&d, k),
                k.unit.to_string(),
                range,
                meaning,
            ]
        })
        .collect();
    let head = ["KEY", "DEFAULT", "UNIT", "RANGE", ""].map(String::from);
    let width = |c: usize| {
        std::iter::once(&head)
            .chain(&rows)
            .map(|r| r[c].chars().count())
            .max()
            .unwrap_or(0)
    };
    let widths: Vec<usize> = (0..4).map(width).collect();
    let line = |r: &[String; 5]| {
        let mut s = String::new();
        for c in 0..4 {
            s += &format!("{:w$}  ", r[c], w = widths[c]);
        }
        s + &r[4]
    };
    let mut out = line(&["KEY", "DEFAULT", "UNIT", "RANGE", "MEANING"].map(String::from));
    let mut section = "";
    for (k, r) in in_sections().into_iter().zip(&rows) {
        if k.split().0 != section {
            section = k.split().0;
            out += "\n";
        }
        out += &format!("\n{}", line(r).trim_end());
    }
    out + "\n\nValues may carry a unit: 100kPa, 10%, 1us, 3mm. `triax config KEY` explains one key.\n"
}

/// `triax config --check`: `cfg` (already loaded, so valid) as the keys whose values differ from
/// the built-in defaults, each with its unit and the default beside it.
pub fn differences(cfg: &Config) -> String {
    let (d, c) = (defaults(), table_of(cfg));
    let text = |t: &toml::Table, k: &Key| match lookup(t, k.name) {
        None => "none".to_string(),
        Some(_) => default_text(t, k) + &k.unit_suffix(),
    };
    let rows: Vec<String> = in_sections()
        .into_iter()
        .filter(|k| lookup(&d, k.name) != lookup(&c, k.name))
        .map(|k| format!("  {} = {}   (default {})", k.name, text(&c, k), text(&d, k)))
        .collect();
    match rows.len() {
        0 => "config valid: every key at the paper's default\n".to_string(),
        n => format!(
            "config valid: {n} key(s) differ from the paper's defaults\n{}\n",
            rows.join("\n")
        ),
    }
}

/// `triax config KEY`: one key explained, or every key of a section; an unknown name is refused
/// with the key it most likely meant.
pub fn explain(name: &str) -> Result<String> {
    let d = defaults();
    if let Some(k) = keys::find(name) {
        return Ok(explain_key(&d, k));
    }
    let section: Vec<&Key> = KEYS.iter().filter(|k| k.split().0 == name).collect();
    if !section.is_empty() {
        return Ok(section
            .iter()
            .map(|k| explain_key(&d, k))
            .collect::<Vec<_>>()
            .join("\n"));
    }
    Err(unknown_name(name))
}

/// Why `name` is neither key nor section: a loading program's keys are its file's own (README
/// sends a reader from `[program]` here), a section name one or two letters off is meant.
fn unknown_name(name: &str) -> anyhow::Error {
    if name == "program" || name.starts_with("program.") {
        return anyhow::anyhow!(
            "'{name}': a [program] section's keys are its stages' (path, until, repeat, the \
             built-in programs' own), written in docs/programs.md; `triax config` lists the keys \
             of every other section"
        );
    }
    let mut sections: Vec<&str> = KEYS.iter().map(|k| k.split().0).collect();
    sections.dedup();
    let near = sections.into_iter().find(|s| {
        let long = s.chars().count().max(name.chars().count());
        keys::edit_distance(s, name) <= (long / 3).max(2) && s.chars().next() == name.chars().next()
    });
    match near.filter(|_| !name.contains('.')) {
        Some(s) => anyhow::anyhow!(
            "unknown config section '{name}': did you mean {s}? (`triax config {s}` lists its keys)"
        ),
        None => keys::unknown(name),
    }
}

fn explain_key(d: &toml::Table, k: &Key) -> String {
    let default = default_text(d, k);
    let example = k
        .example
        .map(str::to_string)
        .or_else(|| with_unit(d, k))
        .unwrap_or_else(|| default.clone());
    let mut s = format!(
        "{} ({}, {})\n  {}\n",
        k.name,
        k.kind.name(),
        k.unit,
        k.meaning
    );
    s += &format!("  default  {default}{}\n", k.unit_suffix());
    s += &format!("  range    {}{}\n", range_text(k), k.unit_suffix());
    if let Some(u) = units_text(k) {
        s += &format!("  units    {u}\n");
    }
    s += &format!("  paper    {}\n", k.source);
    s + &format!("  e.g.     --set {}={example}\n", k.name)
}

/// The default of `k` in the unit its figures show, where a value may be written in it
/// ("100kPa", "10%", "1µs").
fn with_unit(d: &toml::Table, k: &Key) -> Option<String> {
    let v = lookup(d, k.name)?.as_float()?;
    let unit = k.shown.symbol;
    let shown: f64 = format!("{:.6e}", v * k.shown.factor).parse().ok()?;
    let text = format!("{}{unit}", number(shown));
    let same = super::units::parse(k.quantity, &text).ok()? == v;
    (same && !unit.is_empty() && k.quantity.accepted().split(", ").any(|u| u == unit))
        .then_some(text)
}

/// The head of the commented default file.
const TOML_HEAD: &str = "\
# Sazzad & Suzuki, \"A comparison between conventional triaxial and plane-strain compression on a
# particulate system using 3D DEM\". Every value is the built-in default of `triax paper`.
# Written by `triax config --toml` from the key table: above each key its meaning, unit and range,
# after it where the paper gives it (or that the paper leaves it open). A value may carry a unit
# instead: \"100kPa\", \"10%\", \"1us\", \"3mm\" (as a TOML string).
";

/// `triax config --toml`: the defaults as a commented config file (configs/paper.toml).
pub fn toml() -> String {
    let d = defaults();
    let mut out = TOML_HEAD.to_string();
    let mut table = "";
    for k in in_sections() {
        let (section, rest) = k.split();
        let (table_name, leaf) = match rest.rsplit_once('.') {
            Some((sub, leaf)) => (&k.name[..section.len() + 1 + sub.len()], leaf),
            None => (section, rest),
        };
        let value = lookup(&d, k.name);
        // A key without a default is shown commented out, with an example.
        let off = if value.is_none() { "# " } else { "" };
        if table_name != table {
            let opened_off = if table_name == section { "" } else { off };
            out += &format!("\n{opened_off}[{table_name}]\n");
            table = table_name;
        }
        let range = match k.kind {
            Kind::Choice(c) => format!("one of {}", c().join(", ")),
            _ => format!("range {}", range_text(k)),
        };
        out += &comment(&format!("{} Unit: {}; {range}.", k.meaning, k.unit));
        let text = value.map_or_else(|| k.example.unwrap_or("").to_string(), toml_text);
        out += &format!("{off}{leaf} = {text}  # {}\n", k.source);
    }
    out
}

/// A table cell: pipes escaped.
fn cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// `triax config --markdown`: the reference page (docs/config.md).
pub fn markdown() -> String {
    let d = defaults();
    let mut out = String::from(
        "# Config reference\n\n\
         Every key of a triax config, written by `triax config --markdown` from the key table \
         (`src/config/keys.rs`); a test holds this page, `configs/paper.toml` and the table to each \
         other. `triax config` prints the same list, `triax config KEY` explains one key and \
         `triax config --toml` writes a commented default file.\n\n\
         Values are stored and printed in the unit of the table (SI, except minutes for \
         `run.checkpoint_minutes`). Wherever a number is due, in a file (as a TOML string) or in \
         `--set`, it may carry a unit instead: pressures `Pa kPa MPa GPa`, lengths `m cm mm um µm`, \
         times `s ms us µs ns`, stiffnesses `N/m kN/m MN/m`, densities `kg/m3 g/cm3`, strains and \
         fractions `%` (so `--set shear.confining_pressure=100kPa`, `--set shear.max_axial_strain=10%`, \
         `--set run.dt=1us`). A unit of another quantity is refused, as is any value outside its \
         range, NaN or infinity. Ranges: `[a, b]` includes both ends, `(a, b]` excludes a.\n\n\
         A bare number is in the table's unit: `shear.confining_pressure = 100` is 100 Pa. As in \
         other DEM codes (YADE, LIGGGHTS take SI numbers as given) a value within its range runs, \
         but one that looks like a slip of unit warns, on the command's stderr and, for a study, \
         on the runner's console before any task starts: a pressure below 1 kPa (did you mean \
         100kPa?), a confining pressure more than 10× from the pressure its sample was prepared \
         at, a contact law other than the one its sample was prepared under (`material.kn`, the \
         normal law and its constants; the tangential where the preparation had friction: the \
         sample is then not at rest under it), a friction coefficient above 1.5 (an angle \
         written for μ = tan φμ). Outside the \
         range the likely meaning is named in the refusal: `shear.max_axial_strain = 10` (did you \
         mean 10 % = 0.1?), `run.dt = 1` (1 µs?), `material.friction = 30` (tan 30° = 0.577).\n",
    );
    let mut section = "";
    for k in in_sections() {
        if k.split().0 != section {
            section = k.split().0;
            out += &format!(
                "\n## [{section}]\n\n| key | default | unit | range | meaning | paper |\n|---|---|---|---|---|---|\n"
            );
        }
        out += &format!(
            "| `{}` | {} | {} | {} | {} | {} |\n",
            k.name,
            cell(&default_text(&d, k)),
            cell(k.unit),
            cell(&range_text(k)),
            cell(k.meaning),
            cell(k.source)
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::assert_holds;

    #[test]
    fn differences_list_exactly_the_changed_keys_with_units_and_defaults() {
        assert_eq!(
            differences(&Config::default()),
            "config valid: every key at the paper's default\n"
        );
        let sets = [
            "shear.confining_pressure=200kPa".to_string(),
            "material.normal=hertz".to_string(),
            "material.young_modulus=10GPa".to_string(),
            "material.poisson_ratio=0.25".to_string(),
        ];
        let text = differences(&Config::from_toml("", &sets).unwrap());
        assert!(text.starts_with("config valid: 4 key(s) differ"), "{text}");
        assert!(
            text.contains("shear.confining_pressure = 200000 Pa   (default 100000 Pa)"),
            "{text}"
        );
        assert!(
            text.contains("material.normal = hertz   (default linear)"),
            "{text}"
        );
        assert!(
            text.contains("material.young_modulus = 1e10 Pa   (default none)"),
            "{text}"
        );
        assert_eq!(text.lines().count(), 5, "{text}");
    }

    fn file(path: &str) -> String {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{path}: {e}"))
    }

    /// Run `TRIAX_BLESS=1 cargo test --release --lib config::docs` to rewrite both files.
    fn held_to(path: &str, want: &str) {
        if std::env::var_os("TRIAX_BLESS").is_some() {
            let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
            std::fs::write(p, want).unwrap();
        }
        let have = file(path);
        if have != want {
            let line = have
                .lines()
                .zip(want.lines())
                .position(|(a, b)| a != b)
                .unwrap_or(have.lines().count().min(want.lines().count()));
            panic!(
                "{path} disagrees with the key table at line {}: rewrite it with `triax config {}` (or TRIAX_BLESS=1)",
                line + 1,
                if path.ends_with(".md") { "--markdown" } else { "--toml" }
            );
        }
    }

    #[test]
    fn paper_toml_is_the_commented_default_file_of_the_key_table() {
        held_to("configs/paper.toml", &toml());
        // And it reads back as the built-in defaults.
        assert_eq!(Config::from_toml(&toml(), &[]).unwrap(), Config::default());
    }

    #[test]
    fn docs_config_md_is_the_reference_of_the_key_table() {
        held_to("docs/config.md", &markdown());
    }

    #[test]
    fn the_list_and_an_explanation_name_every_key_its_unit_and_range() {
        let l = list();
        for k in in_sections() {
            let row = l.lines().find(|r| r.starts_with(k.name)).unwrap();
            assert!(row.contains(k.unit), "{row}");
        }
        let e = explain("shear.confining_pressure").unwrap();
        assert_holds(&e, &["100000 Pa", "[1, 1e9] Pa", "kPa", "§4"]);
        assert!(explain("shear").unwrap().contains("shear.path.x3"));
        let err = explain("shear.max_axial_strian").unwrap_err().to_string();
        assert!(err.contains("did you mean shear.max_axial_strain"), "{err}");
    }

    /// `triax config shera` and `triax config program` were "unknown config key" alone: a
    /// section typo gets its section, a program's keys their page.
    #[test]
    fn a_mistyped_section_is_meant_and_program_points_at_its_page() {
        let err = explain("shera").unwrap_err().to_string();
        assert!(err.contains("did you mean shear?"), "{err}");
        assert!(explain("materail")
            .unwrap_err()
            .to_string()
            .contains("material?"));
        let err = explain("program.stage.2.until.above")
            .unwrap_err()
            .to_string();
        assert!(err.contains("docs/programs.md"), "{err}");
        let err = explain("xyz").unwrap_err().to_string();
        assert!(err.contains("unknown config key 'xyz'"), "{err}");
    }
}
