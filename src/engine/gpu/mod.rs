//! GPU engine (wgpu + WGSL): the same dynamics as the f64 CPU reference with the data kept on the GPU.
//!
//! One `advance` records all its steps into one submit (up to `buffers::MAX_STEPS` per submit); each
//! step is: decide whether to rebuild (on the GPU, from the largest displacement and the affine strain
//! since the last build), rebuild through indirect dispatches whose workgroup counts the GPU sets (zero
//! when not rebuilding), contact forces, and the gather + kick + drift. Per step the host reads nothing;
//! `sums()` reduces on the GPU and reads back a few hundred bytes.
//!
//! Readbacks are pipelined: `request_sums` records the reduction and the copy of its few hundred
//! bytes into a host-mappable buffer from a small pool, submits, and returns; `take_sums` waits for
//! that one submission only (not for steps queued after it). The protocol queues interval k + 1
//! before it reads the sums of interval k, so the device never waits for the host's servo.
//!
//! A neighbour-list overflow is detected on the GPU: the build halts the engine at the start of that
//! step with the old list intact, and the next readback downloads the state, reopens with larger
//! buffers and replays the remaining steps, so no contact is ever dropped.

mod bin;
mod buffers;
mod device;
mod forces;
mod integrate;
mod neighbours;
mod record;
mod reduce;
mod shared;

use super::{ContactHistory, Engine, EngineInfo, ListSchedule, Physics, State, Sums};
use crate::cell::Cell;
use anyhow::{bail, Result};
use buffers::{
    df, df4, download, from_fixed, readback_buffer, Body, Buffers, PartOut, Status, StepParams,
    AUX_SLOT, CONTACT, FIX, JMASK, MAX_STEPS, N_TOTALS, READBACK_BYTES,
};
use device::Context;
use record::Recorder;
use std::collections::VecDeque;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc;
use std::sync::Arc;

/// Pair slots per sphere at open: a dense packing lists about 5–7 neighbours (i < j) within the skin.
const SLOTS_PER_SPHERE: u32 = 8;

/// One entry of the replay log.
#[derive(Clone, Copy)]
enum Op {
    Steps(u32, [f64; 3]),
    /// A readback, with the rebuild schedule as it stood there, full or for the servo only.
    Request(ListSchedule, bool),
}

/// A readback on its way to the host.
struct InFlight {
    buf: wgpu::Buffer,
    index: wgpu::SubmissionIndex,
    mapped: mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    cell: Cell,
    full: bool,
}

/// A readback that arrived: the status block, the reduced totals, the cell they belong to and
/// whether the reduction was full (else the strong and weak fabric were not reduced).
type Readback = (Status, [f32; N_TOTALS], Cell, bool);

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

