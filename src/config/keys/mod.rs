//! The key table: every config key once, with its type, unit, physical range, meaning and where
//! the paper gives it. Validation reads its ranges, `triax config` prints it, `configs/paper.toml`
//! and docs/config.md are written from it (and tested against it), and figures read their axis
//! names and units from it. The defaults are the `Default` impls of the section structs (the
//! paper's values), read through the config's own TOML: `config::mod`'s, and `[material]`'s beside
//! its keys in `material`.

mod material;
mod prepare;
mod run;
mod sample;
mod shear;

use super::units::{parse, Quantity, UnitError};
pub use material::MaterialConfig;
use std::fmt;

/// What a key's value is.
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// A real number.
    Float,
    /// A whole number.
    Int,
    /// A list of real numbers.
    Floats,
    /// One of a set of names.
    Choice(fn() -> Vec<&'static str>),
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Float => "number",
            Kind::Int => "integer",
            Kind::Floats => "list of numbers",
            Kind::Choice(_) => "name",
        }
    }
}

/// One end of a range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    pub value: f64,
    /// Whether the end itself is allowed.
    pub closed: bool,
}

/// The physical range of a number: `[lo, hi]`, `(lo, hi]`, …. A tolerance, rate or interval
/// has a smallest value too, not 0: at 1e-300 a stage never converges (it runs to
/// `prepare.max_steps`, hours at 8000 spheres) and a shear needs ~1e299 steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    pub lo: Bound,
    pub hi: Bound,
}

const fn range(lo: f64, lo_closed: bool, hi: f64, hi_closed: bool) -> Range {
    Range {
        lo: Bound {
            value: lo,
            closed: lo_closed,
        },
        hi: Bound {
            value: hi,
            closed: hi_closed,
        },
    }
}

/// `[lo, hi]`.
const fn closed(lo: f64, hi: f64) -> Range {
    range(lo, true, hi, true)
}

/// `(lo, hi]`.
const fn above(lo: f64, hi: f64) -> Range {
    range(lo, false, hi, true)
}

/// `[lo, hi)`.
const fn below(lo: f64, hi: f64) -> Range {
    range(lo, true, hi, false)
}

/// `(lo, hi)`.
const fn open(lo: f64, hi: f64) -> Range {
    range(lo, false, hi, false)
}

/// No range: a name.
const NAMES: Range = closed(f64::NAN, f64::NAN);

impl Range {
    /// Whether `v` lies in the range (never for NaN or ±inf).
    pub fn contains(&self, v: f64) -> bool {
        let lo = if self.lo.closed {
            v >= self.lo.value
        } else {
            v > self.lo.value
        };
        let hi = if self.hi.closed {
            v <= self.hi.value
        } else {
            v < self.hi.value
        };
        v.is_finite() && lo && hi
    }

    #[cfg(test)]
    fn is_none(&self) -> bool {
        self.lo.value.is_nan()
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}{}, {}{}",
            if self.lo.closed { "[" } else { "(" },
            number(self.lo.value),
            number(self.hi.value),
            if self.hi.closed { "]" } else { ")" }
        )
    }
}

/// A number as a person writes it: 100000, 0.003, 1e-6, 1e9, 2147483647.
pub fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-3..1e7).contains(&v.abs()) {
        return format!("{v}");
    }
    let short = format!("{v:e}");
    let digits = short
        .split('e')
        .next()
        .unwrap_or("")
        .replace(['-', '.'], "")
        .len();
    if v.fract() == 0.0 && v.abs() < 1e19 && digits > 4 {
        // A whole number of many digits reads better with all of them.
        format!("{}", v as i64)
    } else {
        short
    }
}

/// How a key reads on a figure: the unit shown and what a canonical value is multiplied by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shown {
    pub symbol: &'static str,
    pub factor: f64,
    /// Whether it is varied by decades (a log axis).
    pub log: bool,
}

const fn shown(symbol: &'static str, factor: f64) -> Shown {
    Shown {
        symbol,
        factor,
        log: false,
    }
}

const fn shown_log(symbol: &'static str, factor: f64) -> Shown {
    Shown {
        symbol,
        factor,
        log: true,
    }
}

