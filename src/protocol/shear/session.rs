//! The shear as an object that is advanced: `Session`.

use super::open::open_batch;
use super::run::RunState;
use super::segment::{next_boundary, restart, segment, Segment};
use super::{check_batch, Clock, ShearResult, ShearRun};
use crate::engine::{EngineSpec, PhaseSplit, PhaseTimes, Physics, State};
use crate::error::{Class, ResultExt};
use crate::protocol::paths::Loading;
use crate::protocol::program::Until;
use crate::protocol::{shear_physics, Pipeline};
use crate::records::{Row, StageMark};
use anyhow::Result;
use std::time::Instant;

/// A shear under way: its runs (the systems of one batch), advanced in pieces. See the module
/// `protocol::shear` for its life cycle.
pub struct Session<'a> {
    spec: EngineSpec,
    phys: Physics,
    interval: u32,
    runs: Vec<RunState<'a>>,
    /// The run of each system of the current batch.
    live: Vec<usize>,
    /// The batch between two restart boundaries (None once every run has reached its end).
    pipe: Option<Pipeline>,
    /// The restart boundary the current batch runs to.
    boundary: u64,
    step0: u64,
    clock: Clock,
    /// Where the engines' time went, over every batch of the session (engines that time it).
    times: Option<PhaseTimes>,
}

impl<'a> Session<'a> {
    /// Open `runs` (each from its sample or its checkpoint) as one batch on `spec`. A fresh
    /// run's first snapshot (the sample) is taken here.
    pub fn open(spec: &EngineSpec, runs: Vec<ShearRun<'a>>, log: &dyn Fn(&str)) -> Result<Self> {
        let Some(cfg0) = runs.first().map(|r| r.cfg) else {
            return Err(anyhow::anyhow!("a shear session needs a run")).class(Class::BadInput);
        };
        let step0 = check_batch(&runs)?;
        let (phys, interval) = (shear_physics(cfg0), cfg0.run.servo_interval);
        let (mut batch, mut runs) = open_batch(spec, runs, phys, log)?;
        if step0 == 0 {
            // A fresh run's first snapshot is of the sample (a resumed run has taken it).
            for (s, r) in runs.iter_mut().enumerate() {
                r.snapshot(batch.as_mut(), s, 0)?;
            }
        }
        let clock = Clock {
            info: batch.info(),
            started: Instant::now(),
        };
        let mut session = Session {
            spec: spec.clone(),
            phys,
            interval,
            live: (0..runs.len()).collect(),
            runs,
            pipe: None,
            boundary: 0,
            step0,
            clock,
            times: None,
        };
        session.begin(batch, step0);
        Ok(session)
    }

    /// The batch from `step` to the next restart boundary.
    fn begin(&mut self, batch: Box<dyn crate::engine::Batch>, step: u64) {
        let pipe = Pipeline::new(batch, step);
        for &r in &self.live {
            let run = &mut self.runs[r];
            run.systems_in_engine = run.systems_in_engine.max(pipe.batch.systems_in_engine());
        }
        self.boundary = next_boundary(step);
        self.pipe = Some(pipe);
    }

    /// Advance every run until `until` is met at one of its series rows (the row where it is
    /// met is the last one taken) or the run reaches its end; the rows taken meanwhile, per
    /// run (their dilatancy index is NaN: it needs the rows ahead; sinks and results have it).
    /// Advancing in pieces gives the rows, outputs and checkpoints of one advance. A session of
    /// several runs advances only to `Until::End`.
    pub fn advance(&mut self, until: &Until) -> Result<Vec<Vec<Row>>> {
        if self.runs.len() > 1 && *until != Until::End {
            return Err(anyhow::anyhow!(
                "a shear of several runs advances to its end only; stop a run alone"
            ))
            .class(Class::BadInput);
        }
        for r in &mut self.runs {
            r.set_until(*until);
        }
        while let Some(pipe) = self.pipe.as_mut() {
            let span = (self.interval, self.boundary);
            match segment(pipe, &mut self.runs, &self.live, span, &self.clock)? {
                Segment::Paused => break,
                Segment::Done => self.restart()?,
            }
        }
        Ok(self
            .runs
            .iter_mut()
            .map(|r| std::mem::take(&mut r.taken))
            .collect())
    }

