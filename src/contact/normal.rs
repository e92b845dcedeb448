//! Normal sub-models: the elastic force along the contact normal, with its energy and its
//! stiffnesses. Twin: the `normal_*` functions of shaders/contact.wgsl.
//!
//! δ is the overlap r_i + r_j − d (m), r* = r_i r_j/(r_i + r_j) the effective radius (m).

use anyhow::{bail, Result};

use crate::config::MaterialConfig;

sub_model! {
    /// The normal sub-model of a contact law, with its parameters.
    pub enum Normal {
        /// The paper's linear spring.
        Linear(Linear) = "linear",
        /// Hertz's elastic spheres.
        Hertz(Hertz) = "hertz",
    }
    /// The normal model a config names (`material.normal`).
    names NormalModel("normal contact model");
}

/// The paper's linear spring: fn = kn δ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    /// Normal stiffness kn (N/m), `material.kn`. Paper: 1e6.
    pub kn: f64,
}

/// Hertz's elastic spheres: fn = (4/3) E* √r* δ^(3/2) = (4/3) E* a δ, with a = √(r* δ) the
/// contact radius and E* = E/(2(1 − ν²)) the effective modulus of two spheres of one material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hertz {
    /// The effective modulus E* (Pa), from `material.young_modulus` and `material.poisson_ratio`.
    pub e_star: f64,
}

impl Hertz {
    /// The elastic constants of the spheres: Young's modulus E (Pa) and Poisson's ratio ν (–).
    pub fn new(young: f64, poisson: f64) -> Hertz {
        Hertz {
            e_star: young / (2.0 * (1.0 - poisson * poisson)),
        }
    }

    /// The contact radius a = √(r* δ) (m), zero apart.
    #[inline(always)]
    fn radius(overlap: f64, r_star: f64) -> f64 {
        (r_star * overlap.max(0.0)).sqrt()
    }
}

impl NormalForce for Hertz {
    #[inline(always)]
    fn force(&self, overlap: f64, r_star: f64) -> f64 {
        4.0 / 3.0 * self.e_star * Hertz::radius(overlap, r_star) * overlap
    }
}

/// Young's modulus and Poisson's ratio of a config, which the Hertzian models need: `model` names
/// the choice that needs them in the error where one is missing.
pub fn elastic_constants(m: &MaterialConfig, model: &str) -> Result<(f64, f64)> {
    match (m.young_modulus, m.poisson_ratio) {
        (Some(e), Some(nu)) if e > 0.0 && e.is_finite() && (0.0..=0.5).contains(&nu) => Ok((e, nu)),
        (Some(e), Some(nu)) => bail!(
            "{model} needs material.young_modulus > 0 Pa and material.poisson_ratio in [0, 0.5]: got {e} and {nu}"
        ),
        (e, nu) => {
            let missing: Vec<&str> = [
                (e.is_none(), "material.young_modulus (Pa)"),
                (nu.is_none(), "material.poisson_ratio"),
            ]
            .iter()
            .filter(|(m, _)| *m)
            .map(|(_, k)| *k)
            .collect();
            bail!(
                "{model} needs {}: set it in [material] (e.g. young_modulus = 7e10, poisson_ratio = 0.25 for glass)",
                missing.join(" and ")
            )
        }
    }
}

/// What the pair law asks of a normal sub-model in its loop.
pub trait NormalForce {
    /// The elastic normal force (N), repulsive positive; any value where δ ≤ 0 (the law selects
    /// it away), but finite.
    fn force(&self, overlap: f64, r_star: f64) -> f64;
}

impl NormalForce for Linear {
    #[inline(always)]
    fn force(&self, overlap: f64, _: f64) -> f64 {
        self.kn * overlap
    }
}

impl NormalForce for Normal {
    #[inline(always)]
    fn force(&self, overlap: f64, r_star: f64) -> f64 {
        match self {
            Normal::Linear(l) => l.force(overlap, r_star),
            Normal::Hertz(h) => h.force(overlap, r_star),
        }
    }
}

impl Normal {
    /// The config's normal model with its parameters, each checked (what the key table's ranges
    /// cannot say: the keys a model needs).
    pub fn from_config(m: &MaterialConfig) -> Result<Normal> {
        Ok(match m.normal {
            NormalModel::Linear => Normal::Linear(Linear {
                kn: super::positive("kn", m.kn, "stiffness (N/m)")?,
            }),
            NormalModel::Hertz => {
                let (e, nu) = elastic_constants(m, "material.normal = \"hertz\"")?;
                Normal::Hertz(Hertz::new(e, nu))
            }
        })
    }

    /// Elastic energy (J) stored at overlap δ, the work of the force: ½ kn δ² (linear),
    /// (8/15) E* √r* δ^(5/2) = (2/5) fn δ (Hertz).
    pub fn energy(&self, overlap: f64, r_star: f64) -> f64 {
        match self {
            Normal::Linear(l) => 0.5 * l.kn * overlap * overlap,
            Normal::Hertz(h) => 0.4 * h.force(overlap, r_star) * overlap,
        }
    }

    /// The tangent stiffness dfn/dδ (N/m) at overlap δ: kn (linear), 2 E* a (Hertz).
    #[inline(always)]
    pub fn stiffness(&self, overlap: f64, r_star: f64) -> f64 {
        match self {
            Normal::Linear(l) => l.kn,
            Normal::Hertz(h) => 2.0 * h.e_star * Hertz::radius(overlap, r_star),
        }
    }

