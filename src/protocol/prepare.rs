//! The preparation: isotropic compression of the sparse sample in stages at `prepare.friction`
//! (0, the paper's frictionless compression §3, unless set), then the proof that the packing is
//! at rest.

use super::{log_engine, one, physics, Checkpoints, Pipeline, Reading, RESTART_EVERY};
use crate::config::{Config, PrepareMethod};
use crate::console::Tick;
use crate::engine::{
    Each, EngineInfo, EngineSpec, Fire, PhaseSplit, PhaseTimes, Physics, State, Sums, Want,
};
use crate::measure;
use crate::records::{PrepareInfo, PrepareProgress};
use crate::servo::{Axis, Gains, Servo};
use anyhow::Result;
use std::time::Instant;

/// Proportional time constant of the isotropic servo (steps): no steady drive to follow, so a
/// proportional servo settles exactly; faster than the shear servo since frictionless packings are
/// softer than their affine stiffness suggests.
const PREPARE_TAU: f64 = 30.0;

/// Steps the FIRE polish at a fixed cell runs at least before it may end above a tenth of the
/// unbalanced tolerance.
const POLISH_STEPS: u64 = 5_000;

/// Steps between two progress lines of the isotropic compression.
const PREPARE_LOG_EVERY: u64 = 50_000;

fn mean_stress(r: &Reading) -> f64 {
    measure::mean(measure::diag(&measure::stress(&r.sums, &r.cell)))
}

/// Where a preparation starts: the sparse grid, or a checkpoint.
pub enum Start<'a> {
    Fresh(&'a State),
    Resume(Box<(State, PrepareProgress)>),
}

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

/// The name of stage `k` of `stages` for its progress bar, e.g. "prepare stage 2/2 (FIRE to rest
/// at 100 kPa)".
fn stage_phase(cfg: &Config, stages: &[Stage], k: usize) -> String {
    let s = stages[k];
    let kpa = s.fraction * cfg.prepare.pressure / 1e3;
    let what = match (cfg.prepare.method, s.fixed_cell, s.at_rest) {
        (_, true, _) => "FIRE at the quench's cell".to_string(),
        (PrepareMethod::Fire, false, _) => format!("FIRE to rest at {kpa:.0} kPa"),
        (PrepareMethod::Damped, false, true) => format!("damped to rest at {kpa:.0} kPa"),
        (PrepareMethod::Damped, false, false) => format!("servo to {kpa:.0} kPa"),
    };
    format!("prepare stage {}/{} ({what})", k + 1, stages.len())
}

/// The quench's progress after `steps`: the share of the way from the void ratio `e.0` it started
/// at to its target `e.2` (now `e.1`), or of the way to the stress it stops at, whichever is
/// further.
fn quench_tick(steps: u64, e: (f64, f64, f64), p: f64, stop_stress: Option<f64>) -> Tick {
    let (start, now, target) = e;
    let by_volume = ((start - now) / (start - target)).clamp(0.0, 1.0);
    let by_stress = stop_stress.map_or(0.0, |s| (p / s).clamp(0.0, 1.0));
    Tick {
        phase: "prepare quench".into(),
        fraction: Some(by_volume.max(by_stress)),
        step: steps,
        detail: format!("e {now:.4} (to {target}), p {:.1} kPa", p / 1e3),
    }
}

/// Where a preparation's lines go: its log, and the progress of its phases.
type Say<'a> = (&'a dyn Fn(&str), &'a dyn Fn(&Tick));

/// Isotropic compression to `prepare.pressure` in stages at `prepare.friction`, from the sparse
/// grid or a checkpoint (writing checkpoints to `checkpoint` if given), then the proof that the
/// packing is at rest (a hold at a fixed cell).
pub fn prepare(
    cfg: &Config,
    spec: &EngineSpec,
    start: Start,
    checkpoint: Option<&std::path::Path>,
    log: &dyn Fn(&str),
) -> Result<(State, PrepareInfo)> {
    prepare_with_progress(cfg, spec, start, checkpoint, log, &|_| {})
}

