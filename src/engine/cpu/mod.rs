//! The f64 CPU reference engine: cell-list binning, a half neighbour list with Verlet skin and
//! tangential history, per-contact forces, a per-particle gather in a fixed order, and leapfrog
//! (velocity-Verlet with half-step velocities) integration with viscous body damping.
//!
//! Determinism: every contact's force is computed into its own slot (a pair two threads'
//! segments share, by each from the same inputs: segments.rs), and every particle sums its
//! contacts in list order (own pairs, then the pairs where it is the second particle, by pair index).
//! The list itself is taken from a wider outer list (list.rs), and is exactly the binned one.
//! No result depends on how work is split between threads, so `--threads 1` and `--threads N` are
//! bit-identical, and forces are equal and opposite by construction.

mod force;
mod lanes;
mod list;
mod particle;
mod segments;
mod shards;
mod sums;
mod team;
mod unit;

pub use team::{capped as capped_threads, cores};

use super::{
    strain_ahead, strain_since, BodyConstants, ContactHistory, Counters, Engine, EngineInfo,
    FireState, FireStep, FireSums, Kick, ListRule, ListSchedule, PhaseTimes, Physics, State, Sums,
    Want, FIRE_GROUP,
};
use crate::cell::Cell;
use crate::contact::{ContactLaw, LANES};
use anyhow::Result;
use std::time::Instant;

/// The per-particle state the force pass reads (hot), apart from what only the particle pass and
/// the sums touch (`Motion`, `Net`), so that the pair loop's random accesses pull in no unused
/// bytes. Laid out as three aligned groups of four f64 (s and r, v and a zero, w and a zero), so
/// that the vector force pass loads each group whole and transposes four bodies into lanes.
#[derive(Clone, Copy, Default)]
#[repr(C, align(32))]
struct Body {
    s: [f64; 3],
    /// Radius (m), here too so that a pair needs no third random access.
    r: f64,
    v: [f64; 3],
    _pad_v: f64,
    w: [f64; 3],
    _pad_w: f64,
}

// The vector gather loads each group of four whole (force.rs, `gather_avx2`).
const _: () = {
    use std::mem::{align_of, offset_of, size_of};
    assert!(offset_of!(Body, r) == 24 && offset_of!(Body, v) == 32 && offset_of!(Body, w) == 64);
    assert!(size_of::<Body>() == 96 && align_of::<Body>() == 32);
};

/// Padded to four f64, so that the particle pass loads four particles' displacements whole.
#[derive(Clone, Copy, Default)]
#[repr(C, align(32))]
struct Motion {
    /// Displacement since the last neighbour-list build (m), for the rebuild criterion.
    disp: [f64; 3],
    _pad: f64,
}

