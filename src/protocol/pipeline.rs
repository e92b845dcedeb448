//! The readback pipeline: the one driver of a batch's readbacks, for every phase.

use crate::cell::Cell;
use crate::engine::{Batch, Sums, Want};
use anyhow::Result;
use std::collections::VecDeque;

/// Largest overlap, relative to the smaller radius, before a run is declared blown up.
const BLOW_UP_OVERLAP: f64 = 0.25;

/// What a blow-up's message names as its cure where the phase does not say better.
const CURE: &str =
    "the time step (run.dt) is too large for the stiffness or the servo is too aggressive";

/// Stop a run that has gone unphysical, with a message that names the cause and `cure`.
fn check_sane(s: &Sums, cure: &str) -> Result<()> {
    if !s.max_overlap_ratio.is_finite() || s.max_overlap_ratio > BLOW_UP_OVERLAP {
        physical!(
            "the run blew up: an overlap reached {:.3} of a radius (limit {BLOW_UP_OVERLAP}); {cure}",
            s.max_overlap_ratio
        );
    }
    Ok(())
}

/// The stop of a run `step` steps in, between restart boundaries (exit 5).
fn overdue(step: u64) -> anyhow::Error {
    let sig = crate::stop::requested().map_or("a signal", crate::stop::signal_name);
    crate::error::tag(
        anyhow::anyhow!(
            "stopped by {sig} at step {step}: its next restart boundary was more than {} s away; \
             run it again with --resume to go on from its last checkpoint (from the start where \
             it has none)",
            crate::stop::GRACE.as_secs()
        ),
        crate::error::Class::Interrupted,
    )
}

/// A sums readback and the step count and cell it belongs to.
#[derive(Clone)]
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
    /// The cure a blow-up's message names (`with_cure`).
    cure: String,
}

/// One reading per system of a batch (None for a stopped system).
pub type Readings = Vec<Option<Reading>>;

impl Pipeline {
    /// A pipeline over `batch` whose step count starts at `submitted` (0, or the step of a run
    /// reopened at a restart boundary). A one-system batch is read through [`one`].
    pub fn new(batch: Box<dyn Batch>, submitted: u64) -> Self {
        Pipeline {
            batch,
            inflight: VecDeque::new(),
            submitted,
            cure: CURE.to_string(),
        }
    }

    /// Name `cure` in the message of a blow-up (a phase whose usual cause is its own setting).
    pub fn with_cure(mut self, cure: String) -> Self {
        self.cure = cure;
        self
    }

    /// Steps queued so far.
    pub fn submitted(&self) -> u64 {
        self.submitted
    }

    /// Queue `steps` with system `s` at `rates[s]` and the reading `want` after them; once two
    /// readbacks are in flight, take the oldest and return it. A stop that has waited too long
    /// for the next restart boundary (`stop::overdue`) ends the run here, an `Interrupted` error.
    pub fn push(&mut self, steps: u32, rates: &[[f64; 3]], want: Want) -> Result<Option<Readings>> {
        if crate::stop::overdue() {
            return Err(overdue(self.submitted));
        }
        self.batch.advance(steps, rates)?;
        self.batch.request_sums(want)?;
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
                    check_sane(&sums, &self.cure)?;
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
}

/// The reading of a one-system batch from `push`, `pop` or `drain`: `one(pipe.pop()?)?`.
pub fn one(r: Option<Readings>) -> Result<Option<Reading>> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::engine::EngineSpec;

    /// A batch of `systems` copies of a small sample on the CPU.
    fn pipeline(systems: usize) -> Pipeline {
        let cfg = Config::from_toml("", &["sample.particles=64".into()]).unwrap();
        let s = crate::sample::generate(&cfg);
        let phys = super::super::physics(&cfg, 0.0);
        let states = vec![&s; systems];
        Pipeline::new(EngineSpec::cpu(1).create_batch(&states, phys).unwrap(), 0)
    }

    #[test]
    fn readings_come_one_interval_late_with_their_step() {
        let mut pipe = pipeline(1);
        assert!(pipe.push(10, &[[0.0; 3]], Want::Servo).unwrap().is_none());
        let r = one(pipe.push(5, &[[0.0; 3]], Want::Full).unwrap())
            .unwrap()
            .unwrap();
        assert_eq!((r.step, pipe.submitted()), (10, 15));
        let last = one(pipe.drain().unwrap()).unwrap().unwrap();
        assert_eq!(last.step, 15);
        assert!(pipe.pop().unwrap().is_none() && pipe.drain().unwrap().is_none());
    }

    #[test]
    fn a_step_count_can_start_at_a_restart_boundary() {
        let mut pipe = pipeline(1);
        pipe = Pipeline::new(pipe.batch, 20_000);
        pipe.push(10, &[[0.0; 3]], Want::Servo).unwrap();
        assert_eq!(one(pipe.drain().unwrap()).unwrap().unwrap().step, 20_010);
    }

    #[test]
    fn a_blow_up_names_the_phase_s_cure() {
        let s = Sums {
            max_overlap_ratio: 0.3,
            ..Sums::default()
        };
        let e = check_sane(&s, "lower prepare.compression_rate").unwrap_err();
        assert_eq!(crate::error::class_of(&e).exit_code(), 4);
        assert!(format!("{e:#}")
            .contains("0.300 of a radius (limit 0.25); lower prepare.compression_rate"));
        assert!(check_sane(&Sums::default(), CURE).is_ok());
    }

    #[test]
    fn the_one_system_view_refuses_a_batch_of_two() {
        let mut pipe = pipeline(2);
        let rates = [[0.0; 3]; 2];
        pipe.push(10, &rates, Want::Servo).unwrap();
        let both = pipe.push(10, &rates, Want::Servo).unwrap().unwrap();
        assert_eq!(both.len(), 2);
        assert!(one(Some(both)).is_err());
        assert!(one(None).unwrap().is_none());
    }
}
