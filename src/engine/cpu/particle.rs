//! The particle pass: each particle's contacts gathered in a fixed order, then the kick (FIRE's
//! mixing in a minimisation) and the drift.

use super::shards::{Reads, Shards};
use super::unit::VectorUnit;
use super::{larger, Body, Motion, Net, PairOut, PassOut, SECOND};
use crate::cell::Cell;
use crate::engine::{FireStep, FireSums, Kick, FIRE_GROUP};
use crate::vec3::*;

/// One group's particles, from particle `first`: what the particle pass writes (their next state
/// in `bodies`), from their state at the step's start: `old`, or `bodies` itself (in place).
struct Group<'g> {
    first: usize,
    old: Option<&'g [Body]>,
    bodies: &'g mut [Body],
    motion: &'g mut [Motion],
    net: &'g mut [Net],
}

/// What the gather reads, shared by all its groups.
#[derive(Clone, Copy)]
struct Gather<'a> {
    /// Read item by item: in a fused pass other segments write their own outputs meanwhile.
    outs: Reads<'a, PairOut>,
    /// Each pair's rolling moment on its first particle (N·m); empty without rolling resistance.
    moments: Reads<'a, [f64; 4]>,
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
    unit: VectorUnit,
}

impl Gather<'_> {
    /// Contact force and torque on particle `i` of radius `radius`: its pairs in `adj` order, the
    /// force on the first particle negated for the second (a sign flip, exact: f + (−x) is f − x
    /// to the bit); with the rolling moments where `ROLL` (the law has rolling resistance).
    #[inline(always)]
    fn contacts<const ROLL: bool>(&self, i: usize, radius: f64) -> ([f64; 3], [f64; 3]) {
        let mut f = [0.0; 3];
        let mut t = [0.0; 3];
        for &e in self.entries(i) {
            // SAFETY: the pass's contract (`ParticleChunks::run`): every output a particle
            // gathers is written before, and not written during, its gather.
            let o = unsafe { self.outs.get((e & !SECOND) as usize) };
            let sign = ((e & SECOND) as u64) << 32;
            for a in 0..3 {
                f[a] += f64::from_bits(o.force[a].to_bits() ^ sign);
                t[a] += o.n_cross_ft[a];
            }
        }
        let mut t = scale(t, radius);
        if ROLL {
            // The rolling moments, on the second particle negated, in the same order.
            for &e in self.entries(i) {
                // SAFETY: as the outputs above.
                let m = unsafe { self.moments.get((e & !SECOND) as usize) };
                let sign = ((e & SECOND) as u64) << 32;
                for a in 0..3 {
                    t[a] += f64::from_bits(m[a].to_bits() ^ sign);
                }
            }
        }
        (f, t)
    }

    /// Particle `i`'s entries in `adj`.
    #[inline(always)]
    fn entries(&self, i: usize) -> &[u32] {
        &self.adj[self.adj_start[i] as usize..self.adj_start[i + 1] as usize]
    }

    /// One group on the widest vector unit this CPU has (the same arithmetic, so the same bits:
    /// no fused multiply-adds are formed either way). The gather compiled apart with and
    /// without rolling moments: the test for them in its loop made the pass of a law without
    /// them a sixth slower (a preparation's samples, against a gather without the test).
    fn group(&self, g: Group) -> PassOut {
        match self.moments.is_empty() {
            true => self.group_of::<false>(g),
            false => self.group_of::<true>(g),
        }
    }

    #[inline(always)]
    fn group_of<const ROLL: bool>(&self, g: Group) -> PassOut {
        #[cfg(target_arch = "x86_64")]
        if self.unit.avx2() {
            // SAFETY: the unit is AVX2 only where the CPU has it (`VectorUnit::here`).
            return unsafe { self.group_avx2::<ROLL>(g) };
        }
        self.group_any::<ROLL>(g, PassOut::default())
    }

    /// Four particles at a time after their gathers (`quads_avx2`), the rest one at a time.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn group_avx2<const ROLL: bool>(&self, g: Group) -> PassOut {
        let quads = g.bodies.len() / 4 * 4;
        let (old, old_rest) = match g.old {
            Some(o) => (Some(&o[..quads]), Some(&o[quads..])),
            None => (None, None),
        };
        let (bodies, bodies_rest) = g.bodies.split_at_mut(quads);
        let (motion, motion_rest) = g.motion.split_at_mut(quads);
        let (net, net_rest) = g.net.split_at_mut(quads);
        let four = self.quads_avx2::<ROLL>(Group {
            first: g.first,
            old,
            bodies,
            motion,
            net,
        });
        let rest = Group {
            first: g.first + quads,
            old: old_rest,
            bodies: bodies_rest,
            motion: motion_rest,
            net: net_rest,
        };
        self.group_any::<ROLL>(rest, four)
    }

    /// `group_any` for a multiple of four particles: each particle's gather as there, then the
    /// kick, FIRE's mixing and the drift of four side by side, the same arithmetic lane by lane
    /// (so the same bits: the FIRE sums are added lane by lane in particle order, and the
    /// running maxima are order-free).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn quads_avx2<const ROLL: bool>(&self, g: Group) -> PassOut {
        use super::lanes::{dot3, lanes_of};
        use std::arch::x86_64::*;
        let (dt, zero) = (_mm256_set1_pd(self.dt), _mm256_setzero_pd());
        let inv_lmid = self.inv_lmid.map(|x| _mm256_set1_pd(x));
        let mut out = PassOut::default();
        let mut max = [zero; 3];
        for o in (0..g.bodies.len()).step_by(4) {
            let (f, t) =
                self.gather_four::<ROLL>(g.first + o, at(g.old, g.bodies, o), &mut g.net[o..o + 4]);
            let mut q = Quad::load(at(g.old, g.bodies, o), &g.motion[o..o + 4]);
            let kicks = &self.kicks[g.first + o..g.first + o + 4];
            let [kta, ktb, kra, krb] =
                super::lanes::load_transposed(Quad::rows(kicks.as_ptr(), 4), 0);
            if matches!(self.fire, Some(FireStep { restart: true, .. })) {
                (q.v, q.w) = ([zero; 3], [zero; 3]);
            }
            let v_before = q.v;
            for a in 0..3 {
                // Kick::apply.
                q.v[a] = _mm256_add_pd(_mm256_mul_pd(kta, q.v[a]), _mm256_mul_pd(ktb, f[a]));
                q.w[a] = _mm256_add_pd(_mm256_mul_pd(kra, q.w[a]), _mm256_mul_pd(krb, t[a]));
            }
            if let Some(fs) = self.fire {
                out.fire = fire_four(out.fire, f, v_before, q.v);
                let (keep, mix) = (_mm256_set1_pd(1.0 - fs.alpha), _mm256_set1_pd(fs.mix));
                for a in 0..3 {
                    q.v[a] = _mm256_add_pd(_mm256_mul_pd(keep, q.v[a]), _mm256_mul_pd(mix, f[a]));
                }
            }
            let mut dv = [zero; 3];
            for a in 0..3 {
                let dx = _mm256_mul_pd(q.v[a], dt);
                q.disp[a] = _mm256_add_pd(q.disp[a], dx);
                q.s[a] = wrap(_mm256_add_pd(q.s[a], _mm256_mul_pd(dx, inv_lmid[a])));
                dv[a] = _mm256_sub_pd(q.v[a], v_before[a]);
            }
            // `_mm256_max_pd(b, a)` is b > a ? b : a, as `larger(a, b)`.
            for (m, x) in max.iter_mut().zip([q.disp, q.v, dv]) {
                *m = _mm256_max_pd(dot3(x, x), *m);
            }
            q.store(&mut g.bodies[o..o + 4], &mut g.motion[o..o + 4]);
        }
        let [max_d2, max_v2, max_dv2] = max.map(|m| lanes_of(m).into_iter().fold(0.0, larger));
        PassOut {
            max_d2,
            max_v2,
            max_dv2,
            ..out
        }
    }

    /// The contact forces and torques of the four particles `bodies`, from particle `first`, in
    /// lanes (each kept in `net` where `keep`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn gather_four<const ROLL: bool>(
        &self,
        first: usize,
        bodies: &[Body],
        net: &mut [Net],
    ) -> (
        [std::arch::x86_64::__m256d; 3],
        [std::arch::x86_64::__m256d; 3],
    ) {
        use std::arch::x86_64::*;
        let (mut f, mut t) = ([[0.0; 4]; 3], [[0.0; 4]; 3]);
        for (l, b) in bodies.iter().enumerate() {
            let (fl, tl) = self.contacts::<ROLL>(first + l, b.r);
            if self.keep {
                net[l] = Net {
                    force: fl,
                    torque: tl,
                };
            }
            for a in 0..3 {
                (f[a][l], t[a][l]) = (fl[a], tl[a]);
            }
        }
        let lanes = |v: &[[f64; 4]; 3]| v.map(|c| _mm256_loadu_pd(c.as_ptr()));
        (lanes(&f), lanes(&t))
    }

    /// Group `g`'s particles one at a time: gather, kick, drift; their maxima and FIRE sums
    /// added to `out`'s (a whole group starts from `PassOut::default()`).
    #[inline(always)]
    fn group_any<const ROLL: bool>(&self, g: Group, mut out: PassOut) -> PassOut {
        let Group {
            first,
            old,
            bodies,
            motion,
            net,
        } = g;
        for (o, (next, m)) in bodies.iter_mut().zip(motion.iter_mut()).enumerate() {
            let (i, mut moved) = (first + o, old.map_or(*next, |old| old[o]));
            let b = &mut moved;
            let (f, t) = self.contacts::<ROLL>(i, b.r);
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
            *next = *b;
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

/// The particle pass in runs of particles: each run's particles gathered, kicked and moved from
/// their state at the step's start (`old`) into `next` (whole FIRE groups, each group's output
/// into its slot of `groups`).
pub(super) struct ParticleChunks<'a> {
    /// The bodies at the step's start where they are not `next` itself (in place).
    old: Option<&'a [Body]>,
    next: Shards<'a, Body>,
    motion: Shards<'a, Motion>,
    net: Shards<'a, Net>,
    groups: Shards<'a, PassOut>,
    /// All but the pair outputs, which each run reads as it goes.
    gather: Gather<'a>,
}

impl<'a> ParticleChunks<'a> {
    /// The pass at `length_rate` with the FIRE step `fire`, keeping the forces where `keep` (the
    /// last step of an `advance`).
    pub(super) fn new(
        e: Moving<'a>,
        length_rate: [f64; 3],
        fire: Option<FireStep>,
        keep: bool,
    ) -> Self {
        let dt = e.dt;
        e.groups
            .resize(e.motion.len().div_ceil(FIRE_GROUP), PassOut::default());
        ParticleChunks {
            old: e.old,
            next: Shards::new(e.next),
            motion: Shards::new(e.motion),
            net: Shards::new(e.net),
            groups: Shards::new(e.groups),
            gather: Gather {
                outs: Reads::of(&[]),
                moments: Reads::of(&[]),
                adj_start: e.adj_start,
                adj: e.adj,
                kicks: e.kicks,
                fire,
                keep,
                dt,
                inv_lmid: std::array::from_fn(|k| {
                    1.0 / (e.cell.length[k] + 0.5 * dt * length_rate[k])
                }),
                unit: e.unit,
            },
        }
    }

    /// The bodies at the step's start, for the force pass.
    ///
    /// # Safety
    /// In place, no run of the particles is under way while the slice is in use.
    pub(super) unsafe fn bodies(&self) -> &[Body] {
        self.old.unwrap_or_else(|| self.next.all())
    }

    /// Particles `from..to` (whole FIRE groups from `from`) gathered, kicked and moved.
    ///
    /// # Safety
    /// Every output these particles gather has been written, and none is written while this
    /// runs; no other run touches these particles, and they are moved once.
    pub(super) unsafe fn run(
        &self,
        outs: &Shards<PairOut>,
        moments: &Shards<[f64; 4]>,
        from: usize,
        to: usize,
    ) {
        let gather = Gather {
            outs: outs.reads(),
            moments: moments.reads(),
            ..self.gather
        };
        let groups = self.next.part(from..to).chunks_mut(FIRE_GROUP);
        let groups = groups
            .zip(self.motion.part(from..to).chunks_mut(FIRE_GROUP))
            .zip(self.net.part(from..to).chunks_mut(FIRE_GROUP))
            .zip(self.groups.part(from / FIRE_GROUP..to.div_ceil(FIRE_GROUP)));
        for (g, (((bodies, motion), net), out)) in groups.enumerate() {
            let first = from + g * FIRE_GROUP;
            *out = gather.group(Group {
                first,
                old: self.old.map(|o| &o[first..first + bodies.len()]),
                bodies,
                motion,
                net,
            });
        }
    }
}

/// The engine's buffers the particle pass moves, and what it reads besides the pair outputs.
pub(super) struct Moving<'a> {
    /// The bodies at the step's start and the buffer their next state goes to, or (`None`)
    /// the bodies moved in place.
    pub(super) old: Option<&'a [Body]>,
    pub(super) next: &'a mut [Body],
    pub(super) motion: &'a mut [Motion],
    pub(super) net: &'a mut [Net],
    pub(super) groups: &'a mut Vec<PassOut>,
    pub(super) adj_start: &'a [u32],
    pub(super) adj: &'a [u32],
    pub(super) kicks: &'a [[Kick; 2]],
    pub(super) cell: Cell,
    pub(super) dt: f64,
    pub(super) unit: VectorUnit,
}

