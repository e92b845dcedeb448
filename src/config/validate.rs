//! Validation: every key against its range in the key table, then what holds between keys (a
//! stable time step, sizes that fit the cell, a shear the servo can follow, …); and warnings for
//! values that are legal but look like a mistake.

use super::keys::{number, KEYS};
use super::Config;
use crate::names::is_default;
use anyhow::{bail, Result};

/// Every key of a config (as its TOML) in its range.
pub(super) fn ranges(table: &toml::Table) -> Result<()> {
    for key in KEYS {
        if let Some(v) = lookup(table, key.name) {
            key.read(v).map_err(anyhow::Error::msg)?;
        }
    }
    Ok(())
}

/// The value at dotted `name` in `table`.
pub(super) fn lookup<'a>(table: &'a toml::Table, name: &str) -> Option<&'a toml::Value> {
    let (head, rest) = match name.split_once('.') {
        Some((h, r)) => (h, Some(r)),
        None => (name, None),
    };
    match (table.get(head)?, rest) {
        (v, None) => Some(v),
        (toml::Value::Table(t), Some(r)) => lookup(t, r),
        _ => None,
    }
}

/// What must hold between keys.
pub(super) fn between_keys(cfg: &Config) -> Result<()> {
    // The contact law's sub-models check their own keys (the stable time step reads the law).
    crate::contact::ContactLaw::new(&cfg.material, cfg.material.friction)?;
    sample(cfg)?;
    run(cfg)?;
    prepare(cfg)?;
    rolling(cfg)?;
    shear(cfg)?;
    // A program's stages, expanded and each checked (`protocol::program::stages`).
    crate::protocol::program::stages(cfg).map(|_| ())
}

/// A time step the rolling springs allow (the rolling keys checked themselves in the law).
fn rolling(cfg: &Config) -> Result<()> {
    let law = cfg.contact_law(0.0);
    let Some(rolling) = law.rolling else {
        return Ok(());
    };
    let (k_n, _) = law.reference_stiffness(0.5 * cfg.sample.d_min);
    let kr = rolling.stiffness(k_n);
    let dt = cfg.rolling_dt(kr);
    if cfg.run.dt > dt {
        bail!(
            "run.dt = {:.3e} s is past the stable limit {dt:.3e} s of the rotations with rolling springs k_r = {kr:.3e} N/m (material.rolling_friction, material.rolling_spring): use a smaller rolling_spring or run.dt",
            cfg.run.dt
        );
    }
    Ok(())
}

/// The sample's sizes: enough spheres for the periodic cell.
fn sample(cfg: &Config) -> Result<()> {
    let s = &cfg.sample;
    if s.d_max < s.d_min {
        bail!(
            "sample.d_max ({}) is smaller than sample.d_min ({})",
            s.d_max,
            s.d_min
        );
    }
    // A dense sample must leave the cell at least `cell::MIN_CELL_OVER_DMAX` largest diameters
    // wide once the shear has shortened it by shear.max_axial_strain, or periodic images would
    // interact (checked again on every cell: exit 4). Dense: e = 0.5, below every e0 prepared
    // (0.50–0.59); the sphere volume is the mean of the classes' d³. At the defaults that is 31
    // spheres: 22 and 26 jammed at 2.2 d_max and failed at once, 30 sheared to 10 % (measured).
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
    let per_sphere = std::f64::consts::PI / 6.0 * mean_d3 * 1.5;
    // The shortest side of the dense cell, the cube's times the smallest aspect over the mean.
    let narrow = aspect(s)?;
    let dense_cell = (s.particles as f64 * per_sphere).cbrt() * narrow;
    let shortest = 1.0 - cfg.shear.max_axial_strain.clamp(0.0, 0.99);
    let needed = crate::cell::MIN_CELL_OVER_DMAX * s.d_max / shortest;
    if dense_cell < needed {
        bail!(
            "sample.particles = {} makes a cell about {:.2e} m wide at its narrowest (sample.aspect = {:?}) once dense and sheared by shear.max_axial_strain = {}, less than {} largest diameters ({:.2e} m): periodic images would interact; use at least {} particles",
            s.particles,
            dense_cell * shortest,
            s.aspect,
            cfg.shear.max_axial_strain,
            crate::cell::MIN_CELL_OVER_DMAX,
            crate::cell::MIN_CELL_OVER_DMAX * s.d_max,
            ((needed / narrow).powi(3) / per_sphere).ceil()
        );
    }
    Ok(())
}