/// `prepare`, telling `progress` where each phase (the quench, each stage, the hold) stands.
pub fn prepare_with_progress(
    cfg: &Config,
    spec: &EngineSpec,
    start: Start,
    checkpoint: Option<&std::path::Path>,
    log: &dyn Fn(&str),
    progress: &dyn Fn(&Tick),
) -> Result<(State, PrepareInfo)> {
    let started = Instant::now();
    let mut ckpt = Checkpoints::new(checkpoint, cfg.run.checkpoint_minutes);
    let wall_before = match &start {
        Start::Resume(r) => r.1.wall_seconds,
        Start::Fresh(_) => 0.0,
    };
    let wall = || wall_before + started.elapsed().as_secs_f64();
    let (state, mut prog) = begin(cfg, spec, start, &mut ckpt, &wall, (log, progress))?;
    let n = state.len();
    let solid = state.solid_volume();
    let say = (log, progress);
    let (mut state, mut info) = run_stages(cfg, spec, state, &mut prog, &mut ckpt, &wall, say)?;
    let (state, hold) = loop {
        let before_hold = Reading {
            step: prog.steps,
            sums: prog.sums.clone(),
            cell: prog.cell,
        };
        let (held, h) = hold(cfg, spec, state, before_hold, say)?;
        if !h.moving {
            break (held, h);
        }
        prog.holds_failed += 1;
        if prog.holds_failed >= HOLDS_AT_MOST {
            not_at_rest(cfg, h.change, prog.holds_failed)?;
        }
        // The minimiser can end on an unstable equilibrium that the damped hold falls off:
        // minimise again from where the hold left the packing (the last stage: cell relaxed).
        log(&format!(
            "prepare: hold {} of at most {HOLDS_AT_MOST} found the packing moving; minimising again from the held state",
            prog.holds_failed
        ));
        prog.stage = stage_list(cfg).len() - 1;
        prog.holding = false;
        prog.polish_from = None;
        // The stage judges the held packing, not the reading the hold started from.
        prog.sums = h.last.sums.clone();
        prog.cell = h.last.cell;
        let again = run_stages(cfg, spec, held, &mut prog, &mut ckpt, &wall, say)?;
        state = again.0;
        info = info.or(again.1);
    };
    let unbalanced = measure::unbalanced(&prog.sums, n);
    let engine_info = match info.or(hold.info) {
        Some(i) => i,
        None => spec.create(&state, relax_physics(cfg))?.info(),
    };
    let last = hold.last;
    let (rattler_fraction, cn_force_carrying) = rattlers_and_carrying(&state, cfg.prepare.friction);
    let info = PrepareInfo {
        method: cfg.prepare.method.name().into(),
        friction: cfg.prepare.friction,
        e0: measure::void_ratio(&state.cell, solid),
        cn0: measure::coordination(last.sums.n_contacts, n),
        rattler_fraction,
        cn_force_carrying,
        stress: measure::diag(&measure::stress(&last.sums, &last.cell)),
        unbalanced,
        hold_unbalanced: hold.unbalanced.unwrap_or(unbalanced),
        steps: prog.steps,
        quench_steps: prog.quench_steps,
        hold_steps: cfg.prepare.hold_steps,
        hold_pressure_change: hold.change,
        holds: prog.holds_failed + 1,
        wall_seconds: wall(),
        backend: engine_info.backend,
        device: engine_info.device,
    };
    Ok((state, info))
}

/// The physics of every preparation stage before its own damping and time step: the config's
/// contact law at `prepare.friction`.
fn preparation_physics(cfg: &Config) -> Physics {
    physics(cfg, cfg.prepare.friction)
}

/// The physics of the damped stages and the quench: the preparation's damping.
fn damped_physics(cfg: &Config) -> Physics {
    Physics {
        damping: cfg.prepare.damping,
        ..preparation_physics(cfg)
    }
}

