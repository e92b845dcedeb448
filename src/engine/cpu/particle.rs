//! The particle pass: each particle's contacts gathered in a fixed order, then the kick (FIRE's
//! mixing in a minimisation) and the drift.

use super::{larger, share, Body, CpuEngine, Motion, Net, PairOut, PassOut, SECOND};
use crate::cell::Cell;
use crate::engine::{FireStep, FireSums, Kick, FIRE_GROUP};
use crate::vec3::*;

/// One group's particles, from particle `first`: what the particle pass writes.
struct Group<'g> {
    first: usize,
    bodies: &'g mut [Body],
    motion: &'g mut [Motion],
    net: &'g mut [Net],
}

/// What the gather reads, shared by all its groups.
struct Gather<'a> {
    outs: &'a [PairOut],
    adj_start: &'a [u32],
    adj: &'a [u32],
    kicks: &'a [[Kick; 2]],
    fire: Option<FireStep>,
    /// Whether to keep the forces in `CpuEngine::net` (the last step of an `advance`).
    keep: bool,
    dt: f64,
    /// 1 / L at mid-step: positions advance with the cell length at mid-step, so ṡ = v / L is
    /// centred in time.
    inv_lmid: [f64; 3],
}

impl Gather<'_> {
    /// Contact force and torque on particle `i` of radius `radius`: its pairs in `adj` order, the
    /// force on the first particle negated for the second (a sign flip, exact: f + (−x) is f − x
    /// to the bit).
    #[inline(always)]
    fn contacts(&self, i: usize, radius: f64) -> ([f64; 3], [f64; 3]) {
        let mut f = [0.0; 3];
        let mut t = [0.0; 3];
        for &e in self.entries(i) {
            let o = &self.outs[(e & !SECOND) as usize];
            let sign = ((e & SECOND) as u64) << 32;
            for a in 0..3 {
                f[a] += f64::from_bits(o.force[a].to_bits() ^ sign);
                t[a] += o.n_cross_ft[a];
            }
        }
        (f, scale(t, radius))
    }

    /// Particle `i`'s entries in `adj`.
    #[inline(always)]
    fn entries(&self, i: usize) -> &[u32] {
        &self.adj[self.adj_start[i] as usize..self.adj_start[i + 1] as usize]
    }

    /// One group on the widest vector unit this CPU has (the same arithmetic, so the same bits:
    /// no fused multiply-adds are formed either way).
    fn group(&self, g: Group) -> PassOut {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, just checked.
            return unsafe { self.group_avx2(g) };
        }
        self.group_any(g)
    }

    /// Without FIRE, four particles at a time after their gathers (`quads_avx2`), the rest one
    /// at a time; with FIRE, one at a time (its sums are added particle by particle).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn group_avx2(&self, g: Group) -> PassOut {
        if self.fire.is_some() {
            return self.group_any(g);
        }
        let quads = g.bodies.len() / 4 * 4;
        let (bodies, bodies_rest) = g.bodies.split_at_mut(quads);
        let (motion, motion_rest) = g.motion.split_at_mut(quads);
        let (net, net_rest) = g.net.split_at_mut(quads.min(g.net.len()));
        let four = self.quads_avx2(Group {
            first: g.first,
            bodies,
            motion,
            net,
        });
        let rest = self.group_any(Group {
            first: g.first + quads,
            bodies: bodies_rest,
            motion: motion_rest,
            net: net_rest,
        });
        PassOut::combine(&[four, rest])
    }

    /// `group_any` without FIRE for a multiple of four particles: each particle's gather as
    /// there, then the kick and drift of four side by side, the same arithmetic lane by lane
    /// (so the same bits; the running maxima are order-free).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn quads_avx2(&self, g: Group) -> PassOut {
        use super::lanes::{load_transposed, rows_of};
        use std::arch::x86_64::*;
        let Group {
            first,
            bodies,
            motion,
            net,
        } = g;
        let dt = _mm256_set1_pd(self.dt);
        let inv_lmid = self.inv_lmid.map(|x| _mm256_set1_pd(x));
        let zero = _mm256_setzero_pd();
        let (mut max_d2, mut max_v2, mut max_dv2) = (zero, zero, zero);
        let lanes = |v: &[[f64; 4]; 3]| v.map(|c| _mm256_loadu_pd(c.as_ptr()));
        for o in (0..bodies.len()).step_by(4) {
            let (mut f, mut t) = ([[0.0; 4]; 3], [[0.0; 4]; 3]);
            for l in 0..4 {
                let (fl, tl) = self.contacts(first + o + l, bodies[o + l].r);
                if self.keep {
                    net[o + l] = Net {
                        force: fl,
                        torque: tl,
                    };
                }
                for a in 0..3 {
                    (f[a][l], t[a][l]) = (fl[a], tl[a]);
                }
            }
            let (f, t) = (lanes(&f), lanes(&t));
            let rows = |at: *const f64, stride: usize| -> [*const f64; 4] {
                std::array::from_fn(|l| at.add(l * stride))
            };
            let b = rows(bodies.as_ptr().add(o).cast(), 12);
            let m = rows(motion.as_ptr().add(o).cast(), 4);
            let k = rows(self.kicks.as_ptr().add(first + o).cast(), 4);
            let ([sx, sy, sz, r], v, w) = (
                load_transposed(b, 0),
                load_transposed(b, 4),
                load_transposed(b, 8),
            );
            let [kta, ktb, kra, krb] = load_transposed(k, 0);
            let disp = load_transposed(m, 0);
            let s = [sx, sy, sz];
            let (mut s_new, mut v_new, mut w_new, mut d_new, mut dv) =
                ([zero; 3], [zero; 3], [zero; 3], [zero; 3], [zero; 3]);
            for a in 0..3 {
                // Kick::apply, then the drift of `group_any`.
                v_new[a] = _mm256_add_pd(_mm256_mul_pd(kta, v[a]), _mm256_mul_pd(ktb, f[a]));
                w_new[a] = _mm256_add_pd(_mm256_mul_pd(kra, w[a]), _mm256_mul_pd(krb, t[a]));
                let dx = _mm256_mul_pd(v_new[a], dt);
                d_new[a] = _mm256_add_pd(disp[a], dx);
                s_new[a] = wrap(_mm256_add_pd(s[a], _mm256_mul_pd(dx, inv_lmid[a])));
                dv[a] = _mm256_sub_pd(v_new[a], v[a]);
            }
            // `_mm256_max_pd(b, a)` is b > a ? b : a, as `larger(a, b)`.
            max_d2 = _mm256_max_pd(square4(d_new), max_d2);
            max_v2 = _mm256_max_pd(square4(v_new), max_v2);
            max_dv2 = _mm256_max_pd(square4(dv), max_dv2);
            let [sx, sy, sz] = s_new;
            let store = |at: *mut f64, stride: usize, rows: [__m256d; 4]| {
                for (l, row) in rows.into_iter().enumerate() {
                    _mm256_store_pd(at.add(l * stride), row);
                }
            };
            let b = bodies.as_mut_ptr().add(o).cast::<f64>();
            store(b, 12, rows_of([sx, sy, sz, r]));
            let [vx, vy, vz] = v_new;
            store(b.add(4), 12, rows_of([vx, vy, vz, zero]));
            let [wx, wy, wz] = w_new;
            store(b.add(8), 12, rows_of([wx, wy, wz, zero]));
            let [dx, dy, dz] = d_new;
            store(
                motion.as_mut_ptr().add(o).cast(),
                4,
                rows_of([dx, dy, dz, zero]),
            );
        }
        let most = |v: __m256d| {
            let mut x = [0.0; 4];
            _mm256_storeu_pd(x.as_mut_ptr(), v);
            x.into_iter().fold(0.0, larger)
        };
        PassOut {
            max_d2: most(max_d2),
            max_v2: most(max_v2),
            max_dv2: most(max_dv2),
            fire: FireSums::default(),
        }
    }

    /// One group of `FIRE_GROUP` particles: gather, kick, drift.
    #[inline(always)]
    fn group_any(&self, g: Group) -> PassOut {
        let Group {
            first,
            bodies,
            motion,
            net,
        } = g;
        let mut out = PassOut::default();
        for (o, (b, m)) in bodies.iter_mut().zip(motion.iter_mut()).enumerate() {
            let i = first + o;
            let (f, t) = self.contacts(i, b.r);
            if self.keep {
                net[o] = Net {
                    force: f,
                    torque: t,
                };
            }
            let v_before = self.kick(i, b, f, t, &mut out.fire);
            for k in 0..3 {
                let dx = b.v[k] * self.dt;
                m.disp[k] += dx;
                b.s[k] = Cell::wrap(b.s[k] + dx * self.inv_lmid[k]);
            }
            let dv = sub(b.v, v_before);
            out.max_d2 = larger(out.max_d2, dot(m.disp, m.disp));
            out.max_v2 = larger(out.max_v2, dot(b.v, b.v));
            out.max_dv2 = larger(out.max_dv2, dot(dv, dv));
        }
        out
    }

    /// The kick of particle `i` by force `f` and torque `t`, with FIRE's restart and mixing in a
    /// minimisation (its sums added to `sums`); returns the velocity before the kick (after a
    /// restart).
    #[inline(always)]
    fn kick(
        &self,
        i: usize,
        b: &mut Body,
        f: [f64; 3],
        t: [f64; 3],
        sums: &mut FireSums,
    ) -> [f64; 3] {
        let [kt, kr] = self.kicks[i];
        if let Some(fs) = self.fire {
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
        if let Some(fs) = self.fire {
            // The velocity at the time of the force (the kick's midpoint): the power F·v_after
            // would be biased upward by dt·F²/m and miss every restart in a hot packing.
            let v_sync = std::array::from_fn(|k| 0.5 * (v_before[k] + b.v[k]));
            *sums = sums.plus(FireSums::of(f, v_sync));
            for k in 0..3 {
                b.v[k] = (1.0 - fs.alpha) * b.v[k] + fs.mix * f[k];
            }
        }
        v_before
    }
}

