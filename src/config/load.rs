//! Loading: a TOML file or text with `--set` overrides by dotted path, each key read through
//! the key table (units, range) with an error naming where its value came from.
use super::origin::Origins;
use super::{keys, Config};
use crate::error::{Class, ResultExt};
use anyhow::{anyhow, bail, Context, Result};
use std::path::Path;

impl Config {
    /// Load a TOML file (or the built-in paper defaults when `path` is None) and apply the command
    /// line's `--set` overrides, then validate. An error names where the value came from.
    pub fn load(path: Option<&Path>, sets: &[String]) -> Result<Config> {
        let text = match path {
            Some(p) => std::fs::read_to_string(p)
                .with_context(|| format!("cannot read config file {}", p.display()))
                .class(Class::BadInput)?,
            None => String::new(),
        };
        build(&text, path, sets, "--set ").class(Class::BadInput)
    }

    /// A sample's own config with the command line's `--set` overrides, validated.
    pub fn with_sets(&self, sets: &[String]) -> Result<Config> {
        build(&self.to_toml(), None, sets, "--set ").class(Class::BadInput)
    }

    /// A config from TOML text and overrides (`key=value`) whose origin the caller names.
    pub fn from_toml(text: &str, sets: &[String]) -> Result<Config> {
        build(text, None, sets, "")
    }

    /// This config for a shear of a saved sample: the sample's own `[sample]` and `[prepare]`
    /// sections (what made the sample: its N, seed, sizes and preparation), this config's
    /// material, run and shear. Validated again (the preparation's friction against the shear's);
    /// also says which of the two sections differed from this config's.
    pub fn with_sample_of(&self, sample: &Config) -> Result<(Config, Vec<&'static str>)> {
        let mut differ = Vec::new();
        if self.sample != sample.sample {
            differ.push("sample");
        }
        if self.prepare != sample.prepare {
            differ.push("prepare");
        }
        let cfg = Config {
            sample: sample.sample.clone(),
            prepare: sample.prepare.clone(),
            ..self.clone()
        };
        cfg.validate()
            .context("the sample's [sample] and [prepare] with this config")
            .class(Class::BadInput)?;
        Ok((cfg, differ))
    }
}

/// The config of TOML `text` (from `file`, if any) with `sets` applied, each key read through the
/// key table (units, range) and an error naming where its value came from; validated.
fn build(
    text: &str,
    file: Option<&Path>,
    sets: &[String],
    set_label: &'static str,
) -> Result<Config> {
    let mut doc: toml::Table = toml::from_str(text).map_err(|e| {
        let e = anyhow!("{e}");
        match file {
            Some(f) => e.context(format!(
                "config file {} (a config is TOML, as configs/paper.toml)",
                f.display()
            )),
            None => e,
        }
    })?;
    // A study file's own keys: it is run by `triax study`, not read as one run's config.
    if let Some(f) = file.filter(|_| {
        ["base", "grid", "list"]
            .iter()
            .any(|k| doc.contains_key(*k))
    }) {
        bail!(
            "{} is a study file (base, [grid], [[list]]), not a run's config: run it with \
             `triax study {} --out DIR`",
            f.display(),
            f.display()
        );
    }
    let mut origins = Origins::new(text, file, set_label);
    for set in sets {
        let (key, value) = parse_set(set)?;
        origins.add_set(key, set);
        insert(&mut doc, key, value).map_err(|e| origins.wrap(key, e))?;
    }
    read_keys(&mut doc, "", &origins)?;
    for note in origins.repeated() {
        crate::console::log(&note);
    }
    let cfg: Config = toml::Value::Table(doc)
        .try_into()
        .map_err(|e: toml::de::Error| anyhow!("{}", e.message()))?;
    cfg.validate()?;
    Ok(cfg)
}

/// `key=value` of an override: the value as TOML, or as text where it is none (`100kPa`).
fn parse_set(set: &str) -> Result<(&str, toml::Value)> {
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| anyhow!("--set expects key=value, got '{set}'"))?;
    let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
    Ok((key.trim(), value))
}

