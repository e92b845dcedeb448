//! The shear: a stress path (or a program's stages) from a prepared sample, several runs at
//! once as the systems of one batch. Its rooms: `session` (the shear as an object that is
//! advanced), `open` (opening the batch and its runs), `segment` (the batch between two restart
//! boundaries) and `run` (one run's servo, rows, statistics and outputs).
//!
//! # The session: the shear in pieces
//! A [`Session`] is opened from `ShearRun`s (each from a sample, `ShearStart::Fresh`, or a
//! checkpoint, `ShearStart::Resume`) and then:
//! - `advance(&until)` runs until the `Until` is met at a series row (that row is the last one
//!   taken) or the run reaches its end, and returns the rows taken; advancing in pieces gives
//!   byte for byte the rows, outputs and checkpoints of one advance (tests/programs.rs);
//! - `set_path(loading, stage)` goes on along another `paths::Loading` (axes, rate, stresses)
//!   from the next interval, its rows labelled `stage`;
//! - `state(run)` is a snapshot of a run's particles now; `stage(run)` the stage under way;
//! - `finish(log)` ends every run at its newest row: its rows and `Summary`.
//!
//! Checkpoints are written where the outputs say (`ShearOutputs::checkpoint`), at restart
//! boundaries only, whose progress block includes the stage under way (`StageMark`), so that a
//! resumed program goes on bit for bit. `shear` (one path to `shear.max_axial_strain`) is a
//! session advanced to `Until::End`; `program::run_program` drives one stage by stage.
//!
//! Every `RESTART_EVERY` steps the runs pass a restart boundary: every readback in flight is
//! taken, the states downloaded and the batch reopened from them (and a checkpoint written where
//! `run.checkpoint_minutes` have passed), so a run resumed from a checkpoint goes on bit for bit
//! as the run that was never stopped. An interval never crosses any run's output row or end, so
//! a run is bit for bit the run alone when the other runs' rows and ends fall on its own
//! intervals (the same `shear.output_interval` and ends on output rows, e.g. CTC and PSC of one
//! config). A run that has reached its end stops costing work (`Batch::set_active`) and leaves
//! the batch at the next restart boundary; its result is final (and its rows emitted) as soon as
//! its last reading is in. Every series row goes to its run's sink as soon as it is final: a
//! row's dilatancy index needs the rows `shear.di_half_window` ahead, so rows leave that many
//! rows behind the run (the rest at the end); a resumed run hands on the rows after the
//! checkpoint's `emitted`.

mod open;
mod run;
mod segment;
mod session;

pub use open::check_resumed_path;
pub use session::Session;

use run::RunState;

use super::program::Until;
use crate::config::Config;
use crate::console::Tick;
use crate::engine::{EngineInfo, EngineSpec, State};
use crate::records::{Row, ShearProgress, StressPath, Summary};
use crate::servo::Gains;
use anyhow::Result;
use std::time::Instant;

/// Servo gains of the shear phase in physical time (s), so that a run at another time step keeps
/// the same servo dynamics: proportional time constant 200 µs (longer than the ~100 µs a stress
/// wave needs to cross the cell), integral time 800 µs, largest lateral strain rate 10 /s. At the
/// paper's dt = 1 µs these are 200 steps, 800 steps and 1e-5 per step.
const SHEAR_TAU_S: f64 = 2.0e-4;
const SHEAR_INTEGRAL_S: f64 = 8.0e-4;
const SHEAR_MAX_STRAIN_RATE: f64 = 10.0;

/// The shear servo's gains (see `servo::Gains`) in steps of `dt`.
pub fn shear_gains(dt: f64) -> Gains {
    Gains {
        tau: SHEAR_TAU_S / dt,
        integral: SHEAR_INTEGRAL_S / dt,
        max_strain_per_step: SHEAR_MAX_STRAIN_RATE * dt,
    }
}

/// The outcome of one shear run.
pub struct ShearResult {
    pub rows: Vec<Row>,
    pub summary: Summary,
    /// Where a one-path run that checkpoints reached its end (`shear.max_axial_strain`): its
    /// state there and the progress block a run going on would checkpoint there, from which
    /// a longer run of the same identity goes on bit for bit (`run::extend`) when the end is a
    /// restart boundary. None for a program and for a run ended by its session's driver.
    pub end: Option<Box<(State, ShearProgress)>>,
}

/// Axial strain from which the servo deviation is measured: the start-up transient is excluded.
pub const SERVO_MEASURED_FROM: f64 = 0.005;

/// Takes a snapshot: step, axial strain, state, per-sphere contact force.
pub type SnapshotFn<'a> = dyn FnMut(u64, f64, &State, &[[f64; 3]]) -> Result<()> + 'a;

/// Where a shear's outputs go while it runs (see `shear`).
pub struct ShearOutputs<'a> {
    /// Every series row, as soon as it is final.
    pub sink: &'a mut dyn FnMut(&Row) -> Result<()>,
    pub snapshots: Option<Snapshots<'a>>,
    /// Where to write checkpoints (every `run.checkpoint_minutes`, at restart boundaries).
    pub checkpoint: Option<&'a std::path::Path>,
}

