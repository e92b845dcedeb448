//! The `[program]` section: a loading program as stages (`[[program.stage]]`) or a built-in
//! program that expands to stages (`program.builtin`). Read by serde (not the key table: its
//! stages are a list) after its numbers are read through the unit rules of the key table
//! (`read_units`); expanded and checked by `protocol::program`. docs/programs.md has the
//! stage table and the built-in programs.

use super::units::{Quantity, UnitError};
use crate::protocol::program::UntilSpec;
use crate::stress_path::{PathDefinition, StressPath};
use serde::{Deserialize, Serialize};

crate::named! {
    /// A built-in program (`program.builtin`): stages made from the `[program]` parameters.
    pub enum Builtin("built-in program") {
        /// K0 compression: x1 compressed, x2 and x3 at zero strain, to ε1 = `program.strain`.
        K0 = "k0",
        /// CTC to q/p = `program.q_ratio`, unloading (x1 extended) to q = 0, reloading to
        /// `shear.max_axial_strain`.
        UnloadReload = "unload-reload",
        /// Cycles of q between ±`program.amplitude`·p0, drained (σ2 = σ3 confined) or at constant
        /// volume (`program.drained = false`), `program.cycles` of them.
        Cyclic = "cyclic",
        /// Isotropic compression to p = `program.p_max` and extension to `program.p_min`,
        /// `program.cycles` times (x1, x2 and x3 driven alike).
        IsotropicLoop = "isotropic-loop",
        /// CTC to q/p = `program.q_ratio`, then `program.directions` strain probes of
        /// `program.probe_strain` each from that one state (`protocol::program::probes`).
        Probes = "probes",
    }
}

/// `[program]`: stages, or a built-in program and its parameters (each None: its default).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProgramConfig {
    /// A built-in program (instead of `stage`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub builtin: Option<Builtin>,
    /// The stages, in order (`[[program.stage]]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stage: Vec<StageSpec>,
    /// The program ends at this many steps whatever its stages say (–). Default 10 000 000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
    /// `k0`: the axial strain ε1 it compresses to (–). Default `shear.max_axial_strain`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strain: Option<f64>,
    /// `unload-reload`: q/p at which it unloads (–). Default 0.8. `probes`: q/p of the state
    /// probed. Default 0.5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_ratio: Option<f64>,
    /// `cyclic`: the deviator bounds ±amplitude·p0, p0 = `shear.confining_pressure` (–).
    /// Default 0.3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
    /// `cyclic`, `isotropic-loop`: the number of cycles (–). Default 10 (cyclic), 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycles: Option<u32>,
    /// `cyclic`: drained (σ2 = σ3 = p0) or at constant volume (false). Default true.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drained: Option<bool>,
    /// `isotropic-loop`: the mean stresses it turns at (Pa). Default 2 p0 and p0/2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_min: Option<f64>,
    /// `probes`: the number of directions, evenly spread over 360° (–). Default 8.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub directions: Option<u32>,
    /// `probes`: the strain of each probe, |Δε| in the Rendulic plane (–). Default 1e-4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probe_strain: Option<f64>,
}

/// One `[[program.stage]]`: a leg (a path and where it stops) or a group (`repeat` times its
/// own `[[program.stage.stage]]`). Each setting None: the `[shear]` one.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// A preset path, or `custom` with `axes`. Default: `custom` where `axes` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<StressPath>,
    /// The axes of a custom path (x1, x2, x3: `stress_path::Control`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<PathDefinition>,
    /// Strain per step of the driven axes (–). Default `shear.strain_per_step`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// Stress of `confined` axes, mean stress of `mean` axes (Pa). Default
    /// `shear.confining_pressure`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confining: Option<f64>,
    /// Stress of `held` axes (Pa). Default the stage's confining stress.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stress: Option<f64>,
    /// b of a `b` axis (–). Default `shear.b`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<f64>,
    /// Where the stage stops.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until: Option<UntilSpec>,
    /// A group: its stages, this many times.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repeat: Option<u32>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stage: Vec<StageSpec>,
}

