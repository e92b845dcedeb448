//! The test protocol, engine-agnostic: isotropic compression of the sparse sample in stages with zero
//! friction (paper §3), then CTC or PSC shear from the saved sample (paper §4). The protocol chooses
//! the cell's length rates (through the servo), the stop criteria and the outputs; the engine only
//! integrates.

use crate::cell::Cell;
use crate::config::{Config, PrepareMethod};
use crate::contact::ContactLaw;
use crate::engine::{Batch, Each, Engine, EngineInfo, EngineSpec, Fire, Physics, State, Sums};
use crate::measure::{self, Reference};
use crate::records::{self, Row};
pub use crate::records::{Path, PrepareInfo, PrepareProgress, ShearProgress, Summary};
use crate::servo::{Axis, Gains, Servo};
use anyhow::Result;
use std::collections::VecDeque;
use std::time::Instant;

/// `bail!` with the error tagged as a physical failure (exit code 4).
macro_rules! physical {
    ($($t:tt)*) => {
        return Err(crate::error::tag(anyhow::anyhow!($($t)*), crate::error::Class::Physical))
    };
}

/// Largest overlap, relative to the smaller radius, before a run is declared blown up.
const BLOW_UP_OVERLAP: f64 = 0.25;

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

pub fn physics(cfg: &Config, friction: f64) -> Physics {
    Physics {
        law: ContactLaw {
            kn: cfg.material.kn,
            kt: cfg.material.kt,
            friction,
        },
        density: cfg.material.density,
        damping: cfg.material.damping,
        dt: cfg.run.dt,
        skin: cfg.run.skin * cfg.sample.d_min,
        fire: None,
        check_every: cfg.run.rebuild_check_every,
    }
}

/// Stop a run that has gone unphysical, with a message that names the cause.
fn check_sane(s: &Sums) -> Result<()> {
    if !s.max_overlap_ratio.is_finite() || s.max_overlap_ratio > BLOW_UP_OVERLAP {
        physical!(
            "the run blew up: an overlap reached {:.3} of a radius (limit {BLOW_UP_OVERLAP}); \
             the time step is too large for the stiffness or the servo is too aggressive",
            s.max_overlap_ratio
        );
    }
    Ok(())
}

/// Proportional time constant of the isotropic servo (steps): no steady drive to follow, so a
/// proportional servo settles exactly; faster than the shear servo since frictionless packings are
/// softer than their affine stiffness suggests.
const PREPARE_TAU: f64 = 30.0;

/// Steps the FIRE polish at a fixed cell runs at least before it may end above a tenth of the
/// unbalanced tolerance.
const POLISH_STEPS: u64 = 5_000;

/// Steps between two progress lines of the isotropic compression.
const PREPARE_LOG_EVERY: u64 = 50_000;

/// A sums readback and the step count and cell it belongs to.
pub struct Reading {
    pub step: u64,
    pub sums: Sums,
    pub cell: Cell,
}

/// The one driver of a batch's pipelined readbacks, for every phase: interval k + 1 is queued
/// before the sums of interval k are read, so a GPU never idles while the host runs the servo.
/// The servo therefore acts one interval late (10 µs by default), on both engines alike. Every
/// system of the batch advances by the same steps; a reading holds one entry per system (None for
/// a system stopped when it was requested).
pub struct Pipeline {
    pub batch: Box<dyn Batch>,
    /// Step counts of the readbacks in flight, oldest first.
    inflight: VecDeque<u64>,
    submitted: u64,
}

/// One reading per system of a batch (None for a stopped system).
pub type Readings = Vec<Option<Reading>>;

impl Pipeline {
    pub fn new(batch: Box<dyn Batch>) -> Self {
        Self::new_at(batch, 0)
    }

    /// A pipeline whose step count starts at `submitted` (a run reopened at a restart boundary).
    pub fn new_at(batch: Box<dyn Batch>, submitted: u64) -> Self {
        Pipeline {
            batch,
            inflight: VecDeque::new(),
            submitted,
        }
    }

    /// A pipeline over the one system of `engine` (read with the `_one` methods).
    pub fn single(engine: Box<dyn Engine>) -> Self {
        Self::single_at(engine, 0)
    }

    /// `single`, its step count starting at `submitted`.
    pub fn single_at(engine: Box<dyn Engine>, submitted: u64) -> Self {
        Self::new_at(Box::new(Each::new(vec![engine])), submitted)
    }

    /// Steps queued so far.
    pub fn submitted(&self) -> u64 {
        self.submitted
    }

    /// Queue `steps` with system `s` at `rates[s]` and a readback after them, `full` for a series
    /// row (else the servo's: `Engine::request_servo_sums`); once two readbacks are in flight,
    /// take the oldest and return it.
    pub fn push(&mut self, steps: u32, rates: &[[f64; 3]], full: bool) -> Result<Option<Readings>> {
        self.batch.advance(steps, rates)?;
        self.batch.request_sums(full)?;
        self.submitted += steps as u64;
        self.inflight.push_back(self.submitted);
        if self.inflight.len() < 2 {
            return Ok(None);
        }
        self.pop()
    }

    /// The oldest readback in flight, if any.
    pub fn pop(&mut self) -> Result<Option<Readings>> {
        let Some(step) = self.inflight.pop_front() else {
            return Ok(None);
        };
        let taken = self.batch.take_sums()?;
        let mut readings = Vec::with_capacity(taken.len());
        for t in taken {
            readings.push(match t {
                Some((sums, cell)) => {
                    check_sane(&sums)?;
                    Some(Reading { step, sums, cell })
                }
                None => None,
            });
        }
        Ok(Some(readings))
    }

    /// Every readback in flight; the newest, or None if none was in flight.
    pub fn drain(&mut self) -> Result<Option<Readings>> {
        let mut last = None;
        while let Some(r) = self.pop()? {
            last = Some(r);
        }
        Ok(last)
    }

    /// `push` on a pipeline of one system.
    pub fn push_one(&mut self, steps: u32, rate: [f64; 3], full: bool) -> Result<Option<Reading>> {
        let r = self.push(steps, &[rate], full)?;
        Self::one(r)
    }

