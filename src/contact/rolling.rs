//! Rolling resistance sub-models: none (the paper's; the law's `rolling` is `None`) or the
//! elastic-plastic spring-dashpot (EPSD) rolling resistance of Iwashita & Oda (1998),
//! type C of Ai, Chen, Rotter & Ooi (2011, "Assessment of rolling resistance models in discrete
//! element simulations"), in the kinematics of LAMMPS GRANULAR's `rolling sds`
//! (gran_sub_mod_rolling.cpp; Wang et al. 2015, Particuology 23, eq. 31).
//!
//! Conventions (those of `contact::ContactLaw`): `n` is the unit normal from i's centre to j's,
//! R* = r_i r_j / (r_i + r_j) the effective rolling radius.
//! - Relative rolling velocity v_r = R* (ω_i − ω_j) × n (m/s), a vector in the tangent plane
//!   (Wang et al.'s; with LAMMPS' normal, from j to i, it reads R* (ω_j − ω_i) × n_L, the same).
//! - The spring is carried as a force `fr` (N) in the tangent plane, as the tangential spring is:
//!   each step it is turned onto the new plane keeping its magnitude, then loaded by −k_r v_r dt.
//! - The moment on i is M = R* n × f (N·m), j receives −M: for spin about an axis in the
//!   tangent plane it opposes ω_i − ω_j, with rolling stiffness k_r R*² (N·m/rad).
//! - The spring is capped at μr fn (so |M| ≤ μr R* fn, Ai's M_m); on the cap the dashpot is off
//!   (Ai's f = 0) and the moment is the cap. Below it the dashpot −γ v_r adds to the spring, the
//!   sum clipped at the cap too, so that the moment never exceeds μr R* fn.
//! - The spring k_r = β μr² kn (N/m), kn the normal model's stiffness at the contact (linear: kn;
//!   Ai et al.'s k_r = 2.25 kn μr² R*² in N·m/rad is β = 2.25).
//! - The dashpot is a fraction η_r of critical for the pair's rolling inertia (Ai's eq. for I_r):
//!   C_r = 2 η_r √(I_r k_r R*²) (N·m·s), I_r = 1 / (1/(I_i + m_i r_i²) + 1/(I_j + m_j r_j²)),
//!   i.e. γ = C_r / R*² (N·s/m).
//! - Elastic energy ½ |fr|² / k_r (J), that is ½ |M_spring|² / (k_r R*²).

//!
//! The engines carry the spring in `ContactHistory::fr` across list rebuilds and checkpoints, as
//! the tangential one. Twin: `rolling_moment` in shaders/forces.wgsl (beside the pair law's,
//! until the sub-models' WGSL twins have their own file).

use anyhow::{bail, Result};

use crate::config::MaterialConfig;
use crate::vec3::*;

crate::named! {
    /// The rolling resistance a config names (`material.rolling`).
    #[derive(Default)]
    pub enum RollingModel("rolling resistance model") {
        /// No rolling resistance: the paper's.
        #[default]
        None = "none",
        /// The elastic-plastic spring-dashpot.
        Epsd = "epsd",
    }
}

/// A rolling resistance sub-model, with its parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rolling {
    Epsd(Epsd),
}

impl Rolling {
    /// The config's rolling resistance (None for `none`), its keys checked: a rolling key set
    /// without a rolling resistance is refused rather than ignored.
    pub fn from_config(m: &MaterialConfig) -> Result<Option<Rolling>> {
        Ok(match m.rolling {
            RollingModel::None => {
                let d = MaterialConfig::default();
                for (key, v, default) in [
                    ("rolling_friction", m.rolling_friction, d.rolling_friction),
                    ("rolling_spring", m.rolling_spring, d.rolling_spring),
                    ("rolling_damping", m.rolling_damping, d.rolling_damping),
                ] {
                    if v != default {
                        bail!("material.{key} = {v} is set but material.rolling = \"none\": set material.rolling = \"epsd\" to use it");
                    }
                }
                None
            }
            RollingModel::Epsd => Some(Rolling::Epsd(Epsd {
                friction: super::positive("rolling_friction", m.rolling_friction, "coefficient")?,
                spring: m.rolling_spring,
                damping: m.rolling_damping,
                density: m.density,
            })),
        })
    }

