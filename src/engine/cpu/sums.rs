//! The sums over contacts and particles (`engine::Sums`), added one after the other in pair and
//! particle order, so that they depend on nothing but the state. GPU twin: engine/gpu/reduce.rs.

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
}

/// `ContactView`s of the `LANES` pairs of one block, computed side by side (the same arithmetic
/// lane by lane as one at a time, so the same bits), for the sums to add in pair order.
#[derive(Default)]
struct ViewLanes {
    branch: [[f64; LANES]; 3],
    n: [[f64; LANES]; 3],
    f: [[f64; LANES]; 3],
    fn_mag: [f64; LANES],
    overlap_ratio: [f64; LANES],
    r_min: [f64; LANES],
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
        let (mut ri, mut rj) = ([0.0; LANES], [0.0; LANES]);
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
            (ri[l], rj[l]) = (bi.r, bj.r);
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
            v.r_min[l] = ri[l].min(rj[l]);
            v.fn_mag[l] = dot(lane(&v.f, l), n);
            v.overlap_ratio[l] = (ri[l] + rj[l] - d) / v.r_min[l];
        }
        v
    }

    /// Every block with a pair in contact, and its views.
    fn contact_blocks(&self) -> impl Iterator<Item = (usize, ViewLanes)> + '_ {
        self.springs
            .iter()
            .enumerate()
            .filter(|(_, block)| block.flags.iter().any(|f| f & IN_CONTACT != 0))
            .map(|(b, _)| (b, self.view_lanes(b)))
    }

    /// The sums `want` holds (see `Want`; those it leaves out NaN, the sliding count 0), each the
    /// full reading's bits.
    pub(super) fn all_sums(&self, want: Want) -> Result<Sums> {
        let (full, stress) = (want == Want::Full, want == Want::Stress);
        // On one thread: the reading split over two (the servo's sums on one, the fabric on the
        // other) shortened the sums by a few per cent, yet the preparation ran 0.96× as long
        // without it (4 alternating pairs), so it went.
        let mut s = self.contact_sums(full);
        if full {
            self.strong_weak(&mut s);
        } else {
            let nan = [[f64::NAN; 3]; 3];
            (s.fabric, s.fabric_strong, s.fabric_weak) = (nan, nan, nan);
            s.elastic_energy = f64::NAN;
        }
        if stress {
            s.sum_net_force = f64::NAN;
        }
        for ((b, m), c) in self.bodies.iter().zip(&self.net).zip(&self.consts) {
            if !stress {
                s.sum_net_force += norm(m.force);
            }
            s.kinetic_energy += 0.5 * c.mass * dot(b.v, b.v) + 0.5 * c.inertia * dot(b.w, b.w);
        }
        s.check_finite()
    }

    /// Contact `c`'s share of the shear servo's sums.
    #[inline(always)]
    fn add_stress(&self, s: &mut Sums, c: &ContactView) {
        for a in 0..3 {
            for b in 0..3 {
                s.force_branch[a][b] += c.f[a] * c.branch[b];
            }
            s.stiffness[a] += self.law.affine_stiffness(c.branch[a] * c.n[a]);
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
        s.elastic_energy += self.law.elastic_energy(overlap, lane(&block.ft, l));
    }

    /// The sums over contacts but the strong and weak fabric (and without `all`, but the fabric,
    /// the sliding count and the elastic energy too), on the widest vector unit this CPU has
    /// (the same arithmetic, so the same bits).
    fn contact_sums(&self, all: bool) -> Sums {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, just checked.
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
        use super::lanes::{lanes_of, rows_of};
        use std::arch::x86_64::*;
        let zero = _mm256_setzero_pd();
        let lanes = |v: &[[f64; LANES]; 3]| {
            let [x, y, z] = v.map(|c| _mm256_loadu_pd(c.as_ptr()));
            rows_of([x, y, z, zero])
        };
        let (mut force_branch, mut stiffness) = ([zero; 3], zero);
        let mut s = Sums::default();
        for (b, views) in self.contact_blocks() {
            let flags = self.springs[b].flags;
            let stiff: [[f64; LANES]; 3] = std::array::from_fn(|a| {
                std::array::from_fn(|l| {
                    self.law
                        .affine_stiffness(views.branch[a][l] * views.n[a][l])
                })
            });
            let (branch, stiff) = (lanes(&views.branch), lanes(&stiff));
            for l in (0..LANES).filter(|&l| flags[l] & IN_CONTACT != 0) {
                for (a, row) in force_branch.iter_mut().enumerate() {
                    let f = _mm256_set1_pd(views.f[a][l]);
                    *row = _mm256_add_pd(*row, _mm256_mul_pd(f, branch[l]));
                }
                stiffness = _mm256_add_pd(stiffness, stiff[l]);
                s.sum_normal_force += views.fn_mag[l];
                s.max_overlap_ratio = larger(s.max_overlap_ratio, views.overlap_ratio[l]);
                s.n_contacts += 1;
            }
        }
        let three = |v: __m256d| {
            let [x, y, z, _] = lanes_of(v);
            [x, y, z]
        };
        s.force_branch = force_branch.map(three);
        s.stiffness = three(stiffness);
        s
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
