//! Run configuration: the schema and its defaults (the paper's values), loading a file with
//! `--set` overrides by dotted TOML path, and validation. Every key's unit, range, meaning and
//! source is in the key table (`keys`); `configs/paper.toml` and docs/config.md are written from it.

mod derived;
pub mod docs;
pub mod keys;
mod load;
mod origin;
pub mod program;
pub mod units;
mod validate;

use anyhow::{anyhow, Result};
pub use keys::MaterialConfig;
use serde::{Deserialize, Serialize};
pub use validate::{law_warning, pressure_warning, warnings};

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub sample: SampleConfig,
    pub material: MaterialConfig,
    pub run: RunConfig,
    pub prepare: PrepareConfig,
    pub shear: ShearConfig,
    /// A loading program (`[program]`): none by default, and then left out of the TOML.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub program: Option<program::ProgramConfig>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SampleConfig {
    /// Number of spheres (–). Paper §3: 8000.
    pub particles: usize,
    /// Seed of the size draw (–). Same seed → bit-identical sample.
    pub seed: u64,
    /// Smallest and largest diameter (m). Paper §3: 3.0 and 4.5 mm.
    pub d_min: f64,
    pub d_max: f64,
    /// Number of evenly spaced diameter classes (–). Paper §3: 16.
    pub classes: usize,
    /// Grid spacing of the initial sparse sample, in units of d_max (–): > 1 so nothing touches.
    pub grid_spacing: f64,
    /// Initial cell length ratios L1 : L2 : L3 (–, three numbers in [0.1, 10]): [2, 1, 1] makes x1
    /// twice x2 and x3, so that a sample compressed along x1 to 50 % is still within 1 : 2.
    /// Default [1, 1, 1] (a cube, the paper's), left out of the TOML there, so that a cubic sample
    /// embeds the text (and has the identity) it had before the key.
    #[serde(skip_serializing_if = "is_cube")]
    pub aspect: Vec<f64>,
}

