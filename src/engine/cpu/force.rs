//! The force pass: every listed pair's contact force, computed once into its own slot, on the
//! widest vector unit this CPU has.

#[cfg(target_arch = "x86_64")]
use super::lanes::{load_transposed, rows_of};
use super::shards::Shards;
use super::unit::VectorUnit;
use super::{lane, Body, CpuEngine, PairOut, RollBlock, SpringBlock, IN_CONTACT, SLIDING};
use crate::cell::Cell;
use crate::contact::effective_radius;
use crate::contact::rolling::{Rolling, RollingPair};
use crate::contact::{ContactLaw, PairLanes, PaperSprings, LANES};
use crate::vec3::*;

impl CpuEngine {
    /// Contact forces for every listed pair at the current positions (a pass alone: the engine's
    /// first evaluation).
    pub(super) fn force_pass(&mut self, length_rate: [f64; 3], dt: f64) {
        let chunks = self.chunks();
        let ctx = self.force_context(length_rate, dt);
        let bodies = Shards::new(&mut self.bodies);
        let outs = Shards::new(&mut self.outs);
        let moments = Shards::new(&mut self.moments);
        let force = ForceChunks::new(
            &self.pairs,
            &self.force_chunks,
            &mut self.springs,
            &mut self.rolls,
            ctx,
        );
        // SAFETY: a phase of force chunks alone (see `ForceChunks::run`).
        self.team.phases([chunks], &|_, c| unsafe {
            force.run(&bodies, &outs, &moments, c)
        });
    }

    /// What every force chunk of a step at `length_rate` and `dt` reads but the bodies (which
    /// each pass gives its chunks: `ForceChunks::run`).
    pub(super) fn force_context(&self, length_rate: [f64; 3], dt: f64) -> ForceContext<'static> {
        ForceContext {
            bodies: &[],
            cell: self.cell,
            law: self.law,
            length_rate,
            dt,
            unit: self.unit,
        }
    }
}

/// The force pass in chunks: chunk c evaluates blocks `blocks[c]..blocks[c + 1]`
/// (`CpuEngine::force_chunks`), or in runs of blocks (`run_blocks`).
pub(super) struct ForceChunks<'a> {
    pairs: &'a [[u32; 2]],
    blocks: &'a [u32],
    /// Where block 0's outputs go in `outs` (and `moments`), in blocks: 0 for the list's pairs,
    /// past them for a segment's copies (`segments.rs`).
    out_block: usize,
    springs: Shards<'a, SpringBlock>,
    /// Rolling springs, as `springs`; empty without rolling resistance.
    rolls: Shards<'a, RollBlock>,
    /// All but the bodies, which each chunk reads as it runs.
    ctx: ForceContext<'a>,
}

impl<'a> ForceChunks<'a> {
    pub(super) fn new(
        pairs: &'a [[u32; 2]],
        blocks: &'a [u32],
        springs: &'a mut [SpringBlock],
        rolls: &'a mut [RollBlock],
        ctx: ForceContext<'a>,
    ) -> Self {
        ForceChunks {
            pairs,
            blocks,
            out_block: 0,
            springs: Shards::new(springs),
            rolls: Shards::new(rolls),
            ctx,
        }
    }

    /// Chunk `c`: its blocks' springs and outputs (and rolling springs and moments, where the
    /// law has rolling resistance).
    ///
    /// # Safety
    /// In this phase no chunk writes `bodies`, no other chunk touches `outs` or `moments`, and
    /// chunk `c` runs once.
    pub(super) unsafe fn run(
        &self,
        bodies: &Shards<Body>,
        outs: &Shards<PairOut>,
        moments: &Shards<[f64; 4]>,
        c: usize,
    ) {
        let (from, to) = (self.blocks[c] as usize, self.blocks[c + 1] as usize);
        self.run_blocks(bodies.all(), outs, moments, from..to);
    }

    /// The pairs with the outputs at `out_block` (`segments.rs`).
    pub(super) fn with_outputs_at(self, out_block: usize) -> Self {
        ForceChunks { out_block, ..self }
    }

    /// Blocks `blocks`: their springs and outputs (as `run`), reading `bodies`.
    ///
    /// # Safety
    /// No other run touches these blocks' springs, outputs or moments while this one runs.
    pub(super) unsafe fn run_blocks(
        &self,
        bodies: &[Body],
        outs: &Shards<PairOut>,
        moments: &Shards<[f64; 4]>,
        blocks: std::ops::Range<usize>,
    ) {
        let (from, to) = (blocks.start, blocks.end);
        let pair = |block: usize| (block * LANES).min(self.pairs.len());
        let ctx = ForceContext { bodies, ..self.ctx };
        let at = |block: usize| (self.out_block + block) * LANES;
        let rolls = match ctx.law.rolling {
            Some(_) => Rolls {
                springs: self.rolls.part(from..to),
                moments: moments.part(at(from)..at(to)),
            },
            None => Rolls::default(),
        };
        ctx.run(
            &self.pairs[pair(from)..pair(to)],
            self.springs.part(from..to),
            outs.part(at(from)..at(to)),
            rolls,
        );
    }
}

