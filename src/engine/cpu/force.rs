//! The force pass: every listed pair's contact force, computed once into its own slot, on the
//! widest vector unit this CPU has.

use super::{Body, CpuEngine, OutBlock, SpringBlock, CHUNK, IN_CONTACT, SLIDING};
use crate::cell::Cell;
use crate::contact::{ContactLaw, PairLanes, LANES};
use rayon::prelude::*;

impl CpuEngine {
    /// Contact forces for every listed pair at the current positions.
    pub(super) fn force_pass(&mut self, length_rate: [f64; 3], dt: f64) {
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