impl<'a> ShearOutputs<'a> {
    /// The rows to `sink` and the checkpoints to `checkpoint`, without snapshots.
    pub fn rows(
        sink: &'a mut dyn FnMut(&Row) -> Result<()>,
        checkpoint: Option<&'a std::path::Path>,
    ) -> Self {
        ShearOutputs {
            sink,
            snapshots: None,
            checkpoint,
        }
    }
}

/// Snapshots of a shear run: every `every_rows` output rows (and at the start), the state, the
/// per-sphere contact forces and the axial strain are handed to `take` (e.g. `vtk::Collection`).
pub struct Snapshots<'a> {
    pub every_rows: u64,
    pub take: &'a mut SnapshotFn<'a>,
}

/// Where a shear starts: a prepared sample, or the checkpoint of a killed shear.
pub enum ShearStart<'a> {
    Fresh(&'a State),
    Resume(Box<(State, ShearProgress)>),
}

/// The settings a shear depends on besides its own `[shear]` section (the preparation's and the
/// seed made the sample, which the run is given): shear runs whose keys are equal can share one
/// batch (`shear`, `run::shear_runs_to`, `study::group_tasks`).
pub fn batch_key(cfg: &Config) -> String {
    let mut c = cfg.clone();
    c.shear = Default::default();
    c.prepare = Default::default();
    c.sample.seed = Default::default();
    c.to_toml()
}

/// Which shear runs can share one engine: those with equal keys (the same `batch_key`, samples
/// of one size, the same start step). The one rule: `run::shear_runs_to` groups its runs by it
/// and the studies plan their groups by it.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ShareKey {
    settings: String,
    particles: usize,
    step: u64,
}

impl ShareKey {
    /// The key of a run of `cfg` on a sample of `particles` spheres from `step`.
    pub fn new(cfg: &Config, particles: usize, step: u64) -> Self {
        ShareKey {
            settings: batch_key(cfg),
            particles,
            step,
        }
    }
}

/// One shear run of a batch (see `shear`).
pub struct ShearRun<'a> {
    /// The runs of one batch differ at most in their `shear` section.
    pub cfg: &'a Config,
    pub start: ShearStart<'a>,
    pub path: StressPath,
    /// Told where the run stands (the fraction done, ε1 and the axes' σ1/σ3, not the principal
    /// σI/σIII of the summary's peak) at every series row.
    pub progress: &'a dyn Fn(&Tick),
    pub outputs: ShearOutputs<'a>,
}

impl<'a> ShearRun<'a> {
    /// A run of `cfg` from `start` along `path` into `outputs`, telling no one its progress.
    pub fn new(
        cfg: &'a Config,
        start: ShearStart<'a>,
        path: StressPath,
        outputs: ShearOutputs<'a>,
    ) -> Self {
        ShearRun {
            cfg,
            start,
            path,
            progress: &|_| {},
            outputs,
        }
    }
}

/// The step a shear starts from (0 for a fresh one): the runs of one batch must share it.
pub fn start_step(start: &ShearStart) -> u64 {
    match start {
        ShearStart::Fresh(_) => 0,
        ShearStart::Resume(r) => r.1.step,
    }
}

/// Shear prepared samples to `shear.max_axial_strain` (paper §4): a `Session` of `runs`
/// advanced to their end; a run of a program goes through its stages instead
/// (`program::run_program`). See the module doc for the batch and its restart boundaries.
pub fn shear(
    spec: &EngineSpec,
    runs: Vec<ShearRun<'_>>,
    log: &dyn Fn(&str),
) -> Result<Vec<ShearResult>> {
    if runs.is_empty() {
        return Ok(Vec::new());
    }
    if runs[0].cfg.program.is_some() {
        return super::program::run_program(spec, runs, log);
    }
    let mut session = Session::open(spec, runs, log)?;
    session.advance(&Until::End)?;
    session.finish(log)
}

/// The runs of one batch share every setting but `[shear]` (`batch_key`) and their start step,
/// which is returned.
fn check_batch(runs: &[ShearRun]) -> Result<u64> {
    let bad =
        |msg: &str| crate::error::tag(anyhow::anyhow!("{msg}"), crate::error::Class::BadInput);
    let key = batch_key(runs[0].cfg);
    if runs.iter().any(|r| batch_key(r.cfg) != key) {
        return Err(bad(
            "the shear runs of one batch must share every setting but those of [shear], \
             [prepare] and sample.seed",
        ));
    }
    let step0 = start_step(&runs[0].start);
    if runs.iter().any(|r| start_step(&r.start) != step0) {
        return Err(bad(
            "the shear runs of one batch must start at the same step; run them separately",
        ));
    }
    Ok(step0)
}

/// The engine's description and the wall clock every run's summary is timed by.
struct Clock {
    info: EngineInfo,
    started: Instant,
}

impl Clock {
    /// The wall time of `run` so far (its time before a resume included).
    fn wall(&self, run: &RunState) -> f64 {
        run.wall_before + self.started.elapsed().as_secs_f64()
    }
}

/// Steps of a shear to `shear.max_axial_strain`.
pub fn total_steps(cfg: &Config) -> u64 {
    (cfg.shear.max_axial_strain / cfg.shear.strain_per_step).round() as u64
}
