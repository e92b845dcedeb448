//! The f64 CPU reference engine: cell-list binning, a half neighbour list with Verlet skin and
//! tangential history, per-contact forces, a per-particle gather in a fixed order, and leapfrog
//! (velocity-Verlet with half-step velocities) integration with viscous body damping.
//!
//! Determinism: every contact's force is computed once into its own slot, and every particle sums its
//! contacts in list order (own pairs, then the pairs where it is the second particle, by pair index).
//! No result depends on how work is split between threads, so `--threads 1` and `--threads N` are
//! bit-identical, and forces are equal and opposite by construction.

use super::{
    strain_ahead, BodyConstants, ContactHistory, Counters, Engine, EngineInfo, FireState, FireStep,
    FireSums, Kick, ListRule, ListSchedule, Physics, State, Sums, FIRE_GROUP,
};
use crate::cell::Cell;
use crate::contact::{ContactLaw, PairLanes, LANES};
use crate::vec3::*;
use anyhow::Result;
use rayon::prelude::*;

/// The per-particle state the force pass reads (hot), apart from what only the particle pass and
/// the sums touch (`Motion`), so that the pair loop's random accesses pull in no unused bytes.
#[derive(Clone, Copy, Default)]
struct Body {
    s: [f64; 3],
    v: [f64; 3],
    w: [f64; 3],
    /// Radius (m), here too so that a pair needs no third random access.
    r: f64,
}

#[derive(Clone, Copy, Default)]
struct Motion {
    /// Displacement since the last neighbour-list build (m), for the rebuild criterion.
    disp: [f64; 3],
    force: [f64; 3],
    torque: [f64; 3],
}

/// The persistent state of `LANES` consecutive pairs (pair k is lane k % LANES of block
/// k / LANES), laid out as the force pass's vector lanes so that it loads and stores them whole.
#[derive(Clone, Copy, Default)]
struct SpringBlock {
    /// Tangential spring, force on the first particle (N).
    ft: [[f64; LANES]; 3],
    /// bit 0: in contact at the last step; bit 1: sliding.
    flags: [u8; LANES],
}

/// What the force pass leaves for the gather, for `LANES` consecutive pairs.
#[derive(Clone, Copy, Default)]
struct OutBlock {
    /// Force on the first particle (N).
    force: [[f64; LANES]; 3],
    n_cross_ft: [[f64; LANES]; 3],
}

#[inline(always)]
fn lane(v: &[[f64; LANES]; 3], l: usize) -> [f64; 3] {
    [v[0][l], v[1][l], v[2][l]]
}

/// What a particle pass leaves for the list rule and FIRE.
#[derive(Clone, Copy, Default)]
struct PassOut {
    /// Largest squared displacement since the build (m²), speed and per-step velocity change (m²/s²).
    max_d2: f64,
    max_v2: f64,
    max_dv2: f64,
    fire: FireSums,
}

const IN_CONTACT: u8 = 1;
const SLIDING: u8 = 2;
/// Work items per rayon task: large enough to amortise scheduling, small enough to balance 2–16 cores.
const CHUNK: usize = 512;

