//! What a run is (`identity.json` in a run directory, `SAMPLE.identity.json` beside a
//! preparation's sample), written before its first row or checkpoint and compared by every reader
//! that could take one run for another: `--resume`, a finished run met again, a study counting a
//! task done, `study collect`.
//!
//! A shear's identity is its effective config (every `--set` applied, `[sample]` and `[prepare]`
//! those of the sample it shears), its stress path, the digest of its sample's state and its
//! engine; a preparation's is its config and its engine. The engine is kept apart: a run may be
//! let go on on another one (`--allow-engine-change`), and then it lists both.

use super::StressPath;
use crate::config::Config;
use crate::engine::State;
use crate::error::{Class, ResultExt};
use anyhow::{Context, Result};
use std::collections::BTreeMap;

/// A run directory's identity file.
pub const IDENTITY_FILE: &str = "identity.json";

/// An engine a run ran on: its backend and device (the CPU's without its thread count, which
/// changes no result).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Engine {
    pub backend: String,
    pub device: String,
}

/// What a run is.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Identity {
    /// The stress path of a shear (none for a preparation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<StressPath>,
    /// FNV-1a 64 (hex) of the sheared sample's state (`digest`; none for a preparation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_digest: Option<String>,
    /// The engines the run ran on, in order: one, unless a resume was let change it.
    pub engines: Vec<Engine>,
    /// Every key of the effective config (dotted) with its value as TOML writes it.
    pub config: BTreeMap<String, String>,
    /// Where the run was continued past an earlier end (`triax shear --extend`), oldest first;
    /// none for a run made in one go. Not compared: an extended run is the run made straight.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extended: Vec<Extension>,
}

/// One extension of a finished shear: from which end it went on, by which triax.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Extension {
    /// The `shear.max_axial_strain` (–) the run had finished at, and its step there.
    pub from_max_axial_strain: f64,
    pub from_step: u64,
    /// The triax that went on (`triax VERSION`).
    pub by: String,
}

/// A key whose value differs between two identities: its value there (recorded) and here (now).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Difference {
    pub key: String,
    pub there: String,
    pub here: String,
}

/// Config keys that change no result and so do not tell two runs apart: the wall-time interval
/// of checkpoints (they are written at restart boundaries fixed in steps, `protocol`), which a
/// requeued job on another cluster may well set otherwise.
const NO_RESULT_KEYS: &[&str] = &["run.checkpoint_minutes"];

/// The config's keys that tell runs apart (all but `NO_RESULT_KEYS`).
fn compared(config: &BTreeMap<String, String>) -> BTreeMap<String, String> {
    let mut k = config.clone();
    k.retain(|key, _| !NO_RESULT_KEYS.contains(&key.as_str()));
    k
}

/// What a difference's missing side reads as.
const ABSENT: &str = "(absent)";

impl Identity {
    /// A shear of `sample` along `path` with the effective config `cfg` on `engine` (of a sample
    /// not prepared yet: its digest unknown, and not compared).
    pub fn shear(
        cfg: &Config,
        path: StressPath,
        sample: Option<&State>,
        engine: Engine,
    ) -> Identity {
        Identity {
            path: Some(path),
            sample_digest: sample.map(digest),
            engines: vec![engine],
            config: config_keys(cfg),
            extended: Vec::new(),
        }
    }

    /// A preparation with `cfg` on `engine`.
    pub fn preparation(cfg: &Config, engine: Engine) -> Identity {
        Identity {
            path: None,
            sample_digest: None,
            engines: vec![engine],
            config: config_keys(cfg),
            extended: Vec::new(),
        }
    }

    /// Everything but the engine, as (key, value): `path`, `sample.digest`, the config's keys
    /// but those that change no result (`NO_RESULT_KEYS`).
    fn keys(&self) -> BTreeMap<String, String> {
        let mut k = compared(&self.config);
        if let Some(p) = self.path {
            k.insert("path".into(), p.name().into());
        }
        if let Some(d) = &self.sample_digest {
            k.insert("sample.digest".into(), d.clone());
        }
        k
    }

    /// The keys (the engine apart) whose values differ, in key order: `self` there, `now` here.
    /// A digest that one of them does not know is not compared.
    pub fn differences(&self, now: &Identity) -> Vec<Difference> {
        let (mut a, mut b) = (self.keys(), now.keys());
        if self.sample_digest.is_none() || now.sample_digest.is_none() {
            a.remove("sample.digest");
            b.remove("sample.digest");
        }
        differing(&a, &b)
    }