impl PassOut {
    /// The groups' outputs in group order: maxima, and the FIRE sums added in that order.
    pub(super) fn combine(groups: &[PassOut]) -> PassOut {
        groups.iter().fold(PassOut::default(), |a, g| PassOut {
            max_d2: a.max_d2.max(g.max_d2),
            max_v2: a.max_v2.max(g.max_v2),
            max_dv2: a.max_dv2.max(g.max_dv2),
            fire: a.fire.plus(g.fire),
        })
    }
}

/// Particles `o..o + 4` of a group at the step's start: of `old`, or of `bodies` in place.
#[inline(always)]
fn at<'b>(old: Option<&'b [Body]>, bodies: &'b [Body], o: usize) -> &'b [Body] {
    &old.unwrap_or(bodies)[o..o + 4]
}

/// Four particles' state in lanes: positions, velocities, spins and displacements since the
/// build (the radius rides along with the positions, unchanged).
#[cfg(target_arch = "x86_64")]
struct Quad {
    s: [std::arch::x86_64::__m256d; 3],
    r: std::arch::x86_64::__m256d,
    v: [std::arch::x86_64::__m256d; 3],
    w: [std::arch::x86_64::__m256d; 3],
    disp: [std::arch::x86_64::__m256d; 3],
}

#[cfg(target_arch = "x86_64")]
impl Quad {
    /// The rows of four items `stride` f64 apart from `at`.
    fn rows(at: *const impl Sized, stride: usize) -> [*const f64; 4] {
        std::array::from_fn(|l| at.cast::<f64>().wrapping_add(l * stride))
    }