pub struct CpuEngine {
    phys: Physics,
    law: ContactLaw,
    cell: Cell,
    radius: Vec<f64>,
    consts: Vec<BodyConstants>,
    /// Translational and rotational kick coefficients per particle.
    kicks: Vec<[Kick; 2]>,
    bodies: Vec<Body>,
    motion: Vec<Motion>,
    /// Neighbour pairs (i < j), sorted by (i, j).
    pairs: Vec<[u32; 2]>,
    /// Per-pair state and force-pass output in blocks of `LANES` pairs.
    springs: Vec<SpringBlock>,
    outs: Vec<OutBlock>,
    /// CSR over pairs by first particle: pairs own_start[i]..own_start[i+1] have `i` first.
    own_start: Vec<u32>,
    /// CSR of pair indices where the particle is second, each segment in increasing pair index.
    rev_start: Vec<u32>,
    rev_pairs: Vec<u32>,
    /// Cell lengths at the last build, for the affine part of the rebuild criterion.
    build_length: [f64; 3],
    max_radius: f64,
    rebuilds: u64,
    /// Largest squared displacement since the last build (m²), from the last particle pass.
    max_disp2: f64,
    /// Largest squared speed (m²/s²) and per-step velocity change (m²/s²) since the last list
    /// decision.
    max_v2: f64,
    max_dv2: f64,
    /// Which steps decide on a rebuild.
    schedule: ListSchedule,
    /// Guards that fired between decisions (see `ListRule`).
    replays: u64,
    /// Shared so that `advance` can enter it once for all its steps (see there).
    pool: std::sync::Arc<rayon::ThreadPool>,
    threads: usize,
    /// Sums asked for by `request_sums`, oldest first.
    requested: std::collections::VecDeque<(Sums, Cell)>,
    /// The minimiser's state and the sums of the last kick (`Physics::fire`).
    fire: Option<FireState>,
    fire_last: FireSums,
}