    /// `pop` on a pipeline of one system.
    pub fn pop_one(&mut self) -> Result<Option<Reading>> {
        let r = self.pop()?;
        Self::one(r)
    }

    /// `drain` on a pipeline of one system.
    pub fn drain_one(&mut self) -> Result<Option<Reading>> {
        let r = self.drain()?;
        Self::one(r)
    }

    fn one(r: Option<Readings>) -> Result<Option<Reading>> {
        match r {
            None => Ok(None),
            Some(v) => match <[Option<Reading>; 1]>::try_from(v) {
                Ok([Some(r)]) => Ok(Some(r)),
                _ => Err(anyhow::anyhow!(
                    "a one-system reading from a batch of several systems or a stopped one"
                )),
            },
        }
    }
}

/// Rattlers of a packing (see `PrepareInfo::rattler_fraction`): per sphere, whether it is one.
pub fn rattlers(n: usize, contacts: &[crate::engine::ContactHistory]) -> Vec<bool> {
    let mut count = vec![0u32; n];
    for c in contacts {
        count[c.i as usize] += 1;
        count[c.j as usize] += 1;
    }
    let mut rattler = vec![false; n];
    loop {
        let mut changed = false;
        for i in 0..n {
            if !rattler[i] && count[i] < 4 {
                rattler[i] = true;
                changed = true;
            }
        }
        if !changed {
            return rattler;
        }
        count.iter_mut().for_each(|c| *c = 0);
        for c in contacts {
            let (i, j) = (c.i as usize, c.j as usize);
            if !rattler[i] && !rattler[j] {
                count[i] += 1;
                count[j] += 1;
            }
        }
    }
}

fn mean_stress(r: &Reading) -> f64 {
    measure::mean(measure::diag(&measure::stress(&r.sums, &r.cell)))
}

/// Where a preparation starts: the sparse grid, or a checkpoint.
pub enum Start<'a> {
    Fresh(&'a State),
    Resume(Box<(State, PrepareProgress)>),
}

/// Steps between two restart boundaries of a stage. At a boundary the protocol takes every
/// readback in flight, downloads the state and reopens the engine from it, whether or not a
/// checkpoint is written there, so a run resumed from one continues bit for bit as if never
/// stopped (FIRE's state restarts there in both).
pub const RESTART_EVERY: u64 = 20_000;

/// One stage of the preparation after the quench.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage {
    /// Target mean stress as a fraction of `prepare.pressure`.
    pub fraction: f64,
    /// The stage must end at rest (unbalanced force within its tolerance).
    pub at_rest: bool,
    /// The cell stays where the quench left it: the minimiser relaxes the packing at a fixed
    /// volume, and the stage ends at rest or once the mean stress has fallen below half the target
    /// (the quench stopped short of jamming; the next stage's servo closes the cell).
    pub fixed_cell: bool,
}

impl Stage {
    const fn stress(fraction: f64, at_rest: bool) -> Self {
        Stage {
            fraction,
            at_rest,
            fixed_cell: false,
        }
    }
}

/// The stages of the preparation. FIRE first relaxes the quenched packing at the quench's cell,
/// so that the packing keeps the loose structure the quench gave it (a servo holding the pressure
/// while the packing relaxes compacts it: the relaxed structure carries less stress at the same
/// volume); then, optionally, rest at `overshoot` times the pressure; then rest at the pressure.
/// The damped method servoes through `stages`.
pub fn stage_list(cfg: &Config) -> Vec<Stage> {
    let p = &cfg.prepare;
    match p.method {
        PrepareMethod::Fire => {
            let mut v = vec![Stage {
                fraction: 1.0,
                at_rest: true,
                fixed_cell: true,
            }];
            if p.overshoot > 1.0 {
                v.push(Stage::stress(p.overshoot, true));
            }
            v.push(Stage::stress(1.0, true));
            v
        }
        PrepareMethod::Damped => p
            .stages
            .iter()
            .enumerate()
            .map(|(k, &f)| Stage::stress(f, k + 1 == p.stages.len()))
            .collect(),
    }
}

/// Writes checkpoints at restart boundaries, at most every `run.checkpoint_minutes` of wall time
/// (and always at the end of a phase).
struct Checkpoints<'a> {
    path: Option<&'a std::path::Path>,
    every: f64,
    last: Instant,
}

impl Checkpoints<'_> {
    /// Whether a checkpoint is due at this boundary.
    fn due(&self) -> bool {
        self.path.is_some() && self.last.elapsed().as_secs_f64() >= 60.0 * self.every
    }

    fn save<T: serde::Serialize>(
        &mut self,
        cfg: &Config,
        kind: &str,
        progress: &T,
        state: &State,
    ) -> Result<()> {
        if let Some(path) = self.path {
            let json = serde_json::to_string(progress)?;
            crate::checkpoint::save(path, kind, &json, state, cfg)?;
            self.last = Instant::now();
        }
        Ok(())
    }

    /// A preparation's boundary: a checkpoint when due, and always at the end of a phase.
    fn boundary(
        &mut self,
        cfg: &Config,
        state: &State,
        progress: &PrepareProgress,
        phase_end: bool,
    ) -> Result<()> {
        if phase_end || self.due() {
            self.save(cfg, "prepare", progress, state)?;
        }
        Ok(())
    }
}

/// Isotropic compression to `prepare.pressure` in stages, friction 0 (paper §3), then the proof
/// that the packing is at rest (a hold at a fixed cell).
pub fn prepare(
    cfg: &Config,
    spec: &EngineSpec,
    initial: &State,
    log: &dyn Fn(&str),
) -> Result<(State, PrepareInfo)> {
    prepare_with(cfg, spec, Start::Fresh(initial), None, log)
}

