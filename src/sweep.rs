//! Speed against accuracy (`triax sweep`): the paper's CTC on one saved sample at several time
//! steps, on each engine asked for, every run measured against the CPU run at the finest time step;
//! and the precision of stored positions under the paper's affine increment, where absolute f32
//! coordinates fail.
//!
//! Between time steps the run keeps its physics in physical time: the strain rate (the paper's
//! 2e-7 per 1 µs step), the servo interval (10 µs) and the servo gains (`protocol::shear_gains`).
//! A time step past the stable limit is refused by the config check, which the table reports.

use crate::config::Config;
use crate::engine::{EngineSpec, State};
use crate::measure::Row;
use crate::protocol::{self, Path};
use anyhow::{bail, Result};

/// One run of the sweep.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepRun {
    pub backend: String,
    pub device: String,
    /// Time step (s).
    pub dt: f64,
    pub steps: u64,
    pub wall_seconds: f64,
    pub particle_steps_per_second: f64,
    /// RMS difference of σ1/σ3 from the reference run, relative to the reference's range (–).
    pub ratio_error: f64,
    /// RMS difference of εv from the reference run, relative to the reference's range (–).
    pub epsv_error: f64,
    /// Why the run did not give a result ("" when it did).
    pub failure: String,
}

/// The config of the run at time step `dt`, everything else held in physical time.
pub fn config_at(cfg: &Config, dt: f64, max_axial_strain: f64) -> Config {
    let mut c = cfg.clone();
    let scale = dt / cfg.run.dt;
    c.run.dt = dt;
    c.shear.strain_per_step = cfg.shear.strain_per_step * scale;
    c.run.servo_interval = ((cfg.run.servo_interval as f64 / scale).round() as u32).max(1);
    c.shear.max_axial_strain = max_axial_strain;
    c
}

/// RMS difference of `f` between two runs on the same strain grid, relative to the reference's
/// range.
fn rms_error(run: &[Row], reference: &[Row], f: impl Fn(&Row) -> f64) -> f64 {
    let n = run.len().min(reference.len());
    let (lo, hi) = reference[..n]
        .iter()
        .map(&f)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let sq: f64 = run[..n]
        .iter()
        .zip(&reference[..n])
        .map(|(a, b)| (f(a) - f(b)).powi(2))
        .sum();
    (sq / n as f64).sqrt() / (hi - lo)
}

