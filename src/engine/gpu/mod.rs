//! GPU engine (wgpu + WGSL): the same dynamics as the f64 CPU reference with the data kept on the GPU.
//!
//! One `advance` records all its steps into one submit (up to `buffers::MAX_STEPS` per submit); each
//! step is: decide whether to rebuild (on the GPU, from the largest displacement and the affine strain
//! since the last build), rebuild through indirect dispatches whose workgroup counts the GPU sets (zero
//! when not rebuilding), contact forces, and the gather + kick + drift. Per step the host reads nothing;
//! `sums()` reduces on the GPU and reads back a few hundred bytes.
//!
//! One engine holds up to `MAX_SYSTEMS` independent systems of one size (`engine::Batch`): each has
//! its own share of every buffer, its own cell, rates, friction, list and rebuild decisions, and
//! every dispatch covers all of them (the system is the z index of the grid). A system's work is
//! laid out exactly as if it were alone, so its results are bit for bit those of the system alone.
//!
//! Readbacks are pipelined: `request_sums` records the reduction and the copy of its few hundred
//! bytes into a host-mappable buffer from a small pool, submits, and returns; `take_sums` waits for
//! that one submission only (not for steps queued after it). The protocol queues interval k + 1
//! before it reads the sums of interval k, so the device never waits for the host's servo.
//!
//! A neighbour-list overflow is detected on the GPU: the build halts the engine at the start of that
//! step with the old lists intact, and the next readback copies everything on the GPU into buffers
//! with more pair slots and replays the remaining steps, so no contact is ever dropped and nothing
//! is rounded on the way.

mod bin;
mod buffers;
mod device;
mod forces;
mod integrate;
mod neighbours;
mod record;
mod reduce;
mod shared;

use super::{Batch, ContactHistory, Engine, EngineInfo, ListSchedule, Physics, State, Sums};
use crate::cell::Cell;
use anyhow::{bail, Result};
use buffers::{
    df, df4, download, from_fixed, readback_buffer, readback_bytes, Body, Buffers, PartOut, Status,
    StepParams, SysStep, AUX_SLOT, CONTACT, FIX, JMASK, MAX_STEPS, MAX_SYSTEMS, N_TOTALS,
};
use device::Context;
use record::Recorder;
use shared::{MODE_DECIDE, MODE_GUARD, MODE_IDLE};
use std::collections::VecDeque;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc;
use std::sync::Arc;

/// Pair slots per sphere at open: a dense packing lists about 5–7 neighbours (i < j) within the skin.
const SLOTS_PER_SPHERE: u32 = 8;

/// One entry of the replay log.
#[derive(Clone)]
enum Op {
    /// Steps, with each system's rates and whether it ran.
    Steps(u32, Vec<[f64; 3]>, Vec<bool>),
    /// A readback, with every system's rebuild schedule as it stood there, full or for the servo
    /// only.
    Request(Vec<ListSchedule>, bool),
}

/// A readback on its way to the host.
struct InFlight {
    buf: wgpu::Buffer,
    index: wgpu::SubmissionIndex,
    mapped: mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    cells: Vec<Cell>,
    active: Vec<bool>,
    full: bool,
}

/// A readback that arrived: every system's status block and reduced totals, the cells they
/// belong to, which systems ran, and whether the reduction was full (else the strong and weak
/// fabric were not reduced).
struct Readback {
    status: Vec<Status>,
    totals: Vec<[f32; N_TOTALS]>,
    cells: Vec<Cell>,
    active: Vec<bool>,
    full: bool,
}

/// What the host keeps per system.
struct Sys {
    /// Its physics: the time step, damping and density may differ between the systems of one
    /// engine; the contact stiffnesses, skin, decision interval and minimiser may not
    /// (`compatible`).
    phys: Physics,
    cell: Cell,
    friction: f64,
    radius: Vec<f64>,
    max_radius: f64,
    active: bool,
    /// Which recorded steps decide on a rebuild, at the end of what is recorded, and at the last
    /// good readback (a replay restarts from there).
    schedule: ListSchedule,
    sync_schedule: ListSchedule,
    /// The next recorded step is the halted step of a replay: the build at reopen decided it.
    replaying: bool,
    /// The first step after the last good readback was such a step.
    sync_skip: bool,
    /// Cell at the last good readback.
    sync_cell: Cell,
}

/// Whether the adapter `filter` names (or the first hardware GPU) can be opened: exit 3 if not.
/// The context is cached, so the engine opened later reuses it.
pub fn check_adapter(filter: Option<&str>) -> Result<()> {
    device::context(filter).map(|_| ())
}