    /// The exponent p of fn ∝ δ^p (–): 1 (linear), 3/2 (Hertz).
    pub fn exponent(&self) -> f64 {
        match self {
            Normal::Linear(_) => 1.0,
            Normal::Hertz(_) => 1.5,
        }
    }

    /// The stiffness of a contact between two spheres of `radius` at the reference overlap
    /// (`super::REFERENCE_OVERLAP` × radius), for the stable time step and the body damping (N/m):
    /// kn at any overlap.
    pub fn reference_stiffness(&self, radius: f64) -> f64 {
        let overlap = super::REFERENCE_OVERLAP * radius;
        self.stiffness(overlap, 0.5 * radius)
    }

    /// The stiffness number κ = k/(p·d) (–) of spheres of diameter `d` (m) at pressure `p` (Pa),
    /// k the tangent stiffness at the mean contact force f = p·d² (m): kn/(p·d) (linear),
    /// 1.145 (E*/p)^(2/3) (Hertz: a = (3 f r*/(4 E*))^(1/3) at r* = d/4, k = 2 E* a).
    pub fn stiffness_number(&self, p: f64, d: f64) -> f64 {
        match self {
            Normal::Linear(l) => l.kn / (p * d),
            Normal::Hertz(h) => {
                let (f, r_star) = (p * d * d, 0.25 * d);
                let a = (3.0 * f * r_star / (4.0 * h.e_star)).cbrt();
                2.0 * h.e_star * a / (p * d)
            }
        }
    }

    /// The model's code and constant for the GPU's uniform (`normal_force` in
    /// shaders/contact.wgsl): 0 and kn (linear), 1 and (4/3) E* (Hertz).
    pub fn gpu(&self) -> (u32, f32) {
        match self {
            Normal::Linear(l) => (0, l.kn as f32),
            Normal::Hertz(h) => (1, (4.0 / 3.0 * h.e_star) as f32),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::assert_holds;

    fn material(sets: &[&str]) -> MaterialConfig {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let mut m = MaterialConfig::default();
        for s in &sets {
            let (k, v) = s.split_once('=').unwrap();
            match k {
                "normal" => m.normal = v.parse().unwrap(),
                "young_modulus" => m.young_modulus = Some(v.parse().unwrap()),
                "poisson_ratio" => m.poisson_ratio = Some(v.parse().unwrap()),
                _ => unreachable!("{k}"),
            }
        }
        m
    }

    #[test]
    fn hertz_is_its_closed_forms_and_its_energy_is_the_work_of_its_force() {
        let h = Normal::from_config(&material(&[
            "normal=hertz",
            "young_modulus=7e10",
            "poisson_ratio=0.25",
        ]))
        .unwrap();
        let (delta, r_star): (f64, f64) = (1e-6, 1e-3);
        let e_star = 7e10 / (2.0 * (1.0 - 0.0625));
        let want = 4.0 / 3.0 * e_star * r_star.sqrt() * delta.powf(1.5);
        assert!((h.force(delta, r_star) / want - 1.0).abs() < 1e-14);
        // The stiffness is the force's derivative and the energy its integral (by differences).
        let eps = 1e-6 * delta;
        let slope = (h.force(delta + eps, r_star) - h.force(delta - eps, r_star)) / (2.0 * eps);
        assert!((h.stiffness(delta, r_star) / slope - 1.0).abs() < 1e-9);
        let work = (h.energy(delta + eps, r_star) - h.energy(delta - eps, r_star)) / (2.0 * eps);
        assert!((work / h.force(delta, r_star) - 1.0).abs() < 1e-9);
        assert_eq!(h.force(-1e-6, r_star), 0.0, "apart: no force (and no NaN)");
        // κ: the tangent stiffness where the force is p·d² (d = 4 r*), over p·d.
        let (p, d) = (1e5, 3.75e-3);
        let kappa = h.stiffness_number(p, d);
        let delta = ((p * d * d) / (4.0 / 3.0 * e_star * (0.25 * d).sqrt())).powf(2.0 / 3.0);
        assert!((kappa / (h.stiffness(delta, 0.25 * d) / (p * d)) - 1.0).abs() < 1e-12);
        assert!((kappa / (1.145 * (e_star / p).powf(2.0 / 3.0)) - 1.0).abs() < 1e-3);
        assert_eq!(h.exponent(), 1.5);
    }

    #[test]
    fn each_normal_model_refuses_what_it_cannot_use() {
        let e = Normal::from_config(&material(&["normal=hertz", "poisson_ratio=0.25"]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("material.young_modulus") && !e.contains("poisson_ratio ("),
            "{e}"
        );
        let e = Normal::from_config(&material(&["normal=hertz"]))
            .unwrap_err()
            .to_string();
        assert_holds(&e, &["material.young_modulus", "material.poisson_ratio"]);
        let e = Normal::from_config(&material(&[
            "normal=hertz",
            "young_modulus=-1",
            "poisson_ratio=0.25",
        ]))
        .unwrap_err()
        .to_string();
        assert!(e.contains("young_modulus > 0"), "{e}");
        let linear = MaterialConfig {
            kn: 0.0,
            ..MaterialConfig::default()
        };
        let e = Normal::from_config(&linear).unwrap_err().to_string();
        assert!(e.contains("material.kn"), "{e}");
        // The linear model needs no elastic constants.
        assert!(Normal::from_config(&MaterialConfig::default()).is_ok());
    }
}
