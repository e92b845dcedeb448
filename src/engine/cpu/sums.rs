//! The sums over contacts and particles (`engine::Sums`), added one after the other in pair and
//! particle order, so that they depend on nothing but the state. GPU twin: engine/gpu/reduce.rs.

use super::shards::Shards;
use super::{lane, larger, CpuEngine, SpringBlock, IN_CONTACT, LANES, SLIDING};
use crate::cell::Cell;
use crate::engine::{Sums, Want};
use crate::vec3::*;
use anyhow::Result;

/// Per-contact quantities the sums need, from the stored force and the current branch vector.
struct ContactView {
    branch: [f64; 3],
    n: [f64; 3],
    /// Force on j (N).
    f: [f64; 3],
    fn_mag: f64,
    overlap_ratio: f64,
    /// The smaller radius of the pair (m).
    r_min: f64,
    /// The radii of i and j (m), for the contact law's stiffness and energy.
    ri: f64,
    rj: f64,
}

/// `ContactView`s of the `LANES` pairs of one block, computed side by side (the same arithmetic
/// lane by lane as one at a time, so the same bits), for the sums to add in pair order.
#[derive(Clone, Copy, Default)]
struct ViewLanes {
    branch: [[f64; LANES]; 3],
    n: [[f64; LANES]; 3],
    f: [[f64; LANES]; 3],
    fn_mag: [f64; LANES],
    overlap_ratio: [f64; LANES],
    r_min: [f64; LANES],
    ri: [f64; LANES],
    rj: [f64; LANES],
}

impl ViewLanes {
    fn lane(&self, l: usize) -> ContactView {
        ContactView {
            branch: lane(&self.branch, l),
            n: lane(&self.n, l),
            f: lane(&self.f, l),
            fn_mag: self.fn_mag[l],
            overlap_ratio: self.overlap_ratio[l],
            r_min: self.r_min[l],
            ri: self.ri[l],
            rj: self.rj[l],
        }
    }
}

impl CpuEngine {
    /// The views of block `b`'s pairs (lanes past the last pair: pair 0 again, never added, as
    /// they are not in contact).
    #[inline(always)]
    fn view_lanes(&self, b: usize) -> ViewLanes {
        let mut v = ViewLanes::default();
        let (mut si, mut sj) = ([[0.0; LANES]; 3], [[0.0; LANES]; 3]);
        for l in 0..LANES {
            let k = if b * LANES + l < self.pairs.len() {
                b * LANES + l
            } else {
                0
            };
            let [i, j] = self.pairs[k];
            let (bi, bj) = (&self.bodies[i as usize], &self.bodies[j as usize]);
            let o = &self.outs[k].force;
            for a in 0..3 {
                si[a][l] = bi.s[a];
                sj[a][l] = bj.s[a];
                v.f[a][l] = o[a];
            }
            (v.ri[l], v.rj[l]) = (bi.r, bj.r);
        }
        // Loads first, then the arithmetic lane by lane (`Cell::branch` written out, as in the
        // force pass), so that it vectorises: one `contact_view` a lane ran the servo reading
        // 1.6x slower.
        for l in 0..LANES {
            for a in 0..3 {
                v.branch[a][l] = Cell::min_image(sj[a][l] - si[a][l]) * self.cell.length[a];
                v.f[a][l] *= -1.0;
            }
            let branch = lane(&v.branch, l);
            let d = norm(branch);
            let n = scale(branch, 1.0 / d);
            for a in 0..3 {
                v.n[a][l] = n[a];
            }
            let (ri, rj) = (v.ri[l], v.rj[l]);
            v.r_min[l] = ri.min(rj);
            v.fn_mag[l] = dot(lane(&v.f, l), n);
            v.overlap_ratio[l] = (ri + rj - d) / v.r_min[l];
        }
        v
    }