/// CTC from `sample` to `max_axial_strain` at each of `dts` on each of `specs`, against the CPU
/// run at the smallest time step.
pub fn run(
    cfg: &Config,
    sample: &State,
    specs: &[EngineSpec],
    dts: &[f64],
    max_axial_strain: f64,
    log: &dyn Fn(&str),
) -> Result<Vec<SweepRun>> {
    let Some(&finest) = dts.iter().min_by(|a, b| a.total_cmp(b)) else {
        bail!("sweep: no time steps given");
    };
    let reference_cfg = config_at(cfg, finest, max_axial_strain);
    reference_cfg.validate()?;
    log(&format!("sweep: reference, CPU at dt = {finest:.3e} s"));
    let reference_run = protocol::shear(
        &reference_cfg,
        &EngineSpec::cpu(specs.first().map_or(0, |s| s.threads)),
        sample,
        Path::Ctc,
        log,
        &|_| {},
    )?;
    let reference = reference_run.rows.clone();
    let mut reference_run = Some(reference_run);
    let mut out = Vec::new();
    for spec in specs {
        for &dt in dts {
            let c = config_at(cfg, dt, max_axial_strain);
            let mut r = SweepRun {
                backend: format!("{:?}", spec.backend).to_lowercase(),
                device: String::new(),
                dt,
                steps: 0,
                wall_seconds: f64::NAN,
                particle_steps_per_second: f64::NAN,
                ratio_error: f64::NAN,
                epsv_error: f64::NAN,
                failure: String::new(),
            };
            if let Err(e) = c.validate() {
                r.failure = format!("refused: {e}");
                log(&format!("sweep: dt = {dt:.3e} s {}", r.failure));
                out.push(r);
                continue;
            }
            // The reference is the CPU run at the finest step: not run twice.
            let result = match reference_run.take() {
                Some(res) if spec.backend == crate::engine::Backend::Cpu && dt == finest => Ok(res),
                other => {
                    reference_run = other;
                    log(&format!("sweep: {} at dt = {dt:.3e} s", r.backend));
                    protocol::shear(&c, spec, sample, Path::Ctc, log, &|_| {})
                }
            };
            match result {
                Ok(res) => {
                    let s = &res.summary;
                    r.backend = s.backend.clone();
                    r.device = s.device.clone();
                    r.steps = s.steps;
                    r.wall_seconds = s.wall_seconds;
                    r.particle_steps_per_second = s.particle_steps_per_second;
                    if res.rows.len() != reference.len()
                        || res
                            .rows
                            .iter()
                            .zip(&reference)
                            .any(|(a, b)| (a.eps1 - b.eps1).abs() > 1e-9)
                    {
                        bail!("sweep: the run at dt = {dt:.3e} s has another strain grid than the reference");
                    }
                    r.ratio_error = rms_error(&res.rows, &reference, |w| w.ratio);
                    r.epsv_error = rms_error(&res.rows, &reference, |w| w.epsv);
                }
                Err(e) => r.failure = format!("failed: {e}"),
            }
            out.push(r);
        }
    }
    Ok(out)
}

/// What becomes of a particle's share of the affine motion after `steps` steps of the paper's
/// increment (`strain_per_step` of the initial cell length `l0` per step) for a particle at `x0`
/// (m): the error of its affine displacement, relative to that displacement, for an absolute f32
/// coordinate, an absolute f64 one, and the reduced coordinate both engines store (s is untouched,
/// the cell length accumulates the increments in f64, x = s·L).
pub fn affine_precision(x0: f64, l0: f64, strain_per_step: f64, steps: u64) -> [f64; 3] {
    let dx = -strain_per_step * x0;
    let dl = -strain_per_step * l0;
    let mut x32 = x0 as f32;
    let mut x64 = x0;
    let mut l = l0;
    for _ in 0..steps {
        // The exact increment of the step, rounded to the stored type and added: the best an
        // absolute-coordinate code can do.
        x32 += dx as f32;
        x64 += dx;
        l += dl;
    }
    let exact = x0 * (1.0 - strain_per_step * steps as f64);
    let moved = (exact - x0).abs();
    let reduced = (x0 / l0) * l;
    [
        (x32 as f64 - exact).abs() / moved,
        (x64 - exact).abs() / moved,
        (reduced - exact).abs() / moved,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absolute_f32_loses_the_affine_increment_reduced_coordinates_do_not() {
        // A sphere 4 cm from the origin, 5e4 steps (1 % axial strain): f32 rounds the 8e-9 m
        // increment to a multiple of its 3.7e-9 m spacing, a percent-level error of the motion.
        let [e32, e64, ered] = affine_precision(0.04, 0.0415, 2e-7, 50_000);
        assert!(e32 > 1e-3, "f32 error {e32:.3e}");
        assert!(e64 < 1e-8, "f64 error {e64:.3e}");
        assert!(ered < 1e-8, "reduced error {ered:.3e}");
    }

    #[test]
    fn config_at_keeps_physical_time() {
        let c = Config::default();
        let h = config_at(&c, 0.5e-6, 0.003);
        assert_eq!(h.run.dt, 0.5e-6);
        assert!((h.shear.strain_per_step - 1e-7).abs() < 1e-20);
        assert_eq!(h.run.servo_interval, 20);
        assert_eq!(config_at(&c, 4e-6, 0.003).run.servo_interval, 3);
    }
}