    /// The config keys whose values differ between this identity (there) and `cfg` (here).
    pub fn config_differences(&self, cfg: &Config) -> Vec<Difference> {
        differing(&compared(&self.config), &compared(&config_keys(cfg)))
    }

    /// The engine the run is on now (its last).
    pub fn engine(&self) -> Option<&Engine> {
        self.engines.last()
    }

    /// The run going on on `engine`: added to its engines where it is another.
    pub fn going_on(mut self, engine: &Engine) -> Identity {
        if self.engine() != Some(engine) {
            self.engines.push(engine.clone());
        }
        self
    }

    /// The backends and the devices the run ran on, as a summary says them: `gpu→cpu`, each
    /// once where it did not change.
    pub fn engines_text(&self) -> (String, String) {
        let chain = |f: fn(&Engine) -> &str| {
            let mut parts: Vec<&str> = self.engines.iter().map(f).collect();
            parts.dedup();
            parts.join("→")
        };
        (chain(|e| &e.backend), chain(|e| &e.device))
    }
}

/// The keys whose values differ between `a` (there) and `b` (here), in key order.
fn differing(a: &BTreeMap<String, String>, b: &BTreeMap<String, String>) -> Vec<Difference> {
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let value =
        |m: &BTreeMap<String, String>, k: &str| m.get(k).cloned().unwrap_or_else(|| ABSENT.into());
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| Difference {
            key: k.clone(),
            there: value(a, k),
            here: value(b, k),
        })
        .collect()
}

/// `key = A there, B here; …`, for a refusal.
pub fn describe(differences: &[Difference]) -> String {
    differences
        .iter()
        .map(|d| format!("{} = {} there, {} here", d.key, d.there, d.here))
        .collect::<Vec<_>>()
        .join("; ")
}

/// Keys that change a shear and not the sample it shears: `shear.*`, a loading program
/// (`program.*`) and the shear's friction (the preparation's is `prepare.friction`). Two
/// preparations that differ only in these make one sample.
pub fn shear_only(key: &str) -> bool {
    key.starts_with("shear.") || key.starts_with("program.") || key == "material.friction"
}

/// The keys whose values differ between the configs `there` and `here`.
pub fn differences_of(there: &Config, here: &Config) -> Vec<Difference> {
    let id = |c: &Config| Identity {
        path: None,
        sample_digest: None,
        engines: Vec::new(),
        config: config_keys(c),
        extended: Vec::new(),
    };
    id(there).differences(&id(here))
}

/// Every key of `cfg`, dotted, with its value as TOML writes it.
pub fn config_keys(cfg: &Config) -> BTreeMap<String, String> {
    fn flat(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flat(&key, v, out);
                }
            }
            v => {
                out.insert(prefix.to_string(), v.to_string());
            }
        }
    }
    let mut out = BTreeMap::new();
    let v: toml::Value = toml::from_str(&cfg.to_toml()).expect("a config's own TOML parses");
    flat("", &v, &mut out);
    out
}

/// FNV-1a 64 of a state's numbers (cell, radii, positions, velocities, spins, contacts), as 16 hex
/// digits: two samples with one digest are one sample.
pub fn digest(s: &State) -> String {
    let mut b = Vec::with_capacity(24 + s.len() * 80 + s.contacts.len() * 32);
    let mut f = |x: f64| b.extend_from_slice(&x.to_le_bytes());
    s.cell.length.iter().for_each(|&x| f(x));
    s.radius.iter().for_each(|&x| f(x));
    for a in [&s.pos, &s.vel, &s.omega] {
        a.iter().flatten().for_each(|&x| f(x));
    }
    for c in &s.contacts {
        b.extend_from_slice(&c.i.to_le_bytes());
        b.extend_from_slice(&c.j.to_le_bytes());
        c.ft.iter()
            .for_each(|&x| b.extend_from_slice(&x.to_le_bytes()));
    }
    format!("{:016x}", crate::sample::fnv1a(&b))
}