/// Three cell length ratios (each in its range already): the shortest side over the side of the
/// cube of the same volume.
fn aspect(s: &crate::config::SampleConfig) -> Result<f64> {
    let a = &s.aspect;
    if a.len() != 3 {
        bail!(
            "sample.aspect = {a:?} must be three length ratios L1 : L2 : L3, e.g. [2, 1, 1] (each in [0.1, 10]; default [1, 1, 1], a cube)"
        );
    }
    let mean = (a[0] * a[1] * a[2]).cbrt();
    Ok(a.iter().copied().fold(f64::INFINITY, f64::min) / mean)
}

/// The skins (for the minimum image) and the time steps (against the stable limit).
fn run(cfg: &Config) -> Result<()> {
    for (key, skin) in [
        ("run.skin", cfg.run.skin),
        ("run.shear_skin", cfg.run.shear_skin),
    ] {
        if skin * cfg.sample.d_min > crate::cell::MAX_SKIN_OVER_DMAX * cfg.sample.d_max {
            bail!(
                "{key} = {skin} is too large: skin·d_min must stay below {}·d_max for the minimum image",
                crate::cell::MAX_SKIN_OVER_DMAX
            );
        }
    }
    let dtc = cfg.critical_dt();
    // The paper's law names its stiffness; the others' is theirs at the reference overlap.
    let m = &cfg.material;
    let (k, which) = match (is_default(&m.normal), is_default(&m.tangential)) {
        (true, true) => ("kn", "stiffness"),
        _ => ("k", "the contact law's stiffness k between two smallest spheres at an overlap of 1 % of their radius"),
    };
    for (key, dt) in [
        ("run.dt", cfg.run.dt),
        ("prepare.fire_time_step", cfg.prepare.fire_time_step),
    ] {
        if dt > dtc {
            bail!(
                "{key} = {dt:.3e} s is past the stable limit √(m_min/{k}) = {dtc:.3e} s for these spheres and {which}"
            );
        }
    }
    Ok(())
}

/// The preparation's stages and friction.
fn prepare(cfg: &Config) -> Result<()> {
    let p = &cfg.prepare;
    if p.stages.last() != Some(&1.0) {
        bail!("prepare.stages must be fractions in (0, 1] of prepare.pressure ending with 1.0");
    }
    // A packing at rest under μ_prep is at rest under any larger μ (every tangential force
    // inside μ_prep·fn is inside μ·fn), not under a smaller one: the shear would start by
    // slipping, from a sample that is not at rest for its own contact law.
    if p.friction > cfg.material.friction {
        bail!(
            "prepare.friction = {} is above material.friction = {}: a sample jammed with more friction than the shear's is not at rest once the shear starts",
            p.friction,
            cfg.material.friction
        );
    }
    Ok(())
}

/// A shear of at least one step, at a rate the lateral servo follows, with rows to write.
fn shear(cfg: &Config) -> Result<()> {
    let sh = &cfg.shear;
    if sh.max_axial_strain / sh.strain_per_step < 1.0 {
        bail!(
            "shear.strain_per_step = {} is larger than shear.max_axial_strain = {}: the shear would take no step",
            number(sh.strain_per_step),
            number(sh.max_axial_strain)
        );
    }
    // The lateral axes must follow the dilatancy: in CTC their strain rate is (1 + DI)/2 of the
    // axial one, DI up to about 1 for a dense sample, so the axial rate may not pass the servo's
    // largest strain rate (`protocol::shear_gains`: 10 /s, 1e-5 a step at run.dt = 1 µs).
    let most = crate::protocol::shear_gains(cfg.run.dt).max_strain_per_step;
    if sh.strain_per_step > most * (1.0 + 1e-12) {
        // 10 /s × dt in three digits (1e-5, not 9.999999999999999e-6).
        let most: f64 = format!("{most:.2e}").parse().unwrap_or(most);
        bail!(
            "shear.strain_per_step = {} at run.dt = {} s is faster than the lateral servo can follow (its largest strain is {} a step at this time step, 10 /s): use at most {}",
            number(sh.strain_per_step),
            number(cfg.run.dt),
            number(most),
            number(most)
        );
    }
    if sh.output_interval > sh.max_axial_strain {
        bail!(
            "shear.output_interval = {} is larger than shear.max_axial_strain = {}: the series would hold no row past the start",
            number(sh.output_interval),
            number(sh.max_axial_strain)
        );
    }
    if sh.path.is_some() {
        crate::stress_path::StressPath::Custom.definition(sh.path, sh.b)?;
    }
    Ok(())
}

/// Friction coefficients above this warn: tan 56°, more than any natural material's.
const FRICTION_WARNS_ABOVE: f64 = 1.5;

/// Pressures below this warn (a pressure written in kPa where Pa are due).
const PRESSURE_WARNS_BELOW: f64 = 1e3;

