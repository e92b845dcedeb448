//! The contact law, defined once: linear normal spring, incremental tangential spring with a Coulomb
//! slider (Cundall & Strack 1979; Table 1 of the paper). `shaders/forces.wgsl` mirrors this function and
//! the GPU parity tests hold the two together.

use crate::vec3::*;

/// Contact-law parameters.
#[derive(Clone, Copy, Debug)]
pub struct ContactLaw {
    /// Normal stiffness kn (N/m). Paper: 1e6.
    pub kn: f64,
    /// Tangential stiffness kt (N/m). Paper: 1e6.
    pub kt: f64,
    /// Coulomb friction coefficient μ (–). Paper: 0 during isotropic compression, 0.5 in shear.
    pub friction: f64,
}

/// What one contact contributes, from the point of view of particle `i` (the lower index).
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactForce {
    /// Force on `i` (N); `j` receives the opposite.
    pub force: [f64; 3],
    /// `n × ft` (N): torque on `i` is `r_i · (n × ft)` and on `j` is `r_j · (n × ft)`.
    pub n_cross_ft: [f64; 3],
    /// Whether the tangential force sits on the Coulomb cap.
    pub sliding: bool,
}

/// Relative kinematics of one candidate pair.
pub struct PairKinematics {
    /// Branch vector from the centre of `i` to the centre of `j` (m), minimum image.
    pub branch: [f64; 3],
    /// Velocity of `j`'s centre relative to `i`'s (m/s), affine part across images included.
    pub dv: [f64; 3],
    pub omega_i: [f64; 3],
    pub omega_j: [f64; 3],
    pub ri: f64,
    pub rj: f64,
}

/// Pairs evaluated side by side by [`ContactLaw::evaluate_lanes`]: four f64 lanes fill one AVX2
/// register, and the CPU engine compiles its force pass for AVX2 where the CPU has it.
pub const LANES: usize = 4;

/// `LANES` candidate pairs in structure-of-arrays form (`[component][lane]`), so that each step of
/// the law is one vector operation across the pairs.
#[derive(Clone, Copy, Debug)]
pub struct PairLanes {
    /// Branch vector from i's centre to j's (m), minimum image.
    pub branch: [[f64; LANES]; 3],
    /// Velocity of j's centre relative to i's (m/s), affine part across images included.
    pub dv: [[f64; LANES]; 3],
    pub omega_i: [[f64; LANES]; 3],
    pub omega_j: [[f64; LANES]; 3],
    pub ri: [f64; LANES],
    pub rj: [f64; LANES],
    /// Tangential spring (force on i, N): read before the step, written after it.
    pub ft: [[f64; LANES]; 3],
    /// Out: force on i (N), zero for an open pair.
    pub force: [[f64; LANES]; 3],
    /// Out: `n × ft` (N).
    pub n_cross_ft: [[f64; LANES]; 3],
    /// Out: overlapping, and on the Coulomb cap.
    pub touching: [bool; LANES],
    pub sliding: [bool; LANES],
}

impl Default for PairLanes {
    /// Every lane an open pair (unit branch, zero radii), so that unused lanes of the last block
    /// compute finite values that nobody reads.
    fn default() -> Self {
        PairLanes {
            branch: [[1.0; LANES]; 3],
            dv: [[0.0; LANES]; 3],
            omega_i: [[0.0; LANES]; 3],
            omega_j: [[0.0; LANES]; 3],
            ri: [0.0; LANES],
            rj: [0.0; LANES],
            ft: [[0.0; LANES]; 3],
            force: [[0.0; LANES]; 3],
            n_cross_ft: [[0.0; LANES]; 3],
            touching: [false; LANES],
            sliding: [false; LANES],
        }
    }
}

/// `if c { a } else { b }` on values: compiles to a blend, not a branch.
#[inline(always)]
fn select(c: bool, a: f64, b: f64) -> f64 {
    if c {
        a
    } else {
        b
    }
}