/// `prepare`, from the grid or a checkpoint, writing checkpoints to `checkpoint` if given.
pub fn prepare_with(
    cfg: &Config,
    spec: &EngineSpec,
    start: Start,
    checkpoint: Option<&std::path::Path>,
    log: &dyn Fn(&str),
) -> Result<(State, PrepareInfo)> {
    let p = &cfg.prepare;
    let damped = Physics {
        damping: p.damping,
        ..physics(cfg, 0.0)
    };
    let relax = match p.method {
        PrepareMethod::Fire => Physics {
            damping: 0.0,
            dt: p.fire_time_step,
            fire: Some(Fire::default()),
            ..damped
        },
        PrepareMethod::Damped => damped,
    };
    let method = match p.method {
        PrepareMethod::Fire => "fire",
        PrepareMethod::Damped => "damped",
    };
    let started = Instant::now();
    let mut ckpt = Checkpoints {
        path: checkpoint,
        every: cfg.run.checkpoint_minutes,
        last: Instant::now(),
    };
    let (mut state, mut prog) = match start {
        Start::Resume(resumed) => {
            let (state, prog) = *resumed;
            log(&format!(
                "prepare: resuming at step {} (stage {} of {})",
                prog.steps,
                prog.stage + 1,
                stage_list(cfg).len()
            ));
            (state, prog)
        }
        Start::Fresh(initial) => {
            let solid = initial.solid_volume();
            let (state, reading, quench_steps) = if p.method == PrepareMethod::Fire {
                let mut pipe = Pipeline::single(spec.create(initial, damped)?);
                log_engine(log, "prepare", initial.len(), &pipe.batch.info());
                // The quench: the loose grid is a gas, compressed at a fixed strain rate with
                // damping (which takes out the heat of compression) to just past jamming.
                let r = compress(
                    &mut pipe,
                    cfg,
                    p.compression_rate,
                    p.quench_void_ratio,
                    solid,
                )?;
                log(&format!(
                    "prepare: quench at {:.1e} strain/step to e = {}: {} steps (e = {:.4})",
                    p.compression_rate,
                    p.quench_void_ratio,
                    pipe.submitted(),
                    measure::void_ratio(&r.cell, solid)
                ));
                (pipe.batch.state(0)?, r, pipe.submitted())
            } else {
                // No contacts yet: the servo closes the cell at its largest rate.
                let r = Reading {
                    step: 0,
                    sums: Sums::default(),
                    cell: initial.cell,
                };
                (initial.clone(), r, 0)
            };
            let prog = PrepareProgress {
                steps: quench_steps,
                quench_steps,
                stage: 0,
                holding: false,
                polish_from: None,
                sums: reading.sums,
                cell: reading.cell,
                wall_seconds: 0.0,
            };
            ckpt.boundary(cfg, &state, &prog, true)?;
            (state, prog)
        }
    };
    let wall_before = prog.wall_seconds;
    let n = state.len();
    let solid = state.solid_volume();
    let stages = stage_list(cfg);
    let mut info = None;
    while prog.stage < stages.len() {
        let mut pipe = Pipeline::single_at(spec.create(&state, relax)?, prog.steps);
        if info.is_none() {
            let i = pipe.batch.info();
            if p.method == PrepareMethod::Damped && prog.steps == 0 {
                log_engine(log, "prepare", n, &i);
            }
            info = Some(i);
        }
        let done = stage_segment(
            &mut pipe,
            cfg,
            stages[prog.stage],
            relax.dt,
            &mut prog,
            n,
            solid,
            log,
        )?;
        state = pipe.batch.state(0)?;
        prog.wall_seconds = wall_before + started.elapsed().as_secs_f64();
        if done {
            prog.stage += 1;
            prog.holding = false;
            prog.polish_from = None;
        }
        ckpt.boundary(cfg, &state, &prog, done)?;
    }
    let steps = prog.steps;
    let unbalanced = measure::unbalanced(&prog.sums, n);
    let mut last = Reading {
        step: steps,
        sums: prog.sums.clone(),
        cell: prog.cell,
    };

    // The proof of rest: the paper's dynamics (its damping, no minimiser) at a fixed cell.
    let (mut hold_change, mut hold_unbalanced) = (0.0, unbalanced);
    if p.hold_steps > 0 {
        let mut engine = spec.create(
            &state,
            Physics {
                damping: cfg.material.damping,
                ..physics(cfg, 0.0)
            },
        )?;
        if info.is_none() {
            info = Some(engine.info());
        }
        let before = Reading {
            step: 0,
            sums: engine.sums()?,
            cell: engine.cell(),
        };
        let mut left = p.hold_steps;
        while left > 0 {
            let k = left.min(10_000) as u32;
            engine.advance(k, [0.0; 3])?;
            left -= k as u64;
        }
        let after = Reading {
            step: p.hold_steps,
            sums: engine.sums()?,
            cell: engine.cell(),
        };
        let (p0, p1) = (mean_stress(&before), mean_stress(&after));
        hold_change = (p1 - p0) / p0;
        hold_unbalanced = measure::unbalanced(&after.sums, n);
        log(&format!(
            "prepare: held {} steps at a fixed cell: mean stress {:.2} → {:.2} kPa ({:+.2} %), unbalanced {:.2e}",
            p.hold_steps,
            p0 / 1e3,
            p1 / 1e3,
            100.0 * hold_change,
            hold_unbalanced
        ));
        if hold_change.abs() > p.hold_tolerance {
            physical!(
                "prepare: the packing is not at rest: held at a fixed cell for prepare.hold_steps = {} steps its mean stress changed by {:+.2} % (prepare.hold_tolerance = {} %); tighten prepare.unbalanced_tolerance",
                p.hold_steps,
                100.0 * hold_change,
                100.0 * p.hold_tolerance
            );
        }
        state = engine.state()?;
        last = after;
    }
    let engine_info = match info {
        Some(i) => i,
        None => spec.create(&state, relax)?.info(),
    };
    let rattler = rattlers(n, &state.contacts);
    let n_rattlers = rattler.iter().filter(|&&r| r).count();
    let carrying = state
        .contacts
        .iter()
        .filter(|c| !rattler[c.i as usize] && !rattler[c.j as usize])
        .count();
    let info = PrepareInfo {
        method: method.into(),
        e0: measure::void_ratio(&state.cell, solid),
        cn0: measure::coordination(last.sums.n_contacts, n),
        rattler_fraction: n_rattlers as f64 / n as f64,
        cn_force_carrying: 2.0 * carrying as f64 / (n - n_rattlers).max(1) as f64,
        stress: measure::diag(&measure::stress(&last.sums, &last.cell)),
        unbalanced,
        hold_unbalanced,
        steps,
        quench_steps: prog.quench_steps,
        hold_steps: p.hold_steps,
        hold_pressure_change: hold_change,
        wall_seconds: wall_before + started.elapsed().as_secs_f64(),
        backend: engine_info.backend,
        device: engine_info.device,
    };
    Ok((state, info))
}