    /// A restart boundary: runs at their end finish, the others are checkpointed when due and
    /// the batch reopened from their states; a stop asked for by a signal ends here (exit 5).
    fn restart(&mut self) -> Result<()> {
        let Some(mut pipe) = self.pipe.take() else {
            return Ok(());
        };
        let step = pipe.submitted();
        let (going, states) = restart(&mut pipe, &mut self.runs, &self.live, &self.clock)?;
        self.times = PhaseTimes::add(self.times.take(), pipe.batch.phase_times());
        if going.is_empty() {
            return Ok(());
        }
        crate::protocol::stop_if_asked("shear", step)?;
        self.live = going;
        drop(pipe);
        let batch = self
            .spec
            .create_batch(&states.iter().collect::<Vec<_>>(), self.phys)?;
        self.begin(batch, step);
        Ok(())
    }

    /// Go on along `loading` (every run) from the next interval: the servo steers that interval
    /// by the newest reading already. `stage` (counted from 1) labels the rows from here on; a
    /// new stage begins at the newest reading (where its `Steps` and peak are counted from).
    pub fn set_path(&mut self, loading: Loading, stage: u64) {
        for r in &mut self.runs {
            r.set_loading(loading);
            r.begin_stage(stage);
        }
    }

    /// End the runs at step `steps` instead of `shear.max_axial_strain` (`u64::MAX`: no end
    /// of their own; a program's stages end it, through `finish`).
    pub fn set_end(&mut self, steps: u64) {
        for r in &mut self.runs {
            r.total_steps = steps;
        }
    }

    /// Pause the runs where |ε1| reaches `eps1` whatever the `until` of an advance (a
    /// program's guard against a stage that never stops, e.g. a sample that liquefies).
    pub fn set_strain_limit(&mut self, eps1: f64) {
        for r in &mut self.runs {
            r.strain_limit = eps1;
        }
    }

    /// Whether a run has paused at its strain limit (`set_strain_limit`), not at its `until`.
    pub fn at_strain_limit(&self) -> bool {
        self.runs.iter().any(|r| r.at_limit)
    }

    /// Whether every run has reached its end.
    pub fn ended(&self) -> bool {
        self.runs.iter().all(|r| r.result.is_some())
    }

    /// The stage under way of run `run` and where it began.
    pub fn stage(&self, run: usize) -> &StageMark {
        self.runs[run].mark()
    }

    /// The state of run `run` now (its newest interval queued, perhaps not yet read): taking it
    /// leaves the run exactly as it would have gone.
    pub fn state(&mut self, run: usize) -> Result<State> {
        let s = self.live.iter().position(|&r| r == run);
        match (self.pipe.as_mut(), s) {
            (Some(pipe), Some(s)) => pipe.batch.state(s),
            _ => Err(anyhow::anyhow!("shear run {run} has ended")),
        }
    }

    /// Checkpoint run `run` at `state` (its `state(run)` now) where its outputs say, its stages
    /// marked done: a `probes` program's shared state (`program::run_program`).
    pub fn checkpoint_done(&mut self, run: usize, state: &State) -> Result<()> {
        let wall = self.clock.wall(&self.runs[run]);
        self.runs[run].save_done(state, wall)
    }

    /// End the session: each run that has not reached its end ends at its newest row (the
    /// intervals in flight past it are dropped). Every run's rows and summary; with
    /// `--verbose`, where the engines' time went goes to `log`.
    pub fn finish(mut self, log: &dyn Fn(&str)) -> Result<Vec<ShearResult>> {
        if let Some(pipe) = self.pipe.as_mut() {
            let bpp = pipe.batch.bytes_per_particle();
            for &r in &self.live {
                let run = &mut self.runs[r];
                if run.result.is_none() {
                    let wall = self.clock.wall(run);
                    run.finish(&self.clock.info, bpp, wall)?;
                }
            }
            self.times = PhaseTimes::add(self.times.take(), pipe.batch.phase_times());
        }
        let step = self.runs.iter().map(|r| r.step).max().unwrap_or(self.step0);
        if let Some(t) = self.times.filter(|_| crate::console::verbose()) {
            let names: Vec<&str> = self.runs.iter().map(|r| r.name.as_str()).collect();
            log(&format!(
                "shear {}: {} over {} steps",
                names.join("+"),
                PhaseSplit::per_step(t, step - self.step0).line(),
                step - self.step0
            ));
        }
        self.runs
            .into_iter()
            .map(|r| {
                r.result
                    .ok_or_else(|| anyhow::anyhow!("shear {}: the run did not finish", r.name))
            })
            .collect()
    }
}
