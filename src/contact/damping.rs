//! Damping sub-models: the paper's viscous body damping (its constants, from the law's reference
//! stiffnesses) and what a contact adds to its normal force. Twin: the `damping_*` functions of
//! shaders/contact.wgsl.

use anyhow::{bail, Result};

use crate::config::MaterialConfig;

use super::normal::Normal;

sub_model! {
    /// The contact damping sub-model of a law, with its parameters.
    pub enum Damping {
        /// The paper's: no dashpot in the contacts, the body damping alone (on the spheres).
        None(NoDashpot) = "none",
        /// A viscoelastic dashpot in each contact, that gives a head-on impact the restitution
        /// e = `material.restitution`.
        Restitution(Restitution) = "restitution",
    }
    /// The contact damping a config names (`material.contact_damping`).
    names DampingModel("contact damping model");
}

/// No dashpot: the normal force is the elastic one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoDashpot;

/// A viscoelastic dashpot along the normal, fn = fn_el + η dδ/dt with η = α √(m* fn_el/δ)
/// (m* = m_i m_j/(m_i + m_j)): for a normal force ∝ δ^p the damping goes as δ^((p−1)/2), so
/// that a head-on impact's restitution is the same at any speed, and the closed form
/// α = √(2(p + 1)) β, β = −ln e/√(π² + ln² e) gives exactly e (linear p = 1: η = 2β√(m* kn),
/// the damped oscillator; Hertz p = 3/2: √5 β, Tsuji et al. 1992's form with Antypov & Elliott
/// 2011's coefficient, LAMMPS's `coeff_restitution`). The contact ends where δ = 0, where the
/// force may pull a little at the end (as LAMMPS's); the slider's cap takes fn ≥ 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Restitution {
    /// The head-on coefficient of restitution e (–), `material.restitution`.
    pub restitution: f64,
    /// α = √(2(p + 1)) β (–).
    pub alpha: f64,
    /// ρ 4π/3 (kg/m³): a sphere's mass over r³.
    pub mass_per_r3: f64,
}

impl Restitution {
    /// The dashpot that gives restitution `e` (–) to a normal model of force exponent `p` (–),
    /// for spheres of `density` (kg/m³).
    pub fn new(e: f64, p: f64, density: f64) -> Restitution {
        let ln = e.ln();
        let beta = -ln / (std::f64::consts::PI.powi(2) + ln * ln).sqrt();
        Restitution {
            restitution: e,
            alpha: (2.0 * (p + 1.0)).sqrt() * beta,
            mass_per_r3: density * 4.0 / 3.0 * std::f64::consts::PI,
        }
    }
}

impl Dashpot for Restitution {
    #[inline(always)]
    fn normal_force(&self, fn_el: f64, overlap: f64, rate: f64, ri: f64, rj: f64) -> f64 {
        let (ri3, rj3) = (ri * ri * ri, rj * rj * rj);
        let m_star = self.mass_per_r3 * ri3 * rj3 / (ri3 + rj3);
        fn_el + self.alpha * (m_star * fn_el / overlap).sqrt() * rate
    }
    #[inline(always)]
    fn cap_force(&self, fn_mag: f64) -> f64 {
        fn_mag.max(0.0)
    }
}

/// What the pair law asks of a damping sub-model in its loop.
pub trait Dashpot {
    /// The contact's normal force (N): the elastic `fn_el` with the dashpot's part, at the
    /// approach rate dδ/dt (m/s) of spheres of radii `ri`, `rj` (m) overlapping by δ (m).
    fn normal_force(&self, fn_el: f64, overlap: f64, rate: f64, ri: f64, rj: f64) -> f64;
    /// The normal force that sets the Coulomb cap μ·fn (N), from the contact's `fn_mag`.
    fn cap_force(&self, fn_mag: f64) -> f64;
}