/// `$law.$f::<ROTATE, FRICTIONLESS>($args)`, the variant chosen once for a pair or a block:
/// `ROTATE` where a spring is carried, `FRICTIONLESS` where μ = 0 (see `ContactLaw::law`).
macro_rules! with_variant {
    ($law:expr, $springs:expr, $f:ident, $($arg:expr),*) => {
        match ($springs, $law.friction == 0.0) {
            (true, false) => $law.$f::<true, false>($($arg),*),
            (true, true) => $law.$f::<true, true>($($arg),*),
            (false, false) => $law.$f::<false, false>($($arg),*),
            (false, true) => $law.$f::<false, true>($($arg),*),
        }
    };
}

impl ContactLaw {
    /// The normal force (N) of spheres of radii `ri`, `rj` whose centres are `distance` apart:
    /// kn × overlap (no normal damping), zero apart. What `evaluate` applies along the normal.
    pub fn normal_force(&self, ri: f64, rj: f64, distance: f64) -> f64 {
        self.kn * (ri + rj - distance).max(0.0)
    }

    /// Elastic energy (J) stored in a contact of normal `overlap` (m) and tangential spring `ft`
    /// (N): ½ kn δ² + ½ |ft|²/kt. Mirrored by `contact_elastic_energy` in shaders/forces.wgsl.
    pub fn elastic_energy(&self, overlap: f64, ft: [f64; 3]) -> f64 {
        0.5 * self.kn * overlap * overlap + 0.5 * dot(ft, ft) / self.kt
    }

    /// A contact's share of the cell's affine stiffness along an axis (N/m), for the servo:
    /// kn (l_a n_a)², with `ln` the branch component times the normal component along that axis.
    /// Mirrored by `contact_stiffness` in shaders/forces.wgsl.
    pub fn affine_stiffness(&self, ln: f64) -> f64 {
        self.kn * ln.powi(2)
    }

    /// Whether a tangential spring of magnitude `ft` sits on the Coulomb cap μ·`f_n`, within the
    /// relative `slack` (a frictionless law never slides).
    pub fn on_cap(&self, ft: f64, f_n: f64, slack: f64) -> bool {
        self.friction > 0.0 && ft >= self.friction * f_n * (1.0 - slack)
    }

    /// Evaluate the contact over one step of length `dt`, updating the tangential force history `ft`
    /// (the tangential force on `i`, N). Returns `None` and clears the history when the spheres do not
    /// overlap: a contact that opens forgets its tangential spring.
    #[inline(always)]
    pub fn evaluate(&self, k: &PairKinematics, dt: f64, ft: &mut [f64; 3]) -> Option<ContactForce> {
        let rotate = ft.iter().any(|x| x.to_bits() << 1 != 0);
        let (c, touching) = with_variant!(self, rotate, law, k, dt, ft);
        touching.then_some(c)
    }

    /// [`evaluate`](Self::evaluate) on `LANES` pairs at once, bit for bit the same per lane. The
    /// law's costly parts are skipped where they change nothing (see `law`): the spring's rotation
    /// for a block in which no lane carries a spring, the whole tangential part for a
    /// frictionless law (the preparation).
    #[inline(always)]
    pub fn evaluate_lanes(&self, p: &mut PairLanes, dt: f64) {
        let springs = p.ft.iter().flatten().any(|x| x.to_bits() << 1 != 0);
        with_variant!(self, springs, lanes, p, dt)
    }

    #[inline(always)]
    fn lanes<const ROTATE: bool, const FRICTIONLESS: bool>(&self, p: &mut PairLanes, dt: f64) {
        for l in 0..LANES {
            let get = |v: &[[f64; LANES]; 3]| [v[0][l], v[1][l], v[2][l]];
            let k = PairKinematics {
                branch: get(&p.branch),
                dv: get(&p.dv),
                omega_i: get(&p.omega_i),
                omega_j: get(&p.omega_j),
                ri: p.ri[l],
                rj: p.rj[l],
            };
            let mut ft = get(&p.ft);
            let (c, touching) = self.law::<ROTATE, FRICTIONLESS>(&k, dt, &mut ft);
            for a in 0..3 {
                p.ft[a][l] = ft[a];
                p.force[a][l] = c.force[a];
                p.n_cross_ft[a][l] = c.n_cross_ft[a];
            }
            p.touching[l] = touching;
            p.sliding[l] = c.sliding;
        }
    }