/// One config key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted TOML path, as `--set` names it.
    pub name: &'static str,
    pub kind: Kind,
    /// Which units a value may be written in.
    pub quantity: Quantity,
    /// The canonical unit its values are stored and printed in ("–" for a pure number).
    pub unit: &'static str,
    /// The physical range (every number has one; none for a name).
    pub range: Range,
    /// What it is, in a few words (figure axes).
    pub label: &'static str,
    /// How it reads on a figure.
    pub shown: Shown,
    /// What it does, in a sentence or two.
    pub meaning: &'static str,
    /// Where the paper gives it, or "not in the paper".
    pub source: &'static str,
    /// A value to show for a key without a default.
    pub example: Option<&'static str>,
}

use Kind::{Choice, Float, Floats, Int};
use Quantity::{Coefficient, Fraction, Time};

/// The largest i64, the largest integer a TOML file holds.
const I64_MAX: f64 = i64::MAX as f64;

/// Every config key, section by section, in the order of `configs/paper.toml` (`in_sections`;
/// new keys go at the end): each section's rows from its file, the contact-law and rolling
/// keys of `material` (added later) last.
pub static KEYS: &[Key] = &ALL;

/// How many keys the sections hold together.
const COUNT: usize = sample::KEYS.len()
    + material::KEYS.len()
    + run::KEYS.len()
    + prepare::KEYS.len()
    + shear::KEYS.len()
    + material::LAW.len();

static ALL: [Key; COUNT] = concat([
    sample::KEYS,
    material::KEYS,
    run::KEYS,
    prepare::KEYS,
    shear::KEYS,
    material::LAW,
]);

/// The sections' rows one after the other, at compile time.
const fn concat<const N: usize>(parts: [&[Key]; 6]) -> [Key; N] {
    let mut out = [parts[0][0]; N];
    let (mut p, mut n) = (0, 0);
    while p < parts.len() {
        let mut i = 0;
        while i < parts[p].len() {
            out[n] = parts[p][i];
            (i, n) = (i + 1, n + 1);
        }
        p += 1;
    }
    assert!(n == N, "COUNT is the sections' length");
    out
}

/// Every key, each section's together in the order of its first key (keys appended to the end of
/// `KEYS` join their section): the order of `configs/paper.toml` and the reference pages.
pub fn in_sections() -> Vec<&'static Key> {
    let mut sections: Vec<&str> = Vec::new();
    for k in KEYS {
        if !sections.contains(&k.split().0) {
            sections.push(k.split().0);
        }
    }
    sections
        .iter()
        .flat_map(|s| KEYS.iter().filter(move |k| k.split().0 == *s))
        .collect()
}

/// The key named `name`.
pub fn find(name: &str) -> Option<&'static Key> {
    KEYS.iter().find(|k| k.name == name)
}

/// Why `name` is no key: the key it most likely meant, and where every key is listed.
pub fn unknown(name: &str) -> anyhow::Error {
    let meant = did_you_mean(name).map_or(String::new(), |k| format!(": did you mean {k}?"));
    anyhow::anyhow!("unknown config key '{name}'{meant} (`triax config` lists every key)")
}

/// The key a mistyped `name` most likely meant: the same last part in another section, else the
/// nearest by edit distance (within a third of the longer last part, whose first letters agree).
pub fn did_you_mean(name: &str) -> Option<&'static str> {
    let leaf = |n: &str| n.rsplit('.').next().unwrap_or(n).to_string();
    if let Some(k) = KEYS.iter().find(|k| leaf(k.name) == leaf(name)) {
        return Some(k.name);
    }
    // A word left out (`shear.max_strain`): every word of the name in one key of its section.
    let section = |n: &str| n.split('.').next().unwrap_or("").to_string();
    let words = leaf(name);
    let words: Vec<&str> = words.split('_').collect();
    if let Some(k) = KEYS.iter().find(|k| {
        section(k.name) == section(name)
            && leaf(k.name).split('_').count() > words.len()
            && words
                .iter()
                .all(|w| leaf(k.name).split('_').any(|kw| kw == *w))
    }) {
        return Some(k.name);
    }
    let (best, d) = KEYS
        .iter()
        .map(|k| (k.name, edit_distance(k.name, name)))
        .min_by_key(|&(_, d)| d)?;
    // Near only relative to the key's own part and sharing its first letter: `shear.foo` is three
    // edits from `shear.b`, which no one meant.
    let (typed, key) = (leaf(name), leaf(best));
    let long = typed.chars().count().max(key.chars().count());
    (d <= long / 3 && typed.chars().next() == key.chars().next()).then_some(best)
}