/// Shorten every axis at `rate` (strain per step) until the void ratio is `target`, then take
/// every readback in flight, so the engine's state is the one that goes on. The cell is the
/// host's, so the last batch is cut (and its rate lowered) to land on `target` exactly: at the
/// quench's rate one servo interval moves e by about 0.005, which would otherwise make the knob
/// coarse.
fn compress(
    pipe: &mut Pipeline,
    cfg: &Config,
    rate: f64,
    target: f64,
    solid: f64,
) -> Result<Reading> {
    let mut last = None;
    loop {
        let cell = pipe.batch.cell(0);
        let e = measure::void_ratio(&cell, solid);
        // Per-axis length ratio that brings the volume to the target.
        let shrink = 1.0 - ((1.0 + target) / (1.0 + e)).cbrt();
        if shrink <= 1e-12 {
            return Ok(pipe.drain_one()?.or(last).unwrap_or(Reading {
                step: pipe.submitted(),
                sums: pipe.batch.sums(0)?,
                cell,
            }));
        }
        let steps = (shrink / rate)
            .ceil()
            .clamp(1.0, cfg.run.servo_interval as f64);
        let per_step = rate.min(shrink / steps);
        let rates = cell.length.map(|l| -per_step * l / cfg.run.dt);
        if let Some(r) = pipe.push_one(steps as u32, rates, false)? {
            if r.step >= cfg.prepare.max_steps {
                physical!(
                    "prepare: the compression at {rate:.1e} strain/step did not finish within prepare.max_steps = {} (mean stress {:.1} kPa, {} contacts)",
                    cfg.prepare.max_steps,
                    mean_stress(&r) / 1e3,
                    r.sums.n_contacts
                );
            }
            last = Some(r);
        }
    }
}

/// One segment of a stage of isotropic stress control (a fraction of `prepare.pressure`, and
/// whether it must end at rest: unbalanced force within its tolerance), the engine stepping `dt`
/// (the servo's rates are per second), from `prog` until the stage
/// is done (returns true) or the next restart boundary (false); `prog` is left where it stopped.
/// The cell is held still once the stresses are well inside the tolerance.
#[allow(clippy::too_many_arguments)]
fn stage_segment(
    pipe: &mut Pipeline,
    cfg: &Config,
    stage: Stage,
    dt: f64,
    prog: &mut PrepareProgress,
    n: usize,
    solid: f64,
    log: &dyn Fn(&str),
) -> Result<bool> {
    let p = &cfg.prepare;
    let Stage {
        fraction,
        at_rest,
        fixed_cell,
    } = stage;
    let minimiser = p.method == PrepareMethod::Fire;
    let gains = Gains {
        tau: PREPARE_TAU,
        integral: 0.0,
        max_strain_per_step: p.max_strain_per_step,
    };
    let interval = cfg.run.servo_interval;
    let target = fraction * p.pressure;
    let boundary = pipe.submitted() + RESTART_EVERY;
    // A proportional servo on stress axes keeps no state beyond its gains.
    let mut servo = Servo::new([Axis::Stress(target); 3], gains, prog.cell.length);
    let mut last = Reading {
        step: prog.steps,
        sums: prog.sums.clone(),
        cell: prog.cell,
    };
    let mut holding = prog.holding;
    let mut polish_from = prog.polish_from;
    let done = loop {
        if pipe.submitted() >= boundary {
            if let Some(r) = pipe.drain_one()? {
                last = r;
            }
            break false;
        }
        let sig = measure::diag(&measure::stress(&last.sums, &last.cell));
        let off = sig
            .iter()
            .map(|s| ((s - target) / target).abs())
            .fold(0.0, f64::max);
        let within = off <= p.stress_tolerance;
        // Hold the cell still once the stresses are well inside the tolerance, so that the
        // packing can come to rest instead of the servo stirring it; resume when they leave.
        holding = if holding {
            within
        } else {
            off <= 0.5 * p.stress_tolerance
        };
        let unbalanced = measure::unbalanced(&last.sums, n);
        // FIRE polishes: once inside both tolerances the cell stays put (while the stresses stay
        // inside theirs) and the minimiser takes the packing toward the nearest minimum, so the
        // servo stops stirring a packing that is about to be at rest. The polish ends at a tenth
        // of the tolerance, or at the first reading within it after `POLISH_STEPS` (a packing
        // this near jamming rearranges now and then on its way down, and f32 force sums on the
        // GPU bottom out near 3e-4 at 100 kPa).
        let polishing = minimiser && at_rest && within;
        let stop = if minimiser && at_rest {
            0.1 * p.unbalanced_tolerance
        } else {
            p.unbalanced_tolerance
        };
        polish_from = if polishing {
            polish_from.or((unbalanced <= p.unbalanced_tolerance).then(|| pipe.submitted()))
        } else {
            None
        };
        holding |= polish_from.is_some() || fixed_cell;
        let polished = polish_from.is_some_and(|s| pipe.submitted() - s >= POLISH_STEPS)
            && unbalanced <= p.unbalanced_tolerance;
        let settled = !at_rest || unbalanced <= stop || polished;
        let finished = if fixed_cell {
            unbalanced <= p.unbalanced_tolerance || measure::mean(sig) < 0.5 * target
        } else {
            within && settled
        };
        if finished {
            // Decided on sums one interval old: confirm on the newest state, which is the one
            // that goes on.
            match pipe.drain_one()? {
                Some(r) => {
                    last = r;
                    continue;
                }
                None => {
                    let what = if fixed_cell {
                        format!(
                            "relaxed at the quench's cell ({:.1} kPa)",
                            measure::mean(sig) / 1e3
                        )
                    } else {
                        format!("stage {:.0} kPa reached", target / 1e3)
                    };
                    log(&format!(
                        "prepare: {what} after {} steps (e = {:.4}, cn = {:.3}, unbalanced {:.2e})",
                        pipe.submitted(),
                        measure::void_ratio(&last.cell, solid),
                        measure::coordination(last.sums.n_contacts, n),
                        unbalanced
                    ));
                    break true;
                }
            }
        }
        let total = pipe.submitted();
        if total >= p.max_steps {
            physical!(
                "prepare did not converge within prepare.max_steps = {} (stresses {:.1?} kPa, target {:.1} kPa, unbalanced {:.2e})",
                p.max_steps,
                sig.map(|s| s / 1e3),
                target / 1e3,
                unbalanced
            );
        }
        if total % PREPARE_LOG_EVERY < interval as u64 && total >= PREPARE_LOG_EVERY {
            log(&format!(
                "prepare: step {total}: σ = {:.2?} kPa (target {:.0}), unbalanced {:.2e}, e = {:.4}, cn = {:.3}",
                sig.map(|s| s / 1e3),
                target / 1e3,
                unbalanced,
                measure::void_ratio(&last.cell, solid),
                measure::coordination(last.sums.n_contacts, n)
            ));
        }
        let rate = if holding {
            [0.0; 3]
        } else {
            servo.update(
                sig,
                measure::stiffness(&last.sums, &last.cell),
                last.cell.length,
                interval,
                dt,
            )
        };
        if let Some(r) = pipe.push_one(interval, rate, false)? {
            last = r;
        }
    };
    prog.steps = pipe.submitted();
    prog.holding = holding;
    prog.polish_from = polish_from;
    prog.sums = last.sums;
    prog.cell = last.cell;
    Ok(done)
}