impl CpuEngine {
    pub fn new(state: &State, phys: Physics, threads: usize) -> Result<Self> {
        let threads = if threads == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            threads
        };
        let pool = std::sync::Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?,
        );
        let n = state.len();
        let bodies = (0..n)
            .map(|i| Body {
                s: state.pos[i],
                v: state.vel[i],
                w: state.omega[i],
                r: state.radius[i],
            })
            .collect();
        let mut e = CpuEngine {
            phys,
            law: phys.law,
            cell: state.cell,
            radius: state.radius.clone(),
            consts: state.radius.iter().map(|&r| phys.body(r)).collect(),
            kicks: state
                .radius
                .iter()
                .map(|&r| {
                    let c = phys.body(r);
                    [
                        Kick::new(c.mass, c.c_trans, phys.dt),
                        Kick::new(c.inertia, c.c_rot, phys.dt),
                    ]
                })
                .collect(),
            bodies,
            motion: vec![Motion::default(); n],
            pairs: Vec::new(),
            springs: Vec::new(),
            outs: Vec::new(),
            own_start: Vec::new(),
            rev_start: Vec::new(),
            rev_pairs: Vec::new(),
            build_length: state.cell.length,
            max_radius: state.max_radius(),
            rebuilds: 0,
            max_disp2: 0.0,
            max_v2: 0.0,
            max_dv2: 0.0,
            schedule: ListSchedule::new(phys.check_every),
            replays: 0,
            pool,
            threads,
            requested: Default::default(),
            fire: phys.fire.as_ref().map(FireState::new),
            fire_last: FireSums::default(),
        };
        e.check_cell()?;
        e.rebuild(&state.contacts);
        // Evaluate the contacts of the given state with a zero-length step, which leaves the springs
        // as they are: the sums of a fresh engine then describe its state (the first series row and
        // the first servo update need the real stresses).
        e.force_pass([0.0; 3], 0.0);
        Ok(e)
    }

    /// Neighbour-list rebuilds so far.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    fn check_cell(&self) -> Result<()> {
        self.cell.check_images(self.max_radius)
    }

    fn history(&self) -> Vec<ContactHistory> {
        (0..self.pairs.len())
            .filter(|&k| self.flags(k) & IN_CONTACT != 0)
            .map(|k| ContactHistory {
                i: self.pairs[k][0],
                j: self.pairs[k][1],
                ft: self.spring_ft(k),
            })
            .collect()
    }

    fn flags(&self, k: usize) -> u8 {
        self.springs[k / LANES].flags[k % LANES]
    }

    fn spring_ft(&self, k: usize) -> [f64; 3] {
        lane(&self.springs[k / LANES].ft, k % LANES)
    }

    /// Rebuild the neighbour list by cell-list binning (O(N)), carrying the tangential history of
    /// `old` (sorted by (i, j)) into the new list.
    fn rebuild(&mut self, old: &[ContactHistory]) {
        let n = self.bodies.len();
        let skin = self.phys.skin;
        let cutoff = 2.0 * self.max_radius + skin;
        let len = self.cell.length;
        let nc: [usize; 3] = std::array::from_fn(|k| ((len[k] / cutoff).floor() as usize).max(1));
        let cell_of = |s: &[f64; 3]| -> [usize; 3] {
            std::array::from_fn(|k| ((s[k] * nc[k] as f64) as usize).min(nc[k] - 1))
        };
        let flat = |c: [usize; 3]| (c[0] * nc[1] + c[1]) * nc[2] + c[2];
        // Counting sort of particles into cells.
        let ncell = nc[0] * nc[1] * nc[2];
        let mut start = vec![0u32; ncell + 1];
        let cells: Vec<usize> = self.bodies.iter().map(|b| flat(cell_of(&b.s))).collect();
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut sorted = vec![0u32; n];
        for (i, &c) in cells.iter().enumerate() {
            sorted[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        // Distinct neighbouring cells along each axis (fewer than 3 cells: no duplicates).
        let neigh = |c: usize, m: usize| -> Vec<usize> {
            let mut v = vec![(c + m - 1) % m, c, (c + 1) % m];
            v.sort_unstable();
            v.dedup();
            v
        };
        let bodies = &self.bodies;
        let radius = &self.radius;
        let cell = self.cell;
        let lists: Vec<Vec<u32>> = self.pool.install(|| {
            (0..n)
                .into_par_iter()
                .with_min_len(CHUNK)
                .map(|i| {
                    let si = &bodies[i].s;
                    let ci = cell_of(si);
                    let mut out = Vec::new();
                    for a in neigh(ci[0], nc[0]) {
                        for b in neigh(ci[1], nc[1]) {
                            for c in neigh(ci[2], nc[2]) {
                                let cf = flat([a, b, c]);
                                for &j in &sorted[start[cf] as usize..start[cf + 1] as usize] {
                                    if (j as usize) <= i {
                                        continue;
                                    }
                                    let (_, dx) = cell.branch(si, &bodies[j as usize].s);
                                    let rc = radius[i] + radius[j as usize] + skin;
                                    if dot(dx, dx) < rc * rc {
                                        out.push(j);
                                    }
                                }
                            }
                        }
                    }
                    out.sort_unstable();
                    out
                })
                .collect()
        });
        self.own_start.clear();
        self.own_start.reserve(n + 1);
        self.own_start.push(0);
        let total: usize = lists.iter().map(|l| l.len()).sum();
        let mut pairs = Vec::with_capacity(total);
        for (i, l) in lists.iter().enumerate() {
            pairs.extend(l.iter().map(|&j| [i as u32, j]));
            self.own_start.push(pairs.len() as u32);
        }
        drop(lists);
        // Carry the history: both lists are sorted by (i, j), so one merge finds every old contact.
        let blocks = pairs.len().div_ceil(LANES);
        let mut springs = vec![SpringBlock::default(); blocks];
        let mut k = 0;
        for h in old {
            while k < pairs.len() && (pairs[k][0], pairs[k][1]) < (h.i, h.j) {
                k += 1;
            }
            if k < pairs.len() && pairs[k] == [h.i, h.j] {
                let b = &mut springs[k / LANES];
                for a in 0..3 {
                    b.ft[a][k % LANES] = h.ft[a];
                }
                b.flags[k % LANES] = IN_CONTACT;
            }
            // An old contact missing from the new list is farther apart than r_i + r_j + skin, so
            // it has opened and its spring is rightly forgotten.
        }
        // Reverse CSR: for each particle, the pairs where it is second, by increasing pair index.
        let mut rev_start = vec![0u32; n + 1];
        for p in &pairs {
            rev_start[p[1] as usize + 1] += 1;
        }
        for i in 0..n {
            rev_start[i + 1] += rev_start[i];
        }
        let mut fill = rev_start.clone();
        let mut rev_pairs = vec![0u32; pairs.len()];
        for (k, p) in pairs.iter().enumerate() {
            let j = p[1] as usize;
            rev_pairs[fill[j] as usize] = k as u32;
            fill[j] += 1;
        }
        self.outs = vec![OutBlock::default(); blocks];
        self.pairs = pairs;
        self.springs = springs;
        self.rev_start = rev_start;
        self.rev_pairs = rev_pairs;
        for m in &mut self.motion {
            m.disp = [0.0; 3];
        }
        self.max_disp2 = 0.0;
        self.build_length = self.cell.length;
        self.rebuilds += 1;
    }

    /// Whether a pair not in the list could have come into contact: twice the largest displacement
    /// plus the affine change of the largest cutoff distance must stay within the skin.
    /// At a decision step (every `check_every`), whether the list could go stale before the next;
    /// between decisions, whether it is stale now (the guard). See `ListRule`.
    fn needs_rebuild(&mut self, length_rate: [f64; 3]) -> bool {
        let rule = ListRule {
            skin: self.phys.skin,
            cutoff: 2.0 * self.max_radius + self.phys.skin,
        };
        let strain = (0..3)
            .map(|k| (self.cell.length[k] / self.build_length[k] - 1.0).abs())
            .fold(0.0, f64::max);
        let max_disp = self.max_disp2.sqrt();
        match self.schedule.step() {
            Some(horizon) => {
                let (vmax, amax) = (self.max_v2.sqrt(), self.max_dv2.sqrt() / self.phys.dt);
                (self.max_v2, self.max_dv2) = (0.0, 0.0);
                rule.stale_within(
                    max_disp,
                    strain,
                    vmax,
                    amax,
                    horizon as f64 * self.phys.dt,
                    strain_ahead(length_rate, self.cell.length, horizon, self.phys.dt),
                )
            }
            None => {
                let stale = rule.stale(max_disp, strain);
                if stale {
                    // The guard's rebuild counts as a decision (as the GPU's replay build).
                    self.schedule.guard();
                    (self.max_v2, self.max_dv2) = (0.0, 0.0);
                    self.replays += 1;
                }
                stale
            }
        }
    }

    /// Contact forces for every listed pair at the current positions.
    fn force_pass(&mut self, length_rate: [f64; 3], dt: f64) {
        let ctx = ForceContext {
            bodies: &self.bodies,
            cell: self.cell,
            law: self.law,
            length_rate,
            dt,
        };
        let pairs = &self.pairs;
        let springs = &mut self.springs;
        let outs = &mut self.outs;
        self.pool.install(|| {
            springs
                .par_chunks_mut(CHUNK / LANES)
                .zip(outs.par_chunks_mut(CHUNK / LANES))
                .zip(pairs.par_chunks(CHUNK))
                .for_each(|((springs, outs), pairs)| ctx.run(pairs, springs, outs));
        });
    }

    /// Gather each particle's contacts in fixed order, then kick and drift; returns the largest
    /// squared displacement since the last build, speed and acceleration (maxima are
    /// order-independent, so still deterministic) and the FIRE sums of the kick, added in groups
    /// of `FIRE_GROUP` particles in a fixed order.
    fn particle_pass(&mut self, length_rate: [f64; 3], fire: Option<FireStep>) -> PassOut {
        let dt = self.phys.dt;
        let outs = &self.outs;
        let own = &self.own_start;
        let rev_start = &self.rev_start;
        let rev = &self.rev_pairs;
        let kicks = &self.kicks;
        let radius = &self.radius;
        // Positions advance with the cell length at mid-step, so ṡ = v / L is centred in time.
        let inv_lmid: [f64; 3] =
            std::array::from_fn(|k| 1.0 / (self.cell.length[k] + 0.5 * dt * length_rate[k]));
        let groups: Vec<PassOut> = self.pool.install(|| {
            self.bodies
                .par_chunks_mut(FIRE_GROUP)
                .zip(self.motion.par_chunks_mut(FIRE_GROUP))
                .enumerate()
                .with_min_len(CHUNK / FIRE_GROUP)
                .map(|(g, (bodies, motion))| {
                    let mut out = PassOut::default();
                    let mut sums = FireSums::default();
                    for (o, (b, m)) in bodies.iter_mut().zip(motion.iter_mut()).enumerate() {
                        let i = g * FIRE_GROUP + o;
                        let mut f = [0.0; 3];
                        let mut t = [0.0; 3];
                        for k in own[i] as usize..own[i + 1] as usize {
                            let (b, l) = (&outs[k / LANES], k % LANES);
                            f = add(f, lane(&b.force, l));
                            t = add(t, lane(&b.n_cross_ft, l));
                        }
                        for &k in &rev[rev_start[i] as usize..rev_start[i + 1] as usize] {
                            let (b, l) = (&outs[k as usize / LANES], k as usize % LANES);
                            f = sub(f, lane(&b.force, l));
                            t = add(t, lane(&b.n_cross_ft, l));
                        }
                        let t = scale(t, radius[i]);
                        m.force = f;
                        m.torque = t;
                        let [kt, kr] = kicks[i];
                        if let Some(fs) = fire {
                            if fs.restart {
                                b.v = [0.0; 3];
                                b.w = [0.0; 3];
                            }
                        }
                        let v_before = b.v;
                        for k in 0..3 {
                            b.v[k] = kt.apply(b.v[k], f[k]);
                            b.w[k] = kr.apply(b.w[k], t[k]);
                        }
                        if let Some(fs) = fire {
                            // The velocity at the time of the force (the kick's midpoint): the
                            // power F·v_after would be biased upward by dt·F²/m and miss every
                            // restart in a hot packing.
                            let v_sync = std::array::from_fn(|k| 0.5 * (v_before[k] + b.v[k]));
                            sums = sums.plus(FireSums::of(f, v_sync));
                            for k in 0..3 {
                                b.v[k] = (1.0 - fs.alpha) * b.v[k] + fs.mix * f[k];
                            }
                        }
                        for k in 0..3 {
                            let dx = b.v[k] * dt;
                            m.disp[k] += dx;
                            b.s[k] = Cell::wrap(b.s[k] + dx * inv_lmid[k]);
                        }
                        let dv = sub(b.v, v_before);
                        out.max_d2 = out.max_d2.max(dot(m.disp, m.disp));
                        out.max_v2 = out.max_v2.max(dot(b.v, b.v));
                        out.max_dv2 = out.max_dv2.max(dot(dv, dv));
                    }
                    out.fire = sums;
                    out
                })
                .collect()
        });
        groups.iter().fold(PassOut::default(), |a, g| PassOut {
            max_d2: a.max_d2.max(g.max_d2),
            max_v2: a.max_v2.max(g.max_v2),
            max_dv2: a.max_dv2.max(g.max_dv2),
            fire: a.fire.plus(g.fire),
        })
    }

    fn step(&mut self, length_rate: [f64; 3]) -> Result<()> {
        if self.needs_rebuild(length_rate) {
            self.check_cell()?;
            let old = self.history();
            self.rebuild(&old);
        }
        self.force_pass(length_rate, self.phys.dt);
        let fire = match (&mut self.fire, &self.phys.fire) {
            (Some(state), Some(params)) => Some(state.next(params, self.fire_last)),
            _ => None,
        };
        let pass = self.particle_pass(length_rate, fire);
        self.max_disp2 = pass.max_d2;
        self.max_v2 = self.max_v2.max(pass.max_v2);
        self.max_dv2 = self.max_dv2.max(pass.max_dv2);
        self.fire_last = pass.fire;
        for k in 0..3 {
            self.cell.length[k] += self.phys.dt * length_rate[k];
        }
        Ok(())
    }
}

/// What the force pass reads, shared by all its chunks.
struct ForceContext<'a> {
    bodies: &'a [Body],
    cell: Cell,
    law: ContactLaw,
    length_rate: [f64; 3],
    dt: f64,
}