/// Levenshtein distance, by characters.
pub(crate) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let up = row[j + 1];
            row[j + 1] = (diag + usize::from(ca != cb)).min(up + 1).min(row[j] + 1);
            diag = up;
        }
    }
    row[b.len()]
}

impl Key {
    /// The section (`shear`) and the key within it (`max_axial_strain`, `path.x1`).
    pub fn split(&self) -> (&'static str, &'static str) {
        self.name.split_once('.').expect("a key has a section")
    }

    /// The value of a config entry in canonical form (a number with a unit read, an integer where
    /// a float is due, a whole float where an integer is), checked against the range: or why not,
    /// naming the key, the value and the range.
    pub fn read(&self, v: &toml::Value) -> Result<toml::Value, String> {
        match self.kind {
            Float => self.number(v).map(toml::Value::Float),
            Int => {
                let x = self.number(v)?;
                match v {
                    // Exact, where a double would round a large seed.
                    toml::Value::Integer(_) => Ok(v.clone()),
                    _ if x.fract() == 0.0 => Ok(toml::Value::Integer(x as i64)),
                    _ => Err(format!(
                        "{} = {} must be a whole number",
                        self.name,
                        show(v)
                    )),
                }
            }
            Floats => {
                let toml::Value::Array(items) = v else {
                    return Err(self.expects(v));
                };
                items
                    .iter()
                    .map(|i| self.number(i).map(toml::Value::Float))
                    .collect::<Result<Vec<_>, _>>()
                    .map(toml::Value::Array)
            }
            Choice(choices) => {
                let choices = choices();
                match v {
                    toml::Value::String(s) if choices.contains(&s.as_str()) => Ok(v.clone()),
                    _ => Err(format!(
                        "{} = {} is not one of its choices: {}",
                        self.name,
                        show(v),
                        choices.join(", ")
                    )),
                }
            }
        }
    }

    /// A number of this key's quantity, in its range.
    fn number(&self, v: &toml::Value) -> Result<f64, String> {
        let x = match v {
            toml::Value::Float(x) => *x,
            toml::Value::Integer(i) => *i as f64,
            toml::Value::String(s) => parse(self.quantity, s).map_err(|e| self.unit_error(v, e))?,
            _ => return Err(self.expects(v)),
        };
        if !self.range.contains(x) {
            return Err(format!(
                "{} = {} is outside {}{}{}",
                self.name,
                show(v),
                self.range,
                self.unit_suffix(),
                self.hint(x)
            ));
        }
        Ok(x)
    }

    /// " Pa", " × d_max", or nothing for a pure number.
    pub fn unit_suffix(&self) -> String {
        match self.unit {
            "–" => String::new(),
            u => format!(" {u}"),
        }
    }

    fn expects(&self, v: &toml::Value) -> String {
        format!(
            "{} expects {} ({}), got {}",
            self.name,
            self.kind.name(),
            self.unit,
            show(v)
        )
    }

    fn unit_error(&self, v: &toml::Value, e: UnitError) -> String {
        unit_refusal(self.name, &show(v), self.quantity, self.unit, e)
    }

    /// What a value outside the range may have meant: a percentage for a fraction, an angle for a
    /// friction coefficient, microseconds for a time of a second or more.
    fn hint(&self, x: f64) -> String {
        let micro = || parse(Time, &format!("{}us", number(x))).unwrap_or(f64::NAN);
        match self.quantity {
            Time if x >= 1.0 && x > self.range.hi.value && self.range.contains(micro()) => {
                format!(
                    ": did you mean {} µs? (a bare number is in s: write {}us or {})",
                    number(x),
                    number(x),
                    number(micro())
                )
            }
            Fraction if x >= 1.0 && self.range.contains(x / 100.0) => format!(
                ": did you mean {} % = {}? (a fraction: write {} or {}%)",
                number(x),
                number(x / 100.0),
                number(x / 100.0),
                number(x)
            ),
            Coefficient if x > self.range.hi.value && x < 90.0 => format!(
                ": μ is a coefficient, not an angle (a friction angle of {}° is μ = tan {}° = {:.3})",
                number(x),
                number(x),
                x.to_radians().tan()
            ),
            _ => String::new(),
        }
    }
}