/// The physics of the stages: FIRE at its own time step, or the damped dynamics.
fn relax_physics(cfg: &Config) -> Physics {
    let damped = damped_physics(cfg);
    match cfg.prepare.method {
        PrepareMethod::Fire => Physics {
            damping: 0.0,
            dt: fire_dt(cfg),
            fire: Some(Fire::default()),
            ..damped
        },
        PrepareMethod::Damped => damped,
    }
}

/// The FIRE stages' time step: `prepare.fire_time_step`, at most `Config::rotational_dt` once
/// friction makes the tangential springs and rotations part of the minimisation (at 2.5 µs, past
/// that limit, 1000 spheres at μ = 0.3 crushed to 8.8 MPa kept an unbalanced ratio near 0.33 for
/// 5e5 steps; at 2 µs and below they came to rest within 1.1e4).
fn fire_dt(cfg: &Config) -> f64 {
    match cfg.prepare.friction > 0.0 {
        true => cfg.prepare.fire_time_step.min(cfg.rotational_dt()),
        false => cfg.prepare.fire_time_step,
    }
}

/// Where the stages start: the checkpoint's state and progress (the quench's, if it stopped in
/// the quench), or the grid after the quench (FIRE) or as it is (damped: no contacts yet, the
/// servo closes the cell at its largest rate).
fn begin(
    cfg: &Config,
    spec: &EngineSpec,
    start: Start,
    ckpt: &mut Checkpoints,
    wall: &dyn Fn() -> f64,
    say: Say,
) -> Result<(State, PrepareProgress)> {
    let (log, _) = say;
    let (state, reading, quench_steps) = match start {
        Start::Resume(resumed) if resumed.1.quenching => {
            let (state, prog) = *resumed;
            log(&format!(
                "prepare: resuming at step {}, in the quench",
                prog.steps
            ));
            let from = Reading {
                step: prog.steps,
                sums: prog.sums,
                cell: prog.cell,
            };
            quench(cfg, spec, state, Some(from), ckpt, wall, say)?
        }
        Start::Resume(resumed) => {
            let (state, prog) = *resumed;
            let stages = stage_list(cfg).len();
            log(&match prog.stage < stages {
                true => format!(
                    "prepare: resuming at step {} (stage {} of {stages})",
                    prog.steps,
                    prog.stage + 1
                ),
                false => format!("prepare: resuming at step {}, at the hold", prog.steps),
            });
            return Ok((state, prog));
        }
        Start::Fresh(initial) if cfg.prepare.method == PrepareMethod::Fire => {
            quench(cfg, spec, initial.clone(), None, ckpt, wall, say)?
        }
        Start::Fresh(initial) => {
            let r = Reading {
                step: 0,
                sums: Sums::default(),
                cell: initial.cell,
            };
            (initial.clone(), r, 0)
        }
    };
    let prog = quench_progress(quench_steps, reading, false, wall());
    ckpt.boundary(cfg, &state, &prog, true)?;
    super::stop_if_asked("prepare", prog.steps)?;
    Ok((state, prog))
}

/// The progress of a preparation `steps` into its quench (`quenching`: still in it, else just
/// after it), at `reading`.
fn quench_progress(steps: u64, reading: Reading, quenching: bool, wall: f64) -> PrepareProgress {
    PrepareProgress {
        steps,
        quench_steps: steps,
        stage: 0,
        holding: false,
        polish_from: None,
        sums: reading.sums,
        cell: reading.cell,
        wall_seconds: wall,
        holds_failed: 0,
        quenching,
    }
}

