//! Speed against accuracy (`triax sweep`): the paper's CTC on one saved sample at several time
//! steps, on each engine asked for, every run measured against the CPU run at the finest time step;
//! and the precision of stored positions under the paper's affine increment, where absolute f32
//! coordinates fail.
//!
//! Between time steps the run keeps its physics in physical time: the strain rate (the paper's
//! 2e-7 per 1 µs step), the servo interval (10 µs) and the servo gains (`protocol::shear_gains`).
//! A time step past the stable limit is refused by the config check, which the table reports.

use crate::config::Config;
use crate::engine::{BackendChoice, State};
use crate::error::ResultExt;
use crate::records::Outcome;
use crate::report::{Axis, Style, XyCurve};
use crate::study::{self, Plan, StudyFile};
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

/// The study of a sweep: one task per accepted time step (finest first) and engine (the CPU
/// first), each shearing `sample` (CTC, kept in physical time by [`config_at`]); task 0, the CPU
/// at the finest step, is the reference.
pub fn study_file(
    sample: &std::path::Path,
    cfg: &Config,
    dts: &[f64],
    backends: &[BackendChoice],
    strain: f64,
) -> Result<StudyFile> {
    let names = backends
        .iter()
        .map(toml::Value::try_from)
        .collect::<Result<Vec<_>, _>>()?;
    let list = dts
        .iter()
        .map(|&dt| {
            let c = config_at(cfg, dt, strain);
            OWN_KEYS
                .iter()
                .map(|own| (own.key.to_string(), (own.value)(&c)))
                .collect::<toml::Table>()
        })
        .collect();
    Ok(StudyFile {
        name: Some("sweep".into()),
        sample: Some(sample.display().to_string()),
        reference_task: Some(0),
        grid: toml::Table::from_iter([("backend".to_string(), toml::Value::Array(names))]),
        list,
        ..Default::default()
    })
}

/// A sweep's runs and the sample they sheared.
pub struct Sweep {
    pub runs: Vec<SweepRun>,
    pub sample: State,
}

impl SweepRun {
    /// A run on `backend` at `dt` before anything is known of it.
    fn blank(backend: String, dt: f64, failure: String) -> Self {
        SweepRun {
            backend,
            device: String::new(),
            dt,
            steps: 0,
            wall_seconds: f64::NAN,
            particle_steps_per_second: f64::NAN,
            ratio_error: f64::NAN,
            epsv_error: f64::NAN,
            failure,
        }
    }
}

/// The time steps of `dts` (sorted, once each) that the config check accepts, and a row for each
/// engine at each one it refuses, with the reason.
fn check_steps(
    cfg: &Config,
    dts: &[f64],
    max_axial_strain: f64,
    engines: &[BackendChoice],
) -> (Vec<f64>, Vec<SweepRun>) {
    let mut dts = dts.to_vec();
    dts.sort_by(f64::total_cmp);
    dts.dedup();
    let mut refused = Vec::new();
    let mut accepted = Vec::new();
    for &dt in &dts {
        match config_at(cfg, dt, max_axial_strain).validate() {
            Ok(()) => accepted.push(dt),
            Err(e) => {
                crate::run::log(&format!("sweep: dt = {dt:.3e} s refused: {e}"));
                for &b in engines {
                    refused.push(SweepRun::blank(b.to_string(), dt, format!("refused: {e}")));
                }
            }
        }
    }
    (accepted, refused)
}

/// Write the sweep's study: OUT/sweep.toml (its study file, for the user) and the plan in `dir`.
fn write_study(
    out: &std::path::Path,
    dir: &std::path::Path,
    file: &StudyFile,
    cfg: &Config,
) -> Result<Plan> {
    let text = format!(
        "# Written by `triax sweep`: the time steps of one sample, run by the study machinery.\n{}",
        toml::to_string(file)?
    );
    crate::output::write_atomic(&out.join("sweep.toml"), text.as_bytes())?;
    let mut plan = study::expand(file, "sweep", &cfg.to_toml())?;
    plan.source = file.sample.as_ref().map(Into::into);
    study::write_plan(dir, &text, &plan)?;
    Ok(plan)
}