/// A config value as it was written: a number shortly (1e300, not 300 digits), text quoted.
fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => number(*x),
        toml::Value::String(s) => format!("\"{s}\""),
        other => other.to_string(),
    }
}

/// Why `shown` (a value as written) is no value of the key `name`, a `q` stored in `unit`: the
/// one wording of a unit's refusal, for the key table and a program's stage values.
pub(crate) fn unit_refusal(
    name: &str,
    shown: &str,
    q: Quantity,
    unit: &str,
    e: UnitError,
) -> String {
    let what = q.what();
    // "a fraction in – (units %)" says nothing to a reader: a dimensionless key says how to write it.
    let kind = match (q, q.accepted().as_str()) {
        (Quantity::Fraction, _) => format!("{what} without a unit: write 0.1 or \"10%\""),
        (_, "") if matches!(unit, "–" | "") => format!("{what} without a unit"),
        (_, "") => format!("{what} in {unit}, written without a unit"),
        (_, list) => format!("{what} in {unit} (units {list})"),
    };
    let why = match e {
        UnitError::NotANumber => "is not a number".to_string(),
        e => format!("has the wrong unit: {e}"),
    };
    format!("{name} = {shown} {why}; {name} is {kind}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_say_their_ends_and_hold_no_nan_or_infinity() {
        assert_eq!(above(1.0, 10.0).to_string(), "(1, 10]");
        assert_eq!(closed(1.0, 1e9).to_string(), "[1, 1e9]");
        assert_eq!(open(0.0, 0.5).to_string(), "(0, 0.5)");
        assert_eq!(closed(2.0, 2147483647.0).to_string(), "[2, 2147483647]");
        assert_eq!(below(0.0, 1.0).to_string(), "[0, 1)");
        let r = above(1.0, 10.0);
        assert!(!r.contains(1.0) && r.contains(10.0) && r.contains(1.05));
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(!closed(f64::MIN, f64::MAX).contains(v));
        }
        assert_eq!(number(1e-6), "1e-6");
        assert_eq!(number(1e300), "1e300");
        assert_eq!(number(100000.0), "100000");
        assert_eq!(number(0.0045), "0.0045");
    }

    #[test]
    fn a_mistyped_key_is_matched_to_the_one_meant() {
        for (typo, meant) in [
            ("shear.max_axial_strian", "shear.max_axial_strain"),
            ("shear.max_strain", "shear.max_axial_strain"),
            ("shaer.strain_per_step", "shear.strain_per_step"),
            ("material.dt", "run.dt"),
            ("sample.particle", "sample.particles"),
            ("prepare.overshot", "prepare.overshoot"),
        ] {
            assert_eq!(did_you_mean(typo), Some(meant), "{typo}");
        }
        assert_eq!(
            did_you_mean("sheer.max_axial_strian"),
            Some("shear.max_axial_strain")
        );
        // Nonsense is matched to nothing, however short the keys near it.
        for nonsense in [
            "material.stiffness",
            "x",
            "shear.foo",
            "shear.bxyz",
            "run.ab",
            "shear.c",
        ] {
            assert_eq!(did_you_mean(nonsense), None, "{nonsense}");
        }
        let e = unknown("shear.foo").to_string();
        assert!(
            !e.contains("did you mean") && e.contains("`triax config` lists every key"),
            "{e}"
        );
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn every_key_is_documented_once_with_a_unit_a_range_and_a_meaning() {
        for (i, k) in KEYS.iter().enumerate() {
            assert!(
                KEYS[..i].iter().all(|o| o.name != k.name),
                "{} twice",
                k.name
            );
            assert!(!k.unit.is_empty(), "{}: no unit", k.name);
            assert!(k.meaning.ends_with('.'), "{}: no meaning", k.name);
            assert!(!k.source.is_empty() && !k.label.is_empty(), "{}", k.name);
            match k.kind {
                Choice(c) => assert!(k.range.is_none() && !c().is_empty(), "{}", k.name),
                _ => assert!(
                    k.range.lo.value.is_finite()
                        && k.range.hi.value.is_finite()
                        && k.range.lo.value < k.range.hi.value,
                    "{}: no range",
                    k.name
                ),
            }
        }
    }
}
