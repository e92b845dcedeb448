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
mod bindings;
mod buffers;
mod canary;
mod device;
mod download;
mod forces;
mod integrate;
mod layout;
mod limits;
mod neighbours;
mod readback;
mod record;
mod reduce;
mod replay;
mod shared;
mod steps;
mod timing;
mod traits;

pub use canary::{opaque_pins, CanaryOut};

use super::spec::adapter_filter;
use super::{Batch, Engine, GpuPrecision, GpuTarget, ListSchedule, Physics, State, Sums};
use crate::cell::Cell;
use anyhow::{bail, Result};
use buffers::{Buffers, N_TOTALS};
use device::Context;
use readback::{InFlight, Readback};
use replay::Op;
use shared::{JMASK, MAX_SYSTEMS};
use std::collections::VecDeque;
use std::sync::Arc;

use limits::SLOTS_PER_SPHERE;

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

/// Whether the GPU `on` names can be opened in its precision: exit 3 if not. The context is
/// cached, so the engine opened later reuses it.
pub fn check_adapter(on: GpuTarget) -> Result<()> {
    context(on).map(|_| ())
}

/// The description of the adapter `on` picks, as the engine's `EngineInfo` gives it (with the
/// precision its kernels run in).
pub fn device_name(on: GpuTarget) -> Result<String> {
    Ok(context(on)?.describe())
}

fn context(on: GpuTarget) -> Result<Arc<Context>> {
    device::context(adapter_filter(on.adapter).as_deref(), on.precision)
}

/// Names of the adapters wgpu sees.
// Test support: the integration tests in tests/ (which cannot see `cfg(test)`) look for the
// software adapter with it; the product names adapters through `check_adapter`.
#[doc(hidden)]
pub fn list_adapters() -> Result<Vec<String>> {
    Ok(device::adapters()
        .iter()
        .map(device::describe_adapter)
        .collect())
}

/// Open the GPU engine on the GPU `on`.
pub fn open(state: &State, phys: Physics, on: GpuTarget) -> Result<Box<dyn Engine>> {
    Ok(Box::new(GpuEngine::with_precision(
        state,
        phys,
        on.adapter,
        on.precision,
    )?))
}

/// Whether systems with the physics `a` and `b` can share one engine: the kernels take the
/// contact stiffnesses, the skin and the minimiser from the shared block, and the host records one
/// decision cadence.
pub fn compatible(a: &Physics, b: &Physics) -> bool {
    a.law.shares_kernels_with(&b.law)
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
    on: GpuTarget,
) -> Result<Option<Box<dyn Batch>>> {
    if !shareable(states, phys) {
        return Ok(None);
    }
    Ok(Some(Box::new(GpuEngine::new_batch_in(
        states,
        phys,
        on.adapter,
        buffers::PAIR_GROUPS_X,
        on.precision,
    )?)))
}

/// The error-free transforms as the kernels compute them on the adapter `adapter` (else
/// TRIAX_ADAPTER, else the first hardware GPU), for each case (a, b, c, d), for a check against
/// f64 (`CanaryOut` says what each is).
pub fn df_canary(adapter: Option<&str>, cases: &[[f32; 4]]) -> Result<Vec<CanaryOut>> {
    canary::run(adapter_filter(adapter).as_deref(), cases)
}

/// `df_canary` with the `k`-th `opaque` pin of shaders/common.wgsl removed (`opaque_pins`
/// names them), or None past the last: which pins this adapter's compiler needs.
pub fn df_canary_without_pin(
    adapter: Option<&str>,
    cases: &[[f32; 4]],
    k: usize,
) -> Result<Option<Vec<CanaryOut>>> {
    canary::run_without_pin(adapter_filter(adapter).as_deref(), cases, k)
}