/// The row of task `t` of the sweep's study in `dir`: its run's summary and its errors from
/// study.csv's `row`, or why it has none.
fn task_run(
    dir: &std::path::Path,
    plan: &Plan,
    t: &study::Task,
    row: &study::StudyRow,
) -> Result<SweepRun> {
    let dt = study::config_of(&plan.base, &t.overrides)?.run.dt;
    let mut r = SweepRun::blank(
        t.backend.unwrap_or(BackendChoice::Cpu).to_string(),
        dt,
        String::new(),
    );
    match study::task_outcome(dir, t.id) {
        Some(Outcome::Ok(s)) => {
            r.backend = s.backend;
            r.device = s.device;
            r.steps = s.steps;
            r.wall_seconds = s.wall_seconds;
            r.particle_steps_per_second = s.particle_steps_per_second;
            r.ratio_error = row.ratio_rms_error;
            r.epsv_error = row.epsv_rms_error;
        }
        other => {
            r.failure = format!(
                "failed ({}): see study/logs/task-{:04}.log",
                other.map_or("no summary".into(), |o| o.status().to_string()),
                t.id
            )
        }
    }
    Ok(r)
}

/// A key the sweep sets in each of its runs (a `[[list]]` entry of its study): its value in a
/// run's config (`config_at`), and what a user sets it by instead, since a `--set` of it would
/// go into the base and be overwritten by every run.
struct OwnKey {
    key: &'static str,
    value: fn(&Config) -> toml::Value,
    instead: &'static str,
}

const OWN_KEYS: [OwnKey; 4] = [
    OwnKey {
        key: "run.dt",
        value: |c| c.run.dt.into(),
        instead: "--dts",
    },
    OwnKey {
        key: "shear.strain_per_step",
        value: |c| c.shear.strain_per_step.into(),
        instead: "nothing: the sweep scales it with each time step (the same strain rate)",
    },
    OwnKey {
        key: "run.servo_interval",
        value: |c| i64::from(c.run.servo_interval).into(),
        instead: "nothing: the sweep scales it with each time step (the same servo period)",
    },
    OwnKey {
        key: "shear.max_axial_strain",
        value: |c| c.shear.max_axial_strain.into(),
        instead: "--strain",
    },
];

/// Refuse (bad input) a `--set` of a key the sweep sets in each run itself (`OWN_KEYS`).
fn check_sets(sets: &[String]) -> Result<()> {
    for set in sets {
        let key = set.split_once('=').map_or(set.as_str(), |(k, _)| k).trim();
        if let Some(OwnKey { instead, .. }) = OWN_KEYS.iter().find(|own| own.key == key) {
            return Err(anyhow::anyhow!(
                "sweep: --set {set}: the sweep sets {key} in each of its runs itself; use {instead}"
            ))
            .class(crate::error::Class::BadInput);
        }
    }
    Ok(())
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
    backends: &[BackendChoice],
    max_axial_strain: f64,
    out: &std::path::Path,
    local: &study::Local,
    exe: &std::path::Path,
) -> Result<Sweep> {
    check_sets(sets)?;
    let loaded = crate::sample::load(sample_path)?;
    let cfg = Config::from_toml(&loaded.config.to_toml(), sets)?;
    // The reference is the CPU's, whatever else is asked for.
    let mut engines = vec![BackendChoice::Cpu];
    engines.extend(backends.iter().filter(|&&b| b != BackendChoice::Cpu));
    let (accepted, mut runs) = check_steps(&cfg, dts, max_axial_strain, &engines);
    if accepted.is_empty() {
        bail!("sweep: every time step was refused");
    }
    crate::run::make_out_dir(out)?;
    let abs = std::path::absolute(sample_path)?;
    let file = study_file(&abs, &cfg, &accepted, &engines, max_axial_strain)?;
    let dir = out.join("study");
    let plan = write_study(out, &dir, &file, &cfg)?;
    local.run(exe, &dir, &plan, study::pending(&dir, &plan))?;
    let rows = study::collect(&dir)?;
    for (t, row) in plan.tasks.iter().zip(&rows) {
        runs.push(task_run(&dir, &plan, t, row)?);
    }
    let order = |b: &str| engines.iter().position(|&e| e.name() == b);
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
    let mut csv = csv::Writer::from_writer(Vec::new());
    for r in &sweep.runs {
        csv.serialize(r)?;
    }
    crate::output::write_atomic(&out.join("sweep.csv"), &csv.into_inner()?)?;
    let mut md = runs_table(sample_name, sweep, strain)?;
    let (table, curves) = precision(sweep.sample.cell.length[0])?;
    md += &table;
    crate::output::write_atomic(&out.join("sweep.md"), md.as_bytes())?;
    speed_accuracy_chart(out, &sweep.runs)?;
    let title = (
        "precision",
        "Affine displacement error of a stored position",
    );
    let steps = Axis::log("steps of 2×10⁻⁷ strain (count)");
    let error = Axis::log("error / displacement (–)");
    crate::report::write_xy(out, title, (&steps, &error), curves)?;
    Ok(md)
}