/// A particle's contact force and torque at the last step of an `advance`, the only ones that
/// sums and `forces` read: kept apart from `Motion` and written on that step alone, so that the
/// other steps' particle passes stream 48 bytes a particle less.
#[derive(Clone, Copy, Default)]
struct Net {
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

/// The rolling springs of `LANES` pairs (N), laid out as `SpringBlock::ft`: kept apart from it
/// and only with rolling resistance, so that a run without it streams no byte more.
type RollBlock = [[f64; LANES]; 3];

/// What the force pass leaves for the gather, for one pair: one cache line, each vector padded
/// with a zero: the transposed store of a block writes whole vectors, and a gather reads one line.
#[derive(Clone, Copy, Default)]
#[repr(C, align(64))]
struct PairOut {
    /// Force on the first particle (N).
    force: [f64; 4],
    n_cross_ft: [f64; 4],
}

/// Chunks of the passes (`team::Team::phases`) a thread's share holds, about: enough that a
/// thread that finds its share done takes over the rest of a late one's in small pieces, few
/// enough that a chunk's fixed cost stays out of sight (on one thread, 128-sphere chunks ran
/// the particle pass of 8000 spheres about 3 % slower than one chunk, 2026-12-24).
const CHUNKS_A_SHARE: usize = 16;

/// Particles in a chunk of the passes for `n` particles on `threads` threads: whole FIRE groups
/// (whose sums the particle pass adds group by group), at least two.
fn chunk_size(n: usize, threads: usize) -> usize {
    let groups = n / (FIRE_GROUP * CHUNKS_A_SHARE * threads.max(1));
    groups.max(2) * FIRE_GROUP
}

/// Items a thread takes when `items` are shared out in contiguous runs among `threads`.
fn share(items: usize, threads: usize) -> usize {
    items.div_ceil(threads).max(1)
}

/// The larger of `a` and `b`, `a` where `b` is NaN (as `f64::max`), in one `maxsd`: `f64::max`'s
/// handling of a NaN `a` put two more instructions on each running maximum's chain (the
/// particle pass's, the sums'), and a running maximum starts at 0, never NaN.
#[inline(always)]
fn larger(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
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

/// In `CpuEngine::adj`: the particle is the pair's second.
const SECOND: u32 = 1 << 31;
const IN_CONTACT: u8 = 1;
const SLIDING: u8 = 2;

pub struct CpuEngine {
    phys: Physics,
    law: ContactLaw,
    cell: Cell,
    radius: Vec<f64>,
    consts: Vec<BodyConstants>,
    /// Translational and rotational kick coefficients per particle.
    kicks: Vec<[Kick; 2]>,
    bodies: Vec<Body>,
    /// The buffer a fused step writes the bodies' next state into
    /// (`segments.rs`), swapped with `bodies` after it; empty until then (the other steps move
    /// the bodies in place).
    next: Vec<Body>,
    motion: Vec<Motion>,
    net: Vec<Net>,
    /// Neighbour pairs (i < j), sorted by (i, j).
    pairs: Vec<[u32; 2]>,
    /// Per-pair state in blocks of `LANES` pairs, and the force pass's output a pair (as many:
    /// the last block's unused lanes included).
    springs: Vec<SpringBlock>,
    outs: Vec<PairOut>,
    /// With rolling resistance (`law.rolling`), each block's rolling springs (as `springs`) and
    /// each pair's rolling moment on its first particle (N·m, padded to four; as `outs`).
    /// Without it both are empty.
    rolls: Vec<RollBlock>,
    moments: Vec<[f64; 4]>,
    /// CSR over pairs by first particle: pairs own_start[i]..own_start[i+1] have `i` first.
    own_start: Vec<u32>,
    /// Each particle's pairs in the order its gather adds them: those where it is first, then
    /// those where it is second (flagged `SECOND`), each by increasing pair index; one CSR, so
    /// that the gather is one loop.
    adj_start: Vec<u32>,
    adj: Vec<u32>,
    /// The blocks of each chunk of the force pass: chunk c evaluates blocks
    /// `force_chunks[c]..force_chunks[c + 1]`, the blocks split evenly. Not the pairs whose
    /// first particle is in chunk c of the particle pass: particle i has fewer partners j > i
    /// the larger i is, so the first of two shares held 56 % of the committed sample's pairs
    /// (the LAMMPS deck's 52 %; three quarters were its particles in random order), and the other thread took over
    /// its last chunks every step, their springs moving from core to core.
    force_chunks: Vec<u32>,
    /// Each thread's particles and pair blocks for the step's pass, with its copies of the pairs
    /// it shares with another segment (`segments.rs`).
    segments: segments::Segments,
    /// Steps since the segments were made (`list::segment`).
    since_segmented: u64,
    /// The outer list the rebuilds take their pairs from (list.rs).
    outer: list::Outer,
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
    /// The threads of the passes: each takes the chunks of its contiguous share of the particles
    /// (and their pairs) first, then what is left of the others'.
    team: team::Team,
    threads: usize,
    /// Particles a chunk of the passes (`chunk_size`).
    chunk: usize,
    /// Sums asked for by `request_sums`, oldest first.
    requested: std::collections::VecDeque<(Sums, Cell)>,
    /// The minimiser's state and the sums of the last kick (`Physics::fire`).
    fire: Option<FireState>,
    fire_last: FireSums,
    /// The particle pass's output per group of `FIRE_GROUP` particles (kept: no allocation a step).
    groups: Vec<PassOut>,
    /// Where the steps and readings spent their time.
    times: PhaseTimes,
    /// The ring of a stress reading on the team (`sums.rs`), kept from reading to reading.
    ring: std::sync::Mutex<Vec<sums::StressTerms>>,
    /// The vector unit every pass runs on (the widest this CPU has; any gives the same bits).
    unit: unit::VectorUnit,
}

impl CpuEngine {
    pub fn new(state: &State, phys: Physics, threads: usize) -> Result<Self> {
        Self::on(state, phys, threads, unit::VectorUnit::widest())
    }

    /// `new` with every pass on `unit` (one this CPU has: `VectorUnit::here`).
    fn on(state: &State, phys: Physics, threads: usize, unit: unit::VectorUnit) -> Result<Self> {
        let threads = if threads == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            threads
        };
        let team = team::Team::new(threads)?;
        let n = state.len();
        let bodies: Vec<Body> = (0..n)
            .map(|i| Body {
                s: state.pos[i],
                v: state.vel[i],
                w: state.omega[i],
                r: state.radius[i],
                ..Body::default()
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
            next: Vec::new(),
            bodies,
            motion: vec![Motion::default(); n],
            net: vec![Net::default(); n],
            pairs: Vec::new(),
            springs: Vec::new(),
            outs: Vec::new(),
            rolls: Vec::new(),
            moments: Vec::new(),
            own_start: Vec::new(),
            adj_start: Vec::new(),
            adj: Vec::new(),
            force_chunks: Vec::new(),
            segments: Default::default(),
            since_segmented: 0,
            outer: list::Outer::new(phys.skin, state.max_radius()),
            build_length: state.cell.length,
            max_radius: state.max_radius(),
            rebuilds: 0,
            max_disp2: 0.0,
            max_v2: 0.0,
            max_dv2: 0.0,
            schedule: ListSchedule::new(phys.check_every),
            replays: 0,
            team,
            threads,
            chunk: chunk_size(n, threads),
            requested: Default::default(),
            fire: phys.fire.as_ref().map(FireState::new),
            fire_last: FireSums::default(),
            groups: Vec::new(),
            times: PhaseTimes::default(),
            ring: Default::default(),
            unit,
        };
        e.check_cell()?;
        e.rebuild(&state.contacts);
        // Evaluate the contacts of the given state with a zero-length step, which leaves the springs
        // as they are: the sums of a fresh engine then describe its state (the first series row and
        // the first servo update need the real stresses).
        e.force_pass([0.0; 3], 0.0);
        e.segments.seed(&e.springs, &e.rolls);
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
                fr: self.spring_fr(k),
            })
            .collect()
    }