impl ForceContext<'_> {
    /// One chunk of pairs, on the widest vector unit this CPU has (the arithmetic, and so every
    /// result, is the same on all: no fused multiply-adds are formed either way).
    fn run(&self, pairs: &[[u32; 2]], springs: &mut [SpringBlock], outs: &mut [OutBlock]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, just checked.
            return unsafe { self.run_avx2(pairs, springs, outs) };
        }
        self.run_any(pairs, springs, outs)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(
        &self,
        pairs: &[[u32; 2]],
        springs: &mut [SpringBlock],
        outs: &mut [OutBlock],
    ) {
        self.run_any(pairs, springs, outs)
    }

    /// Gather `LANES` pairs into lanes, evaluate them side by side, store the block.
    #[inline(always)]
    fn run_any(&self, pairs: &[[u32; 2]], springs: &mut [SpringBlock], outs: &mut [OutBlock]) {
        for ((pairs, spring), out) in pairs.chunks(LANES).zip(springs).zip(outs) {
            // Unused lanes of the last block: a quarter cell apart with zero radii, an open pair.
            let mut si = [[0.0; LANES]; 3];
            let mut sj = [[0.25; LANES]; 3];
            let mut p = PairLanes::default();
            for (l, pair) in pairs.iter().enumerate() {
                let (bi, bj) = (
                    &self.bodies[pair[0] as usize],
                    &self.bodies[pair[1] as usize],
                );
                for a in 0..3 {
                    si[a][l] = bi.s[a];
                    sj[a][l] = bj.s[a];
                    p.dv[a][l] = bj.v[a] - bi.v[a];
                    p.omega_i[a][l] = bi.w[a];
                    p.omega_j[a][l] = bj.w[a];
                }
                p.ri[l] = bi.r;
                p.rj[l] = bj.r;
            }
            for a in 0..3 {
                for l in 0..LANES {
                    let ds = Cell::min_image(sj[a][l] - si[a][l]);
                    p.branch[a][l] = ds * self.cell.length[a];
                    p.dv[a][l] += self.length_rate[a] * ds;
                }
            }
            p.ft = spring.ft;
            self.law.evaluate_lanes(&mut p, self.dt);
            spring.ft = p.ft;
            out.force = p.force;
            out.n_cross_ft = p.n_cross_ft;
            for l in 0..LANES {
                spring.flags[l] = p.touching[l] as u8 * IN_CONTACT + p.sliding[l] as u8 * SLIDING;
            }
        }
    }
}