/// The quench: the loose grid is a gas, compressed at a fixed strain rate with damping (which
/// takes out the heat of compression) to just past jamming, from `state` (the grid, or a quench
/// checkpoint's state `from` its reading), through restart boundaries as every phase has them.
/// The state, its reading and the steps.
fn quench(
    cfg: &Config,
    spec: &EngineSpec,
    mut state: State,
    mut from: Option<Reading>,
    ckpt: &mut Checkpoints,
    wall: &dyn Fn() -> f64,
    (log, progress): Say,
) -> Result<(State, Reading, u64)> {
    let p = &cfg.prepare;
    let solid = state.solid_volume();
    // With friction the packing jams far looser than the frictionless quench's void ratio
    // (e0 0.72 at μ = 0.5 against 0.555), and compressing on to it crushes it (8000 spheres at
    // μ = 0.5: overlaps past a quarter radius; a crushed packing unloaded to the pressure ends
    // denser): the quench also stops at its first reading that carries the pressure (at this
    // rate the gas's first collisions, e ≈ 1.0–1.2), and the servo stage loads it monotonically.
    let stop_stress = (p.friction > 0.0).then_some(p.pressure);
    let (mut times, first) = (None, from.as_ref().map_or(0, |r| r.step));
    let e_start = measure::void_ratio(&state.cell, solid);
    let (reading, steps) = loop {
        let step = from.as_ref().map_or(0, |r| r.step);
        let engine = spec.create(&state, damped_physics(cfg))?;
        let mut pipe = Pipeline::new(Box::new(Each::new(vec![engine])), step).with_cure(format!(
            "the quench compresses the grid too fast for these spheres (sample.d_max/d_min = {:.1}): \
             lower prepare.compression_rate (now {:.1e}; a third of it is a first try)",
            cfg.sample.d_max / cfg.sample.d_min,
            p.compression_rate
        ));
        if step == 0 {
            log_engine(log, "prepare", state.len(), &pipe.batch.info());
        }
        let boundary = (step / RESTART_EVERY + 1) * RESTART_EVERY;
        let targets = (p.quench_void_ratio, stop_stress);
        let (r, done) = compress(
            &mut pipe,
            cfg,
            p.compression_rate,
            targets,
            solid,
            (boundary, from),
            (e_start, progress),
        )?;
        state = pipe.batch.state(0)?;
        times = PhaseTimes::add(times, pipe.batch.phase_times());
        let steps = pipe.submitted();
        if done {
            break (r, steps);
        }
        let prog = quench_progress(steps, r.clone(), true, wall());
        ckpt.boundary(cfg, &state, &prog, false)?;
        super::stop_if_asked("prepare (quench)", steps)?;
        from = Some(r);
    };
    let or_stress = match stop_stress {
        Some(s) => format!(" or a mean stress of {:.0} kPa", s / 1e3),
        None => String::new(),
    };
    log(&format!(
        "prepare: quench at {:.1e} strain/step to e = {:.4}{or_stress}: {steps} steps (e = {:.4})",
        p.compression_rate,
        p.quench_void_ratio,
        measure::void_ratio(&reading.cell, solid)
    ));
    log_split(log, "quench", times, steps - first);
    Ok((state, reading, steps))
}

/// The stages from `prog` on, each segment on an engine opened at a restart boundary; the
/// state after the last and the engine's description (None if no stage was left).
fn run_stages(
    cfg: &Config,
    spec: &EngineSpec,
    mut state: State,
    prog: &mut PrepareProgress,
    ckpt: &mut Checkpoints,
    wall: &dyn Fn() -> f64,
    (log, progress): Say,
) -> Result<(State, Option<EngineInfo>)> {
    let relax = relax_physics(cfg);
    let n = state.len();
    let solid = state.solid_volume();
    let stages = stage_list(cfg);
    let mut info = None;
    let (steps_before, mut times) = (prog.steps, None);
    while prog.stage < stages.len() {
        let engine = spec.create(&state, relax)?;
        let mut pipe = Pipeline::new(Box::new(Each::new(vec![engine])), prog.steps);
        if info.is_none() {
            let i = pipe.batch.info();
            if cfg.prepare.method == PrepareMethod::Damped && prog.steps == 0 {
                log_engine(log, "prepare", n, &i);
            }
            info = Some(i);
        }
        let stage = stages[prog.stage];
        let phase = stage_phase(cfg, &stages, prog.stage);
        let say = (log, progress);
        let done = stage_segment(&mut pipe, cfg, stage, relax.dt, prog, n, solid, &phase, say)?;
        state = pipe.batch.state(0)?;
        times = PhaseTimes::add(times, pipe.batch.phase_times());
        prog.wall_seconds = wall();
        if done {
            prog.stage += 1;
            prog.holding = false;
            prog.polish_from = None;
        }
        ckpt.boundary(cfg, &state, prog, done)?;
        super::stop_if_asked("prepare", prog.steps)?;
    }
    log_split(log, "stages", times, prog.steps - steps_before);
    Ok((state, info))
}