/// Read the numbers of a `[program]` table `program` through the unit rules of the other keys
/// (`config::units`: `"100 kPa"`, `"0.2%"`), each to its canonical unit: its parameters, every
/// stage's `rate`, `confining`, `stress`, `b`, `repeat` and `until` (`above` and `below` in the
/// unit of its `quantity`, `past_peak` a strain), a group's stages alike. A value in another
/// quantity's unit, or no number, is refused naming the key (`program.stage.2.until.above`), the
/// value and the unit it is in. Ranges are checked where the stages are (`protocol::program`).
pub fn read_units(program: &mut toml::Value) -> Result<(), String> {
    let toml::Value::Table(t) = program else {
        return Ok(());
    };
    for (key, q) in PARAMETERS {
        read_unit(t, "program", key, *q)?;
    }
    read_stages(t, "program")
}

/// The `[program]` parameters and what each measures.
const PARAMETERS: &[(&str, Quantity)] = &[
    ("max_steps", Quantity::Number),
    ("strain", Quantity::Fraction),
    ("q_ratio", Quantity::Number),
    ("amplitude", Quantity::Number),
    ("cycles", Quantity::Number),
    ("p_max", Quantity::Pressure),
    ("p_min", Quantity::Pressure),
    ("directions", Quantity::Number),
    ("probe_strain", Quantity::Fraction),
];

/// A stage's own settings and what each measures.
const STAGE_KEYS: &[(&str, Quantity)] = &[
    ("rate", Quantity::Fraction),
    ("confining", Quantity::Pressure),
    ("stress", Quantity::Pressure),
    ("b", Quantity::Number),
    ("repeat", Quantity::Number),
];

/// The stages of the table `t` at dotted `at` (`program`, `program.stage.3`), numbered from 1.
fn read_stages(t: &mut toml::Table, at: &str) -> Result<(), String> {
    let Some(toml::Value::Array(stages)) = t.get_mut("stage") else {
        return Ok(());
    };
    for (k, stage) in stages.iter_mut().enumerate() {
        let name = format!("{at}.stage.{}", k + 1);
        let toml::Value::Table(s) = stage else {
            continue;
        };
        for (key, q) in STAGE_KEYS {
            read_unit(s, &name, key, *q)?;
        }
        if let Some(toml::Value::Table(u)) = s.get_mut("until") {
            let measures = u
                .get("quantity")
                .and_then(|v| v.as_str())
                .and_then(|q| q.parse::<crate::protocol::program::Quantity>().ok())
                .map(|q| q.unit_quantity());
            let until = format!("{name}.until");
            if let Some(q) = measures {
                read_unit(u, &until, "above", q)?;
                read_unit(u, &until, "below", q)?;
            }
            read_unit(u, &until, "past_peak", Quantity::Fraction)?;
        }
        read_stages(s, &name)?;
    }
    Ok(())
}

/// Entry `key` of `t` (at dotted `at`), a text with a unit, to its canonical number of `q`
/// (an integer where it is a whole number of a plain-number key: a count). Numbers and other
/// types are left to serde.
fn read_unit(t: &mut toml::Table, at: &str, key: &str, q: Quantity) -> Result<(), String> {
    let Some(toml::Value::String(text)) = t.get(key) else {
        return Ok(());
    };
    let name = format!("{at}.{key}");
    let x = super::units::parse(q, text).map_err(|e| unit_error(&name, text, q, e))?;
    let v = match q {
        Quantity::Number if x.fract() == 0.0 && x.abs() < 9e15 => toml::Value::Integer(x as i64),
        _ => toml::Value::Float(x),
    };
    t.insert(key.to_string(), v);
    Ok(())
}

/// Why `text` is no value of `name`, a `q`: as the key table says it (`keys::unit_refusal`).
fn unit_error(name: &str, text: &str, q: Quantity, e: UnitError) -> String {
    super::keys::unit_refusal(name, &format!("\"{text}\""), q, q.canonical(), e)
}

#[cfg(test)]
mod tests {
    use crate::config::Config;