fn log_engine(log: &dyn Fn(&str), what: &str, n: usize, info: &EngineInfo) {
    log(&format!(
        "{what}: {n} spheres on {} ({})",
        info.backend, info.device
    ));
}

/// The outcome of one shear run.
pub struct ShearResult {
    pub rows: Vec<Row>,
    pub summary: Summary,
}

/// Axial strain from which the servo deviation is measured: the start-up transient is excluded.
pub const SERVO_MEASURED_FROM: f64 = 0.005;

/// Shear a prepared sample along `path` to `shear.max_axial_strain` (paper §4).
pub fn shear(
    cfg: &Config,
    spec: &EngineSpec,
    sample: &State,
    path: Path,
    log: &dyn Fn(&str),
    progress: &dyn Fn(f64),
) -> Result<ShearResult> {
    let outputs = ShearOutputs {
        sink: &mut |_| Ok(()),
        snapshots: None,
        checkpoint: None,
    };
    shear_streaming(
        cfg,
        spec,
        ShearStart::Fresh(sample),
        path,
        log,
        progress,
        outputs,
    )
}

/// Takes a snapshot: step, axial strain, state, per-sphere contact force.
pub type SnapshotFn<'a> = dyn FnMut(u64, f64, &State, &[[f64; 3]]) -> Result<()> + 'a;

/// Where a shear's outputs go while it runs (see `shear_streaming`).
pub struct ShearOutputs<'a> {
    /// Every series row, as soon as it is final.
    pub sink: &'a mut dyn FnMut(&Row) -> Result<()>,
    pub snapshots: Option<Snapshots<'a>>,
    /// Where to write checkpoints (every `run.checkpoint_minutes`, at restart boundaries).
    pub checkpoint: Option<&'a std::path::Path>,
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

/// `shear`, handing every series row to `sink` as soon as it is final: a row's dilatancy index
/// needs the rows `shear.di_half_window` ahead, so rows leave that many rows behind the run (the
/// rest at the end). From a fresh start the rows `sink` sees are exactly `ShearResult::rows`, in
/// order; a resumed run hands on the rows after the checkpoint's `emitted`.
///
/// Every `RESTART_EVERY` steps the run passes a restart boundary: every readback in flight is
/// taken, the state downloaded and the engine reopened from it (and a checkpoint written there
/// when `run.checkpoint_minutes` have passed), so a run resumed from a checkpoint goes on bit for
/// bit as the run that was never stopped. This is `shear_batch` with one run.
pub fn shear_streaming<'a>(
    cfg: &'a Config,
    spec: &EngineSpec,
    start: ShearStart<'a>,
    path: Path,
    log: &dyn Fn(&str),
    progress: &'a dyn Fn(f64),
    outputs: ShearOutputs<'a>,
) -> Result<ShearResult> {
    let run = ShearRun {
        cfg,
        start,
        path,
        progress,
        outputs,
    };
    let mut results = shear_batch(spec, vec![run], log)?;
    Ok(results.remove(0))
}

/// The settings a shear depends on besides its own `[shear]` section (the preparation's and the
/// seed made the sample, which the run is given): shear runs whose keys are equal can share one
/// batch (`shear_batch`, `run::shear_runs_to`, `study::group_tasks`).
pub fn batch_key(cfg: &Config) -> String {
    let mut c = cfg.clone();
    c.shear = Default::default();
    c.prepare = Default::default();
    c.sample.seed = Default::default();
    c.to_toml()
}

/// One shear run of a batch (see `shear_batch`).
pub struct ShearRun<'a> {
    /// The runs of one batch differ at most in their `shear` section.
    pub cfg: &'a Config,
    pub start: ShearStart<'a>,
    pub path: Path,
    /// Told the fraction of the run done at every series row.
    pub progress: &'a dyn Fn(f64),
    pub outputs: ShearOutputs<'a>,
}

/// The step a shear starts from (0 for a fresh one): the runs of one batch must share it.
pub fn start_step(start: &ShearStart) -> u64 {
    match start {
        ShearStart::Fresh(_) => 0,
        ShearStart::Resume(r) => r.1.step,
    }
}