    fn flags(&self, k: usize) -> u8 {
        self.springs[k / LANES].flags[k % LANES]
    }

    fn spring_ft(&self, k: usize) -> [f64; 3] {
        lane(&self.springs[k / LANES].ft, k % LANES)
    }

    /// Pair `k`'s rolling spring (N), zero without rolling resistance.
    fn spring_fr(&self, k: usize) -> [f64; 3] {
        self.rolls
            .get(k / LANES)
            .map_or([0.0; 3], |b| lane(b, k % LANES))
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
        let strain = strain_since(self.cell.length, self.build_length);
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

    /// One step; `last` (of an `advance`): keep its forces in `net`.
    fn step(&mut self, length_rate: [f64; 3], last: bool) -> Result<()> {
        let t0 = Instant::now();
        if self.needs_rebuild(length_rate) {
            self.check_cell()?;
            self.rebuild_carrying();
        }
        let t1 = Instant::now();
        // FIRE's step comes from the last kick's sums, so it is known before this step's forces.
        let fire = match (&mut self.fire, &self.phys.fire) {
            (Some(state), Some(params)) => Some(state.next(params, self.fire_last)),
            _ => None,
        };
        self.times.fused_steps += self.segments.fused as u64;
        let [t2, _] = self.passes(length_rate, fire, last);
        self.since_segmented += 1;
        if self.since_segmented == segments::TIMED_STEPS && self.segments.uneven() {
            self.segment();
        }
        let pass = PassOut::combine(&self.groups);
        self.max_disp2 = pass.max_d2;
        self.max_v2 = self.max_v2.max(pass.max_v2);
        self.max_dv2 = self.max_dv2.max(pass.max_dv2);
        self.fire_last = pass.fire;
        for k in 0..3 {
            self.cell.length[k] += self.phys.dt * length_rate[k];
        }
        let t3 = Instant::now();
        self.times.rebuild += (t1 - t0).as_secs_f64();
        self.times.force += (t2 - t1).as_secs_f64();
        self.times.particle += (t3 - t2).as_secs_f64();
        self.times.steps += 1;
        Ok(())
    }

    /// Chunks of the passes.
    fn chunks(&self) -> usize {
        self.bodies.len().div_ceil(self.chunk)
    }

    /// The step's passes: every pair's force, then every particle's gather, kick and drift
    /// (FIRE's mixing in a minimisation). Where the segments are fused (`segments.rs`), one
    /// team phase of a segment a chunk, into `next` (which then becomes `bodies`); else two
    /// phases, the force chunks, then the particle chunks, in place. Returns when the forces
    /// and the particles ended on this thread (both the pass's end where fused).
    fn passes(
        &mut self,
        length_rate: [f64; 3],
        fire: Option<FireStep>,
        keep: bool,
    ) -> [Instant; 2] {
        let (dt, n, chunk) = (self.phys.dt, self.bodies.len(), self.chunk);
        let in_place = !self.segments.fused;
        let ctx = self.force_context(length_rate, dt);
        if !in_place && self.next.len() != self.bodies.len() {
            self.next = self.bodies.clone();
        }
        let (old, next) = match in_place {
            true => (None, &mut self.bodies[..]),
            false => (Some(&self.bodies[..]), &mut self.next[..]),
        };
        let particles = particle::ParticleChunks::new(
            particle::Moving {
                old,
                next,
                motion: &mut self.motion,
                net: &mut self.net,
                groups: &mut self.groups,
                adj_start: &self.adj_start,
                adj: &self.adj,
                kicks: &self.kicks,
                cell: self.cell,
                dt,
                unit: self.unit,
            },
            length_rate,
            fire,
            keep,
        );
        let force = force::ForceChunks::new(
            &self.pairs,
            &self.force_chunks,
            &mut self.springs,
            &mut self.rolls,
            ctx,
        );
        let (outs, moments) = (
            shards::Shards::new(&mut self.outs),
            shards::Shards::new(&mut self.moments),
        );
        let times = &mut self.times.team;
        let ends = if self.segments.fused {
            let segments = self.segments.len();
            let (bounds, owned, cross) = self.segments.parts();
            let pass = segments::Pass {
                bounds,
                owned,
                cross,
                own_start: &self.own_start,
                chunk: self.chunk,
                force,
                ctx,
                particles,
                outs,
                moments,
            };
            // SAFETY: each segment runs once; it writes its own blocks, copies, outputs and
            // particles alone, and reads the bodies at the step's start, which no chunk writes.
            let [end] = self
                .team
                .phases_timed([segments], &|_, s| unsafe { pass.run(s) }, times);
            [end; 2]
        } else {
            let chunks = n.div_ceil(chunk);
            // SAFETY: phase 0 writes each chunk's springs and outputs and reads the bodies at
            // the step's start; phase 1 writes each chunk's particles and reads the outputs; a
            // chunk runs once a phase.
            let job = |p, c: usize| unsafe {
                match p {
                    0 => force.run_blocks(
                        particles.bodies(),
                        &outs,
                        &moments,
                        self.force_chunks[c] as usize..self.force_chunks[c + 1] as usize,
                    ),
                    _ => particles.run(&outs, &moments, c * chunk, ((c + 1) * chunk).min(n)),
                }
            };
            self.team.phases_timed([chunks, chunks], &job, times)
        };
        if !in_place {
            std::mem::swap(&mut self.bodies, &mut self.next);
        }
        ends
    }

    /// The reading `want` now, its time added to the sums' phase.
    fn timed_sums(&mut self, want: Want) -> Result<Sums> {
        let t0 = Instant::now();
        let s = self.all_sums(want);
        self.times.sums += t0.elapsed().as_secs_f64();
        s
    }
}

/// The CPU engine's device, as `EngineInfo` names it (with its thread count).
pub const DEVICE: &str = "CPU f64 reference";

impl Engine for CpuEngine {
    fn info(&self) -> EngineInfo {
        EngineInfo {
            backend: "cpu".into(),
            device: format!("{DEVICE}, {} thread(s)", self.threads),
            threads: self.threads,
        }
    }