    const STAGES: &str = r#"
[[program.stage]]
path = "ctc"
confining = "100 kPa"
rate = "0.00002%"
until = { quantity = "q", above = "50 kPa" }

[[program.stage]]
path = "cte"
until = { quantity = "eps1", below = "0.1%" }

[[program.stage]]
repeat = 2
[[program.stage.stage]]
path = "ctc"
stress = "0.2MPa"
until = { quantity = "steps", above = 400 }
"#;

    fn stages(text: &str, sets: &[&str]) -> anyhow::Result<Vec<super::StageSpec>> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Ok(Config::from_toml(text, &sets)?.program.unwrap().stage)
    }

    #[test]
    fn stage_values_with_units_read_as_the_canonical_numbers() {
        let st = stages(STAGES, &[]).unwrap();
        assert_eq!(st[0].confining.unwrap().to_bits(), 100e3f64.to_bits());
        assert_eq!(st[0].rate.unwrap().to_bits(), 2e-7f64.to_bits());
        assert_eq!(st[0].until.as_ref().unwrap().above, Some(50e3));
        assert_eq!(st[1].until.as_ref().unwrap().below, Some(0.001));
        assert_eq!(st[2].stage[0].stress, Some(2e5));
        assert_eq!(st[2].stage[0].until.as_ref().unwrap().above, Some(400.0));
        // The config prints them canonical, so a run's config.toml reads back the same.
        let cfg = Config::from_toml(STAGES, &[]).unwrap();
        assert_eq!(Config::from_toml(&cfg.to_toml(), &[]).unwrap(), cfg);
    }

    #[test]
    fn a_set_of_a_stage_value_takes_a_unit() {
        let st = stages(
            STAGES,
            &[
                "program.stage.1.until.above=0.06MPa",
                "program.stage.3.stage.1.stress=150kPa",
            ],
        )
        .unwrap();
        assert_eq!(st[0].until.as_ref().unwrap().above, Some(60e3));
        assert_eq!(st[2].stage[0].stress, Some(150e3));
        let cfg = Config::from_toml(
            "[program]\nbuiltin = \"isotropic-loop\"\np_max = \"0.3 MPa\"\nprobe_strain = \"0.01%\"\n",
            &[],
        )
        .unwrap();
        let p = cfg.program.unwrap();
        assert_eq!((p.p_max, p.probe_strain), (Some(3e5), Some(1e-4)));
    }

    #[test]
    fn a_stage_value_in_the_wrong_unit_is_refused_naming_the_key_the_unit_and_the_value() {
        for (sets, says) in [
            (
                &["program.stage.1.until.above=50mm"][..],
                "program.stage.1.until.above = \"50mm\" has the wrong unit: mm is a unit of length; program.stage.1.until.above is a pressure in Pa (units Pa, kPa, MPa, GPa)",
            ),
            (
                &["program.stage.2.until.below=5kPa"][..],
                "program.stage.2.until.below = \"5kPa\" has the wrong unit: kPa is a unit of pressure; program.stage.2.until.below is a fraction without a unit: write 0.1 or \"10%\"",
            ),
            (
                &["program.stage.3.stage.1.until.above=4%"][..],
                "program.stage.3.stage.1.until.above = \"4%\" has the wrong unit: % is a unit of fraction; program.stage.3.stage.1.until.above is a plain number without a unit",
            ),
            (
                &["program.stage.1.confining=1%"][..],
                "program.stage.1.confining = \"1%\" has the wrong unit",
            ),
            (
                &["program.stage.1.rate=fast"][..],
                "program.stage.1.rate = \"fast\" is not a number",
            ),
        ] {
            let e = stages(STAGES, sets).unwrap_err();
            let text = format!("{e:#}");
            assert!(text.contains(says), "{sets:?}: {text}");
        }
        let e = Config::from_toml("[program]\np_min = \"50 m\"\n", &[]).unwrap_err();
        assert!(format!("{e:#}").contains("program.p_min = \"50 m\" has the wrong unit"));
    }
}