impl Dashpot for NoDashpot {
    #[inline(always)]
    fn normal_force(&self, fn_el: f64, _: f64, _: f64, _: f64, _: f64) -> f64 {
        fn_el
    }
    #[inline(always)]
    fn cap_force(&self, fn_mag: f64) -> f64 {
        fn_mag
    }
}

impl Dashpot for Damping {
    #[inline(always)]
    fn normal_force(&self, fn_el: f64, overlap: f64, rate: f64, ri: f64, rj: f64) -> f64 {
        match self {
            Damping::None(d) => d.normal_force(fn_el, overlap, rate, ri, rj),
            Damping::Restitution(d) => d.normal_force(fn_el, overlap, rate, ri, rj),
        }
    }
    #[inline(always)]
    fn cap_force(&self, fn_mag: f64) -> f64 {
        match self {
            Damping::None(d) => d.cap_force(fn_mag),
            Damping::Restitution(d) => d.cap_force(fn_mag),
        }
    }
}

impl Damping {
    /// The config's contact damping with its parameters, each checked; `normal` is the law's
    /// normal model (a dashpot is calibrated to its force's exponent).
    pub fn from_config(m: &MaterialConfig, normal: &Normal) -> Result<Damping> {
        Ok(match m.contact_damping {
            DampingModel::None => Damping::None(NoDashpot),
            DampingModel::Restitution => match m.restitution {
                Some(e) if e > 0.0 && e <= 1.0 => {
                    Damping::Restitution(Restitution::new(e, normal.exponent(), m.density))
                }
                Some(e) => bail!(
                    "material.restitution = {e} must be in (0, 1] for material.contact_damping = \"restitution\""
                ),
                None => bail!(
                    "material.contact_damping = \"restitution\" needs material.restitution, the head-on coefficient of restitution in (0, 1] (e.g. restitution = 0.5)"
                ),
            },
        })
    }

    /// The model's code and constant for the GPU's uniform (`damping_normal_force` in
    /// shaders/contact.wgsl): 0 and 0 for no dashpot, 1 and α √(ρ 4π/3) for restitution.
    pub fn gpu(&self) -> (u32, f32) {
        match self {
            Damping::None(_) => (0, 0.0),
            Damping::Restitution(d) => (1, (d.alpha * d.mass_per_r3.sqrt()) as f32),
        }
    }
}

/// The paper's body damping of a sphere of `radius`, `mass` and `inertia` at `ratio` α of
/// critical (–): c = α·2√(m kn) on translation (kg/s), c_r = α·2r√(I kt) on rotation (kg·m²/s),
/// with kn, kt the law's stiffnesses `k_n`, `k_t` (N/m) at its reference overlap.
pub fn body(ratio: f64, mass: f64, inertia: f64, radius: f64, k_n: f64, k_t: f64) -> (f64, f64) {
    (
        ratio * 2.0 * (mass * k_n).sqrt(),
        ratio * 2.0 * radius * (inertia * k_t).sqrt(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dashpot_refuses_a_missing_or_impossible_restitution() {
        let normal = Normal::from_config(&MaterialConfig::default()).unwrap();
        let m = MaterialConfig {
            contact_damping: DampingModel::Restitution,
            ..MaterialConfig::default()
        };
        let e = Damping::from_config(&m, &normal).unwrap_err().to_string();
        assert!(e.contains("material.restitution"), "{e}");
        for bad in [0.0, 1.5, f64::NAN] {
            let m = MaterialConfig {
                restitution: Some(bad),
                ..m.clone()
            };
            let e = Damping::from_config(&m, &normal).unwrap_err().to_string();
            assert!(e.contains("(0, 1]"), "{bad}: {e}");
        }
        // e = 1: no dissipation at all.
        let m = MaterialConfig {
            restitution: Some(1.0),
            ..m
        };
        let Damping::Restitution(d) = Damping::from_config(&m, &normal).unwrap() else {
            panic!("a dashpot");
        };
        assert_eq!(d.alpha, 0.0);
    }
}