    /// One step of a touching contact's rolling resistance (see [`Epsd::evaluate`]).
    #[inline(always)]
    pub fn evaluate(&self, p: &RollingPair, dt: f64, fr: &mut [f64; 3]) -> RollingMoment {
        match self {
            Rolling::Epsd(e) => e.evaluate(p, dt, fr),
        }
    }

    /// Elastic energy (J) of a rolling spring `fr` (N) at a contact of normal stiffness `kn`.
    pub fn energy(&self, fr: [f64; 3], kn: f64) -> f64 {
        match self {
            Rolling::Epsd(e) => e.elastic_energy(fr, kn),
        }
    }

    /// The rolling spring k_r (N/m) at a contact of normal stiffness `kn` (N/m), for the stable
    /// time step.
    pub fn stiffness(&self, kn: f64) -> f64 {
        match self {
            Rolling::Epsd(e) => e.stiffness(kn),
        }
    }

    /// The model's constants for the GPU's uniform (`rolling_moment` in shaders/forces.wgsl,
    /// which takes the masses from the particles' properties): μr, β μr² (k_r / kn), η_r, 0.
    pub fn gpu(&self) -> [f32; 4] {
        match self {
            Rolling::Epsd(e) => [
                e.friction as f32,
                (e.spring * e.friction * e.friction) as f32,
                e.damping as f32,
                0.0,
            ],
        }
    }
}

/// Parameters of the EPSD rolling resistance, from `material.rolling_*`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Epsd {
    /// Rolling friction coefficient μr (–): the moment's cap is μr R* fn.
    pub friction: f64,
    /// β (–) of the rolling spring k_r = β μr² kn (N/m) on the rolling displacement, kn the
    /// contact's normal stiffness: the moment stiffness is k_r R*² (N·m/rad). Ai et al.: 2.25.
    pub spring: f64,
    /// Rolling dashpot as a fraction η_r of critical (–), see the module's text.
    pub damping: f64,
    /// Particle density (kg/m³), for the rolling inertia I_r of the dashpot.
    pub density: f64,
}

/// What the rolling resistance contributes to one contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RollingMoment {
    /// Moment on i (N·m); j receives the opposite.
    pub moment: [f64; 3],
    /// Whether the spring sits on the cap μr fn (the plastic regime).
    pub at_cap: bool,
}

/// The pair's kinematics the rolling law reads.
#[derive(Clone, Copy, Debug)]
pub struct RollingPair {
    /// Unit normal from i's centre to j's.
    pub n: [f64; 3],
    pub omega_i: [f64; 3],
    pub omega_j: [f64; 3],
    pub ri: f64,
    pub rj: f64,
    /// Normal force (N), ≥ 0.
    pub fn_mag: f64,
    /// The normal model's stiffness at the contact (N/m), which sets k_r.
    pub kn: f64,
}

/// Relative rolling velocity v_r = R* (ω_i − ω_j) × n (m/s).
#[inline(always)]
pub fn rolling_velocity(p: &RollingPair) -> [f64; 3] {
    scale(
        cross(sub(p.omega_i, p.omega_j), p.n),
        effective_radius(p.ri, p.rj),
    )
}

/// `f` turned onto the plane normal to `n`, its magnitude kept (zero if nothing of it lies in
/// the plane).
#[inline(always)]
pub fn onto_plane(f: [f64; 3], n: [f64; 3]) -> [f64; 3] {
    let p = sub(f, scale(n, dot(f, n)));
    let (mag2, proj2) = (dot(f, f), dot(p, p));
    if proj2 > 0.0 {
        scale(p, (mag2 / proj2).sqrt())
    } else {
        [0.0; 3]
    }
}