/// Per-contact quantities the sums need, from the stored force and the current branch vector.
struct ContactView {
    branch: [f64; 3],
    n: [f64; 3],
    /// Force on j (N).
    f: [f64; 3],
    fn_mag: f64,
    overlap_ratio: f64,
}

impl CpuEngine {
    fn contact_view(&self, k: usize) -> ContactView {
        let [i, j] = self.pairs[k];
        let (_, branch) = self
            .cell
            .branch(&self.bodies[i as usize].s, &self.bodies[j as usize].s);
        let d = norm(branch);
        let n = scale(branch, 1.0 / d);
        let f = scale(lane(&self.outs[k / LANES].force, k % LANES), -1.0);
        let (ri, rj) = (self.radius[i as usize], self.radius[j as usize]);
        ContactView {
            branch,
            n,
            f,
            fn_mag: dot(f, n),
            overlap_ratio: (ri + rj - d) / ri.min(rj),
        }
    }
}

impl Engine for CpuEngine {
    fn info(&self) -> EngineInfo {
        EngineInfo {
            backend: "cpu".into(),
            device: format!("CPU f64 reference, {} thread(s)", self.threads),
            threads: self.threads,
        }
    }

    fn cell(&self) -> Cell {
        self.cell
    }

    fn set_friction(&mut self, friction: f64) {
        self.law.friction = friction;
    }