/// Set dotted `key` of `doc` to `value`, making its tables. A program's stage lists are indexed
/// by the stage's number as docs/programs.md counts them, from 1 (`program.stage.2.until.above`,
/// `program.stage.3.stage.1.rate`).
fn insert(doc: &mut toml::Table, key: &str, value: toml::Value) -> Result<()> {
    insert_under(doc, "", key, value)
}

/// `insert` into the table `doc` at dotted `prefix`.
fn insert_under(doc: &mut toml::Table, prefix: &str, key: &str, value: toml::Value) -> Result<()> {
    let (head, rest) = match key.split_once('.') {
        Some((h, r)) => (h, Some(r)),
        None => (key, None),
    };
    if head.is_empty() {
        bail!("'{key}' is no config key (`triax config` lists them)");
    }
    let name = match prefix {
        "" => head.to_string(),
        p => format!("{p}.{head}"),
    };
    let Some(rest) = rest else {
        doc.insert(head.to_string(), value);
        return Ok(());
    };
    if is_stage_list(&name) {
        let stages = match doc.get_mut(head) {
            Some(toml::Value::Array(stages)) => stages.as_mut_slice(),
            None => &mut [],
            Some(_) => bail!("config key '{name}' is not a list of stages"),
        };
        return insert_stage(stages, &name, rest, value);
    }
    let entry = doc
        .entry(head.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let toml::Value::Table(t) = entry else {
        bail!("config key '{head}' is not a table");
    };
    insert_under(t, &name, rest, value)
}

/// Whether dotted `name` is a program's list of stages (`program.stage`, or a group's
/// `program.stage.3.stage`).
fn is_stage_list(name: &str) -> bool {
    name.starts_with("program.") && name.ends_with(".stage")
}

/// Set `rest` (`N` or `N.key…`, N counted from 1) of the stage list `stages` at dotted `name`.
fn insert_stage(
    stages: &mut [toml::Value],
    name: &str,
    rest: &str,
    value: toml::Value,
) -> Result<()> {
    let (index, key) = match rest.split_once('.') {
        Some((i, k)) => (i, Some(k)),
        None => (rest, None),
    };
    let count = stages.len();
    let n = index
        .parse::<usize>()
        .ok()
        .filter(|n| (1..=count).contains(n));
    let Some(n) = n else {
        bail!(
            "'{name}.{index}' names no stage: {name} has {count} stage{} (numbered from 1{})",
            if count == 1 { "" } else { "s" },
            if count == 0 {
                "; the config has none to set"
            } else {
                ""
            }
        );
    };
    let stage = &mut stages[n - 1];
    let Some(key) = key else {
        *stage = value;
        return Ok(());
    };
    let toml::Value::Table(t) = stage else {
        bail!("'{name}.{n}' is not a stage table");
    };
    insert_under(t, &format!("{name}.{n}"), key, value)
}

/// Read every entry of `doc` (under dotted `prefix`) through its key in the key table: units to
/// the canonical value, the range checked; an entry that is no key is refused with the key it
/// most likely meant.
fn read_keys(doc: &mut toml::Table, prefix: &str, origins: &Origins) -> Result<()> {
    for (k, v) in doc.iter_mut() {
        let name = match prefix {
            "" => k.clone(),
            p => format!("{p}.{k}"),
        };
        if name == "program" {
            // Its stages are a list: their numbers read through the unit rules here, the
            // rest by serde, checked by `protocol::program`.
            super::program::read_units(v).map_err(|e| origins.wrap(&name, anyhow!(e)))?;
            continue;
        }
        if let Some(key) = keys::find(&name) {
            *v = key.read(v).map_err(|e| origins.wrap(&name, anyhow!(e)))?;
            continue;
        }
        let section = format!("{name}.");
        let in_section = keys::KEYS.iter().any(|k| k.name.starts_with(&section));
        match v {
            toml::Value::Table(t) if in_section => read_keys(t, &name, origins)?,
            _ => return Err(origins.wrap(&name, unknown_key(&name, in_section))),
        }
    }
    Ok(())
}

/// Why `name` is no key, with the key it most likely meant.
fn unknown_key(name: &str, is_section: bool) -> anyhow::Error {
    if is_section {
        return anyhow!(
            "'{name}' is a section of the config, not a key (`triax config {name}` lists its keys)"
        );
    }
    keys::unknown(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::tests::refusal;
    use crate::testing::assert_holds;

    /// `--set` arguments as `Config` takes them.
    fn sets(s: &[&str]) -> Vec<String> {
        s.iter().map(|s| s.to_string()).collect()
    }

    /// The whole message of `Config::load`'s refusal of `file` with `set` (`{:#}`, as the CLI
    /// prints it).
    fn load_refusal(file: Option<&Path>, set: &[&str]) -> String {
        format!("{:#}", Config::load(file, &sets(set)).unwrap_err())
    }

    #[test]
    fn a_value_with_a_unit_is_the_same_config_as_the_number() {
        let same = |a: &[&str], b: &[&str]| {
            let c = |s: &[&str]| Config::from_toml("", &sets(s)).unwrap();
            assert_eq!(c(a).to_toml(), c(b).to_toml(), "{a:?} vs {b:?}");
        };
        same(
            &["shear.confining_pressure=100kPa"],
            &["shear.confining_pressure=100000"],
        );
        same(
            &["shear.confining_pressure=\"200 kPa\""],
            &["shear.confining_pressure=200e3"],
        );
        same(
            &["shear.max_axial_strain=2%"],
            &["shear.max_axial_strain=0.02"],
        );
        same(
            &["run.dt=0.5us", "shear.strain_per_step=1e-7"],
            &["run.dt=5e-7", "shear.strain_per_step=1e-7"],
        );
        same(&["run.dt=1µs"], &["run.dt=1e-6"]);
        same(&["sample.d_min=3mm"], &[]);
        same(
            &["prepare.stages=[\"50%\", 1]"],
            &["prepare.stages=[0.5, 1.0]"],
        );
        same(
            &["run.checkpoint_minutes=90s"],
            &["run.checkpoint_minutes=1.5"],
        );
        same(&["sample.particles=1e3"], &["sample.particles=1000"]);
        // In a file, as a TOML string.
        let file = Config::from_toml("[shear]\nconfining_pressure = \"50kPa\"\n", &[]).unwrap();
        assert_eq!(file.shear.confining_pressure.to_bits(), 50e3f64.to_bits());
        let err = refusal("shear.confining_pressure=100mm");
        assert_holds(&err, &["mm is a unit of length", "a pressure in Pa"]);
        let err = refusal("sample.particles=10%");
        assert!(err.contains("sample.particles"), "{err}");
    }

    /// A study file or a JSON file given as `--config` was "unknown config key 'base'" or a bare
    /// TOML parse error: each now says what the file is and what to do.
    #[test]
    fn a_study_file_or_a_json_file_as_a_config_says_what_it_is() {
        let dir = crate::output::scratch_dir("config-kind");
        let study = dir.join("study.toml");
        std::fs::write(
            &study,
            "base = \"paper.toml\"\n[grid]\n\"shear.b\" = [0.2]\n",
        )
        .unwrap();
        let err = format!("{:#}", Config::load(Some(&study), &[]).unwrap_err());
        assert!(
            err.contains("is a study file") && err.contains("triax study"),
            "{err}"
        );
        let json = dir.join("run.json");
        std::fs::write(&json, "{\"sample\": {\"particles\": 1000}}\n").unwrap();
        let err = format!("{:#}", Config::load(Some(&json), &[]).unwrap_err());
        assert!(err.contains("a config is TOML"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_error_names_where_the_value_came_from() {
        let dir = crate::output::scratch_dir("config-origin");
        let file = dir.join("run.toml");
        std::fs::write(
            &file,
            "[sample]\nparticles = 1000\n\n[shear]\nmax_axial_strain = 10\n",
        )
        .unwrap();
        let err = load_refusal(Some(&file), &[]);
        assert!(
            err.contains("run.toml line 5: shear.max_axial_strain = 10 is outside"),
            "{err}"
        );
        let err = load_refusal(Some(&file), &["shear.max_axial_strain=0.1", "shear.x=1"]);
        assert!(
            err.contains("--set shear.x=1: unknown config key 'shear.x'"),
            "{err}"
        );
        std::fs::write(&file, "[material]\nstiffness = 1.0\n").unwrap();
        let err = load_refusal(Some(&file), &[]);
        assert!(
            err.contains("run.toml line 2: unknown config key 'material.stiffness'"),
            "{err}"
        );
        let err = load_refusal(None, &["shear.max_axial_strian=0.1"]);
        assert!(
            err.contains("--set shear.max_axial_strian=0.1: unknown config key 'shear.max_axial_strian': did you mean shear.max_axial_strain? (`triax config` lists every key)"),
            "{err}"
        );
        assert!(!err.contains("built-in"), "{err}");
        assert_eq!(err.matches("bad input").count(), 1, "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// A program of two stages and a group of one, as docs/programs.md writes it.
    const PROGRAM: &str = r#"
[[program.stage]]
path = "ctc"
until = { quantity = "q/p", above = 0.8 }
[[program.stage]]
path = "cte"
until = { quantity = "q", below = 0.0 }
[[program.stage]]
repeat = 2
[[program.stage.stage]]
path = "ctc"
until = { quantity = "q", above = 30e3 }
"#;

    #[test]
    fn a_set_names_a_program_stage_by_its_number_from_one() {
        let cfg = Config::from_toml(
            PROGRAM,
            &sets(&[
                "program.stage.2.until.below=-5e3",
                "program.stage.1.rate=2e-6",
                "program.stage.3.stage.1.until.above=40e3",
                "program.stage.3.repeat=4",
            ]),
        )
        .unwrap();
        let stages = cfg.program.unwrap().stage;
        assert_eq!(stages.len(), 3);
        assert_eq!(stages[0].rate, Some(2e-6));
        assert_eq!(stages[1].rate, None, "stage 2 is the second, not the first");
        assert_eq!(stages[1].until.as_ref().unwrap().below, Some(-5e3));
        assert_eq!(stages[0].until.as_ref().unwrap().above, Some(0.8));
        assert_eq!(stages[2].repeat, Some(4));
        assert_eq!(stages[2].stage[0].until.as_ref().unwrap().above, Some(40e3));
        // A whole stage, as the docs write it.
        let whole =
            "program.stage.2={ path = \"cte\", until = { quantity = \"q\", below = -1e3 } }";
        let cfg = Config::from_toml(PROGRAM, &sets(&[whole])).unwrap();
        let stages = cfg.program.unwrap().stage;
        assert_eq!(stages[1].until.as_ref().unwrap().below, Some(-1e3));
        assert_eq!(stages.len(), 3);
        // 0, past the end, no number, and stages where the config has none: refused, naming the
        // count.
        let refused = |set: &str, text: &str| {
            format!("{:#}", Config::from_toml(text, &sets(&[set])).unwrap_err())
        };
        for (set, says) in [
            ("program.stage.0.rate=1e-6", "program.stage has 3 stages"),
            ("program.stage.4.rate=1e-6", "program.stage has 3 stages"),
            (
                "program.stage.two.rate=1e-6",
                "'program.stage.two' names no stage",
            ),
            (
                "program.stage.3.stage.2.rate=1e-6",
                "program.stage.3.stage has 1 stage ",
            ),
        ] {
            let err = refused(set, PROGRAM);
            assert!(err.contains(says), "{set}: {err}");
        }
        // A config without stages (here the built-in one): the command line's set is named.
        let err = load_refusal(None, &["program.stage.1.rate=1e-6"]);
        assert_holds(
            &err,
            &[
                "--set program.stage.1.rate=1e-6",
                "program.stage has 0 stages",
            ],
        );
    }

    #[test]
    fn a_shear_of_a_sample_takes_the_samples_own_sample_and_preparation() {
        let sample = Config::from_toml(
            "",
            &["sample.particles=1000".into(), "sample.seed=7".into()],
        )
        .unwrap();
        let cfg = Config::from_toml("", &["shear.confining_pressure=50kPa".into()]).unwrap();
        let (eff, differ) = cfg.with_sample_of(&sample).unwrap();
        assert_eq!((eff.sample.particles, eff.sample.seed), (1000, 7));
        assert_eq!(eff.shear.confining_pressure, 50e3);
        assert_eq!(differ, ["sample"]);
        // A sample jammed with more friction than this config's shear is refused.
        let rough = Config::from_toml("", &["prepare.friction=0.3".into()]).unwrap();
        let smooth = Config::from_toml("", &["material.friction=0.1".into()]).unwrap();
        assert!(smooth.with_sample_of(&rough).is_err());
    }
}