    /// The law itself, written without branches on the data: every candidate pair is computed as
    /// if touching and the outcome selected at the end (zero force and spring for an open pair).
    /// Open pairs (a fifth of the list) and sliding contacts come in no predictable order, so
    /// branches would mispredict, and a branch-free body vectorises across pairs. A factor of
    /// exactly 1.0 where a branch would skip the operation leaves every value as it was.
    ///
    /// `ROTATE` false skips the spring's rotation, whose factor is exactly 1.0 for a spring of
    /// ±0 components (its projection is ±0). `FRICTIONLESS` (μ = 0) skips the tangential part:
    /// a cap of zero leaves no spring, so the force is the normal one to the bit (up to the sign
    /// of a zero component) and the torque is zero.
    #[inline(always)]
    fn law<const ROTATE: bool, const FRICTIONLESS: bool>(
        &self,
        k: &PairKinematics,
        dt: f64,
        ft: &mut [f64; 3],
    ) -> (ContactForce, bool) {
        let d2 = dot(k.branch, k.branch);
        let rsum = k.ri + k.rj;
        let touching = d2 < rsum * rsum;
        let d = d2.sqrt();
        // 1/d² is a quotient of d² alone, beside d's root; with friction 1/d is taken from it so
        // that n waits for one of them, not both in turn (the frictionless law keeps 1/d, the
        // preparation's bits).
        let inv_d2 = 1.0 / d2;
        let inv_d = if FRICTIONLESS { 1.0 / d } else { d * inv_d2 };
        let n = scale(k.branch, inv_d);
        let overlap = rsum - d;
        let fn_mag = self.kn * overlap;
        if FRICTIONLESS {
            // μ = 0: the slider's cap is zero, so no spring survives a step and the tangential
            // part is skipped (a frictionless contact never slides, as `on_cap` says).
            *ft = [0.0; 3];
            let force = scale(n, -fn_mag);
            return (
                ContactForce {
                    force: std::array::from_fn(|a| select(touching, force[a], 0.0)),
                    n_cross_ft: [0.0; 3],
                    sliding: false,
                },
                touching,
            );
        }

        // The tangential part works on the branch b = d n and scales by 1/d and 1/d² late, so
        // that little of it waits for n: the roots and quotients are the law's longest chain of
        // dependent operations, which sets its pace.
        let fb = dot(*ft, k.branch);

        // Relative velocity of j's surface point w.r.t. i's at the contact:
        // v_j − v_i − (r_i ω_i + r_j ω_j) × n − n ((v_j − v_i)·n), with n = b / d.
        let wsum = add(scale(k.omega_i, k.ri), scale(k.omega_j, k.rj));
        let vt = sub(
            sub(k.dv, scale(cross(wsum, k.branch), inv_d)),
            scale(k.branch, dot(k.dv, k.branch) * inv_d2),
        );

        // Rotate the old spring into the current tangent plane, keeping its magnitude (a spring
        // with nothing left in the plane, proj = 0, is zero and stays so): the factor
        // |ft| / |ft − n (ft·n)| is sqrt(|ft|² d² / (|ft|² d² − (ft·b)²)), taken as
        // sqrt(num·den) / den so that the root and the quotient run side by side (num·den is
        // (|ft| d)⁴ sin²: a normal f64 for any spring above 1e-70 N).
        let mut f = sub(*ft, scale(k.branch, fb * inv_d2));
        if ROTATE {
            let num = dot(*ft, *ft) * d2;
            let den = num - fb * fb;
            f = scale(f, select(den > 0.0, (num * den).sqrt() * (1.0 / den), 1.0));
        }
        // Incremental spring: i is dragged along with j's surface.
        f = add(f, scale(vt, self.kt * dt));
        let cap = self.friction * fn_mag;
        let mag2 = dot(f, f);
        // Sliding implies mag2 > cap² ≥ 0: the quotient is finite whenever it is selected. The
        // factor cap / |f| is taken as |f| · (cap / |f|²), the root beside the quotient again.
        let sliding = touching & (mag2 > cap * cap);
        f = scale(f, select(sliding, mag2.sqrt() * (cap / mag2), 1.0));
        // An open pair forgets its spring.
        let f: [f64; 3] = std::array::from_fn(|a| select(touching, f[a], 0.0));
        *ft = f;
        let force = add(scale(n, -fn_mag), f);
        (
            ContactForce {
                force: std::array::from_fn(|a| select(touching, force[a], 0.0)),
                n_cross_ft: cross(n, f),
                sliding,
            },
            touching,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAW: ContactLaw = ContactLaw {
        kn: 1e6,
        kt: 1e6,
        friction: 0.5,
    };

    /// Two spheres of radius 1 mm along x1, `gap` apart (negative: overlapping), j sliding by `v`.
    fn pair(gap: f64, v: [f64; 3]) -> PairKinematics {
        PairKinematics {
            branch: [2e-3 + gap, 0.0, 0.0],
            dv: v,
            omega_i: [0.0; 3],
            omega_j: [0.0; 3],
            ri: 1e-3,
            rj: 1e-3,
        }
    }

    #[test]
    fn the_normal_force_is_kn_times_the_overlap() {
        let mut ft = [0.0; 3];
        let c = LAW.evaluate(&pair(-1e-6, [0.0; 3]), 1e-6, &mut ft).unwrap();
        assert!((c.force[0] + 1.0).abs() < 1e-9, "{:?}", c.force);
        assert!((LAW.normal_force(1e-3, 1e-3, 2e-3 - 1e-6) - 1.0).abs() < 1e-9);
        assert_eq!(LAW.normal_force(1e-3, 1e-3, 2.1e-3), 0.0);
    }

    #[test]
    fn the_elastic_energy_is_that_of_both_springs() {
        // ½·1e6·(1e-6)² + ½·0.5²/1e6
        let e = LAW.elastic_energy(1e-6, [0.0, 0.3, 0.4]);
        assert!((e - (0.5e-6 + 0.125e-6)).abs() < 1e-18, "{e}");
    }

    #[test]
    fn an_open_pair_has_no_force_and_forgets_its_spring() {
        let mut ft = [0.0, 0.3, 0.0];
        assert!(LAW.evaluate(&pair(1e-6, [0.0; 3]), 1e-6, &mut ft).is_none());
        assert_eq!(ft, [0.0; 3]);
    }

    #[test]
    fn the_tangential_spring_grows_by_kt_dt_and_slides_at_the_cap() {
        let mut ft = [0.0; 3];
        let c = LAW
            .evaluate(&pair(-1e-6, [0.0, 1.0, 0.0]), 1e-7, &mut ft)
            .unwrap();
        assert!((ft[1] - 0.1).abs() < 1e-12 && !c.sliding, "{ft:?}");
        let c = LAW
            .evaluate(&pair(-1e-6, [0.0, 100.0, 0.0]), 1e-7, &mut ft)
            .unwrap();
        assert!(c.sliding);
        assert!((ft[1] - 0.5).abs() < 1e-9, "capped at μ fn = 0.5 N: {ft:?}");
        assert!(LAW.on_cap(ft[1], 1.0, 1e-3));
        let frictionless = ContactLaw {
            friction: 0.0,
            ..LAW
        };
        assert!(!frictionless.on_cap(0.0, 1.0, 1e-3));
    }

    /// A spring carried into a turned contact lies in the new tangent plane with its old
    /// magnitude, for small and large turns (no relative motion, so nothing is added to it).
    #[test]
    fn the_rotated_spring_keeps_its_magnitude_in_the_new_tangent_plane() {
        let law = ContactLaw {
            friction: 1e3,
            ..LAW
        };
        for angle in [1e-7_f64, 1e-4, 0.1, 0.7] {
            let d = 2e-3 - 1e-6;
            let mut k = pair(0.0, [0.0; 3]);
            k.branch = [d * angle.cos(), d * angle.sin(), 0.0];
            let mut ft = [0.0, 0.3, 0.4];
            let c = law.evaluate(&k, 1e-7, &mut ft).unwrap();
            let n = scale(k.branch, 1.0 / d);
            assert!(!c.sliding);
            let (mag, along) = (dot(ft, ft).sqrt(), dot(ft, n));
            assert!((mag - 0.5).abs() < 1e-15, "turn {angle}: |ft| {mag}");
            assert!(along.abs() < 1e-15, "turn {angle}: ft·n {along}");
        }
    }

    #[test]
    fn a_frictionless_contact_pushes_along_its_normal_only_and_keeps_no_spring() {
        let law = ContactLaw {
            friction: 0.0,
            ..LAW
        };
        let mut ft = [0.0, 0.2, 0.1];
        let c = law
            .evaluate(&pair(-1e-6, [0.0, 5.0, 1.0]), 1e-7, &mut ft)
            .unwrap();
        assert_eq!(ft, [0.0; 3]);
        assert!(!c.sliding);
        assert!((c.force[0] + 1.0).abs() < 1e-9, "{:?}", c.force);
        assert_eq!((c.force[1], c.force[2]), (0.0, 0.0));
        assert_eq!(c.n_cross_ft, [0.0; 3]);
    }

    /// Every lane of a block is the pair evaluated alone, to the bit: open, sticking, sliding and
    /// spinning pairs, with and without springs (the rotation skipped or not), with and without
    /// friction (the quotient or the cap).
    #[test]
    fn lanes_are_the_law_bit_for_bit() {
        let mut pairs = [
            pair(-1e-6, [0.0, 1.0, 0.0]),
            pair(1e-6, [0.0; 3]),
            pair(-2e-6, [0.3, 0.0, 100.0]),
            pair(-5e-7, [0.0, -2.0, 1.0]),
        ];
        pairs[3].omega_i = [30.0, -20.0, 5.0];
        pairs[3].omega_j = [-4.0, 0.0, 70.0];
        pairs[3].branch = [1.2e-3, -1.3e-3, 0.9e-3];
        for friction in [0.5, 0.0] {
            for spring in [[0.0, 0.01, 0.02], [0.0; 3]] {
                let law = ContactLaw { friction, ..LAW };
                let mut lanes = PairLanes::default();
                for (l, p) in pairs.iter().enumerate() {
                    for a in 0..3 {
                        lanes.branch[a][l] = p.branch[a];
                        lanes.dv[a][l] = p.dv[a];
                        lanes.omega_i[a][l] = p.omega_i[a];
                        lanes.omega_j[a][l] = p.omega_j[a];
                        lanes.ft[a][l] = spring[a];
                    }
                    lanes.ri[l] = p.ri;
                    lanes.rj[l] = p.rj;
                }
                law.evaluate_lanes(&mut lanes, 1e-7);
                for (l, p) in pairs.iter().enumerate() {
                    let mut ft = spring;
                    let c = law.evaluate(p, 1e-7, &mut ft);
                    let what = format!("μ {friction}, spring {spring:?}, lane {l}");
                    assert_eq!(lanes.touching[l], c.is_some(), "{what}");
                    assert_eq!(lanes.sliding[l], c.is_some_and(|c| c.sliding), "{what}");
                    let (force, torque) =
                        c.map_or(([0.0; 3], [0.0; 3]), |c| (c.force, c.n_cross_ft));
                    for a in 0..3 {
                        assert_eq!(lanes.force[a][l].to_bits(), force[a].to_bits(), "{what}");
                        assert_eq!(lanes.ft[a][l].to_bits(), ft[a].to_bits(), "{what}");
                        if c.is_some() {
                            assert_eq!(
                                lanes.n_cross_ft[a][l].to_bits(),
                                torque[a].to_bits(),
                                "{what}"
                            );
                        }
                    }
                }
            }
        }
    }
}