impl CpuEngine {
    /// Gather each particle's contacts in fixed order, then kick and drift; returns the largest
    /// squared displacement since the last build, speed and acceleration (maxima are
    /// order-independent, so still deterministic) and the FIRE sums of the kick, added in groups
    /// of `FIRE_GROUP` particles in a fixed order.
    pub(super) fn particle_pass(
        &mut self,
        length_rate: [f64; 3],
        fire: Option<FireStep>,
        keep: bool,
    ) -> PassOut {
        let dt = self.phys.dt;
        let gather = Gather {
            outs: &self.outs,
            adj_start: &self.adj_start,
            adj: &self.adj,
            kicks: &self.kicks,
            fire,
            keep,
            dt,
            inv_lmid: std::array::from_fn(|k| {
                1.0 / (self.cell.length[k] + 0.5 * dt * length_rate[k])
            }),
        };
        let groups = &mut self.groups;
        groups.resize(self.bodies.len().div_ceil(FIRE_GROUP), PassOut::default());
        // Each thread a contiguous share of the groups.
        let per = share(groups.len(), self.threads);
        let mut parts: Vec<_> = self
            .bodies
            .chunks_mut(per * FIRE_GROUP)
            .zip(self.motion.chunks_mut(per * FIRE_GROUP))
            .zip(self.net.chunks_mut(per * FIRE_GROUP))
            .zip(groups.chunks_mut(per))
            .enumerate()
            .collect();
        self.team
            .each(&mut parts, |(t, (((bodies, motion), net), outs))| {
                let groups = bodies
                    .chunks_mut(FIRE_GROUP)
                    .zip(motion.chunks_mut(FIRE_GROUP))
                    .zip(net.chunks_mut(FIRE_GROUP))
                    .zip(outs.iter_mut());
                for (g, (((bodies, motion), net), out)) in groups.enumerate() {
                    *out = gather.group(Group {
                        first: (*t * per + g) * FIRE_GROUP,
                        bodies,
                        motion,
                        net,
                    });
                }
            });
        PassOut::combine(groups)
    }
}