/// Values that are legal but look like a mistake, each a sentence for the log.
pub fn warnings(cfg: &Config) -> Vec<String> {
    let mut out = Vec::new();
    for (key, mu) in [
        ("material.friction", cfg.material.friction),
        ("prepare.friction", cfg.prepare.friction),
    ] {
        if mu > FRICTION_WARNS_ABOVE {
            out.push(format!(
                "{key} = {} is a friction coefficient above {FRICTION_WARNS_ABOVE} (φμ = {:.0}°): μ is tan of the friction angle, not the angle",
                number(mu),
                mu.atan().to_degrees()
            ));
        }
    }
    for (key, p) in [
        ("prepare.pressure", cfg.prepare.pressure),
        ("shear.confining_pressure", cfg.shear.confining_pressure),
    ] {
        if p < PRESSURE_WARNS_BELOW {
            out.push(format!(
                "{key} = {} Pa is below 1 kPa: pressures are in Pa; did you mean {}kPa?",
                number(p),
                number(p)
            ));
        }
    }
    out
}

/// A warning where the shear's confining pressure is more than 10× away from the pressure the
/// sample was prepared at (`sample_pressure`, Pa): the sample would first be crushed or unloaded.
pub fn pressure_warning(cfg: &Config, sample_pressure: f64) -> Option<String> {
    let p = cfg.shear.confining_pressure;
    let ratio = p / sample_pressure;
    if (0.1..=10.0).contains(&ratio) {
        return None;
    }
    let hint = if (0.1..=10.0).contains(&(ratio * 1e3)) {
        format!(
            "; did you mean shear.confining_pressure = {}kPa?",
            number(p)
        )
    } else {
        String::new()
    };
    Some(format!(
        "shear.confining_pressure = {} kPa is {}× {} the {} kPa the sample was prepared at{hint}",
        number(p / 1e3),
        number(if ratio > 1.0 { ratio } else { 1.0 / ratio }),
        if ratio > 1.0 { "above" } else { "below" },
        number(sample_pressure / 1e3),
    ))
}

/// A warning where a shear's contact law (`cfg`) is not the one its sample was prepared under
/// (`sample`, the sample's own config) in what sets the forces of the contacts it was saved with:
/// the normal law, and the tangential one where the preparation had friction (its springs are in
/// the sample). The sample is then not at rest at its pressure under this law (a kn five times
/// smaller: a fifth of the stress), and the shear starts from a state its preparation never made.
/// Friction and damping are the shear's own and never warned of. The differing keys are named
/// with both values.
pub fn law_warning(cfg: &Config, sample: &Config) -> Option<String> {
    let (here, there) = (cfg.contact_law(0.0), sample.contact_law(0.0));
    let springs = sample.prepare.friction > 0.0;
    let mut keys = Vec::new();
    if here.normal != there.normal {
        keys.extend(["normal", "kn", "young_modulus", "poisson_ratio"]);
    }
    if springs && here.tangential != there.tangential {
        keys.extend(["tangential", "kt", "young_modulus", "poisson_ratio"]);
    }
    let table = |c: &Config| toml::Table::try_from(&c.material).unwrap_or_default();
    let (a, b) = (table(cfg), table(sample));
    let text = |t: &toml::Table, k: &str| t.get(k).map_or("its default".into(), |v| v.to_string());
    let mut named: Vec<String> = Vec::new();
    for k in keys {
        let line = format!("material.{k} = {} here, {} there", text(&a, k), text(&b, k));
        if a.get(k) != b.get(k) && !named.contains(&line) {
            named.push(line);
        }
    }
    (!named.is_empty()).then(|| {
        format!(
            "the shear's contact law is not the one its sample was prepared under ({}): the \
             sample's contacts carry other forces under it, so the shear starts from a state \
             not at rest at the pressure it was prepared at; prepare a sample under this law, \
             or shear this one under its own",
            named.join(", ")
        )
    })
}

/// Every key of the table is a key of the config's TOML, and the other way round (a test's).
#[cfg(test)]
pub(super) fn table_keys_are_config_keys(schema: &toml::Table) -> Vec<String> {
    let mut problems = Vec::new();
    let mut leaves = Vec::new();
    fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let name = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(sub) => walk(sub, &name, out),
                _ => out.push(name),
            }
        }
    }
    walk(schema, "", &mut leaves);
    for l in &leaves {
        if super::keys::find(l).is_none() {
            problems.push(format!("{l} is a config key missing from the key table"));
        }
    }
    for k in KEYS {
        if !leaves.iter().any(|l| l == k.name) {
            problems.push(format!("{} is in the key table but no config key", k.name));
        }
    }
    problems
}