/// sweep.md's heading and its table of the runs.
fn runs_table(sample_name: &str, sweep: &Sweep, strain: f64) -> Result<String> {
    use std::fmt::Write;
    let runs = &sweep.runs;
    let finest = runs
        .iter()
        .filter(|r| r.failure.is_empty())
        .map(|r| r.dt)
        .fold(f64::INFINITY, f64::min);
    let n = sweep.sample.len();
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
    Ok(md)
}

/// Precision of stored positions, a sphere at 0.9 of the cell (length `l0`) from the origin:
/// sweep.md's section on it and precision.png's curves.
fn precision(l0: f64) -> Result<(String, Vec<XyCurve>)> {
    use std::fmt::Write;
    let names = ["absolute f32", "absolute f64", "reduced (triax)"];
    let mut curves: Vec<XyCurve> = names
        .iter()
        .map(|s| XyCurve::new(s.to_string(), Style::Line, Vec::new()))
        .collect();
    for k in 0..=20 {
        let steps = (10f64.powf(2.0 + k as f64 * 0.15)) as u64;
        let e = affine_precision(0.9 * l0, l0, 2e-7, steps);
        for (c, v) in curves.iter_mut().zip(e) {
            // An exact result (0) would leave the log axis: drawn at 1e-17, below f64's reach.
            c.points.push((steps as f64, v.max(1e-17)));
        }
    }
    let mut md = String::new();
    writeln!(
        md,
        "\n## Precision of stored positions\n\nA sphere at x = 0.9 L (L = {l0:.4} m) moved by the \
         paper's increment (2e-7 of L per step): error of its affine displacement relative to the \
         displacement.\n\n| steps | ε1 | absolute f32 | absolute f64 | reduced (triax) |\n\
         |---|---|---|---|---|"
    )?;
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
    Ok((md, curves))
}

/// speed_accuracy.png: the error of σ1/σ3 against wall time on log axes, one curve per engine, a
/// marker on every run, each tagged with its time step.
fn speed_accuracy_chart(out: &std::path::Path, runs: &[SweepRun]) -> Result<()> {
    let dt = study::unit_of("run.dt");
    let mut curves = Vec::new();
    let mut backends: Vec<&str> = runs.iter().map(|r| r.backend.as_str()).collect();
    backends.dedup();
    for b in backends {
        // The reference matches itself (error 0): a log axis has no place for it.
        let measured: Vec<&SweepRun> = runs
            .iter()
            .filter(|r| r.backend == b && r.failure.is_empty() && r.ratio_error > 0.0)
            .collect();
        curves.push(XyCurve {
            label: b.to_string(),
            style: Style::MarkedLine,
            points: measured
                .iter()
                .map(|r| (r.wall_seconds, r.ratio_error))
                .collect(),
            tags: measured
                .iter()
                .map(|r| format!("{} {}", dt.value(&r.dt.to_string()), dt.symbol))
                .collect(),
        });
    }
    let title = (
        "speed_accuracy",
        "CTC: error of σ1/σ3 against wall time, one point per time step",
    );
    let (wall, error) = (
        Axis::log("wall time (s)"),
        Axis::log("RMS error of σ1/σ3 / range (–)"),
    );
    crate::report::write_xy(out, title, (&wall, &error), curves)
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
    fn every_key_a_sweep_writes_into_its_runs_is_refused_as_a_set() {
        let c = Config::default();
        let file = study_file(std::path::Path::new("s.bin"), &c, &[1e-6], &[], 0.003).unwrap();
        for key in file.list[0].keys() {
            let e = check_sets(&[format!("{key}=1")]).unwrap_err();
            assert!(format!("{e:#}").contains("itself; use"), "{key}: {e:#}");
        }
        assert_eq!(file.list[0]["run.servo_interval"].as_integer(), Some(10));
        assert_eq!(
            file.list[0]["shear.max_axial_strain"].as_float(),
            Some(0.003)
        );
        assert!(check_sets(&["material.friction=0.4".into()]).is_ok());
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
