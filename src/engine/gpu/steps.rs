//! Recording and submitting work: the parameter block of a step, the steps of an `advance` (up to
//! `MAX_STEPS` a submit, the rebuild chain only on decision steps), and the builds and evaluations
//! between steps.

use super::buffers::{df, df4, AUX_SLOT, FIX, MAX_STEPS};
use super::layout::{Status, StepParams, SysStep};
use super::record::Recorder;
use super::shared::{MODE_DECIDE, MODE_GUARD, MODE_IDLE};
use super::{cell_counts, forces, integrate, neighbours, GpuEngine};
use crate::cell::Cell;
use anyhow::Result;
use std::sync::atomic::Ordering::Relaxed;

impl GpuEngine {
    /// Evaluate the contacts of the current state with a zero-length step, which leaves the springs
    /// as they are, so that a fresh engine's sums describe its state (as `CpuEngine::new` does).
    pub(super) fn evaluate_now(&mut self) {
        let mut p = self.params(&self.zero_rates(), false);
        for q in &mut p.sys {
            q.dt = 0.0;
        }
        self.submit_aux(&p, forces::record);
    }

    pub(super) fn zero_rates(&self) -> Vec<[f64; 3]> {
        vec![[0.0; 3]; self.nsys()]
    }

    /// Record and submit one pass of `record` between steps, with `p` in the auxiliary slot.
    pub(super) fn submit_aux(&self, p: &StepParams, record: impl FnOnce(&mut Recorder)) {
        self.write_params(AUX_SLOT, p);
        self.submit_pass(|r| {
            r.params(AUX_SLOT);
            record(r);
        });
    }