/// `shear_streaming` for several runs at once, each a system of one batch
/// (`EngineSpec::create_batch`): every servo interval the rates of all runs are computed, the
/// batch advances them together and each run takes its own reading; each run's rows, outputs,
/// checkpoints and result are those of the run alone. The runs share the step count, so they
/// must start at the same step (fresh, or resumed from checkpoints of the same step), and they
/// share the physics and the servo interval, so their configs may differ only in `shear`.
///
/// An interval never crosses any run's output row or end, so a run is bit for bit the run alone
/// when the other runs' rows and ends fall on its own intervals (the same `shear.output_interval`
/// and ends on output rows, e.g. CTC and PSC of one config). A run that has reached its end stops
/// costing work (`Batch::set_active`) and leaves the batch at the next restart boundary, where
/// the batch is reopened from the runs still going; a run's result is final (and its rows
/// emitted) as soon as its last reading is in.
pub fn shear_batch(
    spec: &EngineSpec,
    runs: Vec<ShearRun<'_>>,
    log: &dyn Fn(&str),
) -> Result<Vec<ShearResult>> {
    let Some(cfg0) = runs.first().map(|r| r.cfg) else {
        return Ok(Vec::new());
    };
    let bad = |msg: String| crate::error::tag(anyhow::anyhow!(msg), crate::error::Class::BadInput);
    for r in &runs {
        if batch_key(r.cfg) != batch_key(cfg0) {
            return Err(bad(
                "the shear runs of one batch must share every setting but those of [shear], \
                 [prepare] and sample.seed"
                    .into(),
            ));
        }
    }
    let step0 = start_step(&runs[0].start);
    if runs.iter().any(|r| start_step(&r.start) != step0) {
        return Err(bad(
            "the shear runs of one batch must start at the same step; run them separately".into(),
        ));
    }
    let phys = physics(cfg0, cfg0.material.friction);
    let interval = cfg0.run.servo_interval;

    // The systems' states, and what each run resumes from.
    enum Source<'s> {
        Fresh(&'s State),
        Resumed(State),
    }
    let mut sources = Vec::with_capacity(runs.len());
    let mut pending = Vec::with_capacity(runs.len());
    for run in runs {
        let ShearRun {
            cfg,
            start,
            path,
            progress,
            outputs,
        } = run;
        let total_steps = total_steps(cfg);
        let (source, resumed) = match start {
            ShearStart::Fresh(sample) => (Source::Fresh(sample), None),
            ShearStart::Resume(resumed) => {
                let (state, st) = *resumed;
                if st.path != path {
                    return Err(bad(format!(
                        "the checkpoint is of a {} shear, not {}",
                        st.path.name(),
                        path.name()
                    )));
                }
                log(&format!(
                    "shear {}: resuming at step {} of {total_steps}",
                    path.name(),
                    st.step
                ));
                (Source::Resumed(state), Some(st))
            }
        };
        sources.push(source);
        pending.push((cfg, path, progress, outputs, resumed));
    }
    let states: Vec<&State> = sources
        .iter()
        .map(|s| match s {
            Source::Fresh(s) => *s,
            Source::Resumed(s) => s,
        })
        .collect();
    let mut batch = spec.create_batch(&states, phys)?;
    let info = batch.info();
    let mut runners = Vec::with_capacity(pending.len());
    for (s, (cfg, path, progress, outputs, resumed)) in pending.into_iter().enumerate() {
        let r = Runner::new(
            cfg,
            path,
            progress,
            outputs,
            states[s],
            resumed,
            batch.as_mut(),
            s,
        )?;
        let shared = match batch.systems_in_engine() {
            1 => String::new(),
            k => format!(", one engine for {k} systems"),
        };
        log(&format!(
            "shear {}: {} spheres on {} ({}){shared}",
            path.name(),
            r.reference.particles,
            info.backend,
            info.device
        ));
        runners.push(r);
    }
    // The engines hold the states now: the resumed copies can go.
    drop(states);
    drop(sources);
    if step0 == 0 {
        // A fresh run's first snapshot is of the sample (a resumed run has taken it).
        for (s, r) in runners.iter_mut().enumerate() {
            r.snapshot(batch.as_mut(), s, 0)?;
        }
    }
    let started = Instant::now();
    // The run of each system of the current batch.
    let mut live: Vec<usize> = (0..runners.len()).collect();
    let mut step = step0;
    loop {
        // The servo sets interval k + 2 from the sums after interval k: interval k + 1 is already
        // queued when those are read, so a GPU never idles while the host runs the servo. The
        // delay, one servo interval (10 steps by default), is small against the servo's time
        // constant (200 µs = 200 steps, see `shear_gains`); both engines run exactly this loop.
        let mut pipe = Pipeline::new_at(batch, step);
        for &r in &live {
            let run = &mut runners[r];
            run.systems_in_engine = run.systems_in_engine.max(pipe.batch.systems_in_engine());
        }
        let boundary = (step / RESTART_EVERY + 1) * RESTART_EVERY;
        loop {
            let submitted = pipe.submitted();
            // A run whose last interval is queued stops; its readings in flight still come.
            for (s, &r) in live.iter().enumerate() {
                if pipe.batch.active(s) && submitted >= runners[r].total_steps {
                    pipe.batch.set_active(s, false);
                }
            }
            // Queue the next interval, never past a run's output row or its segment's end.
            let steps = live
                .iter()
                .enumerate()
                .filter(|&(s, _)| pipe.batch.active(s))
                .filter_map(|(_, &r)| runners[r].interval_from(submitted, boundary, interval))
                .min();
            let readings = match steps {
                Some(k) => {
                    let at = submitted + k;
                    // A full reduction where any run takes a row, the servo's elsewhere.
                    let full = live
                        .iter()
                        .enumerate()
                        .any(|(s, &r)| pipe.batch.active(s) && runners[r].is_row(at));
                    let rates: Vec<[f64; 3]> = live.iter().map(|&r| runners[r].rate).collect();
                    let pushed = pipe.push(k as u32, &rates, full)?;
                    for (s, &r) in live.iter().enumerate() {
                        if pipe.batch.active(s) {
                            runners[r].snapshot(pipe.batch.as_mut(), s, at)?;
                        }
                    }
                    match pushed {
                        Some(v) => v,
                        None => continue,
                    }
                }
                None => match pipe.pop()? {
                    Some(v) => v,
                    None => break,
                },
            };
            for (s, reading) in readings.into_iter().enumerate() {
                if let Some(reading) = reading {
                    let run = &mut runners[live[s]];
                    run.take(reading)?;
                    if run.step >= run.total_steps {
                        let wall = run.wall_before + started.elapsed().as_secs_f64();
                        run.finish(&info, pipe.batch.bytes_per_particle(), wall)?;
                    }
                }
            }
        }
        step = pipe.submitted();
        for &r in &live {
            let run = &mut runners[r];
            if run.result.is_none() && run.step >= run.total_steps {
                let wall = run.wall_before + started.elapsed().as_secs_f64();
                run.finish(&info, pipe.batch.bytes_per_particle(), wall)?;
            }
        }
        // A restart boundary: the runs still going are downloaded, checkpointed when due, and
        // reopened in a new batch.
        let going: Vec<(usize, usize)> = live
            .iter()
            .copied()
            .enumerate()
            .filter(|&(_, r)| runners[r].result.is_none())
            .collect();
        if going.is_empty() {
            break;
        }
        let mut states = Vec::with_capacity(going.len());
        for &(s, r) in &going {
            let state = pipe.batch.state(s)?;
            let run = &mut runners[r];
            let wall = run.wall_before + started.elapsed().as_secs_f64();
            run.boundary(&state, wall)?;
            states.push(state);
        }
        live = going.iter().map(|&(_, r)| r).collect();
        drop(pipe);
        batch = spec.create_batch(&states.iter().collect::<Vec<_>>(), phys)?;
    }
    runners
        .into_iter()
        .map(|r| {
            r.result
                .ok_or_else(|| anyhow::anyhow!("shear {}: the run did not finish", r.path.name()))
        })
        .collect()
}