/// A chunk's rolling springs (a block each, as its springs) and rolling moments (a pair each,
/// as its outputs); both empty without rolling resistance.
#[derive(Default)]
pub(super) struct Rolls<'a> {
    springs: &'a mut [RollBlock],
    moments: &'a mut [[f64; 4]],
}

/// What the force pass reads, shared by all its chunks.
#[derive(Clone, Copy)]
pub(super) struct ForceContext<'a> {
    pub(super) bodies: &'a [Body],
    pub(super) cell: Cell,
    pub(super) law: ContactLaw,
    pub(super) length_rate: [f64; 3],
    pub(super) dt: f64,
    pub(super) unit: VectorUnit,
}

impl ForceContext<'_> {
    #[inline(always)]
    fn body(&self, particle: u32) -> &Body {
        &self.bodies[particle as usize]
    }

    /// One chunk of pairs, on the widest vector unit this CPU has (the arithmetic, and so every
    /// result, is the same on all: no fused multiply-adds are formed either way).
    /// The law chosen once for the chunk and passed to the loop as a closure
    /// (`PaperSprings::evaluate_lanes` for the paper's, `ContactLaw::evaluate_lanes` for any):
    /// the AVX2 pass runs the paper's law only and the others the portable pass, as a second
    /// copy of the AVX2 one left its gather out of line (the paper's pass 1.7x slower).
    fn run(
        &self,
        pairs: &[[u32; 2]],
        springs: &mut [SpringBlock],
        outs: &mut [PairOut],
        rolls: Rolls,
    ) {
        let dt = self.dt;
        let Some(paper) = self.law.paper_springs() else {
            let law = |p: &mut PairLanes| self.law.evaluate_lanes(p, dt);
            return self.run_any::<false>(law, pairs, springs, outs, rolls);
        };
        #[cfg(target_arch = "x86_64")]
        if self.unit.avx2() {
            // SAFETY: the unit is AVX2 only where the CPU has it (`VectorUnit::here`).
            return unsafe { self.run_avx2(paper, pairs, springs, outs, rolls) };
        }
        self.run_any::<false>(|p| paper.evaluate_lanes(p, dt), pairs, springs, outs, rolls)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(
        &self,
        paper: PaperSprings<'_>,
        pairs: &[[u32; 2]],
        springs: &mut [SpringBlock],
        outs: &mut [PairOut],
        rolls: Rolls,
    ) {
        let dt = self.dt;
        self.run_any::<true>(|p| paper.evaluate_lanes(p, dt), pairs, springs, outs, rolls)
    }

    /// Gather `LANES` pairs into lanes, evaluate them side by side, store the block (and its
    /// rolling resistance, with one). Full blocks gather with AVX2 loads where `AVX2` (the caller
    /// has checked the CPU), the same values; `law`: the contact law on a block (the paper's, its
    /// springs taken out, or any).
    #[inline(always)]
    fn run_any<const AVX2: bool>(
        &self,
        law: impl Fn(&mut PairLanes),
        pairs: &[[u32; 2]],
        springs: &mut [SpringBlock],
        outs: &mut [PairOut],
        rolls: Rolls,
    ) {
        let blocks = pairs.chunks(LANES).zip(springs).zip(outs.chunks_mut(LANES));
        // One set of lanes for the chunk: a full block's gather writes every input lane and the
        // law every output lane, so only a last block of fewer pairs needs them afresh (set
        // afresh each block, a memset of 840 bytes a block was 4 % of a preparation's time).
        let mut p = PairLanes::default();
        for (b, ((pairs, spring), out)) in blocks.enumerate() {
            // Unused lanes of the last block: a quarter cell apart with zero radii, an open pair.
            let mut si = [[0.0; LANES]; 3];
            let mut sj = [[0.25; LANES]; 3];
            if pairs.len() < LANES {
                p = PairLanes::default();
            }
            let full = <&[[u32; 2]; LANES]>::try_from(pairs).ok().filter(|_| AVX2);
            match full {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `AVX2` only where the CPU has it (see `run`).
                Some(full) => unsafe { self.gather_avx2(full, &mut si, &mut sj, &mut p) },
                _ => self.gather_any(pairs, &mut si, &mut sj, &mut p),
            }
            for a in 0..3 {
                for l in 0..LANES {
                    let ds = Cell::min_image(sj[a][l] - si[a][l]);
                    p.branch[a][l] = ds * self.cell.length[a];
                    p.dv[a][l] += self.length_rate[a] * ds;
                }
            }
            p.ft = spring.ft;
            law(&mut p);
            spring.ft = p.ft;
            match full {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: as above.
                Some(_) => unsafe { store_avx2(&p, out) },
                _ => store_any(&p, out),
            }
            for l in 0..LANES {
                spring.flags[l] = p.touching[l] as u8 * IN_CONTACT + p.sliding[l] as u8 * SLIDING;
            }
            if let Some(rolling) = &self.law.rolling {
                let moments = &mut rolls.moments[b * LANES..b * LANES + pairs.len()];
                self.roll(rolling, &p, &mut rolls.springs[b], moments);
            }
        }
    }

    /// The positions, radii, velocity differences v_j − v_i and spins of up to `LANES` pairs,
    /// lane by lane.
    #[inline(always)]
    fn gather_any(
        &self,
        pairs: &[[u32; 2]],
        si: &mut [[f64; LANES]; 3],
        sj: &mut [[f64; LANES]; 3],
        p: &mut PairLanes,
    ) {
        for (l, pair) in pairs.iter().enumerate() {
            let (bi, bj) = (self.body(pair[0]), self.body(pair[1]));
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
    }

    /// `gather_any` of a full block: each body's three groups of four (`Body`) loaded whole and
    /// transposed into lanes, instead of 20 scalar loads a pair.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn gather_avx2(
        &self,
        pairs: &[[u32; 2]; LANES],
        si: &mut [[f64; LANES]; 3],
        sj: &mut [[f64; LANES]; 3],
        p: &mut PairLanes,
    ) {
        use std::arch::x86_64::*;
        let body = |l: usize, side: usize| (self.body(pairs[l][side]) as *const Body).cast::<f64>();
        let (bi, bj): ([*const f64; LANES], [*const f64; LANES]) = (
            std::array::from_fn(|l| body(l, 0)),
            std::array::from_fn(|l| body(l, 1)),
        );
        let store = |to: &mut [f64; LANES], v: __m256d| _mm256_storeu_pd(to.as_mut_ptr(), v);
        // Body: s and r at 0, v at 4, w at 8.
        let [x, y, z, r] = load_transposed(bi, 0);
        for (a, v) in [x, y, z].into_iter().enumerate() {
            store(&mut si[a], v);
        }
        store(&mut p.ri, r);
        let [x, y, z, r] = load_transposed(bj, 0);
        for (a, v) in [x, y, z].into_iter().enumerate() {
            store(&mut sj[a], v);
        }
        store(&mut p.rj, r);
        let (vi, vj) = (load_transposed(bi, 4), load_transposed(bj, 4));
        for a in 0..3 {
            store(&mut p.dv[a], _mm256_sub_pd(vj[a], vi[a]));
        }
        let (wi, wj) = (load_transposed(bi, 8), load_transposed(bj, 8));
        for a in 0..3 {
            store(&mut p.omega_i[a], wi[a]);
            store(&mut p.omega_j[a], wj[a]);
        }
    }
}