/// Names of the adapters wgpu sees.
pub fn list_adapters() -> Result<Vec<String>> {
    Ok(device::adapters()
        .iter()
        .map(device::describe_adapter)
        .collect())
}

/// Open the GPU engine on the adapter whose name contains `adapter` (case-insensitive), else the one
/// named by env TRIAX_ADAPTER, else the first hardware GPU.
pub fn open(state: &State, phys: Physics, adapter: Option<&str>) -> Result<Box<dyn Engine>> {
    Ok(Box::new(GpuEngine::new(state, phys, adapter)?))
}

/// Whether systems with the physics `a` and `b` can share one engine: the kernels take the
/// contact stiffnesses, the skin and the minimiser from the shared block, and the host records one
/// decision cadence.
pub fn compatible(a: &Physics, b: &Physics) -> bool {
    a.law.kn == b.law.kn
        && a.law.kt == b.law.kt
        && a.skin == b.skin
        && a.check_every == b.check_every
        && a.fire.map(|f| (f.alpha_start, f.f_alpha, f.n_min))
            == b.fire.map(|f| (f.alpha_start, f.f_alpha, f.n_min))
}

/// Whether the systems `states`, system s with the physics `phys[s]`, fit one engine: 1 to
/// `MAX_SYSTEMS` of them, all of one size, with `compatible` physics.
fn shareable(states: &[&State], phys: &[Physics]) -> bool {
    let n = states.first().map_or(0, |s| s.len());
    !states.is_empty()
        && states.len() <= MAX_SYSTEMS as usize
        && phys.len() == states.len()
        && states.iter().all(|s| s.len() == n)
        && phys.iter().all(|p| compatible(p, &phys[0]))
}

/// One GPU engine holding every system of `states` (`engine::Batch`), system s with the physics
/// `phys[s]`, or None when they cannot share one (different sizes, physics that are not
/// `compatible`, or more than `MAX_SYSTEMS`): the caller opens one per system.
pub fn open_batch(
    states: &[&State],
    phys: &[Physics],
    adapter: Option<&str>,
) -> Result<Option<Box<dyn Batch>>> {
    if !shareable(states, phys) {
        return Ok(None);
    }
    Ok(Some(Box::new(GpuEngine::new_batch(
        states,
        phys,
        adapter,
        buffers::PAIR_GROUPS_X,
    )?)))
}

/// Whether a real (hardware) GPU adapter exists, for `--backend auto`.
pub fn real_gpu_available() -> bool {
    device::adapters().iter().any(device::is_real)
}

pub struct GpuEngine {
    /// Dispatches, submits and readback bytes so far (`Engine::counters`).
    dispatches: std::sync::atomic::AtomicU64,
    submits: std::sync::atomic::AtomicU64,
    readback_bytes: std::sync::atomic::AtomicU64,
    ctx: Arc<Context>,
    b: Buffers,
    /// The physics every system shares (system 0's; see `compatible`).
    phys: Physics,
    sys: Vec<Sys>,
    /// What was submitted since the last good readback, in order, for replay after a halt.
    log: Vec<Op>,
    /// GPU step count at the last good readback (every system counts every step).
    sync_steps: u32,
    /// Readbacks submitted and not yet taken, oldest first.
    inflight: VecDeque<InFlight>,
    /// Readbacks already waited for (by `sums`, `state`, …) but not yet taken by `take_sums`.
    done: VecDeque<Readback>,
    /// Idle host-mappable readback buffers.
    free: Vec<wgpu::Buffer>,
    /// Guards that halted the engine between decisions (`engine::ListRule`), replayed.
    replays: u64,
}

impl GpuEngine {
    pub fn new(state: &State, phys: Physics, adapter: Option<&str>) -> Result<Self> {
        Self::with_pair_grid(state, phys, adapter, buffers::PAIR_GROUPS_X)
    }

    /// As `new`, with the 2-D pair grid `pair_x` workgroups wide (tests narrow it so that a small
    /// sample runs on several rows).
    pub fn with_pair_grid(
        state: &State,
        phys: Physics,
        adapter: Option<&str>,
        pair_x: u32,
    ) -> Result<Self> {
        Self::new_batch(&[state], &[phys], adapter, pair_x)
    }

