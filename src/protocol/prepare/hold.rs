//! The proof of rest: a hold at a fixed cell under the paper's dynamics.

use super::{log_split, mean_stress, preparation_physics, Say};
use crate::config::Config;
use crate::console::Tick;
use crate::engine::{EngineInfo, EngineSpec, Physics, State, Want};
use crate::measure;
use crate::protocol::Reading;
use anyhow::Result;

/// Holds a preparation may take: a hold that finds the packing moving (its mean stress changes
/// by more than `prepare.hold_tolerance`) is followed by a new minimisation from the held state,
/// and the preparation fails only at the `HOLDS_AT_MOST`-th such hold.
pub const HOLDS_AT_MOST: u32 = 4;

/// The most work a block of the hold takes between two looks at the stop flag, in sphere-steps
/// (one sphere for one step): about 2.5 s on one core (1 ms a step at 8000 spheres), so a stop is
/// answered within `stop::GRACE` at any size (2500 steps at 8000 spheres, 39 at 512 000). Sized in
/// steps, never in seconds: where a stopped hold ends changes no result (it starts again from the
/// stages' checkpoint), and `advance(a)` then `advance(b)` is `advance(a + b)` to the bit.
const BLOCK_SPHERE_STEPS: u64 = 20_000_000;

/// The most steps a block of the hold takes (a small packing's blocks, each a progress tick).
const BLOCK_STEPS_AT_MOST: u64 = 5_000;

/// The steps of the hold's next block, with `left` steps to go at `n` spheres.
fn block_steps(left: u64, n: usize) -> u32 {
    let work = (BLOCK_SPHERE_STEPS / n.max(1) as u64).clamp(1, BLOCK_STEPS_AT_MOST);
    left.min(work) as u32
}

/// What the hold found: the newest reading, the relative change of the mean stress and the
/// unbalanced force at its end (0 and None without a hold), whether the packing moved, and the
/// engine's description.
pub(super) struct Hold {
    pub(super) last: Reading,
    pub(super) change: f64,
    pub(super) unbalanced: Option<f64>,
    pub(super) moving: bool,
    pub(super) info: Option<EngineInfo>,
}

/// The preparation's failure after `holds` holds that found the packing moving.
pub(super) fn not_at_rest(cfg: &Config, change: f64, holds: u32) -> Result<()> {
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
pub(super) fn hold(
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
        let k = block_steps(left, n);
        engine.advance(k, [0.0; 3])?;
        left -= k as u64;
        let step = p.hold_steps - left;
        // The reading waits for the block (a GPU's queue would otherwise run ahead of the stop).
        engine.request_sums(Want::Stress)?;
        let (sums, cell) = engine.take_sums()?;
        let now = mean_stress(&Reading { step, sums, cell });
        progress(&Tick {
            phase: "prepare hold".into(),
            fraction: Some(step as f64 / p.hold_steps as f64),
            step,
            detail: format!("{detail}, now {:.2} kPa", now / 1e3),
        });
        // A stopped hold starts again from the checkpoint at the end of the stages.
        crate::protocol::stop_if_asked("prepare (hold)", p.hold_steps - left)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hold_block_is_sized_in_sphere_steps_and_ends_on_the_hold() {
        // A stop waits for one block: at 512 000 spheres a 10 000-step block was minutes.
        assert_eq!(block_steps(20_000, 512_000), 39);
        assert_eq!(block_steps(20_000, 8000), 2500);
        assert_eq!(block_steps(20_000, 1000), 5000);
        // Never past the hold's end, and at least one step however large the packing.
        assert_eq!(block_steps(7, 1000), 7);
        assert_eq!(block_steps(20_000, 100_000_000), 1);
    }
}
