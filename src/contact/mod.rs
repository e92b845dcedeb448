//! The contact law, composed of sub-models as LAMMPS GRANULAR's (`gran_sub_mod_*`): a normal model
//! (`normal`), a tangential one (`tangential`), a contact damping (`damping`) and a rolling
//! resistance (`rolling`: none, the paper's, or EPSD), with a Coulomb slider of friction μ on the
//! tangential spring (Cundall & Strack 1979). Each sub-model owns its parameters and their check,
//! its energy and its stiffnesses (the servo's affine one, the stable time step's and the body
//! damping's); the pair law below composes them, written once for both the paper's linear law
//! (Table 1) and the others. `shaders/contact.wgsl` holds the WGSL twin of each sub-model and
//! shaders/forces.wgsl the pair law's; the GPU parity tests hold the two engines together.

/// Declare a sub-model once: the enum of its variants with their parameters and, from the same
/// table, the names a config picks them by (`crate::named!`), the first of them the default (the
/// paper's): `sub_model! { /// doc  pub enum Normal { /// doc  Linear(Linear) = "linear", … }
/// /// doc  names NormalModel("normal contact model"); }`.
macro_rules! sub_model {
    (
        $(#[$meta:meta])*
        pub enum $T:ident {
            $( $(#[$vmeta:meta])* $V:ident($P:ty) = $name:literal ),+ $(,)?
        }
        $(#[$nmeta:meta])*
        names $N:ident($what:literal);
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub enum $T {
            $( $(#[$vmeta])* $V($P) ),+
        }

        crate::named! {
            $(#[$nmeta])*
            pub enum $N($what) {
                $( $(#[$vmeta])* $V = $name ),+
            }
        }

        impl Default for $N {
            fn default() -> Self {
                $N::ALL[0]
            }
        }
    };
}

pub mod damping;
pub mod normal;
pub mod rolling;
pub mod tangential;

use anyhow::{Context, Result};

use crate::config::MaterialConfig;
use crate::vec3::*;
use damping::{Damping, Dashpot, NoDashpot};
use normal::{Normal, NormalForce};
use rolling::Rolling;
use tangential::{Tangential, TangentialStiffness};

/// The overlap at which a law's stiffness sets the stable time step and the body damping, as a
/// fraction of the radius (–): 1 % (a linear law's stiffness is the same at any overlap; a
/// Hertzian contact's grows as √δ, and 1 % of the radius is several times the overlap of a
/// granular sample at the pressures of the paper, so the step it sets is on the safe side).
pub const REFERENCE_OVERLAP: f64 = 0.01;

/// A contact law: its sub-models and the slider's friction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLaw {
    /// The normal force: linear (the paper's).
    pub normal: Normal,
    /// The tangential spring's stiffness: linear (the paper's).
    pub tangential: Tangential,
    /// A dashpot in the contact: none (the paper's; its damping is the body damping).
    pub damping: Damping,
    /// Rolling resistance: `None` (the paper's).
    pub rolling: Option<Rolling>,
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

/// The paper's law, taken out of a `ContactLaw` once for a loop
/// ([`ContactLaw::paper_springs`]): references to the law and its linear springs, which the loop
/// reads kn, kt and μ through.
#[derive(Clone, Copy, Debug)]
pub struct PaperSprings<'a> {
    law: &'a ContactLaw,
    normal: &'a normal::Linear,
    tangential: &'a tangential::Linear,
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

/// `with_variant!` on the sub-models: the paper's law (linear springs, no dashpot, no rolling
/// resistance) on their own types, inlined, so that its loop is the arithmetic alone; any other
/// through `$other`, out of line (inlined too, its copies of the law on the enums made the
/// caller's loop a third slower for the paper's law), where the enums match per pair (one
/// outcome a run, so predicted).
macro_rules! with_models {
    ($law:expr, $springs:expr, $f:ident, $other:ident, $($arg:expr),*) => {
        match $law.paper() {
            Some((n, t)) => with_variant!($law, $springs, $f, &n, &t, &NoDashpot, $($arg),*),
            None => $law.$other($springs, $($arg),*),
        }
    };
}

impl PaperSprings<'_> {
    /// [`ContactLaw::evaluate_lanes`] of the paper's law: the arithmetic alone, nothing matched
    /// (the CPU's force pass is arithmetic-bound: with the sub-models' enums matched in its loop,
    /// or an `Option` of this chosen there, it ran a fifth to a third slower).
    #[inline(always)]
    pub fn evaluate_lanes(self, p: &mut PairLanes, dt: f64) {
        let springs = p.ft.iter().flatten().any(|x| x.to_bits() << 1 != 0);
        let (law, n, t) = (self.law, self.normal, self.tangential);
        with_variant!(law, springs, lanes, n, t, &NoDashpot, p, dt)
    }
}

impl ContactLaw {
    /// The law of a config's `[material]` at friction μ = `friction`: each sub-model from its
    /// keys, each checked (a missing or bad key is named).
    pub fn new(m: &MaterialConfig, friction: f64) -> Result<ContactLaw> {
        let normal = Normal::from_config(m).context("material.normal")?;
        Ok(ContactLaw {
            normal,
            tangential: Tangential::from_config(m).context("material.tangential")?,
            damping: Damping::from_config(m, &normal).context("material.contact_damping")?,
            rolling: Rolling::from_config(m).context("material.rolling")?,
            friction,
        })
    }

    /// The paper's law: linear springs kn, kt (N/m), no dashpot, friction μ.
    pub const fn linear(kn: f64, kt: f64, friction: f64) -> ContactLaw {
        ContactLaw {
            normal: Normal::Linear(normal::Linear { kn }),
            tangential: Tangential::Linear(tangential::Linear { kt }),
            damping: Damping::None(NoDashpot),
            rolling: None,
            friction,
        }
    }

    /// The paper's linear springs, where this is the paper's law (with or without rolling
    /// resistance, which the engines evaluate apart: `rolling::Rolling::evaluate`).
    #[inline(always)]
    fn paper(&self) -> Option<(normal::Linear, tangential::Linear)> {
        match (self.normal, self.tangential, self.damping) {
            (Normal::Linear(n), Tangential::Linear(t), Damping::None(_)) => Some((n, t)),
            #[allow(unreachable_patterns)]
            _ => None,
        }
    }

    /// Whether the law differs from `other` in its friction only: the GPU's kernels take the
    /// sub-models from the block that systems share, and μ from each system's.
    pub fn shares_kernels_with(&self, other: &ContactLaw) -> bool {
        ContactLaw {
            friction: other.friction,
            ..*self
        } == *other
    }

    /// The elastic normal force (N) of spheres of radii `ri`, `rj` whose centres are `distance`
    /// apart, zero apart (no dashpot). What `evaluate` applies along the normal without one.
    pub fn normal_force(&self, ri: f64, rj: f64, distance: f64) -> f64 {
        self.normal
            .force((ri + rj - distance).max(0.0), effective_radius(ri, rj))
    }

    /// Elastic energy (J) stored in a contact of spheres of radii `ri`, `rj` at normal `overlap`
    /// (m) with tangential spring `ft` (N): the normal model's and the tangential spring's
    /// (linear: ½ kn δ² + ½ |ft|²/kt). Mirrored by `contact_elastic_energy` in
    /// shaders/contact.wgsl.
    #[inline(always)]
    pub fn elastic_energy(&self, overlap: f64, ri: f64, rj: f64, ft: [f64; 3]) -> f64 {
        let r_star = effective_radius(ri, rj);
        self.normal.energy(overlap, r_star) + self.tangential.energy(dot(ft, ft), overlap, r_star)
    }

    /// A contact's share of the cell's affine stiffness along an axis (N/m), for the servo:
    /// k (l_a n_a)², with `ln` the branch component times the normal component along that axis
    /// and k the normal model's tangent stiffness at the contact's `overlap` (m) between radii
    /// `ri`, `rj` (linear: kn). Mirrored by `contact_stiffness` in shaders/contact.wgsl.
    #[inline(always)]
    pub fn affine_stiffness(&self, ln: f64, overlap: f64, ri: f64, rj: f64) -> f64 {
        self.normal.stiffness(overlap, effective_radius(ri, rj)) * ln.powi(2)
    }

    /// The normal and tangential stiffnesses (N/m) of a contact between two spheres of `radius`
    /// at the reference overlap: the stable time step's and the body damping's (linear: kn, kt).
    pub fn reference_stiffness(&self, radius: f64) -> (f64, f64) {
        (
            self.normal.reference_stiffness(radius),
            self.tangential.reference_stiffness(radius),
        )
    }

    /// The body damping constants (c on translation, kg/s; c_r on rotation, kg·m²/s) of a
    /// sphere of `radius`, `mass` and `inertia` at `ratio` of critical (`damping::body`).
    pub fn body_damping(&self, ratio: f64, mass: f64, inertia: f64, radius: f64) -> (f64, f64) {
        let (k_n, k_t) = self.reference_stiffness(radius);
        damping::body(ratio, mass, inertia, radius, k_n, k_t)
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
        let (c, touching) = with_models!(self, rotate, law, other_law, k, dt, ft);
        touching.then_some(c)
    }

    /// `law` on the sub-models' enums (any law but the paper's).
    #[inline(never)]
    fn other_law(
        &self,
        rotate: bool,
        k: &PairKinematics,
        dt: f64,
        ft: &mut [f64; 3],
    ) -> (ContactForce, bool) {
        let (n, t, d) = (&self.normal, &self.tangential, &self.damping);
        with_variant!(self, rotate, law, n, t, d, k, dt, ft)
    }

    /// The paper's springs, where this is the paper's law (linear springs, no dashpot, no
    /// rolling resistance): what a caller of [`evaluate_paper_lanes`](Self::evaluate_paper_lanes)
    /// decides once, outside its loop.
    pub fn paper_springs(&self) -> Option<PaperSprings<'_>> {
        match (&self.normal, &self.tangential, self.damping, self.rolling) {
            (Normal::Linear(normal), Tangential::Linear(tangential), Damping::None(_), None) => {
                Some(PaperSprings {
                    law: self,
                    normal,
                    tangential,
                })
            }
            _ => None,
        }
    }

    /// [`evaluate`](Self::evaluate) on `LANES` pairs at once, bit for bit the same per lane, for
    /// any law (its sub-models matched per pair). The law's costly parts are skipped where they
    /// change nothing (see `law`): the spring's rotation for a block in which no lane carries a
    /// spring, the whole tangential part for a frictionless law (the preparation).
    #[inline(always)]
    pub fn evaluate_lanes(&self, p: &mut PairLanes, dt: f64) {
        let springs = p.ft.iter().flatten().any(|x| x.to_bits() << 1 != 0);
        let (n, t, d) = (&self.normal, &self.tangential, &self.damping);
        with_variant!(self, springs, lanes, n, t, d, p, dt)
    }

    #[inline(always)]
    fn lanes<const ROTATE: bool, const FRICTIONLESS: bool>(
        &self,
        normal: &impl NormalForce,
        tangential: &impl TangentialStiffness,
        dashpot: &impl Dashpot,
        p: &mut PairLanes,
        dt: f64,
    ) {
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
            let (c, touching) =
                self.law::<ROTATE, FRICTIONLESS>(normal, tangential, dashpot, &k, dt, &mut ft);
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
        normal: &impl NormalForce,
        tangential: &impl TangentialStiffness,
        dashpot: &impl Dashpot,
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
        // The sub-models' inputs: the paper's law reads only the overlap (the rest is not computed).
        let r_star = k.ri * k.rj / rsum;
        let rate = -dot(k.dv, k.branch) * inv_d;
        let fn_el = normal.force(overlap, r_star);
        let fn_mag = dashpot.normal_force(fn_el, overlap, rate, k.ri, k.rj);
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
        f = add(f, scale(vt, tangential.stiffness(overlap, r_star) * dt));
        let cap = self.friction * dashpot.cap_force(fn_mag);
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

/// `v`, the value of `material.KEY`, where it is positive and finite, else the error naming the
/// key and what it is (`what`: "stiffness (N/m)", "coefficient").
fn positive(key: &str, v: f64, what: &str) -> Result<f64> {
    match v > 0.0 && v.is_finite() {
        true => Ok(v),
        false => anyhow::bail!("material.{key} = {v} must be a positive {what}"),
    }
}

/// r_i r_j/(r_i + r_j) (m): the effective radius of a pair.
#[inline(always)]
pub fn effective_radius(ri: f64, rj: f64) -> f64 {
    ri * rj / (ri + rj)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAW: ContactLaw = ContactLaw::linear(1e6, 1e6, 0.5);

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
        let e = LAW.elastic_energy(1e-6, 1e-3, 1e-3, [0.0, 0.3, 0.4]);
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
                let mut paper = lanes;
                law.evaluate_lanes(&mut lanes, 1e-7);
                // The paper's own path, as the CPU's force pass takes it: the same bits.
                law.paper_springs()
                    .unwrap()
                    .evaluate_lanes(&mut paper, 1e-7);
                let bits = |p: &PairLanes| {
                    let v = [p.force, p.ft, p.n_cross_ft];
                    (
                        v.map(|x| x.map(|r| r.map(f64::to_bits))),
                        p.touching,
                        p.sliding,
                    )
                };
                assert_eq!(
                    bits(&paper),
                    bits(&lanes),
                    "μ {friction}, spring {spring:?}"
                );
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