    /// One engine for the systems `states` (1 to `MAX_SYSTEMS`, all of one size), system s with
    /// the physics `phys[s]` (all `compatible`).
    pub fn new_batch(
        states: &[&State],
        phys: &[Physics],
        adapter: Option<&str>,
        pair_x: u32,
    ) -> Result<Self> {
        if !shareable(states, phys) {
            bail!(
                "one GPU engine holds 1 to {MAX_SYSTEMS} systems of one size that share kn, kt, \
                 the skin, run.rebuild_check_every and the minimiser"
            );
        }
        let filter = adapter.map(String::from).or_else(|| {
            std::env::var("TRIAX_ADAPTER")
                .ok()
                .filter(|s| !s.is_empty())
        });
        let ctx = device::context(filter.as_deref())?;
        let n = states[0].len() as u32;
        if n == 0 || n > JMASK {
            bail!("the GPU engine takes 1 to {} spheres, not {}", JMASK, n);
        }
        let mut sys = Vec::with_capacity(states.len());
        let mut cap = (SLOTS_PER_SPHERE * n).max(64);
        let mut ncell_cap = 64;
        for (state, &phys) in states.iter().zip(phys) {
            let max_radius = state.max_radius();
            state.cell.check_images(max_radius)?;
            cap = cap.max(2 * state.contacts.len() as u32);
            ncell_cap = ncell_cap
                .max(2 * cell_counts(state.cell.length, 2.0 * max_radius + phys.skin, u32::MAX)[3]);
            sys.push(Sys {
                phys,
                cell: state.cell,
                friction: phys.law.friction,
                radius: state.radius.clone(),
                max_radius,
                active: true,
                schedule: ListSchedule::new(phys.check_every),
                sync_schedule: ListSchedule::new(phys.check_every),
                replaying: false,
                sync_skip: false,
                sync_cell: state.cell,
            });
        }
        // Never more than the adapter can bind: a list that needs more overflows at its first build
        // and fails there with the numbers.
        let cap = cap.min(buffers::max_pair_slots(&ctx.limits, pair_x) / states.len() as u32);
        let b = Buffers::new(&ctx, states, phys, cap, ncell_cap, pair_x)?;
        let mut e = GpuEngine {
            ctx,
            b,
            phys: phys[0],
            sys,
            log: Vec::new(),
            sync_steps: 0,
            inflight: VecDeque::new(),
            done: VecDeque::new(),
            free: Vec::new(),
            replays: 0,
            dispatches: Default::default(),
            submits: Default::default(),
            readback_bytes: Default::default(),
        };
        let all = vec![true; e.sys.len()];
        e.build_now(&all);
        e.evaluate_now();
        e.sync()?;
        Ok(e)
    }

    fn nsys(&self) -> usize {
        self.sys.len()
    }

    /// Evaluate the contacts of the current state with a zero-length step, which leaves the springs
    /// as they are, so that a fresh engine's sums describe its state (as `CpuEngine::new` does).
    fn evaluate_now(&mut self) {
        let mut p = self.params(&self.zero_rates(), false);
        for q in &mut p.sys {
            q.dt = 0.0;
        }
        self.submit_aux(&p, forces::record);
    }

    fn zero_rates(&self) -> Vec<[f64; 3]> {
        vec![[0.0; 3]; self.nsys()]
    }

    /// Record and submit one pass of `record` between steps, with `p` in the auxiliary slot.
    fn submit_aux(&self, p: &StepParams, record: impl FnOnce(&mut Recorder)) {
        self.write_params(AUX_SLOT, p);
        self.submit_pass(|r| {
            r.params(AUX_SLOT);
            record(r);
        });
    }

    /// Record one compute pass with `record` into `enc`.
    fn record_pass(&self, enc: &mut wgpu::CommandEncoder, record: impl FnOnce(&mut Recorder)) {
        let mut pass = enc.begin_compute_pass(&Default::default());
        let mut r = Recorder {
            pass: &mut pass,
            ctx: &self.ctx,
            b: &self.b,
            dispatches: 0,
        };
        record(&mut r);
        self.dispatches.fetch_add(r.dispatches, Relaxed);
    }

    /// Record one compute pass with `record` and submit it.
    fn submit_pass(&self, record: impl FnOnce(&mut Recorder)) {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.record_pass(&mut enc, record);
        self.ctx.queue.submit([enc.finish()]);
        self.submits.fetch_add(1, Relaxed);
    }

    /// Current neighbour pairs (i < j) of system 0, sorted: what the GPU's binning and listing
    /// found.
    pub fn pairs(&mut self) -> Result<Vec<[u32; 2]>> {
        let st = self.sync()?.0;
        let (own, recs) = self.current_list(0, &st[0])?;
        let mut out = Vec::with_capacity(recs.len());
        for i in 0..self.b.lay.n as usize {
            for r in &recs[own[i] as usize..own[i + 1] as usize] {
                out.push([i as u32, r[3] & JMASK]);
            }
        }
        Ok(out)
    }

