//! Speed against accuracy (`triax sweep`): the paper's CTC on one saved sample at several time
//! steps, on each engine asked for, every run measured against the CPU run at the finest time step;
//! and the precision of stored positions under the paper's affine increment, where absolute f32
//! coordinates fail.
//!
//! Between time steps the run keeps its physics in physical time: the strain rate (the paper's
//! 2e-7 per 1 µs step), the servo interval (10 µs) and the servo gains (`protocol::shear_gains`).
//! A time step past the stable limit is refused by the config check, which the table reports.

use crate::config::Config;
use crate::engine::{Backend, State};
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

/// The study file of a sweep: one task per accepted time step (finest first) and engine (the CPU
/// first), each shearing `sample` (CTC, kept in physical time by [`config_at`]); task 0, the CPU
/// at the finest step, is the reference.
pub fn study_text(
    sample: &std::path::Path,
    cfg: &Config,
    dts: &[f64],
    backends: &[Backend],
    strain: f64,
) -> String {
    use std::fmt::Write;
    let names: Vec<String> = backends.iter().map(|b| format!("\"{b}\"")).collect();
    let mut t = format!(
        "# Written by `triax sweep`: the time steps of one sample, run by the study machinery.\n\
         name = \"sweep\"\nsample = {:?}\nreference_task = 0\n\n[grid]\nbackend = [{}]\n",
        sample.display().to_string(),
        names.join(", ")
    );
    for &dt in dts {
        let c = config_at(cfg, dt, strain);
        let _ = write!(
            t,
            "\n[[list]]\n\"run.dt\" = {:e}\n\"shear.strain_per_step\" = {:e}\n\"run.servo_interval\" = {}\n\"shear.max_axial_strain\" = {:e}\n",
            c.run.dt, c.shear.strain_per_step, c.run.servo_interval, strain
        );
    }
    t
}

/// A sweep's runs and the sample they sheared.
pub struct Sweep {
    pub runs: Vec<SweepRun>,
    pub sample: State,
}

/// CTC from the sample at `sample_path` to `max_axial_strain` at each of `dts` (s) on each of
/// `backends`, against the CPU run at the smallest time step, run as a study in `out/study` by
/// `local` (`exe` is the triax binary). A time step past the stable limit is refused here, with
/// the config check's reason, and not run; a run that fails is a row that says so.
#[allow(clippy::too_many_arguments)]
pub fn run(
    sample_path: &std::path::Path,
    sets: &[String],
    dts: &[f64],
    backends: &[Backend],
    max_axial_strain: f64,
    out: &std::path::Path,
    local: &crate::study::Local,
    exe: &std::path::Path,
) -> Result<Sweep> {
    use crate::study;
    let loaded = crate::sample::load(sample_path)?;
    let cfg = Config::from_toml(&loaded.config.to_toml(), sets)?;
    let mut dts = dts.to_vec();
    dts.sort_by(f64::total_cmp);
    dts.dedup();
    // The reference is the CPU's, whatever else is asked for.
    let mut engines = vec![Backend::Cpu];
    engines.extend(backends.iter().filter(|&&b| b != Backend::Cpu));
    let name = |b: Backend| b.to_string();
    let blank = |backend: String, dt: f64, failure: String| SweepRun {
        backend,
        device: String::new(),
        dt,
        steps: 0,
        wall_seconds: f64::NAN,
        particle_steps_per_second: f64::NAN,
        ratio_error: f64::NAN,
        epsv_error: f64::NAN,
        failure,
    };
    let mut refused = Vec::new();
    let mut accepted = Vec::new();
    for &dt in &dts {
        match config_at(&cfg, dt, max_axial_strain).validate() {
            Ok(()) => accepted.push(dt),
            Err(e) => {
                crate::run::log(&format!("sweep: dt = {dt:.3e} s refused: {e}"));
                for &b in &engines {
                    refused.push(blank(name(b), dt, format!("refused: {e}")));
                }
            }
        }
    }
    if accepted.is_empty() {
        bail!("sweep: every time step was refused");
    }
    crate::run::make_out_dir(out)?;
    let abs = std::path::absolute(sample_path)?;
    let text = study_text(&abs, &cfg, &accepted, &engines, max_axial_strain);
    let file = out.join("sweep.toml");
    crate::output::write_atomic(&file, text.as_bytes())?;
    let (_, plan) = study::load(&file, sets)?;
    let dir = out.join("study");
    study::write_plan(&dir, &text, &plan)?;
    local.run(exe, &dir, &plan, study::pending(&dir, &plan))?;
    let rows = study::collect(&dir)?;
    let mut runs = refused;
    for (t, row) in plan.tasks.iter().zip(&rows) {
        let dt = study::config_of(&plan.base, &t.overrides)?.run.dt;
        let backend = name(t.backend.unwrap_or(Backend::Cpu));
        let mut r = blank(backend, dt, String::new());
        match crate::run::run_summary(&study::task_dir(&dir, t.id)) {
            (Some(ok), Some(s)) if ok == "ok" => {
                r.backend = s.backend;
                r.device = s.device;
                r.steps = s.steps;
                r.wall_seconds = s.wall_seconds;
                r.particle_steps_per_second = s.particle_steps_per_second;
                r.ratio_error = row.ratio_rms_error;
                r.epsv_error = row.epsv_rms_error;
            }
            (status, _) => {
                r.failure = format!(
                    "failed ({}): see study/logs/task-{:04}.log",
                    status.unwrap_or_else(|| "no summary".into()),
                    t.id
                )
            }
        }
        runs.push(r);
    }
    let order = |b: &str| engines.iter().position(|&e| name(e) == b);
    runs.sort_by(|a, b| {
        order(&a.backend)
            .cmp(&order(&b.backend))
            .then(a.dt.total_cmp(&b.dt))
    });
    Ok(Sweep {
        runs,
        sample: loaded.state,
    })
}

