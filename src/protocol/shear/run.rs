//! One run of a shear batch: its servo, rows, statistics and outputs, and its fresh start.

use super::{shear_gains, total_steps, ShearOutputs, ShearResult, Snapshots, SERVO_MEASURED_FROM};
use crate::cell::Cell;
use crate::config::Config;
use crate::console::Tick;
use crate::engine::{Batch, EngineInfo, State, Sums};
use crate::measure::micro::{self, Micro};
use crate::measure::Invariants;
use crate::measure::{self, Reference};
use crate::protocol::paths::Loading;
use crate::protocol::program::Until;
use crate::protocol::{Checkpoints, Reading};
use crate::records::{self, Held, Row, ShearProgress, StageMark, StressPath, Summary};
use crate::servo::{Axis, Servo};
use anyhow::Result;

/// One run of `shear_batch`: its servo, rows, statistics and outputs.
pub(super) struct RunState<'a> {
    cfg: &'a Config,
    pub(super) path: StressPath,
    /// What the user is told the run is (`program::run_name`).
    pub(super) name: String,
    progress: &'a dyn Fn(&Tick),
    sink: &'a mut dyn FnMut(&Row) -> Result<()>,
    snapshots: Option<Snapshots<'a>>,
    ckpt: Checkpoints<'a>,
    /// Rows on either side of the dilatancy window.
    half: usize,
    pub(super) total_steps: u64,
    /// Steps between two series rows.
    per_output: u64,
    pub(super) reference: Reference,
    /// The leg under way (axes and settings), and the cell's volume at the start of shear (m³)
    /// its `volume` axes hold.
    loading: Loading,
    v0: f64,
    /// Where the current `advance` stops, and whether this run has got there.
    until: Until,
    pub(super) paused: bool,
    /// |ε1| at which the run pauses whatever its `until` (–), and whether it has so paused.
    pub(super) strain_limit: f64,
    pub(super) at_limit: bool,
    /// The newest reading, which the servo steers the next interval by (`steer`): kept until
    /// the next interval is queued, so that a new leg set in between already steers it.
    pending: Option<Pending>,
    /// Rows taken since the current `advance` began (what it returns).
    pub(super) taken: Vec<Row>,
    servo: Servo,
    /// The run's constants and running statistics (its step, rate, integral, rows and
    /// `emitted` live in the fields below while it runs).
    st: ShearProgress,
    rows: Vec<Row>,
    emitted: usize,
    /// Rates of the next interval (m/s).
    pub(super) rate: [f64; 3],
    /// Step of the newest reading taken.
    pub(super) step: u64,
    pub(super) wall_before: f64,
    pub(super) systems_in_engine: usize,
    pub(super) result: Option<ShearResult>,
    /// The shear's contact law, for the micromechanical readings of the row states.
    law: crate::contact::ContactLaw,
    /// Micromechanical readings of rows queued but not yet taken, oldest first, by step.
    micro: std::collections::VecDeque<(u64, Micro)>,
    /// The progress block at the run's end, kept by `finish` until its state is downloaded
    /// (`keep_end_state`).
    end: Option<ShearProgress>,
}