use super::effective_radius;

impl Epsd {
    /// The rolling spring k_r = β μr² kn (N/m) at a contact of normal stiffness `kn`.
    #[inline(always)]
    pub fn stiffness(&self, kn: f64) -> f64 {
        self.spring * self.friction * self.friction * kn
    }

    /// The dashpot γ (N·s/m) of a pair of radii `ri`, `rj` with spring `kr`: 2 η_r √(I_r k_r) / R*.
    #[inline(always)]
    pub fn dashpot(&self, ri: f64, rj: f64, kr: f64) -> f64 {
        let rolling_inertia = |r: f64| {
            let m = self.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
            0.4 * m * r * r + m * r * r
        };
        let ir = 1.0 / (1.0 / rolling_inertia(ri) + 1.0 / rolling_inertia(rj));
        2.0 * self.damping * (ir * kr).sqrt() / effective_radius(ri, rj)
    }

    /// Elastic energy (J) of a rolling spring `fr` (N) at normal stiffness `kn`: ½ |fr|² / k_r.
    pub fn elastic_energy(&self, fr: [f64; 3], kn: f64) -> f64 {
        0.5 * dot(fr, fr) / self.stiffness(kn)
    }

    /// One step of length `dt` of a touching contact's rolling resistance, updating its spring
    /// `fr` (N). A contact that opens forgets its spring (the caller clears it, as it clears the
    /// tangential one).
    #[inline(always)]
    pub fn evaluate(&self, p: &RollingPair, dt: f64, fr: &mut [f64; 3]) -> RollingMoment {
        let vr = rolling_velocity(p);
        let kr = self.stiffness(p.kn);
        let mut spring = sub(onto_plane(*fr, p.n), scale(vr, kr * dt));
        let cap = self.friction * p.fn_mag;
        let mag2 = dot(spring, spring);
        let at_cap = mag2 > cap * cap;
        let total = if at_cap {
            spring = scale(spring, cap / mag2.sqrt());
            spring
        } else {
            let total = sub(spring, scale(vr, self.dashpot(p.ri, p.rj, kr)));
            let t2 = dot(total, total);
            if t2 > cap * cap {
                scale(total, cap / t2.sqrt())
            } else {
                total
            }
        };
        *fr = spring;
        RollingMoment {
            moment: scale(cross(p.n, total), effective_radius(p.ri, p.rj)),
            at_cap,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f64 = 1e-3;

    const KN: f64 = 1e6;

    fn law(damping: f64) -> Epsd {
        Epsd {
            friction: 0.1,
            spring: 2.25,
            damping,
            density: 2650.0,
        }
    }

    /// i spins about z at `w` against j at rest along x, pressed with 1 N.
    fn spinning(w: f64) -> RollingPair {
        RollingPair {
            n: [1.0, 0.0, 0.0],
            omega_i: [0.0, 0.0, w],
            omega_j: [0.0; 3],
            ri: R,
            rj: R,
            fn_mag: 1.0,
            kn: KN,
        }
    }

    /// The config's keys make the law: none by default (the paper's), epsd with its constants;
    /// a rolling key set without a rolling resistance is refused by name, not ignored.
    #[test]
    fn the_config_makes_the_law_and_refuses_a_rolling_key_without_it() {
        use crate::config::Config;
        let law = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            Config::from_toml("", &sets).map(|c| c.contact_law(0.5).rolling)
        };
        assert_eq!(law(&[]).unwrap(), None);
        let epsd = law(&[
            "material.rolling=\"epsd\"",
            "material.rolling_friction=0.05",
        ]);
        let Some(Rolling::Epsd(e)) = epsd.unwrap() else {
            panic!("no EPSD law");
        };
        assert_eq!((e.friction, e.spring, e.damping), (0.05, 2.25, 0.3));
        assert_eq!(e.stiffness(1e6), 2.25 * 0.05 * 0.05 * 1e6);
        let err = format!("{:#}", law(&["material.rolling_damping=0.1"]).unwrap_err());
        assert!(err.contains("material.rolling_damping"), "{err}");
    }

    #[test]
    fn the_rolling_velocity_is_r_star_times_the_relative_spin_cross_n() {
        let p = spinning(10.0);
        // R* = R/2; (ω ẑ) × x̂ = ω ŷ.
        let v = rolling_velocity(&p);
        assert_eq!(v, [0.0, 0.5 * R * 10.0, 0.0]);
        // Spin about the normal (twisting) is no rolling.
        let twist = RollingPair {
            omega_i: [5.0, 0.0, 0.0],
            ..p
        };
        assert_eq!(rolling_velocity(&twist), [0.0; 3]);
        // Spinning together (a rigid pair) is no rolling either.
        let rigid = RollingPair {
            omega_j: p.omega_i,
            ..p
        };
        assert_eq!(rolling_velocity(&rigid), [0.0; 3]);
    }

    #[test]
    fn the_spring_grows_by_kr_dt_and_its_moment_opposes_the_relative_spin() {
        let law = law(0.0);
        let (w, dt) = (10.0, 1e-7);
        let mut fr = [0.0; 3];
        let m = law.evaluate(&spinning(w), dt, &mut fr);
        let vr = 0.5 * R * w;
        assert!(!m.at_cap);
        assert_eq!(fr, [0.0, -law.stiffness(KN) * vr * dt, 0.0]);
        // M = R* n × fr = R* x̂ × (−k vr dt ŷ) = −R* k vr dt ẑ: against ω_i.
        let want = -0.5 * R * law.stiffness(KN) * vr * dt;
        assert!((m.moment[2] - want).abs() <= 1e-15 * want.abs(), "{m:?}");
        assert_eq!((m.moment[0], m.moment[1]), (0.0, 0.0));
        // Its energy is that of a spring of stiffness k_r stretched by vr dt.
        let e = law.elastic_energy(fr, KN);
        let want = 0.5 * law.stiffness(KN) * (vr * dt).powi(2);
        assert!((e - want).abs() < 1e-12 * want, "{e} {want}");
        // j feels the opposite moment: with the roles swapped the spin of j is ω_j − ω_i.
        let swapped = RollingPair {
            n: [-1.0, 0.0, 0.0],
            omega_i: [0.0; 3],
            omega_j: [0.0, 0.0, w],
            ..spinning(w)
        };
        let mut fr2 = [0.0; 3];
        let m2 = law.evaluate(&swapped, dt, &mut fr2);
        assert!((m2.moment[2] + m.moment[2]).abs() < 1e-30, "{m2:?}");
    }

    #[test]
    fn the_moment_is_capped_at_mu_r_r_star_fn_with_the_dashpot_off() {
        let law = law(0.5);
        let mut fr = [0.0; 3];
        // A spin so fast that one step passes the cap.
        let m = law.evaluate(&spinning(1e6), 1e-6, &mut fr);
        assert!(m.at_cap);
        let cap = law.friction * 1.0 * 0.5 * R;
        let mag = norm(m.moment);
        assert!((mag - cap).abs() < 1e-15 * cap, "|M| {mag} cap {cap}");
        assert!((norm(fr) - law.friction).abs() < 1e-15, "{fr:?}");
        // On the cap the moment is the spring's alone (no dashpot): R* n × fr.
        let spring_moment = scale(cross([1.0, 0.0, 0.0], fr), 0.5 * R);
        assert_eq!(m.moment, spring_moment);
        // Below the cap the dashpot adds −γ v_r, and the sum stays within the cap.
        let mut fr = [0.0; 3];
        let (w, dt) = (50.0, 1e-7);
        let m = law.evaluate(&spinning(w), dt, &mut fr);
        assert!(!m.at_cap);
        let gamma = law.dashpot(R, R, law.stiffness(KN));
        let want = -0.5 * R * (law.stiffness(KN) * dt + gamma) * 0.5 * R * w;
        assert!(
            (m.moment[2] - want.max(-cap)).abs() < 1e-12 * cap,
            "{m:?} {want}"
        );
        assert!(norm(m.moment) <= cap * (1.0 + 1e-15));
    }

    #[test]
    fn the_dashpot_is_a_fraction_of_critical_for_the_rolling_inertia() {
        let law = law(1.0);
        // Equal spheres: I_r = ½ (I + m r²) = 0.7 m r², R* = r/2, γ = 2 √(I_r k) / R*.
        let m = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
        let want = 2.0 * (0.7 * m * R * R * law.stiffness(KN)).sqrt() / (0.5 * R);
        let got = law.dashpot(R, R, law.stiffness(KN));
        assert!((got - want).abs() < 1e-12 * want, "{got} {want}");
        let undamped = Epsd {
            damping: 0.0,
            ..law
        };
        assert_eq!(undamped.dashpot(R, R, 1.0), 0.0);
    }

    /// A spring carried into a turned contact lies in the new tangent plane with its magnitude
    /// kept (no spin, so nothing is added to it), for small and large turns.
    #[test]
    fn the_spring_is_turned_onto_the_new_contact_plane_keeping_its_magnitude() {
        let law = Epsd {
            friction: 1e3,
            spring: 2.25e-8,
            ..law(0.0)
        };
        for angle in [1e-7_f64, 1e-4, 0.1, 0.7] {
            let n = [angle.cos(), angle.sin(), 0.0];
            let mut fr = [0.0, 0.3, 0.4];
            let p = RollingPair { n, ..spinning(0.0) };
            let m = law.evaluate(&p, 1e-7, &mut fr);
            assert!(!m.at_cap);
            assert!((norm(fr) - 0.5).abs() < 1e-15, "turn {angle}: {fr:?}");
            assert!(
                dot(fr, n).abs() < 1e-15,
                "turn {angle}: fr·n {}",
                dot(fr, n)
            );
        }
        // Nothing of it in the plane: it is gone.
        assert_eq!(onto_plane([2.0, 0.0, 0.0], [1.0, 0.0, 0.0]), [0.0; 3]);
    }

    /// Undamped and below the cap, a sphere spinning against a clamped one oscillates at
    /// ω0 = R* √(k_r / I) (moment stiffness k_r R*² on inertia I): integrated with the leapfrog
    /// the engines use, a quarter period after the start the spin has turned round.
    #[test]
    fn an_elastic_rolling_spring_oscillates_at_its_frequency() {
        let law = Epsd {
            friction: 1e3,
            spring: 2.25e-8,
            ..law(0.0)
        };
        let m = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
        let inertia = 0.4 * m * R * R;
        let omega0 = 0.5 * R * (law.stiffness(KN) / inertia).sqrt();
        let period = 2.0 * std::f64::consts::PI / omega0;
        let dt = period / 2000.0;
        let (mut w, mut fr, mut spins) = (1.0, [0.0; 3], Vec::new());
        for _ in 0..2000 {
            let mom = law.evaluate(&spinning(w), dt, &mut fr);
            w += dt * mom.moment[2] / inertia;
            spins.push(w);
        }
        // One period: back to the start, the least spin a half period in, at −1.
        let least = spins.iter().cloned().fold(f64::MAX, f64::min);
        assert!((least + 1.0).abs() < 1e-3, "{least}");
        assert!((spins[1999] - 1.0).abs() < 1e-2, "{}", spins[1999]);
        let crossing = spins.iter().position(|&s| s < 0.0).unwrap();
        assert!((crossing as f64 - 500.0).abs() <= 2.0, "{crossing}");
    }
}