    fn advance(&mut self, steps: u32, length_rate: [f64; 3]) -> Result<()> {
        // Run every step from inside the pool: each pass's `install` is then a plain call on a
        // worker, instead of a hand-over from this thread and a wake-up of the workers twice a step.
        let pool = self.pool.clone();
        pool.install(|| {
            for _ in 0..steps {
                self.step(length_rate)?;
            }
            Ok(())
        })
    }

    fn sums(&mut self) -> Result<Sums> {
        let mut s = Sums::default();
        let contacts: Vec<usize> = (0..self.pairs.len())
            .filter(|&k| self.flags(k) & IN_CONTACT != 0)
            .collect();
        let kn = self.law.kn;
        for &k in &contacts {
            let c = self.contact_view(k);
            for a in 0..3 {
                for b in 0..3 {
                    s.force_branch[a][b] += c.f[a] * c.branch[b];
                    s.fabric[a][b] += c.n[a] * c.n[b];
                }
                s.stiffness[a] += kn * (c.branch[a] * c.n[a]).powi(2);
            }
            s.sum_normal_force += c.fn_mag;
            if self.flags(k) & SLIDING != 0 {
                s.n_sliding += 1;
            }
            let overlap = c.overlap_ratio
                * self.radius[self.pairs[k][0] as usize]
                    .min(self.radius[self.pairs[k][1] as usize]);
            let ft = self.spring_ft(k);
            s.elastic_energy += 0.5 * kn * overlap * overlap + 0.5 * dot(ft, ft) / self.law.kt;
            s.max_overlap_ratio = s.max_overlap_ratio.max(c.overlap_ratio);
        }
        s.n_contacts = contacts.len() as u64;
        // Strong contacts need the mean normal force first: a second pass.
        if s.n_contacts > 0 {
            let mean = s.sum_normal_force / s.n_contacts as f64;
            for &k in &contacts {
                let c = self.contact_view(k);
                let target = if c.fn_mag > mean {
                    &mut s.fabric_strong
                } else {
                    &mut s.fabric_weak
                };
                for a in 0..3 {
                    for b in 0..3 {
                        target[a][b] += c.n[a] * c.n[b];
                    }
                }
            }
        }
        for ((b, m), c) in self.bodies.iter().zip(&self.motion).zip(&self.consts) {
            s.sum_net_force += norm(m.force);
            s.kinetic_energy += 0.5 * c.mass * dot(b.v, b.v) + 0.5 * c.inertia * dot(b.w, b.w);
        }
        s.check_finite()
    }