/// The identity file `file` (None where there is none). One that cannot be read is bad input: the
/// run it describes is unknown, and only `--overwrite` replaces it.
pub fn read_identity(file: &std::path::Path) -> Result<Option<Identity>> {
    let text = match std::fs::read_to_string(file) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", file.display())),
    };
    serde_json::from_str(&text)
        .map(Some)
        .with_context(|| {
            format!(
                "{} cannot be read, so the run it describes is unknown (--overwrite replaces it)",
                file.display()
            )
        })
        .class(Class::BadInput)
}

pub fn write_identity(file: &std::path::Path, id: &Identity) -> Result<()> {
    crate::output::write_json(file, id)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(sets: &[&str]) -> Config {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Config::from_toml("", &sets).unwrap()
    }

    fn cpu() -> Engine {
        Engine {
            backend: "cpu".into(),
            device: "CPU f64 reference".into(),
        }
    }

    fn gpu() -> Engine {
        Engine {
            backend: "gpu".into(),
            device: "a GPU".into(),
        }
    }

    #[test]
    fn the_keys_that_differ_are_named_with_both_values() {
        let c = cfg(&["sample.particles=32"]);
        let s = crate::sample::generate(&c);
        let a = Identity::shear(&c, StressPath::Ctc, Some(&s), cpu());
        assert!(a.differences(&a.clone()).is_empty());
        // The checkpoints' wall-time interval changes no result, so no run either.
        let requeued = cfg(&["sample.particles=32", "run.checkpoint_minutes=30"]);
        let r = Identity::shear(&requeued, StressPath::Ctc, Some(&s), cpu());
        assert!(a.differences(&r).is_empty());
        assert!(a.config_differences(&requeued).is_empty());
        let other = cfg(&["sample.particles=32", "shear.confining_pressure=2e5"]);
        let b = Identity::shear(&other, StressPath::Psc, Some(&s), gpu());
        let d = a.differences(&b);
        let keys: Vec<&str> = d.iter().map(|d| d.key.as_str()).collect();
        // The engine is not among them: it is compared apart.
        assert_eq!(keys, ["path", "shear.confining_pressure"]);
        assert_eq!((d[0].there.as_str(), d[0].here.as_str()), ("ctc", "psc"));
        assert_eq!(
            describe(&d[1..]),
            "shear.confining_pressure = 100000.0 there, 200000.0 here"
        );
    }

    #[test]
    fn another_sample_of_the_same_size_is_told_by_its_digest() {
        let c = cfg(&["sample.particles=32"]);
        let s = crate::sample::generate(&c);
        let mut moved = s.clone();
        moved.pos[3][1] = f64::from_bits(moved.pos[3][1].to_bits() + 1);
        let a = Identity::shear(&c, StressPath::Ctc, Some(&s), cpu());
        let b = Identity::shear(&c, StressPath::Ctc, Some(&moved), cpu());
        let d = a.differences(&b);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].key, "sample.digest");
        assert_ne!(digest(&s), digest(&moved));
        // Before its sample is prepared, a shear's digest is not known, nor compared.
        let unknown = Identity::shear(&c, StressPath::Ctc, None, cpu());
        assert!(a.differences(&unknown).is_empty());
    }

    #[test]
    fn an_engine_change_is_listed_in_order_and_said_once_where_it_is_not_one() {
        let c = cfg(&["sample.particles=32"]);
        let id = Identity::preparation(&c, gpu());
        assert_eq!(id.clone().going_on(&gpu()).engines.len(), 1);
        let changed = id.going_on(&cpu());
        assert_eq!(changed.engine(), Some(&cpu()));
        assert_eq!(
            changed.engines_text(),
            ("gpu→cpu".into(), "a GPU→CPU f64 reference".into())
        );
    }

    #[test]
    fn an_identity_reads_back_equal_and_a_damaged_one_is_bad_input() {
        let dir = std::env::temp_dir().join(format!("triax-identity-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(IDENTITY_FILE);
        assert_eq!(read_identity(&file).unwrap(), None);
        let c = cfg(&["sample.particles=32"]);
        let id = Identity::shear(
            &c,
            StressPath::Psc,
            Some(&crate::sample::generate(&c)),
            cpu(),
        );
        write_identity(&file, &id).unwrap();
        assert_eq!(read_identity(&file).unwrap(), Some(id));
        std::fs::write(&file, "{\"path\": ").unwrap();
        let e = read_identity(&file).unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        assert!(format!("{e:#}").contains("--overwrite"), "{e:#}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