/// One GPU engine holding every system of `states` (`engine::Batch`), or None when they cannot
/// share one (different sizes, or more than the engine holds): the caller opens one per system.
pub fn open_batch(
    states: &[&State],
    phys: Physics,
    adapter: Option<&str>,
) -> Result<Option<Box<dyn super::Batch>>> {
    // Until the engine holds several systems: one engine per system.
    let _ = (states, phys, adapter);
    Ok(None)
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
    phys: Physics,
    friction: f64,
    cell: Cell,
    radius: Vec<f64>,
    max_radius: f64,
    /// What was submitted since the last good readback, in order, for replay after a halt.
    log: Vec<Op>,
    /// Cell and GPU step count at the last good readback.
    sync_cell: Cell,
    sync_steps: u32,
    /// Readbacks submitted and not yet taken, oldest first.
    inflight: VecDeque<InFlight>,
    /// Readbacks already waited for (by `sums`, `state`, …) but not yet taken by `take_sums`.
    done: VecDeque<Readback>,
    /// Idle host-mappable readback buffers.
    free: Vec<wgpu::Buffer>,
    /// Rebuilds done by buffers replaced after an overflow.
    rebuilds_before: u64,
    /// Which recorded steps decide on a rebuild, at the end of what is recorded, and at the last
    /// good readback (a replay restarts from there).
    schedule: ListSchedule,
    sync_schedule: ListSchedule,
    /// The next recorded step is the halted step of a replay: the build at reopen decided it.
    replaying: bool,
    /// The first step after the last good readback was such a step.
    sync_skip: bool,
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
        let filter = adapter.map(String::from).or_else(|| {
            std::env::var("TRIAX_ADAPTER")
                .ok()
                .filter(|s| !s.is_empty())
        });
        let ctx = device::context(filter.as_deref())?;
        let n = state.len() as u32;
        if n == 0 || n > JMASK {
            bail!("the GPU engine takes 1 to {} spheres, not {}", JMASK, n);
        }
        let max_radius = state.max_radius();
        state.cell.check_images(max_radius)?;
        // Never more than the adapter can bind: a list that needs more overflows at its first build
        // and fails there with the numbers.
        let cap = (SLOTS_PER_SPHERE * n)
            .max(2 * state.contacts.len() as u32)
            .max(64)
            .min(buffers::max_pair_slots(&ctx.limits, pair_x));
        let ncell_cap =
            (2 * cell_counts(state.cell.length, 2.0 * max_radius + phys.skin, u32::MAX)[3]).max(64);
        let b = Buffers::new(&ctx, state, &phys, cap, ncell_cap, pair_x)?;
        let mut e = GpuEngine {
            ctx,
            b,
            phys,
            friction: phys.law.friction,
            cell: state.cell,
            radius: state.radius.clone(),
            max_radius,
            log: Vec::new(),
            sync_cell: state.cell,
            sync_steps: 0,
            inflight: VecDeque::new(),
            done: VecDeque::new(),
            free: Vec::new(),
            rebuilds_before: 0,
            schedule: ListSchedule::new(phys.check_every),
            sync_schedule: ListSchedule::new(phys.check_every),
            replaying: false,
            sync_skip: false,
            replays: 0,
            dispatches: Default::default(),
            submits: Default::default(),
            readback_bytes: Default::default(),
        };
        e.build_now();
        e.evaluate_now();
        e.sync()?;
        Ok(e)
    }

    /// Evaluate the contacts of the current state with a zero-length step, which leaves the springs
    /// as they are, so that a fresh engine's sums describe its state (as `CpuEngine::new` does).
    fn evaluate_now(&mut self) {
        let mut p = self.params(self.cell.length, [0.0; 3], false);
        p.dt = 0.0;
        self.submit_aux(&p, forces::record);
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

    /// Current neighbour pairs (i < j), sorted: what the GPU's binning and listing found.
    pub fn pairs(&mut self) -> Result<Vec<[u32; 2]>> {
        let st = self.sync()?.0;
        let (own, recs) = self.current_list(&st)?;
        let mut out = Vec::with_capacity(recs.len());
        for i in 0..self.b.lay.n as usize {
            for r in &recs[own[i] as usize..own[i + 1] as usize] {
                out.push([i as u32, r[3] & JMASK]);
            }
        }
        Ok(out)
    }

    /// Neighbour-list builds so far (the one at open included).
    pub fn rebuilds(&mut self) -> Result<u64> {
        // sync first: a replay inside it moves rebuilds_before.
        let st = self.sync()?.0;
        Ok(self.rebuilds_before + st.rebuilds as u64)
    }

    /// Rebuild the neighbour list now, between steps (the history carry alone, for tests).
    pub fn rebuild_now(&mut self) -> Result<()> {
        self.ctx
            .queue
            .write_buffer(&self.b.status, 24, bytemuck::bytes_of(&1u32));
        self.build_now();
        self.sync().map(|_| ())
    }

    /// Pair slots currently allocated.
    pub fn capacity(&self) -> u32 {
        self.b.lay.cap
    }

    fn params(&self, l: [f64; 3], rate: [f64; 3], count_step: bool) -> StepParams {
        let mut p = StepParams::default();
        self.b.lay.fill(&mut p);
        (p.l_hi, p.l_lo) = df4(l);
        let dt = self.phys.dt;
        for k in 0..3 {
            p.rate[k] = rate[k] as f32;
            p.drift[k] = (FIX / (l[k] + 0.5 * dt * rate[k])) as f32;
        }
        let cutoff = 2.0 * self.max_radius + self.phys.skin;
        p.nc = cell_counts(l, cutoff, self.b.lay.ncell_cap);
        p.count_step = count_step as u32;
        p.dt = dt as f32;
        p.kn = self.phys.law.kn as f32;
        p.kt = self.phys.law.kt as f32;
        p.mu = self.friction as f32;
        (p.skin_hi, p.skin_lo) = df(self.phys.skin);
        p.cutoff = cutoff as f32;
        p.skin = self.phys.skin as f32;
        if let Some(f) = self.phys.fire {
            p.fire = 1;
            p.fire_alpha0 = f.alpha_start as f32;
            p.fire_falpha = f.f_alpha as f32;
            p.fire_nmin = f.n_min;
        }
        // A decision unless a step says otherwise (`submit_steps`): builds between steps decide.
        self.set_decision(&mut p, Some(self.schedule.interval()), l, rate);
        p
    }

    fn set_decision(&self, p: &mut StepParams, horizon: Option<u32>, l: [f64; 3], rate: [f64; 3]) {
        let dt = self.phys.dt;
        let h = horizon.unwrap_or(1);
        p.decide = horizon.is_some() as u32;
        p.horizon = (h as f64 * dt) as f32;
        p.strain_ahead = super::strain_ahead(rate, l, h, dt) as f32;
    }

    fn write_params(&self, slot: usize, p: &StepParams) {
        let off = slot as u64 * self.ctx.uniform_stride();
        self.ctx
            .queue
            .write_buffer(&self.b.step, off, bytemuck::bytes_of(p));
    }

    /// Record and submit a build between steps (at open, after an overflow, or on request).
    fn build_now(&mut self) {
        let p = self.params(self.cell.length, [0.0; 3], false);
        self.submit_aux(&p, neighbours::record_build);
    }

    fn submit_steps(&mut self, steps: u32, rate: [f64; 3]) -> Result<()> {
        let dt = self.phys.dt;
        let end: [f64; 3] =
            std::array::from_fn(|k| self.cell.length[k] + steps as f64 * dt * rate[k]);
        Cell { length: end }.check_images(self.max_radius)?;
        let stride = self.ctx.uniform_stride() as usize;
        let mut left = steps as usize;
        while left > 0 {
            let m = left.min(MAX_STEPS);
            let mut bytes = vec![0u8; m * stride];
            let mut decide = vec![false; m];
            for (s, d) in decide.iter_mut().enumerate() {
                let mut p = self.params(self.cell.length, rate, true);
                let horizon = if std::mem::take(&mut self.replaying) {
                    None
                } else {
                    self.schedule.step()
                };
                *d = horizon.is_some();
                self.set_decision(&mut p, horizon, self.cell.length, rate);
                bytes[s * stride..s * stride + std::mem::size_of::<StepParams>()]
                    .copy_from_slice(bytemuck::bytes_of(&p));
                for k in 0..3 {
                    self.cell.length[k] += dt * rate[k];
                }
            }
            self.ctx.queue.write_buffer(&self.b.step, 0, &bytes);
            self.submit_pass(|r| {
                for (s, &d) in decide.iter().enumerate() {
                    r.params(s);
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
        self.write_params(AUX_SLOT, &self.params(self.cell.length, [0.0; 3], false));
        let buf = self
            .free
            .pop()
            .unwrap_or_else(|| readback_buffer(&self.ctx));
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.record_pass(&mut enc, |r| {
            r.params(AUX_SLOT);
            reduce::record(r, self.b.lay.n.div_ceil(shared::WG), full);
        });
        let status_bytes = std::mem::size_of::<Status>() as u64;
        enc.copy_buffer_to_buffer(&self.b.status, 0, &buf, 0, status_bytes);
        enc.copy_buffer_to_buffer(
            &self.b.red,
            self.b.lay.red_tot as u64 * 4,
            &buf,
            status_bytes,
            4 * N_TOTALS as u64,
        );
        let index = self.ctx.queue.submit([enc.finish()]);
        self.submits.fetch_add(1, Relaxed);
        self.readback_bytes.fetch_add(READBACK_BYTES, Relaxed);
        let (tx, rx) = mpsc::channel();
        buf.slice(..READBACK_BYTES)
            .map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        self.inflight.push_back(InFlight {
            buf,
            index,
            mapped: rx,
            cell: self.cell,
            full,
        });
    }

    /// Wait for the readback `f` alone and return its bytes, its buffer back in the pool.
    fn wait(&mut self, f: InFlight) -> Result<Vec<u8>> {
        self.ctx.device.poll(wgpu::PollType::Wait {
            submission_index: Some(f.index),
            timeout: None,
        })?;
        f.mapped.recv()??;
        let bytes = f.buf.slice(..READBACK_BYTES).get_mapped_range()?.to_vec();
        f.buf.unmap();
        self.free.push(f.buf);
        Ok(bytes)
    }

    /// Wait for the oldest readback in flight. After a neighbour-list overflow halted the engine,
    /// recover (which replays the steps and readbacks since the last good one) and wait again.
    fn take_one(&mut self) -> Result<Readback> {
        loop {
            let f = self
                .inflight
                .pop_front()
                .ok_or_else(|| anyhow::anyhow!("take_sums without a pending request_sums"))?;
            let (cell, full) = (f.cell, f.full);
            let bytes = self.wait(f)?;
            let status_bytes = std::mem::size_of::<Status>();
            let st: Status = bytemuck::pod_read_unaligned(&bytes[..status_bytes]);
            if st.halt != 0 {
                // Nothing submitted after the halt ran: those readbacks are void, and replayed.
                while let Some(g) = self.inflight.pop_front() {
                    self.wait(g)?;
                }
                self.recover(&st)?;
                continue;
            }
            let mut totals = [0f32; N_TOTALS];
            bytemuck::cast_slice_mut(&mut totals).copy_from_slice(&bytes[status_bytes..]);
            // The log now starts after this readback.
            let first = self
                .log
                .iter()
                .position(|o| matches!(o, Op::Request(..)))
                .expect("every readback in flight has its entry in the log");
            if let Op::Request(sched, _) = self.log[first] {
                self.sync_schedule = sched;
                self.sync_skip = false;
            }
            self.log.drain(..=first);
            self.sync_cell = cell;
            self.sync_steps = st.steps_done;
            return Ok((st, totals, cell, full));
        }
    }

    fn request(&mut self, full: bool) {
        self.log.push(Op::Request(self.schedule, full));
        self.issue_request(full);
    }

    /// Wait for all submitted work and return the status and totals of the current state; the
    /// readbacks requested before stay queued for `take_sums`.
    fn sync(&mut self) -> Result<(Status, [f32; N_TOTALS])> {
        while !self.inflight.is_empty() {
            let r = self.take_one()?;
            self.done.push_back(r);
        }
        self.request(true);
        let (st, totals, _, _) = self.take_one()?;
        Ok((st, totals))
    }

    /// After a halt at the start of some step, replay the steps that did not run: after a list
    /// guard (`engine::ListRule`) with a fresh list in the same buffers; after an overflow from
    /// the downloaded state in buffers with more pair slots.
    fn recover(&mut self, st: &Status) -> Result<()> {
        let mut todo = st.steps_done - self.sync_steps;
        let mut cell = self.sync_cell;
        let mut remaining = Vec::new();
        for &op in &self.log {
            match op {
                Op::Steps(n, rate) => {
                    let done = n.min(todo);
                    for _ in 0..done {
                        for k in 0..3 {
                            cell.length[k] += self.phys.dt * rate[k];
                        }
                    }
                    todo -= done;
                    if n > done {
                        remaining.push(Op::Steps(n - done, rate));
                    }
                }
                // Every readback not yet taken lies after the halt (the earlier ones came back good).
                Op::Request(..) => remaining.push(op),
            }
        }
        // halt 2: the list guard (`engine::ListRule`); else an overflow.
        let guard = st.halt == shared::HALT_STALE;
        self.replays += guard as u64;
        // The schedule at the halted step, as the CPU engine has it: advanced over the steps that
        // ran and the halted one; a guard halves its interval. (The first step after a replay
        // does not advance it: the build before it decided that step.)
        let mut sched = self.sync_schedule;
        for k in 0..=(st.steps_done - self.sync_steps) {
            if !(k == 0 && self.sync_skip) {
                sched.step();
            }
        }
        if guard {
            sched.guard();
        }
        self.schedule = sched;
        self.sync_schedule = sched;
        self.sync_skip = true;
        self.replaying = true;
        self.cell = cell;
        self.sync_cell = cell;
        if guard {
            // The buffers hold the state at the halted step exactly (fixed-point positions that
            // a round trip through f64 would round): clear the halt and rebuild in place.
            self.sync_steps = st.steps_done;
            self.ctx
                .queue
                .write_buffer(&self.b.status, 0, bytemuck::bytes_of(&0u32));
            self.ctx
                .queue
                .write_buffer(&self.b.status, 24, bytemuck::bytes_of(&1u32));
        } else {
            let state = self.download_state(st, cell)?;
            let max_cap = buffers::max_pair_slots(&self.ctx.limits, self.b.lay.pair_x);
            let old = self.b.lay.cap;
            let cap = (st.overflow + st.overflow / 4)
                .max(old + old / 2)
                .min(max_cap);
            if cap < st.overflow {
                bail!(
                    "the neighbour list needs {} pairs but this adapter's buffers hold at most {}",
                    st.overflow,
                    max_cap
                );
            }
            // The overflowed build is done again at reopen: count it once.
            self.rebuilds_before += st.rebuilds as u64 - 1;
            self.b = Buffers::new(
                &self.ctx,
                &state,
                &self.phys,
                cap,
                self.b.lay.ncell_cap,
                self.b.lay.pair_x,
            )?;
            self.sync_steps = 0;
        }
        self.build_now();
        let mut log = Vec::with_capacity(remaining.len());
        for &op in &remaining {
            match op {
                Op::Steps(n, rate) => {
                    self.submit_steps(n, rate)?;
                    log.push(op);
                }
                Op::Request(_, full) => {
                    log.push(Op::Request(self.schedule, full));
                    self.issue_request(full);
                }
            }
        }
        self.log = log;
        Ok(())
    }

    /// The current list: the `own` CSR (n + 1 offsets) and the pair records.
    fn current_list(&self, st: &Status) -> Result<(Vec<u32>, Vec<[u32; 4]>)> {
        let lay = &self.b.lay;
        let n1 = lay.n as u64 + 1;
        let own_off = (lay.off_own as u64 + st.parity as u64 * n1) * 4;
        let own: Vec<u32> =
            bytemuck::pod_collect_to_vec(&download(&self.ctx, &self.b.idx, own_off, n1 * 4)?);
        let recs: Vec<[u32; 4]> = if st.npairs == 0 {
            Vec::new()
        } else {
            let off = st.parity as u64 * lay.cap as u64 * 16;
            bytemuck::pod_collect_to_vec(&download(
                &self.ctx,
                &self.b.pairs,
                off,
                st.npairs as u64 * 16,
            )?)
        };
        Ok((own, recs))
    }

    fn download_state(&self, st: &Status, cell: Cell) -> Result<State> {
        let n = self.b.lay.n as usize;
        let bytes = download(
            &self.ctx,
            &self.b.body,
            0,
            (n * std::mem::size_of::<Body>()) as u64,
        )?;
        let bodies: Vec<Body> =
            bytemuck::pod_collect_to_vec(&bytes[..n * std::mem::size_of::<Body>()]);
        let (own, recs) = self.current_list(st)?;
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
            radius: self.radius.clone(),
            pos: bodies
                .iter()
                .map(|b| std::array::from_fn(|k| from_fixed(b.hi[k], b.lo[k])))
                .collect(),
            vel: bodies.iter().map(|b| v3(b.v)).collect(),
            omega: bodies.iter().map(|b| v3(b.w)).collect(),
            contacts,
        })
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

impl Engine for GpuEngine {
    fn info(&self) -> EngineInfo {
        EngineInfo {
            backend: "gpu".into(),
            device: self.ctx.describe(),
            threads: 1,
        }
    }

    fn cell(&self) -> Cell {
        self.cell
    }

    fn set_friction(&mut self, friction: f64) {
        self.friction = friction;
    }

    fn advance(&mut self, steps: u32, length_rate: [f64; 3]) -> Result<()> {
        self.submit_steps(steps, length_rate)?;
        self.log.push(Op::Steps(steps, length_rate));
        Ok(())
    }

    fn sums(&mut self) -> Result<Sums> {
        decode_sane(&self.sync()?.1)
    }

    fn request_sums(&mut self) -> Result<()> {
        self.request(true);
        Ok(())
    }

    fn request_servo_sums(&mut self) -> Result<()> {
        self.request(false);
        Ok(())
    }

    fn take_sums(&mut self) -> Result<(Sums, Cell)> {
        let (_, totals, cell, full) = match self.done.pop_front() {
            Some(r) => r,
            None => self.take_one()?,
        };
        let mut sums = decode_sane(&totals)?;
        if !full {
            // The totals buffer still holds an older full reduction's split fabric.
            sums.fabric_strong = [[f64::NAN; 3]; 3];
            sums.fabric_weak = [[f64::NAN; 3]; 3];
        }
        Ok((sums, cell))
    }

    fn state(&mut self) -> Result<State> {
        let st = self.sync()?.0;
        self.download_state(&st, self.cell)
    }

    fn forces(&mut self) -> Result<super::ForcesAndTorques> {
        self.sync()?;
        let n = self.b.lay.n as usize;
        let out: Vec<PartOut> =
            bytemuck::pod_collect_to_vec(&download(&self.ctx, &self.b.pout, 0, n as u64 * 32)?);
        let v3 = |a: [f32; 4]| -> [f64; 3] { std::array::from_fn(|k| a[k] as f64) };
        Ok((
            out.iter().map(|o| v3(o.f)).collect(),
            out.iter().map(|o| v3(o.t)).collect(),
        ))
    }

    fn bytes_per_particle(&self) -> f64 {
        self.b.total_bytes as f64 / self.b.lay.n as f64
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