impl PassOut {
    /// The groups' outputs in group order: maxima, and the FIRE sums added in that order.
    fn combine(groups: &[PassOut]) -> PassOut {
        groups.iter().fold(PassOut::default(), |a, g| PassOut {
            max_d2: a.max_d2.max(g.max_d2),
            max_v2: a.max_v2.max(g.max_v2),
            max_dv2: a.max_dv2.max(g.max_dv2),
            fire: a.fire.plus(g.fire),
        })
    }
}

/// `Cell::wrap` of four lanes, branch-free: the same value in each lane (a NaN stays itself, as
/// there).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn wrap(s: std::arch::x86_64::__m256d) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let (one, zero) = (_mm256_set1_pd(1.0), _mm256_setzero_pd());
    let above = _mm256_cmp_pd::<_CMP_GE_OQ>(s, one);
    let below = _mm256_cmp_pd::<_CMP_LT_OQ>(s, zero);
    let up = _mm256_add_pd(s, one);
    // s + 1 of a tiny negative s rounds to 1.0: then 0.
    let up = _mm256_blendv_pd(up, zero, _mm256_cmp_pd::<_CMP_GE_OQ>(up, one));
    let w = _mm256_blendv_pd(s, _mm256_sub_pd(s, one), above);
    _mm256_blendv_pd(w, up, below)
}

