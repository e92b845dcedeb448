//! The quench: the loose grid, a gas, compressed at a fixed strain rate to just past jamming.

use super::{damped_physics, log_split, mean_stress, Say};
use crate::config::Config;
use crate::console::Tick;
use crate::engine::{Each, EngineSpec, PhaseTimes, State, Want};
use crate::measure;
use crate::protocol::{log_engine, one, Checkpoints, Pipeline, Reading, RESTART_EVERY};
use crate::records::PrepareProgress;
use anyhow::Result;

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
        detail: format!("e {now:.4} → {target}, p {:.1} kPa", p / 1e3),
    }
}

/// The progress of a preparation `steps` into its quench (`quenching`: still in it, else just
/// after it), at `reading`.
pub(super) fn quench_progress(
    steps: u64,
    reading: Reading,
    quenching: bool,
    wall: f64,
) -> PrepareProgress {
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
pub(super) fn quench(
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
        crate::protocol::stop_if_asked("prepare (quench)", steps)?;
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