    /// Record one compute pass with `record` into `enc`.
    pub(super) fn record_pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        record: impl FnOnce(&mut Recorder),
    ) {
        if let Some(t) = &self.timing {
            // Stamps that cannot be read are lost times, not a failed step.
            let _ = t.before_pass(&self.ctx);
        }
        let mut pass = enc.begin_compute_pass(&Default::default());
        let stamps = self.timing.as_ref().map(|t| t.begin(&mut pass));
        let mut r = Recorder {
            pass: &mut pass,
            ctx: &self.ctx,
            kernels: &self.kernels,
            b: &self.b,
            dispatches: 0,
            fire: self.phys.fire.is_some(),
            stamps,
        };
        r.begin();
        record(&mut r);
        self.dispatches.fetch_add(r.dispatches, Relaxed);
        let stamps = r.stamps.take();
        drop(pass);
        if let (Some(t), Some(s)) = (&self.timing, stamps) {
            t.end(&self.ctx, enc, s);
        }
    }

    /// Record one compute pass with `record` and submit it.
    pub(super) fn submit_pass(&self, record: impl FnOnce(&mut Recorder)) {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.record_pass(&mut enc, record);
        self.ctx.queue.submit([enc.finish()]);
        self.submits.fetch_add(1, Relaxed);
        self.state_submits.fetch_add(1, Relaxed);
    }

    /// The parameter block of a step at the current cells: every system not stopped runs
    /// (`mode` MODE_IDLE until `set_decision` says otherwise).
    pub(super) fn params(&self, rates: &[[f64; 3]], count_step: bool) -> StepParams {
        let mut p = StepParams::default();
        self.b.lay.fill(&mut p);
        p.nsys = self.nsys() as u32;
        for (s, sy) in self.sys.iter().enumerate() {
            let dt = sy.phys.dt;
            let l = sy.cell.length;
            let q = &mut p.sys[s];
            (q.l_hi, q.l_lo) = df4(l);
            for k in 0..3 {
                q.rate[k] = rates[s][k] as f32;
                q.drift[k] = (FIX / (l[k] + 0.5 * dt * rates[s][k])) as f32;
            }
            let cutoff = 2.0 * sy.max_radius + self.phys.skin;
            q.nc = cell_counts(l, cutoff, self.b.lay.ncell_cap);
            q.cutoff = cutoff as f32;
            q.mu = sy.friction as f32;
            q.running = sy.active as u32;
            q.mode = MODE_IDLE;
            q.dt = dt as f32;
        }
        p.count_step = count_step as u32;
        let law = &self.phys.law;
        (p.normal_model, p.normal_k) = law.normal.gpu();
        (p.tangential_model, p.tangential_k) = law.tangential.gpu();
        (p.damping_model, p.damping_k) = law.damping.gpu();
        p.roll = law.rolling.map_or([0.0; 4], |r| r.gpu());
        (p.skin_hi, p.skin_lo) = df(self.phys.skin);
        p.skin = self.phys.skin as f32;
        if let Some(f) = self.phys.fire {
            p.fire = 1;
            p.fire_alpha0 = f.alpha_start as f32;
            p.fire_falpha = f.f_alpha as f32;
            p.fire_nmin = f.n_min;
        }
        p
    }

    /// A system with the time step `dt` decides on a rebuild over `horizon` steps (else: the
    /// guard alone).
    pub(super) fn set_decision(
        q: &mut SysStep,
        dt: f64,
        horizon: Option<u32>,
        l: [f64; 3],
        rate: [f64; 3],
    ) {
        let h = horizon.unwrap_or(1);
        q.mode = if horizon.is_some() {
            MODE_DECIDE
        } else {
            MODE_GUARD
        };
        q.horizon = (h as f64 * dt) as f32;
        q.strain_ahead = crate::engine::strain_ahead(rate, l, h, dt) as f32;
    }

    pub(super) fn write_params(&self, slot: usize, p: &StepParams) {
        let off = slot as u64 * self.ctx.uniform_stride();
        self.ctx
            .queue
            .write_buffer(&self.b.step, off, bytemuck::bytes_of(p));
    }

    /// Set the status word `force_rebuild` of the systems in `which`.
    pub(super) fn force_rebuild(&self, which: &[bool]) {
        let size = std::mem::size_of::<Status>() as u64;
        let at = std::mem::offset_of!(Status, force_rebuild) as u64;
        for (s, &on) in which.iter().enumerate() {
            if on {
                self.ctx.queue.write_buffer(
                    &self.b.status,
                    s as u64 * size + at,
                    bytemuck::bytes_of(&1u32),
                );
            }
        }
    }

    /// Record and submit a build between steps of the systems in `which` (at open, after a
    /// halt, or on request); it rebuilds those whose `force_rebuild` is set and leaves the
    /// others untouched.
    pub(super) fn build_now(&mut self, which: &[bool]) {
        let mut p = self.params(&self.zero_rates(), false);
        for (s, &on) in which.iter().enumerate() {
            let q = &mut p.sys[s];
            q.running = on as u32;
            if on {
                let sy = &self.sys[s];
                let h = Some(sy.schedule.interval());
                Self::set_decision(q, sy.phys.dt, h, sy.cell.length, [0.0; 3]);
            }
        }
        self.submit_aux(&p, neighbours::record_build);
    }

    pub(super) fn submit_steps(&mut self, steps: u32, rates: &[[f64; 3]]) -> Result<()> {
        for (sy, rate) in self.sys.iter().zip(rates).filter(|(s, _)| s.active) {
            let dt = sy.phys.dt;
            let end: [f64; 3] =
                std::array::from_fn(|k| sy.cell.length[k] + steps as f64 * dt * rate[k]);
            Cell { length: end }.check_images(sy.max_radius)?;
        }
        let stride = self.ctx.uniform_stride() as usize;
        let mut left = steps as usize;
        while left > 0 {
            let m = left.min(MAX_STEPS);
            let mut bytes = vec![0u8; m * stride];
            let mut decide = vec![false; m];
            for (i, d) in decide.iter_mut().enumerate() {
                let mut p = self.params(rates, true);
                for s in 0..self.nsys() {
                    if !self.sys[s].active {
                        continue;
                    }
                    let horizon = if std::mem::take(&mut self.sys[s].replaying) {
                        None
                    } else {
                        self.sys[s].schedule.step()
                    };
                    *d |= horizon.is_some();
                    let (l, dt) = (self.sys[s].cell.length, self.sys[s].phys.dt);
                    Self::set_decision(&mut p.sys[s], dt, horizon, l, rates[s]);
                }
                bytes[i * stride..i * stride + std::mem::size_of::<StepParams>()]
                    .copy_from_slice(bytemuck::bytes_of(&p));
                for (s, sy) in self.sys.iter_mut().enumerate() {
                    if sy.active {
                        for k in 0..3 {
                            sy.cell.length[k] += sy.phys.dt * rates[s][k];
                        }
                    }
                }
            }
            self.ctx.queue.write_buffer(&self.b.step, 0, &bytes);
            if let Some(t) = &self.timing {
                t.count_steps(m as u64);
            }
            self.submit_pass(|r| {
                for (i, &d) in decide.iter().enumerate() {
                    r.params(i);
                    // Only a decision step can rebuild, so only there is the chain recorded;
                    // between decisions nb_decide is the guard.
                    if d {
                        neighbours::record_build(r);
                    } else {
                        neighbours::record_guard(r);
                    }
                    forces::record(r);
                    integrate::record(r);
                }
            });
            left -= m;
        }
        Ok(())
    }
}