/// Steps of a shear to `shear.max_axial_strain`.
fn total_steps(cfg: &Config) -> u64 {
    (cfg.shear.max_axial_strain / cfg.shear.strain_per_step).round() as u64
}

/// One run of `shear_batch`: its servo, rows, statistics and outputs.
struct Runner<'a> {
    cfg: &'a Config,
    path: Path,
    progress: &'a dyn Fn(f64),
    sink: &'a mut dyn FnMut(&Row) -> Result<()>,
    snapshots: Option<Snapshots<'a>>,
    ckpt: Checkpoints<'a>,
    /// Rows on either side of the dilatancy window.
    half: usize,
    total_steps: u64,
    /// Steps between two series rows.
    per_output: u64,
    reference: Reference,
    servo: Servo,
    /// The run's constants and running statistics (its step, rate, integral, rows and
    /// `emitted` live in the fields below while it runs).
    st: ShearProgress,
    rows: Vec<Row>,
    emitted: usize,
    /// Rates of the next interval (m/s).
    rate: [f64; 3],
    /// Step of the newest reading taken.
    step: u64,
    wall_before: f64,
    systems_in_engine: usize,
    result: Option<ShearResult>,
}

impl<'a> Runner<'a> {
    /// A run on system `s` of `batch`, made from `state`: fresh (its first reading taken here)
    /// or `resumed` from a checkpoint's progress.
    #[allow(clippy::too_many_arguments)]
    fn new(
        cfg: &'a Config,
        path: Path,
        progress: &'a dyn Fn(f64),
        outputs: ShearOutputs<'a>,
        state: &State,
        resumed: Option<ShearProgress>,
        batch: &mut dyn Batch,
        s: usize,
    ) -> Result<Self> {
        let sh = &cfg.shear;
        let pc = sh.confining_pressure;
        let axes = match path {
            Path::Ctc => [
                Axis::Strain(sh.strain_per_step),
                Axis::Stress(pc),
                Axis::Stress(pc),
            ],
            Path::Psc => [
                Axis::Strain(sh.strain_per_step),
                Axis::Strain(0.0),
                Axis::Stress(pc),
            ],
        };
        let interval = cfg.run.servo_interval;
        let dt = cfg.run.dt;
        let n = state.len();
        let (st, rows) = match resumed {
            Some(st) => {
                let rows = st.rows()?;
                (st, rows)
            }
            None => {
                let sums = batch.sums(s)?;
                let cell = batch.cell(s);
                let reference = Reference {
                    length0: state.cell.length,
                    solid_volume: state.solid_volume(),
                    particles: n,
                };
                let mut servo = Servo::new(axes, shear_gains(dt), state.cell.length);
                let rate = servo.update(
                    measure::diag(&measure::stress(&sums, &cell)),
                    measure::stiffness(&sums, &cell),
                    cell.length,
                    interval,
                    dt,
                );
                let st = ShearProgress {
                    path,
                    step: 0,
                    length0: state.cell.length,
                    solid_volume: reference.solid_volume,
                    e0: measure::void_ratio(&state.cell, reference.solid_volume),
                    cn0: measure::coordination(sums.n_contacts, n),
                    rate,
                    integral: servo.integral(),
                    rows_csv: String::new(),
                    emitted: 0,
                    dev_sum: 0.0,
                    dev_max: 0.0,
                    dev_count: 0,
                    offdiag: 0.0,
                    wall_seconds: 0.0,
                };
                let rows = vec![Row::new(&reference, 0, 0.0, &sums, &cell)];
                (st, rows)
            }
        };
        let ShearOutputs {
            sink,
            snapshots,
            checkpoint,
        } = outputs;
        Ok(Runner {
            cfg,
            path,
            progress,
            sink,
            snapshots,
            ckpt: Checkpoints {
                path: checkpoint,
                every: cfg.run.checkpoint_minutes,
                last: Instant::now(),
            },
            half: (sh.di_half_window / sh.output_interval).round() as usize,
            total_steps: total_steps(cfg),
            per_output: ((sh.output_interval / sh.strain_per_step).round() as u64).max(1),
            reference: Reference {
                length0: st.length0,
                solid_volume: st.solid_volume,
                particles: n,
            },
            servo: Servo::new(axes, shear_gains(dt), st.length0).with_integral(st.integral),
            rows,
            emitted: st.emitted,
            rate: st.rate,
            step: st.step,
            wall_before: st.wall_seconds,
            systems_in_engine: 1,
            result: None,
            st,
        })
    }

