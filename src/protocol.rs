//! The test protocol, engine-agnostic: isotropic compression of the sparse sample in stages with zero
//! friction (paper §3), then CTC or PSC shear from the saved sample (paper §4). The protocol chooses
//! the cell's length rates (through the servo), the stop criteria and the outputs; the engine only
//! integrates.

use crate::cell::Cell;
use crate::config::{Config, PrepareMethod};
use crate::contact::ContactLaw;
use crate::engine::{Engine, EngineInfo, EngineSpec, Fire, Physics, State, Sums};
use crate::measure::{self, Reference, Row};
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

/// Stress path of the shear phase.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Path {
    /// Conventional triaxial compression: σ2 = σ3 = confining pressure.
    Ctc,
    /// Plane-strain compression: ε2 = 0, σ3 = confining pressure.
    Psc,
}

impl Path {
    pub fn name(self) -> &'static str {
        match self {
            Path::Ctc => "ctc",
            Path::Psc => "psc",
        }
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

/// The one driver of an engine's pipelined readbacks, for every phase: interval k + 1 is queued
/// before the sums of interval k are read, so a GPU never idles while the host runs the servo.
/// The servo therefore acts one interval late (10 µs by default), on both engines alike.
pub struct Pipeline {
    pub engine: Box<dyn Engine>,
    /// Step counts of the readbacks in flight, oldest first.
    inflight: VecDeque<u64>,
    submitted: u64,
}

impl Pipeline {
    pub fn new(engine: Box<dyn Engine>) -> Self {
        Self::new_at(engine, 0)
    }

    /// A pipeline whose step count starts at `submitted` (a run reopened at a restart boundary).
    pub fn new_at(engine: Box<dyn Engine>, submitted: u64) -> Self {
        Pipeline {
            engine,
            inflight: VecDeque::new(),
            submitted,
        }
    }

    /// Steps queued so far.
    pub fn submitted(&self) -> u64 {
        self.submitted
    }

    /// Queue `steps` at `rate` and a readback after them, `full` for a series row (else the
    /// servo's: `Engine::request_servo_sums`); once two readbacks are in flight, take the oldest
    /// and return it.
    pub fn push(&mut self, steps: u32, rate: [f64; 3], full: bool) -> Result<Option<Reading>> {
        self.engine.advance(steps, rate)?;
        if full {
            self.engine.request_sums()?;
        } else {
            self.engine.request_servo_sums()?;
        }
        self.submitted += steps as u64;
        self.inflight.push_back(self.submitted);
        if self.inflight.len() < 2 {
            return Ok(None);
        }
        self.pop()
    }

    /// The oldest readback in flight, if any.
    pub fn pop(&mut self) -> Result<Option<Reading>> {
        let Some(step) = self.inflight.pop_front() else {
            return Ok(None);
        };
        let (sums, cell) = self.engine.take_sums()?;
        check_sane(&sums)?;
        Ok(Some(Reading { step, sums, cell }))
    }