    fn request_sums(&mut self) -> Result<()> {
        let s = self.sums()?;
        self.requested.push_back((s, self.cell));
        Ok(())
    }

    fn take_sums(&mut self) -> Result<(Sums, Cell)> {
        self.requested
            .pop_front()
            .ok_or_else(|| anyhow::anyhow!("take_sums without a pending request_sums"))
    }

    fn state(&mut self) -> Result<State> {
        Ok(State {
            cell: self.cell,
            radius: self.radius.clone(),
            pos: self.bodies.iter().map(|b| b.s).collect(),
            vel: self.bodies.iter().map(|b| b.v).collect(),
            omega: self.bodies.iter().map(|b| b.w).collect(),
            contacts: self.history(),
        })
    }

    fn forces(&mut self) -> Result<super::ForcesAndTorques> {
        Ok((
            self.motion.iter().map(|m| m.force).collect(),
            self.motion.iter().map(|m| m.torque).collect(),
        ))
    }

    fn counters(&self) -> Counters {
        Counters {
            replays: self.replays,
            ..Counters::default()
        }
    }

    fn bytes_per_particle(&self) -> f64 {
        use std::mem::size_of;
        let n = self.bodies.len().max(1) as f64;
        let bytes = self.bodies.capacity() * size_of::<Body>()
            + self.motion.capacity() * size_of::<Motion>()
            + self.radius.capacity() * 8
            + self.consts.capacity() * size_of::<BodyConstants>()
            + self.kicks.capacity() * size_of::<[Kick; 2]>()
            + self.pairs.capacity() * 8
            + self.springs.capacity() * size_of::<SpringBlock>()
            + self.outs.capacity() * size_of::<OutBlock>()
            + (self.own_start.capacity() + self.rev_start.capacity() + self.rev_pairs.capacity())
                * 4;
        bytes as f64 / n
    }
}