/// The default `sample.aspect`: a cube.
pub const CUBE: [f64; 3] = [1.0; 3];
fn is_cube(v: &[f64]) -> bool {
    v == CUBE
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Time step (s). Paper Table 1: 1e-6.
    pub dt: f64,
    /// Verlet skin of the preparation as a fraction of d_min (–). Not in the paper; affects speed
    /// only. Default 0.05: the quench moves spheres fast, and a thinner skin rebuilds more.
    pub skin: f64,
    /// Verlet skin of the shear as a fraction of d_min (–). Not in the paper; affects speed only.
    /// Default 0.002: spheres move slowly in a shear, and a thinner skin lists fewer open pairs
    /// (README, Performance: the CPU's best for the paper's shears; the GPU's is not measured).
    pub shear_skin: f64,
    /// Steps between two servo updates (–). Not in the paper (OVAL updates every step).
    pub servo_interval: u32,
    /// Steps between two decisions whether to rebuild the neighbour list (–); speed only, no
    /// contact is missed at any value (`engine::ListRule`). Default 20, from `triax bench`.
    pub rebuild_check_every: u32,
    /// Wall time between two checkpoints of a running preparation (minutes); they are written at
    /// restart boundaries (`protocol::RESTART_EVERY` steps apart) once this much time has passed.
    pub checkpoint_minutes: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PrepareConfig {
    /// Final isotropic pressure (Pa). Paper §3: 100 kPa.
    pub pressure: f64,
    /// Intermediate stages as fractions of `pressure` (–). Paper §3: "in different stages".
    pub stages: Vec<f64>,
    /// A stage is done when every stress is within this fraction of its target (–).
    pub stress_tolerance: f64,
    /// ... and, for a stage that must end at rest, the unbalanced-force ratio is below this (–);
    /// `fire` polishes to a tenth of it.
    pub unbalanced_tolerance: f64,
    /// Largest strain per step the isotropic servo applies, either way (–).
    pub max_strain_per_step: f64,
    /// Give up after this many steps (–).
    pub max_steps: u64,
    /// Viscous body damping while compressing, fraction of critical (–). The paper gives one
    /// damping (Table 1: 0.05) and does not say whether its preparation used another; default 0.05.
    pub damping: f64,
    /// Interparticle friction μ of every preparation stage (the quench, the FIRE or damped stages,
    /// the hold), with tangential springs as in the shear (–). Default 0: the paper's frictionless
    /// compression (§3). Above 0 the packing jams looser with fewer contacts (README: "Density as
    /// a knob"); at most `material.friction`. Left out of the config's TOML when 0, so that a
    /// frictionless sample or checkpoint embeds the text it did before the key existed.
    #[serde(skip_serializing_if = "is_zero")]
    pub friction: f64,
    /// How the packing is brought to rest (the paper does not say): `fire` (default) compresses the
    /// grid at `compression_rate` (damped) to `quench_void_ratio`, relaxes it there with the FIRE
    /// minimiser at a fixed cell, then brings it to rest with FIRE while the servo relaxes the
    /// cell (at `overshoot` × `pressure` first if `overshoot` > 1), at `pressure`; `damped` servoes
    /// through `stages` with damped dynamics only (slow: the packing creeps at constant stress, see
    /// the README).
    pub method: PrepareMethod,
    /// Isotropic compressive strain per step of the quench from the sparse grid (–), `fire` only.
    pub compression_rate: f64,
    /// Void ratio the quench compresses the grid to (–), `fire` only: the knob of the prepared
    /// state. At or just past the jamming point of the quench the relaxed packing keeps about this
    /// void ratio; looser than that it unjams and the servo closes it onto the jamming point
    /// (README table: 8000 spheres end near 0.553 from any quench looser than 0.555). With
    /// `friction` above 0 the quench also stops at its first reading that carries `pressure`.
    pub quench_void_ratio: f64,
    /// Pressure of a first rest, as a multiple of `pressure` (–), `fire` only; 1 (default) for
    /// none. Above 1 it makes the packing denser (README table).
    pub overshoot: f64,
    /// Time step of the FIRE stages (s), `fire` only. A frictionless minimiser's path does not
    /// matter, only where it ends, so it may step longer than the dynamics' `run.dt` up to the stable limit
    /// (`Config::critical_dt`); the quench and the hold use `run.dt`. With `friction` above 0 the
    /// stages step at most `Config::rotational_dt` (the tangential springs' rotations are stiffer).
    pub fire_time_step: f64,
    /// Steps the finished packing is held at a fixed cell with `material.damping`, to prove it is
    /// at rest (–). 0 skips the proof.
    pub hold_steps: u64,
    /// Largest relative change of the mean stress over the hold before the preparation fails (–).
    pub hold_tolerance: f64,
}

crate::named! {
    /// See [`PrepareConfig::method`].
    pub enum PrepareMethod("preparation method") {
        Fire = "fire",
        Damped = "damped",
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ShearConfig {
    /// Lateral stress held by the servo (Pa). Paper §4: 100 kPa.
    pub confining_pressure: f64,
    /// Stop at this axial strain (–). Paper Figs. 2–11: 10 %.
    pub max_axial_strain: f64,
    /// Axial strain increment per step (–). Paper §4: 0.00002 % = 2e-7.
    pub strain_per_step: f64,
    /// Axial strain between two rows of series.csv (–).
    pub output_interval: f64,
    /// Half-width of the centred difference for the dilatancy index, in axial strain (–).
    pub di_half_window: f64,
    /// Intermediate stress ratio b = (σ2 − σ3)/(σ1 − σ3) held by a path's `b` axis (`tt`,
    /// a custom path), in [0, 1] (–). No default: a path with a `b` axis needs it, the others
    /// ignore it (and a config without it writes the text it did before the key existed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub b: Option<f64>,
    /// The axes of path `custom` (`[shear.path]`: x1, x2, x3 = "compress", "confined", …; see
    /// `stress_path::Control`); other paths ignore it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<crate::stress_path::PathDefinition>,
}

impl Default for SampleConfig {
    fn default() -> Self {
        SampleConfig {
            particles: 8000,
            seed: 1,
            d_min: 3.0e-3,
            d_max: 4.5e-3,
            classes: 16,
            grid_spacing: 1.05,
            aspect: CUBE.to_vec(),
        }
    }
}
impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            dt: 1.0e-6,
            skin: 0.05,
            shear_skin: 0.002,
            servo_interval: 10,
            rebuild_check_every: 20,
            checkpoint_minutes: 2.0,
        }
    }
}
/// Viscous body damping of the paper's Table 1, fraction of critical.
const PAPER_DAMPING: f64 = 0.05;