    /// Every readback in flight; the newest, or None if none was in flight.
    pub fn drain(&mut self) -> Result<Option<Reading>> {
        let mut last = None;
        while let Some(r) = self.pop()? {
            last = Some(r);
        }
        Ok(last)
    }
}

/// What isotropic compression produced (the sample's sidecar JSON).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct PrepareInfo {
    /// Empty in sidecars written before the field existed.
    #[serde(default)]
    pub method: String,
    /// Void ratio and coordination number 2Nc/N (all spheres) of the saved sample.
    pub e0: f64,
    pub cn0: f64,
    /// Fraction of spheres that are rattlers: fewer than four contacts, removed repeatedly (a
    /// removed rattler's contacts no longer count for its neighbours) until none is left.
    #[serde(default)]
    pub rattler_fraction: f64,
    /// 2Nc/N over the spheres that are not rattlers (isostatic frictionless packings: 6).
    #[serde(default)]
    pub cn_force_carrying: f64,
    pub stress: [f64; 3],
    /// Unbalanced-force ratio when the stop criterion was met, and at the end of the hold.
    pub unbalanced: f64,
    #[serde(default)]
    pub hold_unbalanced: f64,
    /// Time steps (force evaluations) in all stages before the hold, of which in the quench.
    pub steps: u64,
    #[serde(default)]
    pub quench_steps: u64,
    #[serde(default)]
    pub hold_steps: u64,
    /// (p_end − p_start)/p_start of the mean stress over the hold (–).
    #[serde(default)]
    pub hold_pressure_change: f64,
    pub wall_seconds: f64,
    pub backend: String,
    pub device: String,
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

/// Where a preparation stands at a restart boundary: a checkpoint's progress block.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrepareProgress {
    /// Steps done before the hold, of which in the quench.
    pub steps: u64,
    pub quench_steps: u64,
    /// Index of the current stage in `stage_list`; its length once the stages are done.
    pub stage: usize,
    /// The stage loop's state: cell held still, FIRE polish under way since this step.
    pub holding: bool,
    pub polish_from: Option<u64>,
    /// The newest readback, which the next decision is made on.
    pub sums: Sums,
    pub cell: Cell,
    pub wall_seconds: f64,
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
                let mut pipe = Pipeline::new(spec.create(initial, damped)?);
                log_engine(log, "prepare", initial.len(), &pipe.engine.info());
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
                (pipe.engine.state()?, r, pipe.submitted())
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
        let mut pipe = Pipeline::new_at(spec.create(&state, relax)?, prog.steps);
        if info.is_none() {
            let i = pipe.engine.info();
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
        state = pipe.engine.state()?;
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
        let cell = pipe.engine.cell();
        let e = measure::void_ratio(&cell, solid);
        // Per-axis length ratio that brings the volume to the target.
        let shrink = 1.0 - ((1.0 + target) / (1.0 + e)).cbrt();
        if shrink <= 1e-12 {
            return Ok(pipe.drain()?.or(last).unwrap_or(Reading {
                step: pipe.submitted(),
                sums: pipe.engine.sums()?,
                cell,
            }));
        }
        let steps = (shrink / rate)
            .ceil()
            .clamp(1.0, cfg.run.servo_interval as f64);
        let per_step = rate.min(shrink / steps);
        let rates = cell.length.map(|l| -per_step * l / cfg.run.dt);
        if let Some(r) = pipe.push(steps as u32, rates, false)? {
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
            if let Some(r) = pipe.drain()? {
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
            match pipe.drain()? {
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
        if let Some(r) = pipe.push(interval, rate, false)? {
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

/// Reads `null` (how JSON writes NaN) back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// summary.json.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// "ok" for a finished run (a failed one leaves `{"status": "failed", "error": …}`).
    pub status: String,
    pub path: Path,
    pub backend: String,
    pub device: String,
    pub threads: usize,
    pub particles: usize,
    pub steps: u64,
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_seconds: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub particle_steps_per_second: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub e0: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub cn0: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub peak_ratio: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub eps1_at_peak: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub b_at_peak: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub ratio_at_end: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub b_at_end: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub eps1_end: f64,
    /// Mean and largest |σ_k − target| over the servo-held axes, from ε1 = 0.5 % on (Pa).
    #[serde(deserialize_with = "nan_if_null")]
    pub servo_mean_dev_pa: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub servo_max_dev_pa: f64,
    /// Largest |σ_ij|, i ≠ j, relative to the mean stress: the cell stays principal-aligned.
    #[serde(deserialize_with = "nan_if_null")]
    pub max_offdiag_stress_ratio: f64,
    pub servo_interval: u32,
    #[serde(deserialize_with = "nan_if_null")]
    pub bytes_per_particle: f64,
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

/// What a shear has done when it reaches a restart boundary: the progress block of its
/// checkpoint. With the engine state it is everything the run needs to go on exactly.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ShearProgress {
    pub path: Path,
    /// Steps done.
    pub step: u64,
    /// Cell lengths (m), solid volume (m³), void ratio and coordination at the start of shear.
    pub length0: [f64; 3],
    pub solid_volume: f64,
    pub e0: f64,
    pub cn0: f64,
    /// Cell-length rates of the next interval (m/s) and the servo's integral terms.
    pub rate: [f64; 3],
    pub integral: [f64; 3],
    /// Every row so far as series.csv text (its numbers round-trip exactly, NaN included); the
    /// first `emitted` of them are in series.csv already.
    pub rows_csv: String,
    pub emitted: usize,
    /// Running servo-deviation and off-diagonal-stress statistics (see `Summary`).
    pub dev_sum: f64,
    pub dev_max: f64,
    pub dev_count: u64,
    pub offdiag: f64,
    /// Wall time of the shear so far (s).
    pub wall_seconds: f64,
}

impl ShearProgress {
    /// The rows of `rows_csv`.
    pub fn rows(&self) -> Result<Vec<Row>> {
        let mut r = csv::Reader::from_reader(self.rows_csv.as_bytes());
        Ok(r.deserialize().collect::<std::result::Result<_, _>>()?)
    }
}

/// `shear`, handing every series row to `sink` as soon as it is final: a row's dilatancy index
/// needs the rows `shear.di_half_window` ahead, so rows leave that many rows behind the run (the
/// rest at the end). From a fresh start the rows `sink` sees are exactly `ShearResult::rows`, in
/// order; a resumed run hands on the rows after the checkpoint's `emitted`.
///
/// Every `RESTART_EVERY` steps the run passes a restart boundary: every readback in flight is
/// taken, the state downloaded and the engine reopened from it (and a checkpoint written there
/// when `run.checkpoint_minutes` have passed), so a run resumed from a checkpoint goes on bit for
/// bit as the run that was never stopped.
pub fn shear_streaming(
    cfg: &Config,
    spec: &EngineSpec,
    start: ShearStart,
    path: Path,
    log: &dyn Fn(&str),
    progress: &dyn Fn(f64),
    outputs: ShearOutputs,
) -> Result<ShearResult> {
    let ShearOutputs {
        sink,
        mut snapshots,
        checkpoint,
    } = outputs;
    let sh = &cfg.shear;
    let half = (sh.di_half_window / sh.output_interval).round() as usize;
    let phys = physics(cfg, cfg.material.friction);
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
    let total_steps = (sh.max_axial_strain / sh.strain_per_step).round() as u64;
    let per_output = ((sh.output_interval / sh.strain_per_step).round() as u64).max(1);
    // The steps that give a series row (and so need a full reduction).
    let is_row = |step: u64| step.is_multiple_of(per_output) || step == total_steps;
    let dt = cfg.run.dt;
    // One engine for the run (reopened only at restart boundaries).
    let (mut engine, n, mut st, mut rows) = match start {
        ShearStart::Fresh(sample) => {
            let n = sample.len();
            let mut engine = spec.create(sample, phys)?;
            let sums = engine.sums()?;
            let cell = engine.cell();
            let reference = Reference {
                length0: sample.cell.length,
                solid_volume: sample.solid_volume(),
                particles: n,
            };
            let mut servo = Servo::new(axes, shear_gains(dt), sample.cell.length);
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
                length0: sample.cell.length,
                solid_volume: reference.solid_volume,
                e0: measure::void_ratio(&sample.cell, reference.solid_volume),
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
            let rows = vec![reference.row(0, 0.0, &sums, &cell)];
            (engine, n, st, rows)
        }
        ShearStart::Resume(resumed) => {
            let (state, st) = *resumed;
            if st.path != path {
                return Err(crate::error::tag(
                    anyhow::anyhow!(
                        "the checkpoint is of a {} shear, not {}",
                        st.path.name(),
                        path.name()
                    ),
                    crate::error::Class::BadInput,
                ));
            }
            log(&format!(
                "shear {}: resuming at step {} of {total_steps}",
                path.name(),
                st.step
            ));
            let rows = st.rows()?;
            (spec.create(&state, phys)?, state.len(), st, rows)
        }
    };
    let reference = Reference {
        length0: st.length0,
        solid_volume: st.solid_volume,
        particles: n,
    };
    let mut servo = Servo::new(axes, shear_gains(dt), st.length0).with_integral(st.integral);
    let mut emitted = st.emitted;
    // Row k is final once row k + half exists.
    let mut emit = |rows: &mut [Row], upto: usize, emitted: &mut usize| -> Result<()> {
        while *emitted < upto {
            let k = *emitted;
            if half > 0 && k >= half && k + half < rows.len() {
                let (a, b) = (&rows[k - half], &rows[k + half]);
                rows[k].di = -(b.epsv - a.epsv) / (b.eps1 - a.eps1);
            } else {
                rows[k].di = f64::NAN;
            }
            sink(&rows[k])?;
            *emitted += 1;
        }
        Ok(())
    };
    let mut ckpt = Checkpoints {
        path: checkpoint,
        every: cfg.run.checkpoint_minutes,
        last: Instant::now(),
    };
    let length0 = st.length0;
    // The state right after the interval that ends on a snapshot row is that row's state: taking
    // it there leaves the pipeline, and so the run, exactly as without snapshots.
    let mut snapshot = |pipe: &mut Pipeline| -> Result<()> {
        if let Some(s) = snapshots.as_mut() {
            let at = pipe.submitted();
            if at.is_multiple_of(per_output * s.every_rows.max(1)) {
                let state = pipe.engine.state()?;
                let (force, _) = pipe.engine.forces()?;
                let eps1 = (length0[0] - state.cell.length[0]) / length0[0];
                (s.take)(at, eps1, &state, &force)?;
            }
        }
        Ok(())
    };
    let start = Instant::now();
    let wall_before = st.wall_seconds;
    let info: EngineInfo = engine.info();
    log(&format!(
        "shear {}: {} spheres on {} ({})",
        path.name(),
        n,
        info.backend,
        info.device
    ));
    if st.step == 0 {
        // A fresh run's first snapshot is of the sample (a resumed run has taken it).
        let mut pipe = Pipeline::new(engine);
        snapshot(&mut pipe)?;
        engine = pipe.engine;
    }
    let mut rate = st.rate;
    let mut step = st.step;
    let bytes_per_particle;
    loop {
        // The servo sets interval k + 2 from the sums after interval k: interval k + 1 is already
        // queued when those are read, so a GPU never idles while the host runs the servo. The
        // delay, one servo interval (10 steps by default), is small against the servo's time
        // constant (200 µs = 200 steps, see `shear_gains`); both engines run exactly this loop.
        let mut pipe = Pipeline::new_at(engine, step);
        let segment_end = ((step / RESTART_EVERY + 1) * RESTART_EVERY).min(total_steps);
        loop {
            // Queue the next interval, never past an output row or the segment's end.
            let submitted = pipe.submitted();
            let reading = if submitted < segment_end {
                let next_out = (submitted / per_output + 1) * per_output;
                let batch = (interval as u64)
                    .min(next_out - submitted)
                    .min(segment_end - submitted) as u32;
                // A full reduction where a row is taken, the servo's elsewhere.
                let pushed = pipe.push(batch, rate, is_row(submitted + batch as u64))?;
                snapshot(&mut pipe)?;
                match pushed {
                    Some(r) => r,
                    None => continue,
                }
            } else {
                match pipe.pop()? {
                    Some(r) => r,
                    None => break,
                }
            };
            let sums = reading.sums;
            let cell = reading.cell;
            step = reading.step;
            if is_row(step) {
                rows.push(reference.row(step, step as f64 * dt, &sums, &cell));
                let ready = rows.len().saturating_sub(half);
                emit(&mut rows, ready, &mut emitted)?;
                progress(step as f64 / total_steps as f64);
            }
            let sig_t = measure::stress(&sums, &cell);
            let sig = measure::diag(&sig_t);
            let eps1 = (length0[0] - cell.length[0]) / length0[0];
            if eps1 >= SERVO_MEASURED_FROM {
                for (k, a) in servo.axes().iter().enumerate() {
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
            rate = servo.update(
                sig,
                measure::stiffness(&sums, &cell),
                cell.length,
                interval,
                dt,
            );
        }
        if step >= total_steps {
            bytes_per_particle = pipe.engine.bytes_per_particle();
            break;
        }
        // A restart boundary.
        let state = pipe.engine.state()?;
        if ckpt.due() {
            let saved = ShearProgress {
                step,
                rate,
                integral: servo.integral(),
                rows_csv: String::from_utf8(crate::output::series_csv(&rows)?)?,
                emitted,
                wall_seconds: wall_before + start.elapsed().as_secs_f64(),
                ..st.clone()
            };
            ckpt.save(cfg, "shear", &saved, &state)?;
        }
        engine = spec.create(&state, phys)?;
    }
    let wall = wall_before + start.elapsed().as_secs_f64();
    let all = rows.len();
    emit(&mut rows, all, &mut emitted)?;

    let peak = rows
        .iter()
        .filter(|r| r.ratio.is_finite())
        .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
        .cloned()
        .unwrap_or_else(|| rows[0].clone());
    let end = rows.last().unwrap();
    let summary = Summary {
        status: "ok".into(),
        path,
        backend: info.backend,
        device: info.device,
        threads: info.threads,
        particles: n,
        steps: step,
        wall_seconds: wall,
        particle_steps_per_second: (n as f64 * step as f64) / wall,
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
        servo_interval: interval,
        bytes_per_particle,
    };
    Ok(ShearResult { rows, summary })
}