/// sweep.csv, sweep.md (the runs and the precision table), speed_accuracy.png and precision.png
/// in `out`; returns sweep.md's text.
pub fn write_outputs(
    out: &std::path::Path,
    sample_name: &str,
    sweep: &Sweep,
    strain: f64,
) -> Result<String> {
    let (runs, sample) = (&sweep.runs, &sweep.sample);
    use std::fmt::Write;
    let mut csv = csv::Writer::from_writer(Vec::new());
    for r in runs.iter() {
        csv.serialize(r)?;
    }
    crate::output::write_atomic(&out.join("sweep.csv"), &csv.into_inner()?)?;
    let finest = runs
        .iter()
        .filter(|r| r.failure.is_empty())
        .map(|r| r.dt)
        .fold(f64::INFINITY, f64::min);
    let n = sample.len();
    let mut md = format!(
        "# Speed against accuracy\n\nCTC of `{sample_name}` ({n} spheres) to ε1 = {:.2} % at each time \
         step; errors are RMS differences from the CPU run at dt = {:.2} µs, relative to its \
         range.\n\n| engine | dt (µs) | steps | wall (s) | particle-steps/s | σ1/σ3 error | \
         εv error | note |\n|---|---|---|---|---|---|---|---|\n",
        100.0 * strain,
        finest * 1e6
    );
    for r in runs {
        writeln!(
            md,
            "| {} | {:.2} | {} | {:.1} | {:.3e} | {:.2e} | {:.2e} | {} |",
            if r.device.is_empty() {
                &r.backend
            } else {
                &r.device
            },
            r.dt * 1e6,
            r.steps,
            r.wall_seconds,
            r.particle_steps_per_second,
            r.ratio_error,
            r.epsv_error,
            r.failure.replace('|', "/")
        )?;
    }
    // Precision of stored positions: a sphere at 0.9 of the cell from the origin.
    let l0 = sample.cell.length[0];
    let steps_grid: Vec<u64> = (0..=20)
        .map(|k| (10f64.powf(2.0 + k as f64 * 0.15)) as u64)
        .collect();
    let names = ["absolute f32", "absolute f64", "reduced (triax)"];
    let mut prec: Vec<(String, Vec<(f64, f64)>)> =
        names.iter().map(|s| (s.to_string(), Vec::new())).collect();
    writeln!(
        md,
        "\n## Precision of stored positions\n\nA sphere at x = 0.9 L (L = {l0:.4} m) moved by the \
         paper's increment (2e-7 of L per step): error of its affine displacement relative to the \
         displacement.\n\n| steps | ε1 | absolute f32 | absolute f64 | reduced (triax) |\n\
         |---|---|---|---|---|"
    )?;
    for &k in &steps_grid {
        let e = affine_precision(0.9 * l0, l0, 2e-7, k);
        for (c, v) in prec.iter_mut().zip(e) {
            c.1.push(((k as f64).log10(), v.max(1e-17).log10()));
        }
    }
    for k in [100u64, 1000, 10_000, 50_000] {
        let e = affine_precision(0.9 * l0, l0, 2e-7, k);
        writeln!(
            md,
            "| {k} | {:.4} % | {:.2e} | {:.2e} | {:.2e} |",
            2e-5 * k as f64,
            e[0],
            e[1],
            e[2]
        )?;
    }
    crate::output::write_atomic(&out.join("sweep.md"), md.as_bytes())?;
    let mut curves: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut backends: Vec<&str> = runs.iter().map(|r| r.backend.as_str()).collect();
    backends.dedup();
    for b in backends {
        let pts: Vec<(f64, f64)> = runs
            .iter()
            .filter(|r| r.backend == b && r.failure.is_empty() && r.ratio_error > 0.0)
            .map(|r| (r.wall_seconds.log10(), r.ratio_error.log10()))
            .collect();
        curves.push((b.to_string(), pts));
    }
    crate::report::write_xy(
        out,
        "speed_accuracy",
        "CTC: error of σ1/σ3 against wall time, one point per time step",
        "log10 wall time (s)",
        "log10 RMS error of σ1/σ3 / range",
        curves,
    )?;
    crate::report::write_xy(
        out,
        "precision",
        "Affine displacement error of a stored position",
        "log10 steps of 2e-7 strain",
        "log10 relative error",
        prec,
    )?;
    Ok(md)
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