/// Serde's test for a key left out of the config's TOML at its default 0.
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for PrepareConfig {
    fn default() -> Self {
        PrepareConfig {
            pressure: 100.0e3,
            stages: vec![0.25, 0.5, 1.0],
            stress_tolerance: 0.005,
            unbalanced_tolerance: 1.0e-3,
            max_strain_per_step: 1.0e-5,
            max_steps: 5_000_000,
            damping: PAPER_DAMPING,
            friction: 0.0,
            method: PrepareMethod::Fire,
            compression_rate: 1.0e-4,
            quench_void_ratio: 0.555,
            overshoot: 1.0,
            fire_time_step: 2.5e-6,
            hold_steps: 20_000,
            hold_tolerance: 0.02,
        }
    }
}
impl Default for ShearConfig {
    fn default() -> Self {
        ShearConfig {
            confining_pressure: 100.0e3,
            max_axial_strain: 0.10,
            strain_per_step: 2.0e-7,
            output_interval: 1.0e-4,
            di_half_window: 1.0e-3,
            b: None,
            path: None,
        }
    }
}

impl Config {
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// Every key in its range (the key table's), then what must hold between keys.
    pub fn validate(&self) -> Result<()> {
        let table = toml::Table::try_from(self).map_err(|e| anyhow!("{e}"))?;
        validate::ranges(&table)?;
        validate::between_keys(self)
    }