/// Holds a preparation may take: a hold that finds the packing moving (its mean stress changes
/// by more than `prepare.hold_tolerance`) is followed by a new minimisation from the held state,
/// and the preparation fails only at the `HOLDS_AT_MOST`-th such hold.
pub const HOLDS_AT_MOST: u32 = 4;

/// What the hold found: the newest reading, the relative change of the mean stress and the
/// unbalanced force at its end (0 and None without a hold), whether the packing moved, and the
/// engine's description.
struct Hold {
    last: Reading,
    change: f64,
    unbalanced: Option<f64>,
    moving: bool,
    info: Option<EngineInfo>,
}

/// The preparation's failure after `holds` holds that found the packing moving.
fn not_at_rest(cfg: &Config, change: f64, holds: u32) -> Result<()> {
    let p = &cfg.prepare;
    physical!(
        "prepare: the packing is not at rest: held at a fixed cell for prepare.hold_steps = {} steps its mean stress changed by {:+.2} % (prepare.hold_tolerance = {} %), in each of {holds} holds (each after minimising again); tighten prepare.unbalanced_tolerance",
        p.hold_steps,
        100.0 * change,
        100.0 * p.hold_tolerance
    );
}

/// The proof of rest: the paper's dynamics (its damping, no minimiser, the preparation's
/// friction) at a fixed cell for `prepare.hold_steps`; a physical failure if the mean stress
/// moves by more than the tolerance.
fn hold(
    cfg: &Config,
    spec: &EngineSpec,
    state: State,
    last: Reading,
    (log, progress): Say,
) -> Result<(State, Hold)> {
    let p = &cfg.prepare;
    if p.hold_steps == 0 {
        let none = Hold {
            last,
            change: 0.0,
            unbalanced: None,
            moving: false,
            info: None,
        };
        return Ok((state, none));
    }
    let n = state.len();
    let phys = Physics {
        damping: cfg.material.damping,
        ..preparation_physics(cfg)
    };
    let mut engine = spec.create(&state, phys)?;
    let info = engine.info();
    let before = Reading {
        step: 0,
        sums: engine.sums()?,
        cell: engine.cell(),
    };
    let mut left = p.hold_steps;
    let detail = format!(
        "at a fixed cell from p {:.2} kPa",
        mean_stress(&before) / 1e3
    );
    while left > 0 {
        let k = left.min(10_000) as u32;
        engine.advance(k, [0.0; 3])?;
        left -= k as u64;
        let step = p.hold_steps - left;
        progress(&Tick {
            phase: "prepare hold".into(),
            fraction: Some(step as f64 / p.hold_steps as f64),
            step,
            detail: detail.clone(),
        });
        // A stopped hold starts again from the checkpoint at the end of the stages.
        super::stop_if_asked("prepare (hold)", p.hold_steps - left)?;
    }
    let after = Reading {
        step: p.hold_steps,
        sums: engine.sums()?,
        cell: engine.cell(),
    };
    log_split(log, "hold", engine.phase_times(), p.hold_steps);
    let (p0, p1) = (mean_stress(&before), mean_stress(&after));
    let change = (p1 - p0) / p0;
    let unbalanced = measure::unbalanced(&after.sums, n);
    log(&format!(
        "prepare: held {} steps at a fixed cell: mean stress {:.2} → {:.2} kPa ({:+.2} %), unbalanced {:.2e}",
        p.hold_steps,
        p0 / 1e3,
        p1 / 1e3,
        100.0 * change,
        unbalanced
    ));
    let hold = Hold {
        last: after,
        change,
        unbalanced: Some(unbalanced),
        moving: change.abs() > p.hold_tolerance,
        info: Some(info),
    };
    Ok((engine.state()?, hold))
}