/// `vec3::dot(x, x)` of four lanes, added in its order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn square4(x: [std::arch::x86_64::__m256d; 3]) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let sq = |v| _mm256_mul_pd(v, v);
    _mm256_add_pd(_mm256_add_pd(sq(x[0]), sq(x[1])), sq(x[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eleven particles, each with up to three pairs of made-up forces, placed where the drift
    /// wraps them (past 1, below 0 and a tiny negative step that rounds to 1).
    struct Scene {
        outs: Vec<PairOut>,
        adj_start: Vec<u32>,
        adj: Vec<u32>,
        kicks: Vec<[Kick; 2]>,
        bodies: Vec<Body>,
    }

    fn scene() -> Scene {
        let x = |k: usize| ((k as f64 * 0.618_033_988_75).fract() - 0.5) * 1e-3;
        let outs: Vec<PairOut> = (0..20)
            .map(|k| PairOut {
                force: [x(k), x(k + 1), -x(k + 2), 0.0],
                n_cross_ft: [x(k + 3), -x(k + 4), x(k + 5), 0.0],
            })
            .collect();
        let (mut adj_start, mut adj) = (vec![0], Vec::new());
        for i in 0..11u32 {
            for e in 0..i % 4 {
                adj.push(((3 * i + e) % 20) | if e == 1 { SECOND } else { 0 });
            }
            adj_start.push(adj.len() as u32);
        }
        let kicks = (0..11)
            .map(|i| {
                let m = 1e-4 * (1.0 + i as f64);
                [Kick::new(m, 1e-3, 1e-6), Kick::new(m * 1e-6, 1e-9, 1e-6)]
            })
            .collect();
        let edge = [0.999_999_9, 1e-300, 0.5, 1e-9, 0.0, 0.25];
        let bodies = (0..11)
            .map(|i| Body {
                s: [edge[i % 6], edge[(i + 1) % 6], edge[(i + 2) % 6]],
                r: 2e-3,
                // Particles 0, 4 and 8 have no contacts: at s = 0, particle 4's tiny step
                // down rounds to 1.0.
                v: [
                    if i % 4 == 0 { -1e-290 } else { x(i) * 1e5 },
                    -x(i + 7) * 1e5,
                    x(i + 1) * 1e5,
                ],
                w: [x(i + 2), x(i + 3), x(i + 4)],
                ..Body::default()
            })
            .collect();
        Scene {
            outs,
            adj_start,
            adj,
            kicks,
            bodies,
        }
    }

    #[test]
    fn four_particles_side_by_side_move_as_one_at_a_time() {
        let Scene {
            outs,
            adj_start,
            adj,
            kicks,
            bodies,
        } = scene();
        let gather = Gather {
            outs: &outs,
            adj_start: &adj_start,
            adj: &adj,
            kicks: &kicks,
            fire: None,
            keep: true,
            dt: 1e-6,
            inv_lmid: [1.0 / 0.07, 1.0 / 0.069, 1.0 / 0.071],
        };
        let pass = |vector: bool| {
            let (mut b, mut m, mut n) = (
                bodies.clone(),
                vec![Motion::default(); 11],
                vec![Net::default(); 11],
            );
            let g = Group {
                first: 0,
                bodies: &mut b,
                motion: &mut m,
                net: &mut n,
            };
            let out = if vector {
                gather.group(g)
            } else {
                gather.group_any(g)
            };
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let flat: Vec<f64> = b.iter().flat_map(|b| [b.s, b.v, b.w].concat()).collect();
            let moved: Vec<f64> = m
                .iter()
                .flat_map(|m| m.disp)
                .chain(n.iter().flat_map(|n| [n.force, n.torque].concat()))
                .collect();
            (
                bits(&flat),
                bits(&moved),
                bits(&[out.max_d2, out.max_v2, out.max_dv2]),
            )
        };
        let (one, four) = (pass(false), pass(true));
        assert_eq!(one, four);
        // The scene wraps both ways, and every coordinate is back in [0, 1).
        let s = |b: &[u64]| -> Vec<f64> {
            b.chunks(9)
                .flat_map(|c| c[..3].to_vec())
                .map(f64::from_bits)
                .collect()
        };
        let before: Vec<f64> = bodies.iter().flat_map(|b| b.s).collect();
        let after = s(&one.0);
        assert!(after.iter().all(|x| (0.0..1.0).contains(x)));
        assert!(before.iter().zip(&after).any(|(b, a)| a - b > 0.5));
        assert!(before.iter().zip(&after).any(|(b, a)| b - a > 0.5));
    }
}