    /// Whether `step` gives a series row (and so needs a full reduction).
    fn is_row(&self, step: u64) -> bool {
        step.is_multiple_of(self.per_output) || step == self.total_steps
    }

    /// The longest interval from `submitted` this run allows: at most `interval` steps, never
    /// past its next output row, the restart `boundary` or its end (None once at either).
    fn interval_from(&self, submitted: u64, boundary: u64, interval: u32) -> Option<u64> {
        let end = boundary.min(self.total_steps);
        (submitted < end).then(|| {
            let next_out = (submitted / self.per_output + 1) * self.per_output;
            (interval as u64)
                .min(next_out - submitted)
                .min(end - submitted)
        })
    }

    /// Hand on the rows before `upto`; row k is final once row k + half exists.
    fn emit(&mut self, upto: usize) -> Result<()> {
        let half = self.half;
        while self.emitted < upto {
            let k = self.emitted;
            self.rows[k].di = records::dilatancy_at(&self.rows, k, half);
            (self.sink)(&self.rows[k])?;
            self.emitted += 1;
        }
        Ok(())
    }

    /// The state right after the interval that ends on a snapshot row is that row's state:
    /// taking it there (system `s` at step `at`) leaves the pipeline, and so the run, exactly as
    /// without snapshots.
    fn snapshot(&mut self, batch: &mut dyn Batch, s: usize, at: u64) -> Result<()> {
        if let Some(snap) = self.snapshots.as_mut() {
            if at.is_multiple_of(self.per_output * snap.every_rows.max(1)) {
                let state = batch.state(s)?;
                let (force, _) = batch.forces(s)?;
                let length0 = self.st.length0;
                let eps1 = (length0[0] - state.cell.length[0]) / length0[0];
                (snap.take)(at, eps1, &state, &force)?;
            }
        }
        Ok(())
    }

    /// Take the reading after an interval: a series row where one is due, the statistics, and
    /// the servo's rates for the next interval.
    fn take(&mut self, reading: Reading) -> Result<()> {
        let (interval, dt) = (self.cfg.run.servo_interval, self.cfg.run.dt);
        let sums = reading.sums;
        let cell = reading.cell;
        let step = reading.step;
        self.step = step;
        if self.is_row(step) {
            self.rows.push(Row::new(
                &self.reference,
                step,
                step as f64 * dt,
                &sums,
                &cell,
            ));
            let ready = self.rows.len().saturating_sub(self.half);
            self.emit(ready)?;
            (self.progress)(step as f64 / self.total_steps as f64);
        }
        let sig_t = measure::stress(&sums, &cell);
        let sig = measure::diag(&sig_t);
        let length0 = self.st.length0;
        let eps1 = (length0[0] - cell.length[0]) / length0[0];
        let st = &mut self.st;
        if eps1 >= SERVO_MEASURED_FROM {
            for (k, a) in self.servo.axes().iter().enumerate() {
                if let Axis::Stress(target) = a {
                    let d = (sig[k] - target).abs();
                    st.dev_sum += d;
                    st.dev_max = st.dev_max.max(d);
                    st.dev_count += 1;
                }
            }
        }
        let p_mean = measure::mean(sig);
        st.offdiag = st.offdiag.max(measure::max_off_diagonal(&sig_t) / p_mean);
        self.rate = self.servo.update(
            sig,
            measure::stiffness(&sums, &cell),
            cell.length,
            interval,
            dt,
        );
        Ok(())
    }

    /// At a restart boundary: a checkpoint of the run at `state` when one is due.
    fn boundary(&mut self, state: &State, wall: f64) -> Result<()> {
        if self.ckpt.due() {
            let saved = ShearProgress {
                step: self.step,
                rate: self.rate,
                integral: self.servo.integral(),
                rows_csv: String::from_utf8(records::series_csv(&self.rows)?)?,
                emitted: self.emitted,
                wall_seconds: wall,
                ..self.st.clone()
            };
            self.ckpt.save(self.cfg, "shear", &saved, state)?;
        }
        Ok(())
    }

    /// The run is done: the rest of its rows are handed on and its result made.
    fn finish(&mut self, info: &EngineInfo, bytes_per_particle: f64, wall: f64) -> Result<()> {
        let all = self.rows.len();
        self.emit(all)?;
        let rows = std::mem::take(&mut self.rows);
        let peak = rows
            .iter()
            .filter(|r| r.ratio.is_finite())
            .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
            .cloned()
            .unwrap_or_else(|| rows[0].clone());
        let end = rows.last().unwrap();
        let st = &self.st;
        let n = self.reference.particles;
        let summary = Summary {
            path: self.path,
            backend: info.backend.clone(),
            device: info.device.clone(),
            threads: info.threads,
            particles: n,
            steps: self.step,
            wall_seconds: wall,
            particle_steps_per_second: (n as f64 * self.step as f64) / wall,
            e0: st.e0,
            cn0: st.cn0,
            peak_ratio: peak.ratio,
            eps1_at_peak: peak.eps1,
            b_at_peak: peak.b,
            ratio_at_end: end.ratio,
            b_at_end: end.b,
            eps1_end: end.eps1,
            servo_mean_dev_pa: if st.dev_count > 0 {
                st.dev_sum / st.dev_count as f64
            } else {
                f64::NAN
            },
            servo_max_dev_pa: if st.dev_count > 0 {
                st.dev_max
            } else {
                f64::NAN
            },
            max_offdiag_stress_ratio: st.offdiag,
            servo_interval: self.cfg.run.servo_interval,
            bytes_per_particle,
            systems_in_engine: self.systems_in_engine,
        };
        self.result = Some(ShearResult { rows, summary });
        Ok(())
    }
}