    /// Every block with a pair in contact, and its views.
    fn contact_blocks(&self) -> impl Iterator<Item = (usize, ViewLanes)> + '_ {
        self.springs
            .iter()
            .enumerate()
            .filter(|(_, block)| in_contact(block))
            .map(|(b, _)| (b, self.view_lanes(b)))
    }

    /// The sums `want` holds (see `Want`; those it leaves out NaN, the sliding count 0), each the
    /// full reading's bits.
    pub(super) fn all_sums(&self, want: Want) -> Result<Sums> {
        let (full, stress) = (want == Want::Full, want == Want::Stress);
        // On one thread: the reading split over two (the servo's sums on one, the fabric on the
        // other) shortened the sums by a few per cent, yet the preparation ran 0.96× as long
        // without it (4 alternating pairs), so it went. A stress reading on several threads
        // is the same sums in the same order, its terms computed side by side (`team_stress`).
        #[cfg(target_arch = "x86_64")]
        let team =
            !full && self.threads > 1 && self.springs.len() >= TEAM_BLOCKS && self.unit.avx2();
        #[cfg(not(target_arch = "x86_64"))]
        let team = false;
        let (mut s, (net, kinetic)) = match team {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU has AVX2, just checked.
            true => unsafe { self.team_stress(stress) },
            _ => (self.contact_sums(full), self.particle_sums(stress)),
        };
        if full {
            self.strong_weak(&mut s);
        } else {
            let nan = [[f64::NAN; 3]; 3];
            (s.fabric, s.fabric_strong, s.fabric_weak) = (nan, nan, nan);
            s.elastic_energy = f64::NAN;
        }
        (s.sum_net_force, s.kinetic_energy) = (net, kinetic);
        s.check_finite()
    }

    /// The sums over particles: the net force (NaN for a stress reading, which leaves it out)
    /// and the kinetic energy, each added in particle order.
    fn particle_sums(&self, stress: bool) -> (f64, f64) {
        let (mut net, mut kinetic) = (0.0, 0.0);
        for ((b, m), c) in self.bodies.iter().zip(&self.net).zip(&self.consts) {
            if !stress {
                net += norm(m.force);
            }
            kinetic += 0.5 * c.mass * dot(b.v, b.v) + 0.5 * c.inertia * dot(b.w, b.w);
        }
        (if stress { f64::NAN } else { net }, kinetic)
    }

    /// Contact `c`'s share of the shear servo's sums.
    #[inline(always)]
    fn add_stress(&self, s: &mut Sums, c: &ContactView) {
        for a in 0..3 {
            for b in 0..3 {
                s.force_branch[a][b] += c.f[a] * c.branch[b];
            }
            let overlap = c.overlap_ratio * c.r_min;
            s.stiffness[a] += self
                .law
                .affine_stiffness(c.branch[a] * c.n[a], overlap, c.ri, c.rj);
        }
        s.sum_normal_force += c.fn_mag;
        s.max_overlap_ratio = larger(s.max_overlap_ratio, c.overlap_ratio);
        s.n_contacts += 1;
    }

    /// Contact `c`'s (lane `l` of `block`) share of the fabric, the sliding count and the
    /// elastic energy.
    #[inline(always)]
    fn add_fabric(&self, s: &mut Sums, c: &ContactView, block: &SpringBlock, l: usize) {
        for a in 0..3 {
            for b in 0..3 {
                s.fabric[a][b] += c.n[a] * c.n[b];
            }
        }
        s.n_sliding += (block.flags[l] & SLIDING != 0) as u64;
        let overlap = c.overlap_ratio * c.r_min;
        s.elastic_energy += self
            .law
            .elastic_energy(overlap, c.ri, c.rj, lane(&block.ft, l));
    }

    /// The sums over contacts but the strong and weak fabric (and without `all`, but the fabric,
    /// the sliding count and the elastic energy too), on the widest vector unit this CPU has
    /// (the same arithmetic, so the same bits).
    fn contact_sums(&self, all: bool) -> Sums {
        #[cfg(target_arch = "x86_64")]
        if self.unit.avx2() {
            // SAFETY: the unit is AVX2 only where the CPU has it (`VectorUnit::here`).
            return unsafe {
                match all {
                    true => self.contact_sums_avx2::<true>(),
                    false => self.stress_sums_avx2(),
                }
            };
        }
        match all {
            true => self.contact_sums_any::<true>(),
            false => self.contact_sums_any::<false>(),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn contact_sums_avx2<const ALL: bool>(&self) -> Sums {
        self.contact_sums_any::<ALL>()
    }

    /// `contact_sums_any::<false>` (the shear servo's reading) with each contact's rows of the
    /// stress and the stiffness added as vectors: the same products added in the same order
    /// element by element, so the same bits (the sums phase of a shear about a tenth shorter).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn stress_sums_avx2(&self) -> Sums {
        let mut acc = StressAcc::new();
        for (b, _) in self
            .springs
            .iter()
            .enumerate()
            .filter(|(_, s)| in_contact(s))
        {
            acc.add(&self.stress_terms(b));
        }
        acc.sums()
    }

    /// Block `b`'s terms of the stress reading.
    #[inline(always)]
    fn stress_terms(&self, b: usize) -> StressTerms {
        let views = self.view_lanes(b);
        let stiff = std::array::from_fn(|a| {
            std::array::from_fn(|l| {
                let overlap = views.overlap_ratio[l] * views.r_min[l];
                self.law.affine_stiffness(
                    views.branch[a][l] * views.n[a][l],
                    overlap,
                    views.ri[l],
                    views.rj[l],
                )
            })
        });
        StressTerms {
            flags: self.springs[b].flags,
            branch: views.branch,
            f: views.f,
            stiff,
            fn_mag: views.fn_mag,
            overlap_ratio: views.overlap_ratio,
        }
    }

    /// The terms of `blocks`' blocks in contact into `slot`, in block order; how many.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn stress_terms_of(
        &self,
        blocks: std::ops::Range<usize>,
        slot: &mut [StressTerms],
    ) -> usize {
        let mut len = 0;
        for b in blocks.filter(|&b| in_contact(&self.springs[b])) {
            slot[len] = self.stress_terms(b);
            len += 1;
        }
        len
    }

    /// `stress_sums_avx2` and `particle_sums` on the team: chunks of `SUM_CHUNK` blocks have
    /// their terms computed by any thread into a ring of slots, and one thread adds them in
    /// block order as they come (so the same sums in the same order: the same bits), computing
    /// its next chunk itself where no other thread has taken it; another thread adds the
    /// particles' sums first.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn team_stress(&self, stress: bool) -> (Sums, (f64, f64)) {
        use std::sync::atomic::{AtomicU8, AtomicUsize, Ordering::*};
        let blocks = self.springs.len();
        let chunks = blocks.div_ceil(SUM_CHUNK);
        let slots = (4 * self.threads).clamp(8, 64);
        // Kept from reading to reading; a slot's terms are written before they are read.
        let mut ring = std::mem::take(&mut *self.ring.lock().unwrap());
        ring.resize(slots * SUM_CHUNK, StressTerms::default());
        let mut lens = vec![0usize; slots];
        let (slot, lens) = (Shards::new(&mut ring), Shards::new(&mut lens));
        let state: Vec<AtomicU8> = (0..chunks).map(|_| AtomicU8::new(FREE)).collect();
        // The chunks added so far.
        let added = AtomicUsize::new(0);
        // Chunk c's terms into its slot; the slot is free (chunk c - slots is added).
        let fill = |c: usize| {
            let from = c * SUM_CHUNK;
            let slot = slot.part(c % slots * SUM_CHUNK..(c % slots + 1) * SUM_CHUNK);
            lens.part(c % slots..c % slots + 1)[0] =
                self.stress_terms_of(from..(from + SUM_CHUNK).min(blocks), slot);
        };
        // A helper fills the free chunk farthest ahead in the ring, so that the adder, which
        // takes its next chunk itself where it is free, meets a helper's chunk late, when it
        // is most likely done (a helper without a core holds it up only there).
        let help = || loop {
            let from = added.load(Acquire);
            if from >= chunks {
                return;
            }
            let window = from..(from + slots).min(chunks);
            match window.rev().find(|&c| take(&state[c])) {
                Some(c) => {
                    fill(c);
                    state[c].store(READY, Release);
                }
                None => super::team::wait(|| added.load(Acquire) != from),
            }
        };
        let mut sums = Sums::default();
        let mut particles = [(0.0, 0.0)];
        let (out, part) = (
            Shards::new(std::slice::from_mut(&mut sums)),
            Shards::new(&mut particles),
        );
        // SAFETY (the three parts): the adder reads a slot once its chunk is ready and frees it
        // after; a helper fills a slot only once the chunk that last held it is added, and only
        // a chunk it has taken from FREE; the particle sums are written once.
        self.team.phases([self.threads], &|_, p| match p {
            0 => {
                let mut acc = StressAcc::new();
                for c in 0..chunks {
                    if take(&state[c]) {
                        fill(c);
                    } else {
                        super::team::wait(|| state[c].load(Acquire) == READY);
                    }
                    let len = lens.read(c % slots..c % slots + 1)[0];
                    acc.add_all(slot.read(c % slots * SUM_CHUNK..c % slots * SUM_CHUNK + len));
                    added.store(c + 1, Release);
                }
                out.part(0..1)[0] = acc.sums();
            }
            1 => {
                part.part(0..1)[0] = self.particle_sums(stress);
                help();
            }
            _ => help(),
        });
        *self.ring.lock().unwrap() = ring;
        (sums, particles[0])
    }

    /// Each contact's terms added in pair order.
    #[inline(always)]
    fn contact_sums_any<const ALL: bool>(&self) -> Sums {
        let mut s = Sums::default();
        for (b, views) in self.contact_blocks() {
            let block = &self.springs[b];
            for l in (0..LANES).filter(|&l| block.flags[l] & IN_CONTACT != 0) {
                let c = views.lane(l);
                self.add_stress(&mut s, &c);
                if ALL {
                    self.add_fabric(&mut s, &c, block, l);
                    if let (Some(rolling), Some(roll)) = (self.law.rolling, self.rolls.get(b)) {
                        let r_star = crate::contact::effective_radius(c.ri, c.rj);
                        let kn = self.law.normal.stiffness(c.overlap_ratio * c.r_min, r_star);
                        s.elastic_energy += rolling.energy(lane(roll, l), kn);
                    }
                }
            }
        }
        s
    }

    /// Strong contacts need the mean normal force first: a second pass.
    fn strong_weak(&self, s: &mut Sums) {
        if s.n_contacts == 0 {
            return;
        }
        let mean = s.sum_normal_force / s.n_contacts as f64;
        for (b, views) in self.contact_blocks() {
            let block = &self.springs[b];
            for l in (0..LANES).filter(|&l| block.flags[l] & IN_CONTACT != 0) {
                let c = views.lane(l);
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
    }
}

/// Whether a block has a pair in contact.
#[inline(always)]
fn in_contact(block: &SpringBlock) -> bool {
    block.flags.iter().any(|f| f & IN_CONTACT != 0)
}

/// Blocks in a chunk of the stress reading on the team (`CpuEngine::team_stress`).
const SUM_CHUNK: usize = 32;

/// A chunk's state in `team_stress`'s ring of slots: free, taken by a thread, its terms ready.
#[cfg(target_arch = "x86_64")]
const FREE: u8 = 0;
#[cfg(target_arch = "x86_64")]
const TAKEN: u8 = 1;
#[cfg(target_arch = "x86_64")]
const READY: u8 = 2;

/// Take a chunk that is free (for this thread to compute its terms); false if another has it.
#[cfg(target_arch = "x86_64")]
fn take(state: &std::sync::atomic::AtomicU8) -> bool {
    use std::sync::atomic::Ordering::{Acquire, Relaxed};
    state
        .compare_exchange(FREE, TAKEN, Acquire, Relaxed)
        .is_ok()
}

/// Blocks from which a stress reading is taken on the team: on two threads (2026-12-24, the
/// committed sample tiled), a reading of 7634 blocks took 120 µs against 194 µs on one, while
/// one of 955 blocks did not gain from the second thread.
pub(super) const TEAM_BLOCKS: usize = 2048;

/// One block's terms of the stress reading: what it adds of its views, and each lane's affine
/// stiffness.
#[derive(Clone, Copy, Default)]
pub(super) struct StressTerms {
    flags: [u8; LANES],
    branch: [[f64; LANES]; 3],
    f: [[f64; LANES]; 3],
    stiff: [[f64; LANES]; 3],
    fn_mag: [f64; LANES],
    overlap_ratio: [f64; LANES],
}

/// The stress reading's running sums: the stress and stiffness rows as vectors.
#[cfg(target_arch = "x86_64")]
struct StressAcc {
    force_branch: [std::arch::x86_64::__m256d; 3],
    stiffness: std::arch::x86_64::__m256d,
    s: Sums,
}

#[cfg(target_arch = "x86_64")]
impl StressAcc {
    /// # Safety
    /// The CPU has AVX2 (as for every method).
    #[target_feature(enable = "avx2")]
    unsafe fn new() -> Self {
        use std::arch::x86_64::*;
        StressAcc {
            force_branch: [_mm256_setzero_pd(); 3],
            stiffness: _mm256_setzero_pd(),
            s: Sums::default(),
        }
    }

    /// A block's contacts, lane by lane.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn add(&mut self, t: &StressTerms) {
        use super::lanes::rows_of;
        use std::arch::x86_64::*;
        let lanes = |v: &[[f64; LANES]; 3]| {
            let [x, y, z] = v.map(|c| _mm256_loadu_pd(c.as_ptr()));
            rows_of([x, y, z, _mm256_setzero_pd()])
        };
        let (views, s) = (t, &mut self.s);
        let (branch, stiff) = (lanes(&views.branch), lanes(&t.stiff));
        for l in (0..LANES).filter(|&l| t.flags[l] & IN_CONTACT != 0) {
            for (a, row) in self.force_branch.iter_mut().enumerate() {
                let f = _mm256_set1_pd(views.f[a][l]);
                *row = _mm256_add_pd(*row, _mm256_mul_pd(f, branch[l]));
            }
            self.stiffness = _mm256_add_pd(self.stiffness, stiff[l]);
            s.sum_normal_force += views.fn_mag[l];
            s.max_overlap_ratio = larger(s.max_overlap_ratio, views.overlap_ratio[l]);
            s.n_contacts += 1;
        }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn add_all(&mut self, terms: &[StressTerms]) {
        for t in terms {
            self.add(t);
        }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn sums(self) -> Sums {
        use super::lanes::lanes_of;
        let three = |v| {
            let [x, y, z, _] = lanes_of(v);
            [x, y, z]
        };
        Sums {
            force_branch: self.force_branch.map(three),
            stiffness: three(self.stiffness),
            ..self.s
        }
    }
}