    fn cell(&self) -> Cell {
        self.cell
    }

    fn advance(&mut self, steps: u32, length_rate: [f64; 3]) -> Result<()> {
        for k in 0..steps {
            self.step(length_rate, k + 1 == steps)?;
        }
        Ok(())
    }

    fn sums(&mut self) -> Result<Sums> {
        self.timed_sums(Want::Full)
    }

    /// A servo's reading leaves out the strong and weak fabric (their second pass over the
    /// contacts); a shear servo's the fabric, the elastic energy and the net force too (a fifth of
    /// the reading's time): see `Want`.
    fn request_sums(&mut self, want: Want) -> Result<()> {
        let s = self.timed_sums(want)?;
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
            self.net.iter().map(|m| m.force).collect(),
            self.net.iter().map(|m| m.torque).collect(),
        ))
    }

    fn phase_times(&self) -> Option<PhaseTimes> {
        Some(self.times)
    }

    fn counters(&self) -> Counters {
        Counters {
            replays: self.replays,
            ..Counters::default()
        }
    }

    /// What the current state and list occupy: the buffers a rebuild reuses keep the capacity
    /// of the largest list so far, which is not counted.
    fn bytes_per_particle(&self) -> f64 {
        use std::mem::size_of;
        let n = self.bodies.len().max(1) as f64;
        let bytes = (self.bodies.len() + self.next.len()) * size_of::<Body>()
            + self.motion.len() * size_of::<Motion>()
            + self.net.len() * size_of::<Net>()
            + self.radius.len() * 8
            + self.consts.len() * size_of::<BodyConstants>()
            + self.kicks.len() * size_of::<[Kick; 2]>()
            + (self.pairs.len() + self.segments.copies()) * 8
            + self.springs.len() * size_of::<SpringBlock>()
            + self.outs.len() * size_of::<PairOut>()
            + self.rolls.len() * size_of::<RollBlock>()
            + self.moments.len() * size_of::<[f64; 4]>()
            + (self.own_start.len() + self.adj_start.len() + self.adj.len()) * 4;
        bytes as f64 / n
    }
}

#[cfg(test)]
mod tests;
