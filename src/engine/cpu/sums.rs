//! The sums over contacts and particles (`engine::Sums`), added one after the other in pair and
//! particle order, so that they depend on nothing but the state. GPU twin: engine/gpu/reduce.rs.

use super::{lane, CpuEngine, IN_CONTACT, LANES, SLIDING};
use crate::engine::Sums;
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
}

impl CpuEngine {
    #[inline(always)]
    fn contact_view(&self, k: usize) -> ContactView {
        let [i, j] = self.pairs[k];
        let (bi, bj) = (&self.bodies[i as usize], &self.bodies[j as usize]);
        let (_, branch) = self.cell.branch(&bi.s, &bj.s);
        let d = norm(branch);
        let n = scale(branch, 1.0 / d);
        let o = self.outs[k].force;
        let f = scale([o[0], o[1], o[2]], -1.0);
        let r_min = bi.r.min(bj.r);
        ContactView {
            branch,
            n,
            f,
            fn_mag: dot(f, n),
            overlap_ratio: (bi.r + bj.r - d) / r_min,
            r_min,
        }
    }

    /// The pairs in contact, in pair order.
    fn contacts(&self) -> impl Iterator<Item = usize> + '_ {
        self.springs.iter().enumerate().flat_map(move |(b, block)| {
            let len = LANES.min(self.pairs.len() - b * LANES);
            (0..len)
                .filter(move |&l| block.flags[l] & IN_CONTACT != 0)
                .map(move |l| b * LANES + l)
        })
    }

    /// Every sum, or (`full` false) every sum but the strong and weak fabric, left NaN: the
    /// servo's reading, the same bits otherwise.
    pub(super) fn all_sums(&self, full: bool) -> Result<Sums> {
        let mut s = self.contact_sums();
        if full {
            self.strong_weak(&mut s);
        } else {
            s.fabric_strong = [[f64::NAN; 3]; 3];
            s.fabric_weak = [[f64::NAN; 3]; 3];
        }
        for ((b, m), c) in self.bodies.iter().zip(&self.motion).zip(&self.consts) {
            s.sum_net_force += norm(m.force);
            s.kinetic_energy += 0.5 * c.mass * dot(b.v, b.v) + 0.5 * c.inertia * dot(b.w, b.w);
        }
        s.check_finite()
    }

    /// The sums over contacts but the strong and weak fabric.
    fn contact_sums(&self) -> Sums {
        let mut s = Sums::default();
        for k in self.contacts() {
            let c = self.contact_view(k);
            for a in 0..3 {
                for b in 0..3 {
                    s.force_branch[a][b] += c.f[a] * c.branch[b];
                    s.fabric[a][b] += c.n[a] * c.n[b];
                }
                s.stiffness[a] += self.law.affine_stiffness(c.branch[a] * c.n[a]);
            }
            s.sum_normal_force += c.fn_mag;
            let block = &self.springs[k / LANES];
            if block.flags[k % LANES] & SLIDING != 0 {
                s.n_sliding += 1;
            }
            let overlap = c.overlap_ratio * c.r_min;
            let ft = lane(&block.ft, k % LANES);
            s.elastic_energy += self.law.elastic_energy(overlap, ft);
            s.max_overlap_ratio = s.max_overlap_ratio.max(c.overlap_ratio);
            s.n_contacts += 1;
        }
        s
    }

    /// Strong contacts need the mean normal force first: a second pass.
    fn strong_weak(&self, s: &mut Sums) {
        if s.n_contacts == 0 {
            return;
        }
        let mean = s.sum_normal_force / s.n_contacts as f64;
        for k in self.contacts() {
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
}