/// Where a phase's steps went, for an engine that times them (the CPU engine).
fn log_split(log: &dyn Fn(&str), phase: &str, times: Option<PhaseTimes>, steps: u64) {
    if let Some(t) = times.filter(|_| steps > 0 && crate::console::verbose()) {
        log(&format!(
            "prepare {phase}: {} over {steps} steps",
            PhaseSplit::per_step(t, steps).line()
        ));
    }
}

/// The rattler fraction of a packing at `friction` and 2Nc/N over the spheres that are not
/// rattlers.
fn rattlers_and_carrying(state: &State, friction: f64) -> (f64, f64) {
    let n = state.len();
    let rattler = measure::rattlers(n, &state.contacts, friction);
    let n_rattlers = rattler.iter().filter(|&&r| r).count();
    let carrying = state
        .contacts
        .iter()
        .filter(|c| !rattler[c.i as usize] && !rattler[c.j as usize])
        .count();
    (
        n_rattlers as f64 / n as f64,
        2.0 * carrying as f64 / (n - n_rattlers).max(1) as f64,
    )
}

/// Shorten every axis at `rate` (strain per step) until the void ratio is `target.0` (or a
/// reading's mean stress reaches `target.1`, if given), or until the restart boundary `at.0`,
/// from the reading `at.1` (None at the start); then take every readback in flight, so the
/// engine's state is the one that goes on: the newest reading and whether the target is reached.
/// The cell is the host's, so the last batch is cut (and its rate lowered) to land on the void
/// ratio exactly: at the quench's rate one servo interval moves e by about 0.005, which would
/// otherwise make the knob coarse.
fn compress(
    pipe: &mut Pipeline,
    cfg: &Config,
    rate: f64,
    (target, stop_stress): (f64, Option<f64>),
    solid: f64,
    (boundary, mut last): (u64, Option<Reading>),
    (e_start, progress): (f64, &dyn Fn(&Tick)),
) -> Result<(Reading, bool)> {
    loop {
        let cell = pipe.batch.cell(0);
        let e = measure::void_ratio(&cell, solid);
        let p_now = last.as_ref().map_or(0.0, mean_stress);
        progress(&quench_tick(
            pipe.submitted(),
            (e_start, e, target),
            p_now,
            stop_stress,
        ));
        // Per-axis length ratio that brings the volume to the target.
        let shrink = 1.0 - ((1.0 + target) / (1.0 + e)).cbrt();
        let loaded = matches!((&last, stop_stress), (Some(r), Some(s)) if mean_stress(r) >= s);
        let done = shrink <= 1e-12 || loaded;
        if done || pipe.submitted() >= boundary {
            let newest = one(pipe.drain()?)?.or(last);
            let r = match newest {
                Some(r) => r,
                None => Reading {
                    step: pipe.submitted(),
                    sums: pipe.batch.sums(0)?,
                    cell,
                },
            };
            return Ok((r, done));
        }
        let longest = cfg.run.servo_interval.clamp(1, RESTART_EVERY as u32) as f64;
        let steps = (shrink / rate)
            .ceil()
            .clamp(1.0, longest)
            .min((boundary - pipe.submitted()) as f64);
        let per_step = rate.min(shrink / steps);
        let rates = cell.length.map(|l| -per_step * l / cfg.run.dt);
        if let Some(r) = one(pipe.push(steps as u32, &[rates], Want::Servo)?)? {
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
/// (the servo's rates are per second), from `prog` until the stage is done (returns true) or the
/// next restart boundary (false); `prog` is left where it stopped.
#[allow(clippy::too_many_arguments)]
fn stage_segment(
    pipe: &mut Pipeline,
    cfg: &Config,
    stage: Stage,
    dt: f64,
    prog: &mut PrepareProgress,
    n: usize,
    solid: f64,
    phase: &str,
    (log, progress): Say,
) -> Result<bool> {
    let p = &cfg.prepare;
    let gains = Gains {
        tau: PREPARE_TAU,
        integral: 0.0,
        max_strain_per_step: p.max_strain_per_step,
    };
    let interval = cfg.run.servo_interval;
    let mut ctl = StageControl {
        p,
        stage,
        target: stage.fraction * p.pressure,
        n,
        holding: prog.holding,
        polish_from: prog.polish_from,
    };
    let boundary = pipe.submitted() + RESTART_EVERY;
    // A proportional servo on stress axes keeps no state beyond its gains.
    let mut servo = Servo::new(gains, prog.cell.length);
    let mut last = Reading {
        step: prog.steps,
        sums: prog.sums.clone(),
        cell: prog.cell,
    };
    let done = loop {
        if pipe.submitted() >= boundary {
            if let Some(r) = one(pipe.drain()?)? {
                last = r;
            }
            break false;
        }
        let v = ctl.judge(&last, pipe.submitted());
        progress(&ctl.tick(phase, pipe.submitted(), &v));
        if v.finished {
            // Decided on sums one interval old: confirm on the newest state, which is the one
            // that goes on.
            match one(pipe.drain()?)? {
                Some(r) => {
                    last = r;
                    continue;
                }
                None => {
                    ctl.log_done(pipe.submitted(), &v, &last, solid, log);
                    break true;
                }
            }
        }
        ctl.check_progress(pipe.submitted(), interval, &v, &last, solid, log)?;
        let rate = if ctl.holding {
            [0.0; 3]
        } else {
            let k = measure::stiffness(&last.sums, &last.cell);
            servo.update(
                [Axis::Stress(ctl.target); 3],
                v.sig,
                k,
                last.cell.length,
                interval,
                dt,
            )
        };
        // Never past the boundary, whatever the servo interval.
        let k = interval.min((boundary - pipe.submitted()) as u32);
        if let Some(r) = one(pipe.push(k, &[rate], Want::Servo)?)? {
            last = r;
        }
    };
    prog.steps = pipe.submitted();
    prog.holding = ctl.holding;
    prog.polish_from = ctl.polish_from;
    prog.sums = last.sums;
    prog.cell = last.cell;
    Ok(done)
}

/// A stage's decisions on each reading: whether the cell is held still, whether the FIRE polish
/// is under way, whether the stage is finished.
struct StageControl<'a> {
    p: &'a crate::config::PrepareConfig,
    stage: Stage,
    /// The stage's mean stress (Pa).
    target: f64,
    n: usize,
    holding: bool,
    polish_from: Option<u64>,
}

/// What a reading says: the principal stresses, the unbalanced force, and whether the stage is
/// finished on it.
struct Verdict {
    sig: [f64; 3],
    unbalanced: f64,
    finished: bool,
}

impl StageControl<'_> {
    /// Judge the reading `last`, `submitted` steps into the preparation.
    fn judge(&mut self, last: &Reading, submitted: u64) -> Verdict {
        let (p, target) = (self.p, self.target);
        let Stage {
            at_rest,
            fixed_cell,
            ..
        } = self.stage;
        let minimiser = p.method == PrepareMethod::Fire;
        let sig = measure::diag(&measure::stress(&last.sums, &last.cell));
        let off = sig
            .iter()
            .map(|s| ((s - target) / target).abs())
            .fold(0.0, f64::max);
        let within = off <= p.stress_tolerance;
        // Hold the cell still once the stresses are well inside the tolerance, so that the
        // packing can come to rest instead of the servo stirring it; resume when they leave.
        self.holding = if self.holding {
            within
        } else {
            off <= 0.5 * p.stress_tolerance
        };
        let unbalanced = measure::unbalanced(&last.sums, self.n);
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
        self.polish_from = if polishing {
            self.polish_from
                .or((unbalanced <= p.unbalanced_tolerance).then_some(submitted))
        } else {
            None
        };
        self.holding |= self.polish_from.is_some() || fixed_cell;
        let polished = self
            .polish_from
            .is_some_and(|s| submitted - s >= POLISH_STEPS)
            && unbalanced <= p.unbalanced_tolerance;
        let settled = !at_rest || unbalanced <= stop || polished;
        let finished = if fixed_cell {
            unbalanced <= p.unbalanced_tolerance || measure::mean(sig) < 0.5 * target
        } else {
            within && settled
        };
        Verdict {
            sig,
            unbalanced,
            finished,
        }
    }

    fn log_done(&self, steps: u64, v: &Verdict, last: &Reading, solid: f64, log: &dyn Fn(&str)) {
        let what = if self.stage.fixed_cell {
            format!(
                "relaxed at the quench's cell ({:.1} kPa)",
                measure::mean(v.sig) / 1e3
            )
        } else {
            format!("stage {:.0} kPa reached", self.target / 1e3)
        };
        log(&format!(
            "prepare: {what} after {steps} steps (e = {:.4}, cn = {:.3}, unbalanced {:.2e})",
            measure::void_ratio(&last.cell, solid),
            measure::coordination(last.sums.n_contacts, self.n),
            v.unbalanced
        ));
    }

    /// Where the stage stands after `steps` steps of the preparation, at verdict `v`.
    fn tick(&self, phase: &str, steps: u64, v: &Verdict) -> Tick {
        Tick {
            phase: phase.to_string(),
            fraction: None,
            step: steps,
            detail: format!(
                "p {:.1} kPa (target {:.1}), unbalanced {:.2e} (tolerance {:.1e})",
                measure::mean(v.sig) / 1e3,
                self.target / 1e3,
                v.unbalanced,
                self.p.unbalanced_tolerance
            ),
        }
    }

    /// A physical failure past `prepare.max_steps`; a progress line every `PREPARE_LOG_EVERY`.
    fn check_progress(
        &self,
        total: u64,
        interval: u32,
        v: &Verdict,
        last: &Reading,
        solid: f64,
        log: &dyn Fn(&str),
    ) -> Result<()> {
        let (p, target) = (self.p, self.target);
        if total >= p.max_steps {
            physical!(
                "prepare did not converge within prepare.max_steps = {} (stresses {:.1?} kPa, target {:.1} kPa, unbalanced {:.2e})",
                p.max_steps,
                v.sig.map(|s| s / 1e3),
                target / 1e3,
                v.unbalanced
            );
        }
        if total % PREPARE_LOG_EVERY < interval as u64 && total >= PREPARE_LOG_EVERY {
            log(&format!(
                "prepare: step {total}: σ = {:.2?} kPa (target {:.0}), unbalanced {:.2e}, e = {:.4}, cn = {:.3}",
                v.sig.map(|s| s / 1e3),
                target / 1e3,
                v.unbalanced,
                measure::void_ratio(&last.cell, solid),
                measure::coordination(last.sums.n_contacts, self.n)
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stages(sets: &[&str]) -> Vec<Stage> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        stage_list(&Config::from_toml("", &sets).unwrap())
    }

    #[test]
    fn fire_relaxes_at_the_quench_cell_then_rests_at_the_pressure() {
        let s = stages(&["prepare.method=\"fire\"", "prepare.overshoot=1.0"]);
        assert_eq!(s.len(), 2);
        assert!(s[0].fixed_cell && s[0].at_rest);
        assert_eq!(s[1], Stage::stress(1.0, true));
        let s = stages(&["prepare.method=\"fire\"", "prepare.overshoot=1.5"]);
        assert_eq!(s[1..], [Stage::stress(1.5, true), Stage::stress(1.0, true)]);
    }

    #[test]
    fn damped_servoes_through_its_stages_and_rests_at_the_last() {
        let s = stages(&[
            "prepare.method=\"damped\"",
            "prepare.stages=[0.25, 0.5, 1.0]",
        ]);
        let want = [
            Stage::stress(0.25, false),
            Stage::stress(0.5, false),
            Stage::stress(1.0, true),
        ];
        assert_eq!(s, want);
    }
}