/// Every adapter wgpu sees, each with the limits that size an engine on it and the largest
/// sample they allow (`triax devices`).
pub fn describe_devices() -> Result<Vec<String>> {
    Ok(device::adapters()
        .iter()
        .map(|a| {
            let granted = device::granted(&a.limits());
            format!(
                "{}\n  {}\n  {}\n  {}",
                device::describe_adapter(a),
                limits::describe(&granted, buffers::PAIR_GROUPS_X),
                device::describe_features(a),
                device::describe_precisions(a)
            )
        })
        .collect())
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
    /// Submits that change the state (steps, builds, evaluations, a grow), so far: a readback
    /// issued when it stood where it stands now holds the current status.
    state_submits: std::sync::atomic::AtomicU64,
    /// The newest readback taken: `state_submits` at its issue, and its status blocks.
    newest: Option<(u64, Vec<layout::Status>)>,
    ctx: Arc<Context>,
    /// The kernels compiled for this engine's law (`device::Specialisation`).
    kernels: Arc<device::Kernels>,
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
    /// The kernels' GPU times, when asked for (`timing`).
    timing: Option<timing::Timing>,
}

impl GpuEngine {
    pub fn new(state: &State, phys: Physics, adapter: Option<&str>) -> Result<Self> {
        Self::with_precision(state, phys, adapter, GpuPrecision::Df)
    }

    /// As `new`, in the precision `want` (tests run both on one adapter).
    pub fn with_precision(
        state: &State,
        phys: Physics,
        adapter: Option<&str>,
        want: GpuPrecision,
    ) -> Result<Self> {
        Self::new_batch_in(&[state], &[phys], adapter, buffers::PAIR_GROUPS_X, want)
    }

    /// One engine for the systems `states` (1 to `MAX_SYSTEMS`, all of one size), system s with
    /// the physics `phys[s]` (all `compatible`), in the precision `want`, its pair grid `pair_x`
    /// workgroups wide.
    pub fn new_batch_in(
        states: &[&State],
        phys: &[Physics],
        adapter: Option<&str>,
        pair_x: u32,
        want: GpuPrecision,
    ) -> Result<Self> {
        if !shareable(states, phys) {
            bail!(
                "one GPU engine holds 1 to {MAX_SYSTEMS} systems of one size that share kn, kt, \
                 the skin, run.rebuild_check_every and the minimiser"
            );
        }
        let ctx = device::context(adapter_filter(adapter).as_deref(), want)?;
        let n = states[0].len() as u32;
        if n == 0 {
            bail!("the GPU engine takes at least one sphere");
        }
        let nsys = states.len() as u32;
        limits::check_fits(&ctx.limits, &ctx.info.name, n, nsys, pair_x)?;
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
        // Never more than the adapter can bind (a state with more contacts than 4 a sphere): a
        // list that needs more overflows at its first build and fails there with the numbers.
        let cap = cap.min(limits::max_pair_slots(&ctx.limits, pair_x) / nsys);
        let b = Buffers::new(&ctx, states, phys, cap, ncell_cap, pair_x)?;
        let timing = timing::Timing::asked()
            .then(|| timing::Timing::open(&ctx))
            .flatten();
        let kernels = ctx.kernels(device::Specialisation::of(&phys[0].law))?;
        let mut e = GpuEngine {
            timing,
            kernels,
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
            state_submits: Default::default(),
            newest: None,
        };
        let all = vec![true; e.sys.len()];
        e.build_now(&all);
        e.evaluate_now();
        e.sync()?;
        Ok(e)
    }

    /// Time every kernel from now on (as TRIAX_GPU_TIMESTAMPS=1 does from the open), where the
    /// adapter has timestamp queries inside passes: `Engine::phase_times` then gives their GPU
    /// time by phase. Returns whether it does.
    pub fn time_kernels(&mut self) -> bool {
        if self.timing.is_none() {
            self.timing = timing::Timing::open(&self.ctx);
        }
        self.timing.is_some()
    }

    fn nsys(&self) -> usize {
        self.sys.len()
    }

    /// The precision the kernels run in: `F64` or `Df` (auto resolved at open).
    pub fn precision(&self) -> GpuPrecision {
        self.ctx.precision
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

    /// Rebuild every system's neighbour list now, between steps (the history carry alone).
    // Test support: tests/gpu.rs compares a fresh list with the brute-force pairs (tests/ cannot
    // see `cfg(test)`); the engine itself rebuilds only by its own decisions.
    #[doc(hidden)]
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
