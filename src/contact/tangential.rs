//! Tangential sub-models: the stiffness of the incremental tangential spring (its history is the
//! force, carried and rotated by the pair law and capped by Coulomb friction there), with its
//! energy. Twin: the `tangential_*` functions of shaders/contact.wgsl.

use anyhow::Result;

use crate::config::MaterialConfig;

sub_model! {
    /// The tangential sub-model of a contact law, with its parameters.
    pub enum Tangential {
        /// The paper's linear incremental spring.
        Linear(Linear) = "linear",
        /// Mindlin's no-slip stiffness, from the contact radius.
        Mindlin(Mindlin) = "mindlin",
    }
    /// The tangential model a config names (`material.tangential`).
    names TangentialModel("tangential contact model");
}

/// The paper's linear incremental spring: dft = kt vt dt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    /// Tangential stiffness kt (N/m), `material.kt`. Paper: 1e6.
    pub kt: f64,
}

/// Mindlin's no-slip stiffness of two elastic spheres, incremental (the spring is a force, as
/// LAMMPS's `mindlin/force`): kt = 8 G* a, with a = √(r* δ) the Hertzian contact radius and
/// G* = G/(2(2 − ν)), G = E/(2(1 + ν)), the effective shear modulus of one material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mindlin {
    /// The effective shear modulus G* (Pa), from `material.young_modulus` and
    /// `material.poisson_ratio`.
    pub g_star: f64,
}

impl Mindlin {
    /// The elastic constants of the spheres: Young's modulus E (Pa) and Poisson's ratio ν (–).
    pub fn new(young: f64, poisson: f64) -> Mindlin {
        let g = young / (2.0 * (1.0 + poisson));
        Mindlin {
            g_star: g / (2.0 * (2.0 - poisson)),
        }
    }
}

impl TangentialStiffness for Mindlin {
    #[inline(always)]
    fn stiffness(&self, overlap: f64, r_star: f64) -> f64 {
        8.0 * self.g_star * (r_star * overlap.max(0.0)).sqrt()
    }
}

/// What the pair law asks of a tangential sub-model in its loop.
pub trait TangentialStiffness {
    /// The spring's stiffness kt (N/m) at overlap δ (m) of a pair of effective radius r* (m);
    /// any finite value where δ ≤ 0.
    fn stiffness(&self, overlap: f64, r_star: f64) -> f64;
}

impl TangentialStiffness for Linear {
    #[inline(always)]
    fn stiffness(&self, _: f64, _: f64) -> f64 {
        self.kt
    }
}

impl TangentialStiffness for Tangential {
    #[inline(always)]
    fn stiffness(&self, overlap: f64, r_star: f64) -> f64 {
        match self {
            Tangential::Linear(l) => l.stiffness(overlap, r_star),
            Tangential::Mindlin(m) => m.stiffness(overlap, r_star),
        }
    }
}

impl Tangential {
    /// The config's tangential model with its parameters, each checked.
    pub fn from_config(m: &MaterialConfig) -> Result<Tangential> {
        Ok(match m.tangential {
            TangentialModel::Linear => Tangential::Linear(Linear {
                kt: super::positive("kt", m.kt, "stiffness (N/m)")?,
            }),
            TangentialModel::Mindlin => {
                let (e, nu) =
                    super::normal::elastic_constants(m, "material.tangential = \"mindlin\"")?;
                Tangential::Mindlin(Mindlin::new(e, nu))
            }
        })
    }

    /// Elastic energy (J) of a spring of force `ft2` = |ft|² (N²): ½ |ft|²/kt. Mindlin's kt is
    /// zero at δ ≤ 0, where a contact read from positions after its step may just have arrived
    /// (its spring, at most μ fn, is then zero too): nothing is stored there.
    pub fn energy(&self, ft2: f64, overlap: f64, r_star: f64) -> f64 {
        match self {
            Tangential::Linear(l) => 0.5 * ft2 / l.kt,
            Tangential::Mindlin(m) => match m.stiffness(overlap, r_star) {
                kt if kt > 0.0 => 0.5 * ft2 / kt,
                _ => 0.0,
            },
        }
    }

    /// The spring's stiffness between two spheres of `radius` at the reference overlap
    /// (`super::REFERENCE_OVERLAP` × radius), for the stable time step and the body damping (N/m).
    pub fn reference_stiffness(&self, radius: f64) -> f64 {
        let overlap = super::REFERENCE_OVERLAP * radius;
        self.stiffness(overlap, 0.5 * radius)
    }

    /// The model's code and constant for the GPU's uniform (`tangential_stiffness` in
    /// shaders/contact.wgsl): 0 and kt (linear), 1 and 8 G* (Mindlin).
    pub fn gpu(&self) -> (u32, f32) {
        match self {
            Tangential::Linear(l) => (0, l.kt as f32),
            Tangential::Mindlin(m) => (1, (8.0 * m.g_star) as f32),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::assert_holds;

    #[test]
    fn mindlin_stiffness_grows_with_the_contact_radius() {
        let m = MaterialConfig {
            tangential: TangentialModel::Mindlin,
            young_modulus: Some(7e10),
            poisson_ratio: Some(0.25),
            ..MaterialConfig::default()
        };
        let t = Tangential::from_config(&m).unwrap();
        let g_star = 7e10 / 2.5 / (2.0 * 1.75);
        let (delta, r_star): (f64, f64) = (1e-6, 1e-3);
        let want = 8.0 * g_star * (r_star * delta).sqrt();
        assert!((t.stiffness(delta, r_star) / want - 1.0).abs() < 1e-14);
        assert_eq!(
            t.stiffness(4.0 * delta, r_star),
            2.0 * t.stiffness(delta, r_star)
        );
        // The spring's energy at its own stiffness.
        assert!((t.energy(0.25, delta, r_star) / (0.125 / want) - 1.0).abs() < 1e-14);
    }

    #[test]
    fn each_tangential_model_refuses_what_it_cannot_use() {
        let m = MaterialConfig {
            tangential: TangentialModel::Mindlin,
            young_modulus: Some(7e10),
            ..MaterialConfig::default()
        };
        let e = Tangential::from_config(&m).unwrap_err().to_string();
        assert_holds(&e, &["mindlin", "material.poisson_ratio"]);
        let m = MaterialConfig {
            kt: f64::NAN,
            ..MaterialConfig::default()
        };
        let e = Tangential::from_config(&m).unwrap_err().to_string();
        assert!(e.contains("material.kt"), "{e}");
    }
}