    /// # Safety
    /// The CPU has AVX2; `bodies` and `motion` hold four items each.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load(bodies: &[Body], motion: &[Motion]) -> Quad {
        use super::lanes::load_transposed;
        assert!(bodies.len() == 4 && motion.len() == 4);
        let b = Self::rows(bodies.as_ptr(), 12);
        let [sx, sy, sz, r] = load_transposed(b, 0);
        let [vx, vy, vz, _] = load_transposed(b, 4);
        let [wx, wy, wz, _] = load_transposed(b, 8);
        let [dx, dy, dz, _] = load_transposed(Self::rows(motion.as_ptr(), 4), 0);
        Quad {
            s: [sx, sy, sz],
            r,
            v: [vx, vy, vz],
            w: [wx, wy, wz],
            disp: [dx, dy, dz],
        }
    }

    /// # Safety
    /// As `load`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn store(&self, bodies: &mut [Body], motion: &mut [Motion]) {
        use super::lanes::rows_of;
        use std::arch::x86_64::*;
        assert!(bodies.len() == 4 && motion.len() == 4);
        let zero = _mm256_setzero_pd();
        let with = |x: [__m256d; 3], e3: __m256d| rows_of([x[0], x[1], x[2], e3]);
        let (s, v, w, d) = (
            with(self.s, self.r),
            with(self.v, zero),
            with(self.w, zero),
            with(self.disp, zero),
        );
        for l in 0..4 {
            let b = (&mut bodies[l] as *mut Body).cast::<f64>();
            _mm256_store_pd(b, s[l]);
            _mm256_store_pd(b.add(4), v[l]);
            _mm256_store_pd(b.add(8), w[l]);
            _mm256_store_pd((&mut motion[l] as *mut Motion).cast(), d[l]);
        }
    }
}

