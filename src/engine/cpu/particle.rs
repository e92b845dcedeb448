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

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn group_avx2(&self, g: Group) -> PassOut {
        self.group_any(g)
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