    /// Values that are legal but look like a mistake (to be logged by the caller).
    pub fn warnings(&self) -> Vec<String> {
        warnings(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::assert_holds;
    use std::path::Path;

    #[test]
    fn paper_toml_spells_out_the_built_in_defaults() {
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper.toml"));
        assert_eq!(Config::load(Some(path), &[]).unwrap(), Config::default());
    }

    #[test]
    fn paper_loose_toml_is_the_paper_with_friction_while_preparing() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/configs/paper_loose.toml"
        ));
        let want = Config::from_toml("", &["prepare.friction=0.01".into()]).unwrap();
        assert_eq!(Config::load(Some(path), &[]).unwrap(), want);
    }

    #[test]
    fn preparation_keys_are_validated_by_name() {
        for (set, key) in [
            ("prepare.overshoot=0.5", "prepare.overshoot"),
            ("prepare.compression_rate=0.01", "prepare.compression_rate"),
            ("prepare.quench_void_ratio=-1", "prepare.quench_void_ratio"),
            ("prepare.hold_tolerance=0", "prepare.hold_tolerance"),
            ("run.rebuild_check_every=0", "run.rebuild_check_every"),
            ("prepare.friction=-0.1", "prepare.friction"),
            // More friction while jamming than in the shear.
            ("prepare.friction=0.6", "material.friction"),
            // A cell that would be narrower than 2.2 largest diameters once dense.
            ("sample.particles=8", "sample.particles"),
            // 22 and 26 spheres passed the old estimate and failed every compressive shear at
            // once (exit 4); 30 sheared to 10 %.
            ("sample.particles=26", "use at least 31 particles"),
        ] {
            let err = Config::from_toml("", &[set.into()])
                .unwrap_err()
                .to_string();
            assert!(err.contains(key), "{set}: {err}");
        }
        assert!(Config::from_toml("", &["sample.particles=31".into()]).is_ok());
        let deeper = [
            "sample.particles=31".into(),
            "shear.max_axial_strain=0.3".into(),
        ];
        assert!(Config::from_toml("", &deeper).is_err(), "30 % needs more");
        assert!(Config::from_toml("", &["prepare.method=\"damped\"".into()]).is_ok());
        assert!(Config::from_toml("", &["prepare.friction=0.5".into()]).is_ok());
    }

    #[test]
    fn preparation_friction_is_zero_by_default_and_left_out_of_the_toml_there() {
        let d = Config::default();
        assert_eq!(d.prepare.friction, 0.0);
        // Samples and checkpoints embed the config's TOML: at 0 it is the text from before the key.
        let t: toml::Table = toml::from_str(&d.to_toml()).unwrap();
        assert!(!t["prepare"].as_table().unwrap().contains_key("friction"));
        assert_eq!(
            Config::from_toml("", &["prepare.friction=0".into()]).unwrap(),
            d
        );
        let c = Config::from_toml("", &["prepare.friction=0.2".into()]).unwrap();
        assert_eq!(c.prepare.friction, 0.2);
        assert_eq!(Config::from_toml(&c.to_toml(), &[]).unwrap(), c);
    }

    /// Every key's TOML as the config accepts it: the defaults (also those the TOML leaves out,
    /// as `triax config` shows them) and each key without a default at its example.
    fn schema() -> toml::Table {
        let mut t = docs::defaults();
        for k in keys::KEYS {
            if validate::lookup(&t, k.name).is_some() {
                continue;
            }
            let example = k
                .example
                .unwrap_or_else(|| panic!("{} has neither a default nor an example", k.name));
            let value =
                toml::from_str::<toml::Table>(&format!("v = {example}")).unwrap()["v"].clone();
            let mut parts: Vec<&str> = k.name.split('.').collect();
            let leaf = parts.pop().unwrap();
            let mut table = &mut t;
            for p in parts {
                table = table
                    .entry(p)
                    .or_insert_with(|| toml::Table::new().into())
                    .as_table_mut()
                    .unwrap();
            }
            table.insert(leaf.into(), value);
        }
        t
    }

    #[test]
    fn the_contact_law_keys_are_checked_by_their_models_and_left_out_at_the_paper_s_law() {
        let e = format!(
            "{:#}",
            Config::from_toml("", &["material.normal=hertz".into()]).unwrap_err()
        );
        assert_holds(&e, &["material.young_modulus", "material.poisson_ratio"]);
        let e = format!(
            "{:#}",
            Config::from_toml("", &["material.tangential=coulomb".into()]).unwrap_err()
        );
        assert!(e.contains("linear, mindlin"), "{e}");
        // Glass at the paper's steps: the FIRE stage's 2.5 µs is past Hertz's stable limit at
        // the reference overlap (2.2 µs), named as the law's, not kn's.
        let glass = |e: &str| {
            let sets = [
                "material.normal=hertz",
                "material.tangential=mindlin",
                "material.poisson_ratio=0.25",
            ];
            let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            sets.push(format!("material.young_modulus={e}"));
            Config::from_toml("", &sets)
        };
        let e = format!("{:#}", glass("70GPa").unwrap_err());
        assert_holds(&e, &["prepare.fire_time_step", "1 %"]);
        let c = glass("10GPa").unwrap();
        assert!(c.to_toml().contains("normal = \"hertz\""));
        assert_eq!(Config::from_toml(&c.to_toml(), &[]).unwrap(), c);
        // The paper's law writes the TOML it did before the keys existed.
        let paper = Config::default().to_toml();
        for key in [
            "normal",
            "tangential",
            "young_modulus",
            "contact_damping",
            "restitution",
        ] {
            assert!(!paper.contains(key), "{key} in the paper's TOML");
        }
    }

    #[test]
    fn the_key_table_holds_every_config_key_and_no_other() {
        let problems = validate::table_keys_are_config_keys(&schema());
        assert!(problems.is_empty(), "{problems:#?}");
        // And the schema is a config: every key deserialises.
        let text = toml::to_string(&schema()).unwrap();
        let c = Config::from_toml(&text, &["shear.b=0.5".into()]).unwrap();
        assert!(c.shear.path.is_some() && c.shear.b == Some(0.5));
    }

    pub(super) fn refusal(set: &str) -> String {
        match Config::from_toml("", &[set.to_string()]) {
            Ok(_) => panic!("{set} was accepted"),
            Err(e) => format!("{e:#}"),
        }
    }

    #[test]
    fn every_number_out_of_its_range_is_refused_naming_the_key_and_the_range() {
        let bad = [
            "nan", "inf", "-inf", "1e300", "-1e300", "1e-300", "0", "-1", "\"text\"", "true",
            "[1]", "{a = 1}", "1e19",
        ];
        for key in keys::KEYS {
            let (keys::Kind::Float | keys::Kind::Int) = key.kind else {
                continue;
            };
            for v in bad {
                let set = format!("{}={v}", key.name);
                let Ok(_) = Config::from_toml("", std::slice::from_ref(&set)) else {
                    let err = refusal(&set);
                    assert!(err.contains(key.name), "{set}: {err}");
                    continue;
                };
                // Accepted: only a value inside the range (0 where 0 is allowed, a tiny
                // positive where the lower end is open and ≥ 0…).
                let x: f64 = toml::from_str::<toml::Table>(&format!("v = {v}")).unwrap()["v"]
                    .as_float()
                    .or_else(|| {
                        toml::from_str::<toml::Table>(&format!("v = {v}")).unwrap()["v"]
                            .as_integer()
                            .map(|i| i as f64)
                    })
                    .unwrap();
                assert!(
                    key.range.contains(x),
                    "{set} accepted outside {}",
                    key.range
                );
            }
            // Just past each end is refused with the range in the message.
            for x in [key.range.lo.value, key.range.hi.value] {
                let past = if x == key.range.lo.value {
                    if key.range.lo.closed {
                        x - x.abs().max(1.0) * 1e-6
                    } else {
                        x
                    }
                } else if key.range.hi.closed {
                    x + x.abs().max(1.0) * 1e-6
                } else {
                    x
                };
                let set = format!("{}={past:?}", key.name);
                let err = refusal(&set);
                assert!(
                    err.contains(key.name) && err.contains(&key.range.to_string()),
                    "{set}: {err}"
                );
            }
        }
    }

    #[test]
    fn the_issues_values_are_refused_by_name() {
        for (set, says) in [
            (
                "sample.grid_spacing=inf",
                "sample.grid_spacing = inf is outside (1, 10] × d_max",
            ),
            ("sample.grid_spacing=1e300", "(1, 10]"),
            (
                "sample.grid_spacing=nan",
                "sample.grid_spacing = NaN is outside",
            ),
            ("shear.strain_per_step=1e300", "shear.strain_per_step"),
            ("prepare.stress_tolerance=1e300", "[1e-5, 0.1]"),
            // Tolerances, rates and intervals of 1e-300 never converge or never end.
            ("prepare.stress_tolerance=1e-300", "[1e-5, 0.1]"),
            ("prepare.compression_rate=1e-300", "[1e-8, 0.001]"),
            ("shear.strain_per_step=1e-300", "outside [1e-10, "),
            ("shear.output_interval=1e-300", "[1e-6, 0.5)"),
            ("shear.confining_pressure=1e300", "[1, 1e9] Pa"),
            ("material.kn=1e-300", "[1, 1e12] N/m"),
            ("run.servo_interval=4000000000", "[1, 1000] steps"),
            ("material.friction=30", "μ = tan 30° = 0.577"),
            ("shear.max_axial_strain=10", "did you mean 10 % = 0.1?"),
            (
                "run.dt=1",
                "run.dt = 1 is outside [1e-10, 0.001] s: did you mean 1 µs? (a bare number is in s: write 1us or 1e-6)",
            ),
            ("prepare.fire_time_step=2.5", "write 2.5us or 2.5e-6"),
            ("shear.max_axial_strain=0.6", "(0, 0.6)"),
            (
                "shear.max_axial_strian=0.1",
                "did you mean shear.max_axial_strain?",
            ),
            ("shear=1", "is a section"),
            (
                "shear.max_axial_strain=5kPa",
                "shear.max_axial_strain is a fraction without a unit: write 0.1 or \"10%\"",
            ),
            ("sample.particles=1000.5", "whole number"),
        ] {
            let err = refusal(set);
            assert!(err.contains(says), "{set}: {err}");
        }
        // 5000 µs is above the range too: no hint where the other reading is no better.
        assert!(!refusal("run.dt=5000").contains("did you mean"));
    }

    #[test]
    fn a_shear_of_no_step_or_faster_than_the_servo_is_refused() {
        let err = refusal("shear.strain_per_step=1e-4");
        assert!(err.contains("faster than the lateral servo"), "{err}");
        assert!(err.contains("use at most 1e-5"), "{err}");
        // At a smaller time step the bound is smaller (10 /s).
        let err = format!(
            "{:#}",
            Config::from_toml(
                "",
                &["run.dt=1e-7".into(), "shear.strain_per_step=2e-6".into()]
            )
            .unwrap_err()
        );
        assert!(err.contains("1e-6"), "{err}");
        let err = format!(
            "{:#}",
            Config::from_toml(
                "",
                &[
                    "shear.max_axial_strain=1e-6".into(),
                    "shear.strain_per_step=2e-6".into()
                ]
            )
            .unwrap_err()
        );
        assert!(err.contains("no step"), "{err}");
        let err = refusal("shear.output_interval=0.2");
        assert!(err.contains("no row"), "{err}");
        assert!(Config::from_toml("", &["shear.strain_per_step=1e-5".into()]).is_ok());
    }

    #[test]
    fn suspicious_values_warn() {
        let c = |s: &str| Config::from_toml("", &[s.to_string()]).unwrap();
        assert!(Config::default().warnings().is_empty());
        let w = c("material.friction=2").warnings();
        assert!(w.len() == 1 && w[0].contains("material.friction"), "{w:?}");
        let w = c("shear.confining_pressure=100").warnings();
        assert!(
            w.len() == 1 && w[0].contains("did you mean 100kPa"),
            "{w:?}"
        );
        let low = c("shear.confining_pressure=100");
        let w = pressure_warning(&low, 100e3).unwrap();
        assert!(w.contains("1000× below") && w.contains("100kPa"), "{w}");
        assert!(pressure_warning(&c("shear.confining_pressure=2MPa"), 100e3)
            .unwrap()
            .contains("20× above"));
        assert_eq!(
            pressure_warning(&c("shear.confining_pressure=400kPa"), 100e3),
            None
        );
        assert_eq!(pressure_warning(&Config::default(), 100e3), None);
    }

    #[test]
    fn a_shear_under_another_law_than_its_samples_warns_naming_the_keys() {
        // A sample prepared at kn = 1e6 sheared under kn = 2e5 (a --config of another study)
        // started at a fifth of its stress without a word.
        let c = |s: &[&str]| {
            let sets: Vec<String> = s.iter().map(|s| s.to_string()).collect();
            Config::from_toml("", &sets).unwrap()
        };
        let paper = Config::default();
        let w = law_warning(&c(&["material.kn=2e5"]), &paper).unwrap();
        assert!(
            w.contains("material.kn = 200000.0 here, 1000000.0 there"),
            "{w}"
        );
        // The shear's own keys, and a tangential stiffness a frictionless preparation never
        // loaded, are no other law for the sample.
        let own = c(&[
            "material.friction=0.3",
            "material.damping=0.1",
            "material.kt=5e5",
        ]);
        assert_eq!(law_warning(&own, &paper), None);
        let rough = c(&["prepare.friction=0.01"]);
        let w = law_warning(&c(&["material.kt=5e5"]), &rough).unwrap();
        assert!(w.contains("material.kt"), "{w}");
        let hertz = c(&[
            "material.normal=hertz",
            "material.young_modulus=10GPa",
            "material.poisson_ratio=0.25",
        ]);
        let w = law_warning(&hertz, &paper).unwrap();
        assert!(
            w.contains("material.normal = \"hertz\" here, its default there")
                && w.contains("material.young_modulus"),
            "{w}"
        );
        // Under Hertz, kn is no part of the normal law.
        let hertz_kn = Config {
            material: MaterialConfig {
                kn: 2e5,
                ..hertz.material.clone()
            },
            ..hertz.clone()
        };
        assert_eq!(law_warning(&hertz_kn, &hertz), None);
    }
}