impl ForceContext<'_> {
    /// The rolling resistance of a block's pairs after their force (`p`, whose lanes say which
    /// touch): each contact's rolling spring and moment, lane by lane; an open pair's spring is
    /// forgotten, as its tangential one.
    #[inline(always)]
    fn roll(&self, rolling: &Rolling, p: &PairLanes, fr: &mut RollBlock, moments: &mut [[f64; 4]]) {
        for (l, moment) in moments.iter_mut().enumerate() {
            let mut f = lane(fr, l);
            let m = if p.touching[l] {
                let branch = lane(&p.branch, l);
                let (ri, rj) = (p.ri[l], p.rj[l]);
                let d = norm(branch);
                let pair = RollingPair {
                    n: scale(branch, 1.0 / d),
                    omega_i: lane(&p.omega_i, l),
                    omega_j: lane(&p.omega_j, l),
                    ri,
                    rj,
                    fn_mag: self.law.normal_force(ri, rj, d),
                    kn: self
                        .law
                        .normal
                        .stiffness(ri + rj - d, effective_radius(ri, rj)),
                };
                rolling.evaluate(&pair, self.dt, &mut f).moment
            } else {
                f = [0.0; 3];
                [0.0; 3]
            };
            for a in 0..3 {
                fr[a][l] = f[a];
            }
            *moment = [m[0], m[1], m[2], 0.0];
        }
    }
}

/// Each lane's force and `n × ft` into its pair's output.
#[inline(always)]
fn store_any(p: &PairLanes, out: &mut [PairOut]) {
    for (l, o) in out.iter_mut().enumerate() {
        o.force = [p.force[0][l], p.force[1][l], p.force[2][l], 0.0];
        o.n_cross_ft = [
            p.n_cross_ft[0][l],
            p.n_cross_ft[1][l],
            p.n_cross_ft[2][l],
            0.0,
        ];
    }
}

/// `store_any` of a full block, each vector transposed from lanes into rows in registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn store_avx2(p: &PairLanes, out: &mut [PairOut]) {
    use std::arch::x86_64::*;
    let rows = |v: &[[f64; LANES]; 3]| {
        let [x, y, z] = v.map(|c| _mm256_loadu_pd(c.as_ptr()));
        rows_of([x, y, z, _mm256_setzero_pd()])
    };
    let (force, torque) = (rows(&p.force), rows(&p.n_cross_ft));
    for (l, o) in out.iter_mut().enumerate() {
        _mm256_store_pd(o.force.as_mut_ptr(), force[l]);
        _mm256_store_pd(o.n_cross_ft.as_mut_ptr(), torque[l]);
    }
}