    /// Neighbour-list builds of system 0 so far (the one at open included).
    pub fn rebuilds(&mut self) -> Result<u64> {
        Ok(self.sync()?.0[0].rebuilds as u64)
    }

    /// Rebuild every system's neighbour list now, between steps (the history carry alone, for
    /// tests).
    pub fn rebuild_now(&mut self) -> Result<()> {
        let all = vec![true; self.nsys()];
        self.force_rebuild(&all);
        self.build_now(&all);
        self.sync().map(|_| ())
    }

    /// Pair slots currently allocated (per system).
    pub fn capacity(&self) -> u32 {
        self.b.lay.cap
    }

    /// The parameter block of a step at the current cells: every system not stopped runs
    /// (`mode` MODE_IDLE until `set_decision` says otherwise).
    fn params(&self, rates: &[[f64; 3]], count_step: bool) -> StepParams {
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
        p.kn = self.phys.law.kn as f32;
        p.kt = self.phys.law.kt as f32;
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
    fn set_decision(q: &mut SysStep, dt: f64, horizon: Option<u32>, l: [f64; 3], rate: [f64; 3]) {
        let h = horizon.unwrap_or(1);
        q.mode = if horizon.is_some() {
            MODE_DECIDE
        } else {
            MODE_GUARD
        };
        q.horizon = (h as f64 * dt) as f32;
        q.strain_ahead = super::strain_ahead(rate, l, h, dt) as f32;
    }

    fn write_params(&self, slot: usize, p: &StepParams) {
        let off = slot as u64 * self.ctx.uniform_stride();
        self.ctx
            .queue
            .write_buffer(&self.b.step, off, bytemuck::bytes_of(p));
    }

    /// Set the status word `force_rebuild` of the systems in `which`.
    fn force_rebuild(&self, which: &[bool]) {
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
    fn build_now(&mut self, which: &[bool]) {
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

    fn submit_steps(&mut self, steps: u32, rates: &[[f64; 3]]) -> Result<()> {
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

    /// Record the reduction of the current state and its copy to a readback buffer, submit, and
    /// start mapping it; returns without waiting.
    fn issue_request(&mut self, full: bool) {
        self.write_params(AUX_SLOT, &self.params(&self.zero_rates(), false));
        let ns = self.nsys() as u32;
        let buf = self
            .free
            .pop()
            .unwrap_or_else(|| readback_buffer(&self.ctx, ns));
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.record_pass(&mut enc, |r| {
            r.params(AUX_SLOT);
            reduce::record(r, self.b.lay.n.div_ceil(shared::WG), full);
        });
        let status_bytes = ns as u64 * std::mem::size_of::<Status>() as u64;
        enc.copy_buffer_to_buffer(&self.b.status, 0, &buf, 0, status_bytes);
        let totals = 4 * N_TOTALS as u64;
        for s in 0..ns as u64 {
            enc.copy_buffer_to_buffer(
                &self.b.red,
                (s * self.b.lay.red_len as u64 + self.b.lay.red_tot as u64) * 4,
                &buf,
                status_bytes + s * totals,
                totals,
            );
        }
        let index = self.ctx.queue.submit([enc.finish()]);
        self.submits.fetch_add(1, Relaxed);
        let size = readback_bytes(ns);
        self.readback_bytes.fetch_add(size, Relaxed);
        let (tx, rx) = mpsc::channel();
        buf.slice(..size).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.inflight.push_back(InFlight {
            buf,
            index,
            mapped: rx,
            cells: self.sys.iter().map(|s| s.cell).collect(),
            active: self.sys.iter().map(|s| s.active).collect(),
            full,
        });
    }

    /// Wait for the readback `f` alone and return its bytes, its buffer back in the pool.
    fn wait(&mut self, f: InFlight) -> Result<(Vec<u8>, InFlight)> {
        self.ctx.device.poll(wgpu::PollType::Wait {
            submission_index: Some(f.index.clone()),
            timeout: None,
        })?;
        f.mapped.recv()??;
        let size = readback_bytes(self.nsys() as u32);
        let bytes = f.buf.slice(..size).get_mapped_range()?.to_vec();
        f.buf.unmap();
        self.free.push(f.buf.clone());
        Ok((bytes, f))
    }

    /// Wait for the oldest readback in flight. After a halt (a stale list, or a neighbour-list
    /// overflow), recover (which replays the steps and readbacks since the last good one) and
    /// wait again.
    fn take_one(&mut self) -> Result<Readback> {
        loop {
            let f = self
                .inflight
                .pop_front()
                .ok_or_else(|| anyhow::anyhow!("take_sums without a pending request_sums"))?;
            let (bytes, f) = self.wait(f)?;
            let ns = self.nsys();
            let sb = std::mem::size_of::<Status>();
            let status: Vec<Status> = (0..ns)
                .map(|s| bytemuck::pod_read_unaligned(&bytes[s * sb..(s + 1) * sb]))
                .collect();
            if status.iter().any(|st| st.halt != 0) {
                // Nothing submitted after the halt ran: those readbacks are void, and replayed.
                while let Some(g) = self.inflight.pop_front() {
                    self.wait(g)?;
                }
                self.recover(&status)?;
                continue;
            }
            let totals: Vec<[f32; N_TOTALS]> = (0..ns)
                .map(|s| {
                    let o = ns * sb + s * 4 * N_TOTALS;
                    let mut t = [0f32; N_TOTALS];
                    bytemuck::cast_slice_mut(&mut t).copy_from_slice(&bytes[o..o + 4 * N_TOTALS]);
                    t
                })
                .collect();
            // The log now starts after this readback.
            let first = self
                .log
                .iter()
                .position(|o| matches!(o, Op::Request(..)))
                .expect("every readback in flight has its entry in the log");
            if let Op::Request(scheds, _) = &self.log[first] {
                for (sy, sched) in self.sys.iter_mut().zip(scheds) {
                    sy.sync_schedule = *sched;
                    sy.sync_skip = false;
                }
            }
            self.log.drain(..=first);
            for (sy, cell) in self.sys.iter_mut().zip(&f.cells) {
                sy.sync_cell = *cell;
            }
            self.sync_steps = status[0].steps_done;
            return Ok(Readback {
                status,
                totals,
                cells: f.cells,
                active: f.active,
                full: f.full,
            });
        }
    }

    fn request(&mut self, full: bool) {
        self.log.push(Op::Request(
            self.sys.iter().map(|s| s.schedule).collect(),
            full,
        ));
        self.issue_request(full);
    }

    /// Wait for all submitted work and return the status and totals of the current state; the
    /// readbacks requested before stay queued for `take_sums`.
    fn sync(&mut self) -> Result<(Vec<Status>, Vec<[f32; N_TOTALS]>)> {
        while !self.inflight.is_empty() {
            let r = self.take_one()?;
            self.done.push_back(r);
        }
        self.request(true);
        let r = self.take_one()?;
        Ok((r.status, r.totals))
    }

    /// After a halt at the start of some step, replay the steps that did not run, from the state
    /// at that step exactly (the buffers hold it: fixed-point positions that a round trip through
    /// f64 would round), with a fresh list for the systems that halted: after a list guard
    /// (`engine::ListRule`) in the same buffers, after an overflow in buffers with more pair
    /// slots. The other systems go on as if nothing had happened.
    fn recover(&mut self, sts: &[Status]) -> Result<()> {
        let ns = self.nsys();
        let ran = sts[0].steps_done - self.sync_steps;
        let mut todo = ran;
        let mut cells: Vec<Cell> = self.sys.iter().map(|s| s.sync_cell).collect();
        let mut remaining = Vec::new();
        for op in &self.log {
            match op {
                Op::Steps(n, rates, on) => {
                    let done = (*n).min(todo);
                    for _ in 0..done {
                        for s in (0..ns).filter(|&s| on[s]) {
                            for k in 0..3 {
                                cells[s].length[k] += self.sys[s].phys.dt * rates[s][k];
                            }
                        }
                    }
                    todo -= done;
                    if *n > done {
                        remaining.push(Op::Steps(n - done, rates.clone(), on.clone()));
                    }
                }
                // Every readback not yet taken lies after the halt (the earlier ones came back good).
                Op::Request(..) => remaining.push(op.clone()),
            }
        }
        let overflow = sts.iter().any(|st| st.halt == shared::HALT_OVERFLOW);
        // The systems that rebuild before the halted step runs again: after a guard those that
        // went stale; after an overflow those that were building (nb_finish marked them).
        let again: Vec<bool> = sts
            .iter()
            .map(|st| {
                if overflow {
                    st.force_rebuild != 0
                } else {
                    st.halt == shared::HALT_STALE
                }
            })
            .collect();
        if !overflow {
            self.replays += again.iter().filter(|&&a| a).count() as u64;
        }
        for (s, sy) in self.sys.iter_mut().enumerate() {
            // The schedule at the halted step, as the CPU engine has it: advanced over the steps
            // that ran, and for a system that rebuilds again over the halted one too (the build
            // before it decides that step); a guard halves its interval. (The first step after a
            // replay does not advance it: the build before it decided that step.)
            let mut sched = sy.sync_schedule;
            let upto = if again[s] { ran + 1 } else { ran };
            for k in 0..upto {
                if !(k == 0 && sy.sync_skip) {
                    sched.step();
                }
            }
            if again[s] && !overflow {
                sched.guard();
            }
            sy.schedule = sched;
            sy.sync_schedule = sched;
            let skip = again[s] || (ran == 0 && sy.sync_skip);
            sy.sync_skip = skip;
            sy.replaying = skip;
            sy.cell = cells[s];
            sy.sync_cell = cells[s];
        }
        self.sync_steps = sts[0].steps_done;
        if overflow {
            self.grow(sts)?;
        }
        // Clear the halt (the status block's first word) of every system.
        let size = std::mem::size_of::<Status>() as u64;
        for s in 0..ns as u64 {
            self.ctx
                .queue
                .write_buffer(&self.b.status, s * size, bytemuck::bytes_of(&0u32));
        }
        self.force_rebuild(&again);
        self.build_now(&again);
        let mut log = Vec::with_capacity(remaining.len());
        for op in remaining {
            match op {
                Op::Steps(n, ref rates, ref on) => {
                    let was: Vec<bool> = self.sys.iter().map(|s| s.active).collect();
                    for (sy, &a) in self.sys.iter_mut().zip(on) {
                        sy.active = a;
                    }
                    self.submit_steps(n, rates)?;
                    for (sy, a) in self.sys.iter_mut().zip(was) {
                        sy.active = a;
                    }
                    log.push(op);
                }
                Op::Request(_, full) => {
                    log.push(Op::Request(
                        self.sys.iter().map(|s| s.schedule).collect(),
                        full,
                    ));
                    self.issue_request(full);
                }
            }
        }
        self.log = log;
        Ok(())
    }

    /// After an overflow: buffers with more pair slots, everything copied over on the GPU (each
    /// system's current list, its reverse CSR and its force slots, the bodies, the counters and
    /// FIRE's state), so that the run goes on exactly.
    fn grow(&mut self, sts: &[Status]) -> Result<()> {
        let need = sts.iter().map(|s| s.overflow).max().unwrap_or(0);
        let ns = self.nsys() as u32;
        let max_cap = buffers::max_pair_slots(&self.ctx.limits, self.b.lay.pair_x) / ns;
        let old = self.b.lay;
        let cap = (need + need / 4).max(old.cap + old.cap / 2).min(max_cap);
        if cap < need {
            bail!(
                "the neighbour list needs {} pairs but this adapter's buffers hold at most {}",
                need,
                max_cap
            );
        }
        // Buffers of the new shape, uploaded from what the host knows (the radii, for the
        // properties); everything else is copied over below.
        let n = old.n as usize;
        let states: Vec<State> = self
            .sys
            .iter()
            .map(|sy| State {
                cell: sy.cell,
                radius: sy.radius.clone(),
                pos: vec![[0.5; 3]; n],
                vel: vec![[0.0; 3]; n],
                omega: vec![[0.0; 3]; n],
                contacts: Vec::new(),
            })
            .collect();
        let refs: Vec<&State> = states.iter().collect();
        let phys: Vec<Physics> = self.sys.iter().map(|s| s.phys).collect();
        let nb = Buffers::new(&self.ctx, &refs, &phys, cap, old.ncell_cap, old.pair_x)?;
        let new = nb.lay;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        for (src, dst) in [
            (&self.b.status, &nb.status),
            (&self.b.body, &nb.body),
            (&self.b.cnt, &nb.cnt),
            (&self.b.pout, &nb.pout),
        ] {
            enc.copy_buffer_to_buffer(src, 0, dst, 0, src.size().min(dst.size()));
        }
        let w = 4u64;
        for (s, st) in sts.iter().enumerate() {
            let s = s as u64;
            let np = st.npairs as u64;
            let par = st.parity as u64;
            // Index words up to the reverse list keep their offsets; the reverse list its length.
            let (oi, ni) = (s * old.idx_len as u64, s * new.idx_len as u64);
            enc.copy_buffer_to_buffer(
                &self.b.idx,
                oi * w,
                &nb.idx,
                ni * w,
                (old.off_rev as u64 + np) * w,
            );
            let rec = 16u64;
            let (op, npr) = (
                s * 2 * old.cap as u64 + par * old.cap as u64,
                s * 2 * new.cap as u64 + par * new.cap as u64,
            );
            if np > 0 {
                enc.copy_buffer_to_buffer(&self.b.pairs, op * rec, &nb.pairs, npr * rec, np * rec);
                let slot = 32u64;
                enc.copy_buffer_to_buffer(
                    &self.b.pforce,
                    s * old.cap as u64 * slot,
                    &nb.pforce,
                    s * new.cap as u64 * slot,
                    np * slot,
                );
            }
            let fire = (old.red_len - old.red_fire) as u64;
            enc.copy_buffer_to_buffer(
                &self.b.red,
                (s * old.red_len as u64 + old.red_fire as u64) * w,
                &nb.red,
                (s * new.red_len as u64 + new.red_fire as u64) * w,
                fire * w,
            );
        }
        self.ctx.queue.submit([enc.finish()]);
        self.submits.fetch_add(1, Relaxed);
        self.b = nb;
        // Readback buffers of the old size still fit: the readback does not depend on the cap.
        Ok(())
    }

    /// System s's current list: the `own` CSR (n + 1 offsets) and the pair records.
    fn current_list(&self, s: usize, st: &Status) -> Result<(Vec<u32>, Vec<[u32; 4]>)> {
        let lay = &self.b.lay;
        let n1 = lay.n as u64 + 1;
        let own_off =
            (s as u64 * lay.idx_len as u64 + lay.off_own as u64 + st.parity as u64 * n1) * 4;
        let own: Vec<u32> =
            bytemuck::pod_collect_to_vec(&download(&self.ctx, &self.b.idx, own_off, n1 * 4)?);
        let recs: Vec<[u32; 4]> = if st.npairs == 0 {
            Vec::new()
        } else {
            let off = (s as u64 * 2 + st.parity as u64) * lay.cap as u64 * 16;
            bytemuck::pod_collect_to_vec(&download(
                &self.ctx,
                &self.b.pairs,
                off,
                st.npairs as u64 * 16,
            )?)
        };
        Ok((own, recs))
    }

    fn download_state(&self, s: usize, st: &Status, cell: Cell) -> Result<State> {
        let n = self.b.lay.n as usize;
        let size = std::mem::size_of::<Body>();
        let bytes = download(
            &self.ctx,
            &self.b.body,
            (s * n * size) as u64,
            (n * size) as u64,
        )?;
        let bodies: Vec<Body> = bytemuck::pod_collect_to_vec(&bytes[..n * size]);
        let (own, recs) = self.current_list(s, st)?;
        let mut contacts = Vec::new();
        for i in 0..n {
            for r in &recs[own[i] as usize..own[i + 1] as usize] {
                if r[3] & CONTACT != 0 {
                    contacts.push(ContactHistory {
                        i: i as u32,
                        j: r[3] & JMASK,
                        ft: std::array::from_fn(|k| f32::from_bits(r[k]) as f64),
                    });
                }
            }
        }
        let v3 = |a: [f32; 4]| -> [f64; 3] { std::array::from_fn(|k| a[k] as f64) };
        Ok(State {
            cell,
            radius: self.sys[s].radius.clone(),
            pos: bodies
                .iter()
                .map(|b| std::array::from_fn(|k| from_fixed(b.hi[k], b.lo[k])))
                .collect(),
            vel: bodies.iter().map(|b| v3(b.v)).collect(),
            omega: bodies.iter().map(|b| v3(b.w)).collect(),
            contacts,
        })
    }

    /// Sums of a readback for system s (None if it was stopped).
    fn decode(r: &Readback, s: usize) -> Result<Option<(Sums, Cell)>> {
        if !r.active[s] {
            return Ok(None);
        }
        let mut sums = decode_sane(&r.totals[s])?;
        if !r.full {
            // The totals buffer still holds an older full reduction's split fabric.
            sums.fabric_strong = [[f64::NAN; 3]; 3];
            sums.fabric_weak = [[f64::NAN; 3]; 3];
        }
        Ok(Some((sums, r.cells[s])))
    }

    fn take_readback(&mut self) -> Result<Readback> {
        match self.done.pop_front() {
            Some(r) => Ok(r),
            None => self.take_one(),
        }
    }
}

/// Cells per axis (at least 1, each at least `cutoff` long), the coarsest axes first coarsened further
/// until their product fits `max_cells`; w = the product.
fn cell_counts(l: [f64; 3], cutoff: f64, max_cells: u32) -> [u32; 4] {
    let mut nc: [u32; 3] =
        std::array::from_fn(|k| ((l[k] / cutoff).floor() as u32).clamp(1, 65535));
    while nc.iter().map(|&c| c as u64).product::<u64>() > max_cells as u64 {
        let k = (0..3).max_by_key(|&k| nc[k]).unwrap_or(0);
        nc[k] -= 1;
    }
    [nc[0], nc[1], nc[2], nc[0] * nc[1] * nc[2]]
}

fn decode_sane(totals: &[f32; N_TOTALS]) -> Result<Sums> {
    reduce::decode(totals).check_finite()
}

/// The engine as one system: system 0 of its batch.
impl Engine for GpuEngine {
    fn info(&self) -> EngineInfo {
        Batch::info(self)
    }

    fn cell(&self) -> Cell {
        self.sys[0].cell
    }

    fn set_friction(&mut self, friction: f64) {
        Batch::set_friction(self, 0, friction);
    }

    fn advance(&mut self, steps: u32, length_rate: [f64; 3]) -> Result<()> {
        let mut rates = self.zero_rates();
        rates[0] = length_rate;
        Batch::advance(self, steps, &rates)
    }

    fn sums(&mut self) -> Result<Sums> {
        Batch::sums(self, 0)
    }

    fn request_sums(&mut self) -> Result<()> {
        Batch::request_sums(self, true)
    }

    fn request_servo_sums(&mut self) -> Result<()> {
        Batch::request_sums(self, false)
    }

    fn take_sums(&mut self) -> Result<(Sums, Cell)> {
        let r = self.take_readback()?;
        Self::decode(&r, 0)?.ok_or_else(|| anyhow::anyhow!("system 0 is stopped"))
    }

    fn state(&mut self) -> Result<State> {
        Batch::state(self, 0)
    }

    fn forces(&mut self) -> Result<super::ForcesAndTorques> {
        Batch::forces(self, 0)
    }

    fn bytes_per_particle(&self) -> f64 {
        Batch::bytes_per_particle(self)
    }

    fn counters(&self) -> super::Counters {
        Batch::counters(self)
    }
}

impl Batch for GpuEngine {
    fn systems_in_engine(&self) -> usize {
        self.nsys()
    }

    fn info(&self) -> EngineInfo {
        EngineInfo {
            backend: "gpu".into(),
            device: self.ctx.describe(),
            threads: 1,
        }
    }

    fn cell(&self, s: usize) -> Cell {
        self.sys[s].cell
    }

    fn set_friction(&mut self, s: usize, friction: f64) {
        self.sys[s].friction = friction;
    }

    fn set_active(&mut self, s: usize, active: bool) {
        self.sys[s].active = active;
    }

    fn active(&self, s: usize) -> bool {
        self.sys[s].active
    }

    fn advance(&mut self, steps: u32, rates: &[[f64; 3]]) -> Result<()> {
        self.submit_steps(steps, rates)?;
        self.log.push(Op::Steps(
            steps,
            rates.to_vec(),
            self.sys.iter().map(|s| s.active).collect(),
        ));
        Ok(())
    }

    fn request_sums(&mut self, full: bool) -> Result<()> {
        self.request(full);
        Ok(())
    }

    fn take_sums(&mut self) -> Result<Vec<Option<(Sums, Cell)>>> {
        let r = self.take_readback()?;
        (0..self.nsys()).map(|s| Self::decode(&r, s)).collect()
    }

    fn sums(&mut self, s: usize) -> Result<Sums> {
        decode_sane(&self.sync()?.1[s])
    }

    fn state(&mut self, s: usize) -> Result<State> {
        let st = self.sync()?.0;
        self.download_state(s, &st[s], self.sys[s].cell)
    }

    fn forces(&mut self, s: usize) -> Result<super::ForcesAndTorques> {
        self.sync()?;
        let n = self.b.lay.n as usize;
        let out: Vec<PartOut> = bytemuck::pod_collect_to_vec(&download(
            &self.ctx,
            &self.b.pout,
            (s * n) as u64 * 32,
            n as u64 * 32,
        )?);
        let v3 = |a: [f32; 4]| -> [f64; 3] { std::array::from_fn(|k| a[k] as f64) };
        Ok((
            out.iter().map(|o| v3(o.f)).collect(),
            out.iter().map(|o| v3(o.t)).collect(),
        ))
    }

    fn bytes_per_particle(&self) -> f64 {
        self.b.total_bytes as f64 / (self.b.lay.n as f64 * self.nsys() as f64)
    }

    fn counters(&self) -> super::Counters {
        super::Counters {
            dispatches: self.dispatches.load(Relaxed),
            replays: self.replays,
            submits: self.submits.load(Relaxed),
            readback_bytes: self.readback_bytes.load(Relaxed),
        }
    }
}
