//! One segment of a stage: the isotropic servo up to the stage's end or the next restart
//! boundary, and the stage's decisions on each reading.

use super::{Say, Stage};
use crate::config::{Config, PrepareMethod};
use crate::console::Tick;
use crate::engine::Want;
use crate::measure;
use crate::protocol::{one, Pipeline, Reading, RESTART_EVERY};
use crate::records::PrepareProgress;
use crate::servo::{Axis, Gains, Servo};
use anyhow::Result;

/// Proportional time constant of the isotropic servo (steps): no steady drive to follow, so a
/// proportional servo settles exactly; faster than the shear servo since frictionless packings are
/// softer than their affine stiffness suggests.
const PREPARE_TAU: f64 = 30.0;

/// Steps the FIRE polish at a fixed cell runs at least before it may end above a tenth of the
/// unbalanced tolerance.
const POLISH_STEPS: u64 = 5_000;

/// Steps between two progress lines of the isotropic compression.
const PREPARE_LOG_EVERY: u64 = 50_000;

/// One segment of a stage of isotropic stress control (a fraction of `prepare.pressure`, and
/// whether it must end at rest: unbalanced force within its tolerance), the engine stepping `dt`
/// (the servo's rates are per second), from `prog` until the stage is done (returns true) or the
/// next restart boundary (false); `prog` is left where it stopped.
#[allow(clippy::too_many_arguments)]
pub(super) fn stage_segment(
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
    let mut servo = stage_servo(cfg, prog);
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
        let rate = ctl.rate(&mut servo, &v, &last, interval, dt);
        // Never past the boundary, whatever the servo interval.
        let k = interval.min((boundary - pipe.submitted()) as u32);
        if let Some(r) = one(pipe.push(k, &[rate], Want::Servo)?)? {
            last = r;
        }
    };
    ctl.store(prog, pipe.submitted(), last);
    Ok(done)
}

/// The isotropic servo of a stage from `prog`'s cell: proportional at `PREPARE_TAU`.
fn stage_servo(cfg: &Config, prog: &PrepareProgress) -> Servo {
    let gains = Gains {
        tau: PREPARE_TAU,
        integral: 0.0,
        max_strain_per_step: cfg.prepare.max_strain_per_step,
    };
    // A proportional servo on stress axes keeps no state beyond its gains.
    Servo::new(gains, prog.cell.length)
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
    /// The cell's length rates for the next `interval` steps of `dt`: none while the cell is held,
    /// else the servo's toward the target on verdict `v` of the reading `last`.
    fn rate(
        &self,
        servo: &mut Servo,
        v: &Verdict,
        last: &Reading,
        interval: u32,
        dt: f64,
    ) -> [f64; 3] {
        if self.holding {
            [0.0; 3]
        } else {
            let k = measure::stiffness(&last.sums, &last.cell);
            servo.update(
                [Axis::Stress(self.target); 3],
                v.sig,
                k,
                last.cell.length,
                interval,
                dt,
            )
        }
    }

    /// Leave `prog` where the segment stopped: `steps` into the preparation, at the reading
    /// `last`.
    fn store(&self, prog: &mut PrepareProgress, steps: u64, last: Reading) {
        prog.steps = steps;
        prog.holding = self.holding;
        prog.polish_from = self.polish_from;
        prog.sums = last.sums;
        prog.cell = last.cell;
    }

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
                // Inside the progress line's own parentheses: none of its own.
                "p {:.1} kPa → {:.1} kPa, unbalanced {:.2e}, tolerance {:.1e}",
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
                "prepare: step {total}: σ = {:.2?} kPa (target {:.0} kPa), unbalanced {:.2e}, e = {:.4}, cn = {:.3}",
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
