//! Run configuration: the schema, its defaults (the paper's values, each with its source), `--set`
//! overrides by dotted TOML path, and validation. `configs/paper.toml` spells out the same defaults.

use crate::error::{Class, ResultExt};
use anyhow::{anyhow, bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub sample: SampleConfig,
    pub material: MaterialConfig,
    pub run: RunConfig,
    pub prepare: PrepareConfig,
    pub shear: ShearConfig,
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
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialConfig {
    /// Normal contact stiffness kn (N/m). Paper Table 1: 1e6.
    pub kn: f64,
    /// Tangential contact stiffness kt (N/m). Paper Table 1: 1e6.
    pub kt: f64,
    /// Particle density (kg/m³). Paper Table 1: 2650.
    pub density: f64,
    /// Interparticle friction during shear (–). Paper Table 1: 0.5.
    pub friction: f64,
    /// Viscous body damping, fraction of critical, translation and rotation (–). Paper Table 1: 0.05.
    pub damping: f64,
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
        }
    }
}
impl Default for MaterialConfig {
    fn default() -> Self {
        MaterialConfig {
            kn: 1.0e6,
            kt: 1.0e6,
            density: 2650.0,
            friction: 0.5,
            damping: PAPER_DAMPING,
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
    /// Load a TOML file (or the built-in paper defaults when `path` is None) and apply `--set`
    /// overrides, then validate.
    pub fn load(path: Option<&Path>, sets: &[String]) -> Result<Config> {
        Self::load_unclassified(path, sets).class(Class::BadInput)
    }

    fn load_unclassified(path: Option<&Path>, sets: &[String]) -> Result<Config> {
        let text = match path {
            Some(p) => std::fs::read_to_string(p)
                .with_context(|| format!("cannot read config file {}", p.display()))?,
            None => String::new(),
        };
        Self::from_toml(&text, sets).with_context(|| match path {
            Some(p) => format!("invalid config {}", p.display()),
            None => "invalid built-in config".to_string(),
        })
    }

    pub fn from_toml(text: &str, sets: &[String]) -> Result<Config> {
        let mut doc: toml::Table = toml::from_str(text).map_err(|e| anyhow!("{e}"))?;
        let defaults = schema()?;
        for set in sets {
            apply_set(&mut doc, &defaults, set)?;
        }
        let cfg: Config = toml::Value::Table(doc)
            .try_into()
            .map_err(|e: toml::de::Error| anyhow!("{}", e.message()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// Largest stable time step estimate: √(m_min/kn), i.e. 2/ω for a sphere held by springs of
    /// total stiffness 4kn — a densely packed sphere's. Leapfrog diverges near 2/ω of the stiffest mode.
    pub fn critical_dt(&self) -> f64 {
        (self.smallest_mass() / self.material.kn.max(self.material.kt)).sqrt()
    }

    /// Largest stable time step of the rotations once tangential springs carry force (friction
    /// above 0): 2/ω for the smallest sphere with 12 contacts (a close-packed sphere's), each
    /// spring sheared by both spheres' rotations (up to 2 kt r² of torque per radian), × 2/3 over
    /// an isotropic fan: 16 kt r² against I = 0.4 m r², ω² = 40 kt/m, 2/ω = √(m_min/(10 kt))
    /// (1.93 µs for the paper's spheres). A crushed frictional packing's FIRE stage at 2.5 µs
    /// never came to rest (README: "Density as a knob").
    pub fn rotational_dt(&self) -> f64 {
        (self.smallest_mass() / (10.0 * self.material.kt)).sqrt()
    }

    fn smallest_mass(&self) -> f64 {
        let r = 0.5 * self.sample.d_min;
        self.material.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
    }

    pub fn validate(&self) -> Result<()> {
        self.validate_signs()?;
        self.validate_sample()?;
        self.validate_run()?;
        self.validate_prepare()?;
        self.validate_shear()
    }

    /// Every number that must be positive, or zero or positive, or a fraction below 1.
    fn validate_signs(&self) -> Result<()> {
        let positive = [
            ("material.kn", self.material.kn),
            ("material.kt", self.material.kt),
            ("material.density", self.material.density),
            ("run.dt", self.run.dt),
            ("prepare.fire_time_step", self.prepare.fire_time_step),
            ("sample.d_min", self.sample.d_min),
            ("sample.d_max", self.sample.d_max),
            ("prepare.pressure", self.prepare.pressure),
            ("prepare.stress_tolerance", self.prepare.stress_tolerance),
            (
                "prepare.unbalanced_tolerance",
                self.prepare.unbalanced_tolerance,
            ),
            (
                "prepare.max_strain_per_step",
                self.prepare.max_strain_per_step,
            ),
            ("prepare.compression_rate", self.prepare.compression_rate),
            ("prepare.quench_void_ratio", self.prepare.quench_void_ratio),
            ("prepare.hold_tolerance", self.prepare.hold_tolerance),
            ("shear.confining_pressure", self.shear.confining_pressure),
            ("shear.max_axial_strain", self.shear.max_axial_strain),
            ("shear.strain_per_step", self.shear.strain_per_step),
            ("shear.output_interval", self.shear.output_interval),
            ("shear.di_half_window", self.shear.di_half_window),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                bail!("{key} must be a positive number, got {v}");
            }
        }
        let nonneg = [
            ("material.friction", self.material.friction),
            ("material.damping", self.material.damping),
            ("prepare.damping", self.prepare.damping),
            ("prepare.friction", self.prepare.friction),
            ("run.skin", self.run.skin),
            ("run.shear_skin", self.run.shear_skin),
            ("run.checkpoint_minutes", self.run.checkpoint_minutes),
        ];
        for (key, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{key} must be zero or positive, got {v}");
            }
        }
        for (key, v) in [
            ("material.damping", self.material.damping),
            ("prepare.damping", self.prepare.damping),
        ] {
            if v >= 1.0 {
                bail!("{key} is a fraction of critical and must be below 1, got {v}");
            }
        }
        Ok(())
    }

    /// The sample's sizes: enough spheres for the periodic cell, a grid that leaves them apart.
    fn validate_sample(&self) -> Result<()> {
        if self.sample.particles < 2 {
            bail!(
                "sample.particles must be at least 2, got {}",
                self.sample.particles
            );
        }
        if self.sample.classes < 1 {
            bail!("sample.classes must be at least 1");
        }
        if self.sample.d_max < self.sample.d_min {
            bail!(
                "sample.d_max ({}) is smaller than sample.d_min ({})",
                self.sample.d_max,
                self.sample.d_min
            );
        }
        // A dense sample must leave the cell at least `cell::MIN_CELL_OVER_DMAX` largest
        // diameters wide once the shear has shortened it by shear.max_axial_strain, or periodic
        // images would interact (checked again on every cell: exit 4). Dense: e = 0.5, below
        // every e0 prepared (0.50–0.59); the sphere volume is the mean of the classes' d³. At
        // the defaults that is 31 spheres: 22 and 26 jammed at 2.2 d_max and failed at once, 30
        // sheared to 10 % (measured).
        let s = &self.sample;
        let mean_d3 = match s.classes {
            // One class is of d_max (`sample::generate`).
            1 => s.d_max.powi(3),
            c if c <= 1000 => {
                let d = |k: usize| s.d_min + (s.d_max - s.d_min) * k as f64 / (c - 1) as f64;
                (0..c).map(|k| d(k).powi(3)).sum::<f64>() / c as f64
            }
            // Many classes: the uniform distribution's.
            _ => (s.d_max.powi(4) - s.d_min.powi(4)) / (4.0 * (s.d_max - s.d_min)),
        };
        let sphere = std::f64::consts::PI / 6.0 * mean_d3;
        let dense_cell = |n: f64| (n * sphere * 1.5).cbrt();
        let shortest = 1.0 - self.shear.max_axial_strain.clamp(0.0, 0.99);
        let needed = crate::cell::MIN_CELL_OVER_DMAX * s.d_max / shortest;
        if dense_cell(s.particles as f64) < needed {
            let least = (needed.powi(3) / (sphere * 1.5)).ceil();
            bail!(
                "sample.particles = {} makes a cell about {:.2e} m wide once dense and sheared by shear.max_axial_strain = {}, less than {} largest diameters ({:.2e} m): periodic images would interact; use at least {least:.0} particles",
                s.particles,
                dense_cell(s.particles as f64) * shortest,
                self.shear.max_axial_strain,
                crate::cell::MIN_CELL_OVER_DMAX,
                crate::cell::MIN_CELL_OVER_DMAX * s.d_max,
            );
        }
        if self.sample.grid_spacing <= 1.0 {
            bail!("sample.grid_spacing must exceed 1 (in units of d_max) so that no spheres touch initially");
        }
        Ok(())
    }

    /// The run's skin, intervals and time step (against the stable limit).
    fn validate_run(&self) -> Result<()> {
        for (key, skin) in [
            ("run.skin", self.run.skin),
            ("run.shear_skin", self.run.shear_skin),
        ] {
            if skin * self.sample.d_min > crate::cell::MAX_SKIN_OVER_DMAX * self.sample.d_max {
                bail!(
                    "{key} is too large: skin·d_min must stay below {}·d_max for the minimum image",
                    crate::cell::MAX_SKIN_OVER_DMAX
                );
            }
        }
        if self.run.servo_interval == 0 {
            bail!("run.servo_interval must be at least 1 step");
        }
        if !(1..=1000).contains(&self.run.rebuild_check_every) {
            bail!(
                "run.rebuild_check_every must be between 1 and 1000 steps, got {}",
                self.run.rebuild_check_every
            );
        }
        let dtc = self.critical_dt();
        if self.run.dt > dtc {
            bail!(
                "run.dt = {:.3e} s is past the stable limit √(m_min/kn) = {:.3e} s for these spheres and stiffness",
                self.run.dt,
                dtc
            );
        }
        if self.prepare.fire_time_step > dtc {
            bail!(
                "prepare.fire_time_step = {:.3e} s is past the stable limit √(m_min/kn) = {:.3e} s for these spheres and stiffness",
                self.prepare.fire_time_step,
                dtc
            );
        }
        Ok(())
    }

    /// The preparation's stages, overshoot, friction and quench rate.
    fn validate_prepare(&self) -> Result<()> {
        if self.prepare.stages.is_empty()
            || self.prepare.stages.iter().any(|&s| !(s > 0.0 && s <= 1.0))
            || self.prepare.stages.last() != Some(&1.0)
        {
            bail!("prepare.stages must be fractions in (0, 1] of prepare.pressure ending with 1.0");
        }
        if !(self.prepare.overshoot >= 1.0 && self.prepare.overshoot <= 100.0) {
            bail!(
                "prepare.overshoot must be between 1 and 100 (a multiple of prepare.pressure), got {}",
                self.prepare.overshoot
            );
        }
        // A packing at rest under μ_prep is at rest under any larger μ (every tangential force
        // inside μ_prep·fn is inside μ·fn), not under a smaller one: the shear would start by
        // slipping, from a sample that is not at rest for its own contact law.
        if self.prepare.friction > self.material.friction {
            bail!(
                "prepare.friction = {} is above material.friction = {}: a sample jammed with more friction than the shear's is not at rest once the shear starts",
                self.prepare.friction,
                self.material.friction
            );
        }
        if self.prepare.compression_rate > 1e-3 {
            bail!(
                "prepare.compression_rate = {} is above 1e-3 strain per step: the grid would be crushed, not compressed",
                self.prepare.compression_rate
            );
        }
        Ok(())
    }

    fn validate_shear(&self) -> Result<()> {
        if self.shear.max_axial_strain >= 0.5 {
            bail!("shear.max_axial_strain must be below 0.5");
        }
        if self.shear.path.is_some() {
            crate::stress_path::Path::Custom.definition(self.shear.path, self.shear.b)?;
        }
        Ok(())
    }
}

/// Every key `--set` may name, each with its default (whose type a value must have): the defaults'
/// TOML, and the keys that TOML leaves out at their default.
fn schema() -> Result<toml::Table> {
    let mut t = toml::Table::try_from(Config::default())?;
    if let Some(toml::Value::Table(p)) = t.get_mut("prepare") {
        p.insert("friction".into(), toml::Value::Float(0.0));
    }
    if let Some(toml::Value::Table(s)) = t.get_mut("shear") {
        s.insert("b".into(), toml::Value::Float(0.0));
    }
    Ok(t)
}

/// Apply one `key=value` override to `doc`. The key must exist in the schema (`defaults`); the value is
/// parsed as a TOML value (bare words become strings) and integers become floats where a float is due.
fn apply_set(doc: &mut toml::Table, defaults: &toml::Table, set: &str) -> Result<()> {
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| anyhow!("--set expects key=value, got '{set}'"))?;
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    let mut def = defaults;
    let mut table = doc;
    for (n, part) in parts.iter().enumerate() {
        let last = n + 1 == parts.len();
        let Some(d) = def.get(*part) else {
            bail!("unknown config key '{key}'");
        };
        if last {
            let mut value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(raw.to_string()));
            if let (toml::Value::Float(_), toml::Value::Integer(i)) = (d, &value) {
                value = toml::Value::Float(*i as f64);
            }
            if std::mem::discriminant(d) != std::mem::discriminant(&value) {
                bail!("config key '{key}' expects a {}, got '{raw}'", d.type_str());
            }
            table.insert(part.to_string(), value);
        } else {
            let toml::Value::Table(dt) = d else {
                bail!("unknown config key '{key}'");
            };
            def = dt;
            let entry = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            let toml::Value::Table(t) = entry else {
                bail!("config key '{}' is not a table", parts[..=n].join("."));
            };
            table = t;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