impl<'a> RunState<'a> {
    /// A run on system `s` of `batch`, made from `state`: fresh (its first reading taken here)
    /// or `resumed` from a checkpoint's progress.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        cfg: &'a Config,
        path: StressPath,
        progress: &'a dyn Fn(&Tick),
        outputs: ShearOutputs<'a>,
        state: &State,
        resumed: Option<ShearProgress>,
        batch: &mut dyn Batch,
        s: usize,
    ) -> Result<Self> {
        let sh = &cfg.shear;
        let (_, first) = crate::protocol::program::first_loading(cfg, path)?;
        // A resumed run goes on along the leg its checkpoint names, where its driver changed it.
        let loading = resumed.as_ref().and_then(|st| st.loading).unwrap_or(first);
        let dt = cfg.run.dt;
        let n = state.len();
        let law = crate::protocol::shear_physics(cfg).law;
        let (st, rows, pending) = match resumed {
            Some(st) => {
                let rows = st.rows()?;
                (st, rows, None)
            }
            None => {
                let (st, mut rows, pending) = fresh(path, state, batch, s)?;
                let m = micro::micro(&batch.network(s)?, &law);
                rows[0] = rows[0].clone().with_micro(&m);
                (st, rows, Some(pending))
            }
        };
        let ShearOutputs {
            sink,
            snapshots,
            checkpoint,
        } = outputs;
        Ok(RunState {
            cfg,
            path,
            name: crate::protocol::program::run_name(cfg, path),
            progress,
            sink,
            snapshots,
            ckpt: Checkpoints::new(checkpoint, cfg.run.checkpoint_minutes),
            half: (sh.di_half_window / sh.output_interval).round() as usize,
            total_steps: total_steps(cfg),
            per_output: ((sh.output_interval / sh.strain_per_step).round() as u64).max(1),
            reference: Reference {
                length0: st.length0,
                solid_volume: st.solid_volume,
                particles: n,
            },
            loading,
            v0: st.length0.iter().product(),
            until: Until::End,
            paused: false,
            strain_limit: f64::INFINITY,
            at_limit: false,
            pending,
            taken: Vec::new(),
            servo: Servo::new(shear_gains(dt), st.length0).with_integral(st.integral),
            rows,
            emitted: st.emitted,
            rate: st.rate,
            step: st.step,
            wall_before: st.wall_seconds,
            systems_in_engine: 1,
            result: None,
            law,
            micro: Default::default(),
            end: None,
            st,
        })
    }

    /// Whether `step` gives a series row (and so needs a full reduction).
    pub(super) fn is_row(&self, step: u64) -> bool {
        step.is_multiple_of(self.per_output) || step == self.total_steps
    }

    /// The longest interval from `submitted` this run allows: at most `interval` steps, never
    /// past its next output row, the restart `boundary` or its end (None once at either).
    pub(super) fn interval_from(
        &self,
        submitted: u64,
        boundary: u64,
        interval: u32,
    ) -> Option<u64> {
        let end = boundary.min(self.total_steps);
        (submitted < end && !self.paused).then(|| {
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
    pub(super) fn snapshot(&mut self, batch: &mut dyn Batch, s: usize, at: u64) -> Result<()> {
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

    /// The micromechanical reading of the row at `at` (system `s`, right after the interval
    /// that ends there, like `snapshot`), kept until its row is taken. Every row gets one: the
    /// network is downloaded there (on a GPU one wait and one copy per row, 0.01 % of strain).
    pub(super) fn read_micro(&mut self, batch: &mut dyn Batch, s: usize, at: u64) -> Result<()> {
        if self.is_row(at) {
            let m = micro::micro(&batch.network(s)?, &self.law);
            self.micro.push_back((at, m));
        }
        Ok(())
    }

    /// Take the reading after an interval: a series row where one is due (where the run
    /// pauses if its `until` is met), and the reading kept for `steer`.
    pub(super) fn take(&mut self, reading: Reading) -> Result<()> {
        let dt = self.cfg.run.dt;
        let Reading { step, sums, cell } = reading;
        self.step = step;
        if self.is_row(step) {
            let mut row = Row::new(&self.reference, step, step as f64 * dt, &sums, &cell);
            while let Some((at, m)) = self.micro.pop_front() {
                if at == step {
                    row = row.with_micro(&m);
                    break;
                }
            }
            row.stage = self.st.mark.stage;
            let met = self.until.met(&row, &mut self.st.mark);
            let over = row.eps1.abs() >= self.strain_limit;
            self.paused |= met || over;
            self.at_limit |= over && !met;
            self.taken.push(row.clone());
            self.rows.push(row);
            let ready = self.rows.len().saturating_sub(self.half);
            self.emit(ready)?;
            self.tick(step);
        }
        self.pending = Some(Pending {
            sums,
            cell,
            first: false,
        });
        Ok(())
    }

    /// Set the servo's rates for the next interval from the newest reading (once per reading,
    /// right before the next interval is queued or the run is checkpointed), with the
    /// statistics of the leg's held stresses.
    pub(super) fn steer(&mut self) {
        let Some(Pending { sums, cell, first }) = self.pending.take() else {
            return;
        };
        let (interval, dt) = (self.cfg.run.servo_interval, self.cfg.run.dt);
        let sig_t = measure::stress(&sums, &cell);
        let sig = measure::diag(&sig_t);
        let targets = self.loading.targets(sig, self.v0);
        if !first {
            let length0 = self.st.length0;
            let eps1 = (length0[0] - cell.length[0]) / length0[0];
            if eps1.abs() >= SERVO_MEASURED_FROM {
                self.measure_held(sig, targets, cell.volume());
            }
            let p_mean = measure::mean(sig);
            let st = &mut self.st;
            st.offdiag = st.offdiag.max(measure::max_off_diagonal(&sig_t) / p_mean);
        }
        self.rate = self.servo.update(
            targets,
            sig,
            measure::stiffness(&sums, &cell),
            cell.length,
            interval,
            dt,
        );
    }

    /// Go on along `loading` from the next interval.
    pub(super) fn set_loading(&mut self, loading: Loading) {
        self.loading = loading;
    }

    /// Run until `until` (`Session::advance`).
    pub(super) fn set_until(&mut self, until: Until) {
        self.until = until;
        self.paused = false;
    }

    /// Label the rows from here on stage `stage`: a new stage begins at the newest reading.
    pub(super) fn begin_stage(&mut self, stage: u64) {
        if self.st.mark.stage != stage {
            self.st.mark = StageMark::begin(stage, self.step);
        }
    }

    /// The program stage under way and where it began.
    pub(super) fn mark(&self) -> &StageMark {
        &self.st.mark
    }

    /// Tell the progress where the run stands at its newest row, `step`.
    fn tick(&self, step: u64) {
        let row = self.rows.last().expect("a row");
        // A program's end is where its stages stop, not a step count: its stage instead.
        let program = self.cfg.program.is_some();
        let stage = match program {
            true => format!("stage {}, ", self.st.mark.stage),
            false => String::new(),
        };
        (self.progress)(&Tick {
            phase: format!("shear {}", self.name),
            fraction: (!program).then(|| step as f64 / self.total_steps as f64),
            step,
            detail: format!(
                "{stage}ε1 {:.2} %, σ1/σ3 (axes) {:.3}",
                100.0 * row.eps1,
                row.ratio
            ),
        });
    }

    /// The servo's deviations from its stress targets and the path's constraint errors, at a
    /// reading of principal stresses `sig` and cell volume `volume`.
    fn measure_held(&mut self, sig: [f64; 3], targets: [Axis; 3], volume: f64) {
        let st = &mut self.st;
        for (k, a) in targets.iter().enumerate() {
            if let Axis::Stress(target) = a {
                let d = (sig[k] - target).abs();
                st.dev_sum += d;
                st.dev_max = st.dev_max.max(d);
                st.dev_count += 1;
            }
        }
        let l = &self.loading;
        let def = &l.axes;
        st.held.add(
            def.measured_b(sig).zip(l.b).map(|(b, target)| b - target),
            def.holds_mean()
                .then(|| measure::mean(sig) / l.confining - 1.0),
            def.holds_volume().then(|| (self.v0 - volume) / self.v0),
        );
    }

    /// At a restart boundary: a checkpoint of the run at `state` when one is due. A run whose
    /// output lock was deleted or replaced stops here (`lock::check_held`).
    pub(super) fn boundary(&mut self, state: &State, wall: f64) -> Result<()> {
        crate::lock::check_held()?;
        self.steer();
        if self.ckpt.due() {
            let saved = ShearProgress {
                loading: self.driven_leg(),
                ..self.progress(wall)?
            };
            self.ckpt.save(self.cfg, "shear", &saved, state)?;
        }
        Ok(())
    }

    /// The run's progress now, for a checkpoint (its stage mark and leg as they stand).
    fn progress(&self, wall: f64) -> Result<ShearProgress> {
        Ok(ShearProgress {
            step: self.step,
            rate: self.rate,
            integral: self.servo.integral(),
            rows_csv: String::from_utf8(records::series_csv(&self.rows)?)?,
            emitted: self.emitted,
            wall_seconds: wall,
            ..self.st.clone()
        })
    }

    /// The leg under way where a driver changed it from the first (`ShearProgress::loading`).
    fn driven_leg(&self) -> Option<Loading> {
        (self.cfg.program.is_none() && self.st.mark.stage > 1).then_some(self.loading)
    }

    /// A checkpoint of the run at `state` now, its stages marked done (`StageMark::done`): the
    /// shared state a `probes` program's probes branch from, which `--resume` goes on from.
    pub(super) fn save_done(&mut self, state: &State, wall: f64) -> Result<()> {
        let mut mark = self.st.mark.clone();
        mark.done = true;
        let saved = ShearProgress {
            mark,
            ..self.progress(wall)?
        };
        self.ckpt.save(self.cfg, "shear", &saved, state)
    }

    /// The progress block a run going on past this one's end would checkpoint at the restart
    /// boundary there: its newest reading steered (`boundary`), its rows not yet final left
    /// unemitted. Its statistics are put back: the summary is that of a run that ends here (the
    /// servo and rates it steered are no one's once the run is done).
    fn end_progress(&mut self, wall: f64) -> Result<ShearProgress> {
        let st = self.st.clone();
        self.steer();
        let end = ShearProgress {
            loading: self.driven_leg(),
            ..self.progress(wall)?
        };
        self.st = st;
        Ok(end)
    }

    /// Whether the run keeps its end state: a one-path run that checkpoints, at its end.
    fn keeps_end(&self) -> bool {
        self.cfg.program.is_none() && self.ckpt.writes() && self.step >= self.total_steps
    }

    /// The run has finished at its end (`keeps_end`): its end state `state` (system's state at
    /// its last row) joins its result. Once; a run that keeps none is left as it is.
    pub(super) fn keep_end_state(&mut self, state: impl FnOnce() -> Result<State>) -> Result<()> {
        if let (Some(progress), Some(result)) = (self.end.take(), self.result.as_mut()) {
            result.end = Some(Box::new((state()?, progress)));
        }
        Ok(())
    }

    /// Whether the run's end state waits to be downloaded (`keep_end_state`).
    pub(super) fn wants_end_state(&self) -> bool {
        self.end.is_some()
    }

    /// The run is done: the rest of its rows are handed on and its result made.
    pub(super) fn finish(
        &mut self,
        info: &EngineInfo,
        bytes_per_particle: f64,
        wall: f64,
    ) -> Result<()> {
        if self.keeps_end() {
            self.end = Some(self.end_progress(wall)?);
        }
        let all = self.rows.len();
        self.emit(all)?;
        let rows = std::mem::take(&mut self.rows);
        // The one peak: of the principal ratio σI/σIII over the rows (`Invariants::peak`).
        let peak = Invariants::peak(rows.iter().map(Invariants::of_row));
        let end = Invariants::of_row(rows.last().unwrap());
        let st = &self.st;
        let (def, b) = (&self.loading.axes, self.loading.b);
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
            peak,
            end,
            held: Held::of(
                &st.held,
                b.filter(|_| def.holds_b()),
                def.holds_mean(),
                def.holds_volume(),
            ),
            kappa: crate::measure::stiffness_number(self.cfg),
            micro: micro::summary(&rows),
            stationarity: crate::measure::stationary::stationarity(&rows, peak.eps1),
            stages: Vec::new(),
            probes: Vec::new(),
        };
        self.result = Some(ShearResult {
            rows,
            summary,
            end: None,
        });
        Ok(())
    }
}

/// A reading kept for `steer`; `first` for the sample's own (no statistics taken of it).
struct Pending {
    sums: Sums,
    cell: Cell,
    first: bool,
}

/// The progress block, first row and first reading of a fresh run on system `s` of `batch`,
/// made from `state`: its reference state (the servo steers by the reading once its leg is set).
fn fresh(
    path: StressPath,
    state: &State,
    batch: &mut dyn Batch,
    s: usize,
) -> Result<(ShearProgress, Vec<Row>, Pending)> {
    let n = state.len();
    let sums = batch.sums(s)?;
    let cell = batch.cell(s);
    let reference = Reference {
        length0: state.cell.length,
        solid_volume: state.solid_volume(),
        particles: n,
    };
    let st = ShearProgress {
        path,
        step: 0,
        length0: state.cell.length,
        solid_volume: reference.solid_volume,
        e0: measure::void_ratio(&state.cell, reference.solid_volume),
        cn0: measure::coordination(sums.n_contacts, n),
        rate: [0.0; 3],
        integral: [0.0; 3],
        rows_csv: String::new(),
        emitted: 0,
        dev_sum: 0.0,
        dev_max: 0.0,
        dev_count: 0,
        offdiag: 0.0,
        wall_seconds: 0.0,
        held: Default::default(),
        mark: Default::default(),
        loading: None,
    };
    let row = Row::new(&reference, 0, 0.0, &sums, &cell);
    let first = Pending {
        sums,
        cell,
        first: true,
    };
    Ok((st, vec![row], first))
}
