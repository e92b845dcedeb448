//! The preparation: isotropic compression of the sparse sample in stages at `prepare.friction`
//! (0, the paper's frictionless compression §3, unless set), then the proof that the packing is
//! at rest. Its rooms: `quench` (the gas compressed to jamming), `stages` (the stage list and
//! running it), `segment` (one segment of a stage under the servo) and `hold` (the proof of rest).

mod hold;
mod quench;
mod segment;
mod stages;

pub use hold::HOLDS_AT_MOST;
pub use stages::{stage_list, Stage};

use super::{physics, Checkpoints, Reading};
use crate::config::{Config, PrepareMethod};
use crate::console::Tick;
use crate::engine::{EngineSpec, Fire, PhaseSplit, PhaseTimes, Physics, State, Sums};
use crate::measure;
use crate::records::{PrepareInfo, PrepareProgress};
use anyhow::Result;
use hold::{hold, not_at_rest};
use quench::{quench, quench_progress};
use stages::run_stages;
use std::time::Instant;

fn mean_stress(r: &Reading) -> f64 {
    measure::mean(measure::diag(&measure::stress(&r.sums, &r.cell)))
}

/// Where a preparation starts: the sparse grid, or a checkpoint.
pub enum Start<'a> {
    Fresh(&'a State),
    Resume(Box<(State, PrepareProgress)>),
}

/// Where a preparation's lines go: its log, and the progress of its phases.
type Say<'a> = (&'a dyn Fn(&str), &'a dyn Fn(&Tick));

/// Isotropic compression to `prepare.pressure` in stages at `prepare.friction`, from the sparse
/// grid or a checkpoint (writing checkpoints to `checkpoint` if given), then the proof that the
/// packing is at rest (a hold at a fixed cell); telling `progress` where each phase (the quench,
/// each stage, the hold) stands.
pub fn prepare(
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