/// `sums` plus the FIRE sums of four particles (`FireSums::of` of the force and the velocity at
/// its time, the kick's midpoint, as `Gather::kick`), added in lane order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn fire_four(
    sums: FireSums,
    f: [std::arch::x86_64::__m256d; 3],
    v_before: [std::arch::x86_64::__m256d; 3],
    v_after: [std::arch::x86_64::__m256d; 3],
) -> FireSums {
    use super::lanes::{dot3, lanes_of};
    use std::arch::x86_64::*;
    let half = _mm256_set1_pd(0.5);
    let v: [__m256d; 3] =
        std::array::from_fn(|a| _mm256_mul_pd(half, _mm256_add_pd(v_before[a], v_after[a])));
    let dot = |x, y| lanes_of(dot3(x, y));
    let (power, f2, v2) = (dot(f, v), dot(f, f), dot(v, v));
    (0..4).fold(sums, |s, l| {
        s.plus(FireSums {
            power: power[l],
            f2: f2[l],
            v2: v2[l],
        })
    })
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

    /// Group `g` of `scene` moved once, one particle at a time or (AVX2) four at a time: every
    /// bit of the particles and of the pass's output.
    fn moved(scene: &Scene, fire: Option<FireStep>, vector: bool) -> (Vec<u64>, Vec<u64>) {
        let gather = Gather {
            outs: Reads::of(&scene.outs),
            moments: Reads::of(&[]),
            adj_start: &scene.adj_start,
            adj: &scene.adj,
            kicks: &scene.kicks,
            fire,
            keep: true,
            dt: 1e-6,
            inv_lmid: [1.0 / 0.07, 1.0 / 0.069, 1.0 / 0.071],
            unit: VectorUnit::widest(),
        };
        let n = scene.bodies.len();
        let (mut b, mut m) = (scene.bodies.clone(), vec![Motion::default(); n]);
        let mut net = vec![Net::default(); n];
        let g = Group {
            first: 0,
            old: Some(&scene.bodies),
            bodies: &mut b,
            motion: &mut m,
            net: &mut net,
        };
        let out = match vector {
            true => gather.group(g),
            false => gather.group_any::<false>(g, PassOut::default()),
        };
        let state = b.iter().flat_map(|b| [b.s, b.v, b.w].concat());
        let rest = m.iter().flat_map(|m| m.disp);
        let rest = rest.chain(net.iter().flat_map(|n| [n.force, n.torque].concat()));
        let (fs, pass) = (out.fire, [out.max_d2, out.max_v2, out.max_dv2]);
        let rest = rest.chain(pass).chain([fs.power, fs.f2, fs.v2]);
        let bits = |v: &mut dyn Iterator<Item = f64>| v.map(f64::to_bits).collect();
        (bits(&mut state.into_iter()), bits(&mut rest.into_iter()))
    }

    #[test]
    fn four_particles_side_by_side_move_as_one_at_a_time() {
        let scene = scene();
        let fire = |restart| FireStep {
            restart,
            alpha: 0.1,
            mix: 0.37,
        };
        // Eleven particles: two groups of four and three alone, FIRE's sums running through.
        for step in [None, Some(fire(false)), Some(fire(true))] {
            let one = moved(&scene, step, false);
            assert_eq!(one, moved(&scene, step, true), "{step:?}");
            // The scene wraps both ways (but after a restart), and every coordinate is back in
            // [0, 1).
            let after: Vec<f64> = one
                .0
                .chunks(9)
                .flat_map(|c| c[..3].to_vec())
                .map(f64::from_bits)
                .collect();
            let before: Vec<f64> = scene.bodies.iter().flat_map(|b| b.s).collect();
            assert!(after.iter().all(|x| (0.0..1.0).contains(x)));
            let wrapped = |up: f64| before.iter().zip(&after).any(|(b, a)| up * (a - b) > 0.5);
            let restart = step.is_some_and(|s| s.restart);
            assert!(restart || (wrapped(1.0) && wrapped(-1.0)));
        }
    }
}
