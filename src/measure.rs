//! Measurements of the paper's figures 2–12 from an engine's sums, engine-agnostic.

use crate::cell::Cell;
use crate::engine::Sums;
use crate::records::Row;
use glam::{DMat3, DVec3};

pub mod dilatancy;
pub mod micro;
pub mod stationary;

/// A 3×3 tensor from the engines' row-major sums (`m[a][b]`, row a).
pub fn tensor(m: &[[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(m).transpose()
}

/// Love–Weber stress σ_ij = (1/V) Σ_c f_i l_j (Pa); `stress(..).row(i)[j]` is σ_ij.
pub fn stress(s: &Sums, cell: &Cell) -> DMat3 {
    tensor(&s.force_branch) / cell.volume()
}

pub fn diag(m: &DMat3) -> [f64; 3] {
    [m.x_axis.x, m.y_axis.y, m.z_axis.z]
}

/// The largest of |σ12|, |σ13|, |σ23| (the upper triangle).
pub fn max_off_diagonal(m: &DMat3) -> f64 {
    DVec3::new(m.y_axis.x, m.z_axis.x, m.z_axis.y)
        .abs()
        .max_element()
}

/// Affine stiffness along each axis (Pa per unit strain).
pub fn stiffness(s: &Sums, cell: &Cell) -> [f64; 3] {
    s.stiffness.map(|k| k / cell.volume())
}

/// Mean normal stress p = (σ1 + σ2 + σ3)/3.
pub fn mean(s: [f64; 3]) -> f64 {
    (s[0] + s[1] + s[2]) / 3.0
}

/// Void ratio e = V/V_solid − 1.
pub fn void_ratio(cell: &Cell, solid_volume: f64) -> f64 {
    cell.volume() / solid_volume - 1.0
}

/// Coordination number 2Nc/N over all particles (the paper's definition).
pub fn coordination(n_contacts: u64, particles: usize) -> f64 {
    2.0 * n_contacts as f64 / particles as f64
}

/// Below this |σ1 − σ3|, relative to the mean stress, b is a ratio of two noise terms (the isotropic
/// start of shear) and is reported as undefined.
pub const B_UNDEFINED_BELOW: f64 = 0.01;

/// b = (σ2 − σ3)/(σ1 − σ3) (eq. 3); NaN while σ1 − σ3 is within `B_UNDEFINED_BELOW` of the mean
/// stress, which includes σ1 = σ3.
pub fn b_value(s: [f64; 3]) -> f64 {
    let p = mean(s);
    if (s[0] - s[2]).abs() <= B_UNDEFINED_BELOW * p.abs() || s[0] == s[2] {
        f64::NAN
    } else {
        (s[1] - s[2]) / (s[0] - s[2])
    }
}

/// Unbalanced-force ratio: mean |net contact force on a particle| / mean contact normal force.
pub fn unbalanced(s: &Sums, particles: usize) -> f64 {
    if s.n_contacts == 0 {
        return f64::INFINITY;
    }
    (s.sum_net_force / particles as f64) / (s.sum_normal_force / s.n_contacts as f64)
}

/// Fabric tensor normalised by the total contact count (eqs. 4, 6, 7).
pub fn fabric(f: &[[f64; 3]; 3], n_contacts: u64) -> DMat3 {
    tensor(f) / n_contacts.max(1) as f64
}

/// Everything known about the reference state of the phase.
pub struct Reference {
    pub length0: [f64; 3],
    pub solid_volume: f64,
    pub particles: usize,
}

/// Fraction of the contacts that slide (0 without contacts).
pub fn sliding_fraction(s: &Sums) -> f64 {
    let nc = s.n_contacts as f64;
    if nc > 0.0 {
        s.n_sliding as f64 / nc
    } else {
        0.0
    }
}

/// Dilatancy index DI = −dεv/dε1 between two states, each given as (before, after).
pub fn dilatancy_index(epsv: [f64; 2], eps1: [f64; 2]) -> f64 {
    -(epsv[1] - epsv[0]) / (eps1[1] - eps1[0])
}

/// Rattlers of a packing at interparticle friction `friction` (see
/// `PrepareInfo::rattler_fraction`): per sphere, whether it is one. A sphere at rest carries force
/// only on at least d + 1 = 4 contacts without friction, on at least 2 with it (two opposite forces
/// inside their Coulomb cones; Thornton 2000's mechanical coordination number leaves out the
/// spheres with 0 or 1). Removed repeatedly: a rattler's contacts carry nothing to its neighbours.
pub fn rattlers(n: usize, contacts: &[crate::engine::ContactHistory], friction: f64) -> Vec<bool> {
    let least = if friction > 0.0 { 2 } else { 4 };
    let mut count = vec![0u32; n];
    for c in contacts {
        count[c.i as usize] += 1;
        count[c.j as usize] += 1;
    }
    let mut rattler = vec![false; n];
    loop {
        let mut changed = false;
        for i in 0..n {
            if !rattler[i] && count[i] < least {
                rattler[i] = true;
                changed = true;
            }
        }
        if !changed {
            return rattler;
        }
        count.iter_mut().for_each(|c| *c = 0);
        for c in contacts {
            let (i, j) = (c.i as usize, c.j as usize);
            if !rattler[i] && !rattler[j] {
                count[i] += 1;
                count[j] += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensors_keep_the_engines_row_major_order() {
        // m[a][b] = Σ f_a l_b: row a. σ12 = 2 must stay σ12, not become σ21 = 4.
        let m = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]];
        let t = tensor(&m);
        assert_eq!(t.row(0).y, 2.0);
        assert_eq!(t.col(0).y, 4.0);
        assert_eq!(diag(&t), [1.0, 5.0, 9.0]);
        assert_eq!(max_off_diagonal(&t), 6.0, "upper triangle: σ12, σ13, σ23");
        assert_eq!(diag(&fabric(&m, 2)), [0.5, 2.5, 4.5]);
    }
}

// The numbers of an element test that follow from its config and its series, beside the series'
// own columns (a study's `collect` reports them per task).

/// Mobilised friction angle (degrees) from R = σ1/σ3: sin φ = (σ1 − σ3)/(σ1 + σ3) = (R − 1)/(R + 1).
pub fn friction_angle_deg(ratio: f64) -> f64 {
    ((ratio - 1.0) / (ratio + 1.0)).asin().to_degrees()
}

/// A state's stress and strain invariants, from the principal values whatever the axis order
/// (compression positive; any stress path's report reads these).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Invariants {
    /// Mean stress p = (σ1 + σ2 + σ3)/3 (Pa).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub p: f64,
    /// Deviator stress q = √(½[(σ1 − σ2)² + (σ2 − σ3)² + (σ3 − σ1)²]) (Pa).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub q: f64,
    /// b = (σII − σIII)/(σI − σIII) of the sorted principal stresses σI ≥ σII ≥ σIII (–); NaN
    /// near isotropy (`B_UNDEFINED_BELOW`).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub b: f64,
    /// Lode angle θ (degrees): 0 in triaxial compression (b = 0), 60 in extension (b = 1);
    /// tan θ = √3 b/(2 − b).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub lode_deg: f64,
    /// Principal stress ratio σI/σIII (–).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub ratio: f64,
    /// Mobilised friction angle, sin φ = (σI − σIII)/(σI + σIII) (degrees).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub phi_deg: f64,
    /// Axial strain ε1 and volumetric strain εv of the row (–).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub eps1: f64,
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub epsv: f64,
    /// Deviatoric strain εq = (√2/3)√((ε1 − ε2)² + (ε2 − ε3)² + (ε3 − ε1)²) (–), 2(ε1 − ε3)/3
    /// in a triaxial test.
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub eps_q: f64,
}

crate::unmeasured_default! {
    Invariants {
        p, q, b, lode_deg, ratio, phi_deg, eps1, epsv, eps_q
    }
}

impl Invariants {
    /// The invariants of principal stresses `sig` (Pa) and strains `eps` (–), with the row's εv.
    pub fn of(sig: [f64; 3], eps: [f64; 3], epsv: f64) -> Self {
        let mut s = sig;
        s.sort_by(|a, b| b.total_cmp(a));
        let [hi, mid, lo] = s;
        let b = b_value([hi, mid, lo]);
        let d = |a: [f64; 3]| {
            ((a[0] - a[1]).powi(2) + (a[1] - a[2]).powi(2) + (a[2] - a[0]).powi(2)).sqrt()
        };
        Invariants {
            p: mean(sig),
            q: d(sig) / std::f64::consts::SQRT_2,
            b,
            lode_deg: (3f64.sqrt() * b).atan2(2.0 - b).to_degrees(),
            ratio: hi / lo,
            phi_deg: friction_angle_deg(hi / lo),
            eps1: eps[0],
            epsv,
            eps_q: std::f64::consts::SQRT_2 / 3.0 * d(eps),
        }
    }

    /// The state of the peak of σI/σIII among `states` (nothing known where none is finite):
    /// the one rule for a run's principal peak, in its summary and in reports.
    pub fn peak(states: impl IntoIterator<Item = Invariants>) -> Invariants {
        states
            .into_iter()
            .filter(|v| v.ratio.is_finite())
            .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
            .unwrap_or_default()
    }

    /// The invariants of a series row.
    pub fn of_row(r: &Row) -> Self {
        Self::of([r.s1, r.s2, r.s3], [r.eps1, r.eps2, r.eps3], r.epsv)
    }
}

/// The mean sphere diameter of a config's sample, (d_min + d_max)/2 (m).
pub fn mean_diameter(cfg: &crate::config::Config) -> f64 {
    0.5 * (cfg.sample.d_min + cfg.sample.d_max)
}

/// Inertial number I = ε̇ d √(ρ/p) of a config's shear: ε̇ the axial strain rate, d the mean
/// diameter, p the confining pressure.
pub fn inertial_number(cfg: &crate::config::Config) -> f64 {
    let rate = cfg.shear.strain_per_step / cfg.run.dt;
    rate * mean_diameter(cfg) * (cfg.material.density / cfg.shear.confining_pressure).sqrt()
}

/// Stiffness number κ = kn/(p·d) of a config's shear: kn the normal contact stiffness, p the
/// confining pressure, d the mean diameter. A linear law's contacts overlap by about d/κ, so κ says
/// how soft the packing is at that pressure (the paper's: about 2700 at 100 kPa, 670 at 400 kPa).
/// For another normal model kn is its stiffness at the mean contact force (`Normal::stiffness_number`).
pub fn stiffness_number(cfg: &crate::config::Config) -> f64 {
    cfg.contact_law(0.0)
        .normal
        .stiffness_number(cfg.shear.confining_pressure, mean_diameter(cfg))
}

/// Solid volume of a config's sample taken as N spheres of the mean diameter, N π d³/6 (m³).
pub fn solid_volume_of_mean(cfg: &crate::config::Config) -> f64 {
    cfg.sample.particles as f64 * std::f64::consts::PI / 6.0 * mean_diameter(cfg).powi(3)
}

/// p·V of a config's sample at void ratio `e` (J): the confining pressure times V = V_s (1 + e),
/// V_s from the mean diameter. The scale a shear's kinetic energy is measured against.
pub fn pressure_volume(cfg: &crate::config::Config, e: f64) -> f64 {
    cfg.shear.confining_pressure * solid_volume_of_mean(cfg) * (1.0 + e)
}

#[cfg(test)]
mod element_test_numbers {
    use super::*;
    use crate::config::Config;

    #[test]
    fn invariants_of_compression_extension_and_a_true_triaxial_state() {
        // Triaxial compression 300/100/100 kPa: q = 200 kPa, b = 0, θ = 0, φ = 30°.
        let c = Invariants::of([3e5, 1e5, 1e5], [0.02, -0.005, -0.005], 0.01);
        assert!(
            (c.q - 2e5).abs() < 1e-6 && c.b == 0.0 && c.lode_deg == 0.0,
            "{c:?}"
        );
        assert!((c.phi_deg - 30.0).abs() < 1e-12 && (c.p - 5e5 / 3.0).abs() < 1e-6);
        assert!((c.eps_q - 2.0 / 3.0 * 0.025).abs() < 1e-15);
        // Extension: σ1 the least, whatever the axis: b = 1, θ = 60°.
        let e = Invariants::of([1e5, 3e5, 3e5], [-0.02, 0.01, 0.01], 0.0);
        assert!(
            (e.b - 1.0).abs() < 1e-15 && (e.lode_deg - 60.0).abs() < 1e-12,
            "{e:?}"
        );
        assert!((e.ratio - 3.0).abs() < 1e-15);
        // b = 0.5 is θ = 30°, and q is the same for any axis order.
        let t = Invariants::of([3e5, 2e5, 1e5], [0.0; 3], 0.0);
        let u = Invariants::of([2e5, 1e5, 3e5], [0.0; 3], 0.0);
        assert!((t.lode_deg - 30.0).abs() < 1e-12 && t.q == u.q && t.b == u.b);
        assert!(Invariants::of([1e5; 3], [0.0; 3], 0.0).b.is_nan());
    }

    #[test]
    fn friction_angle_of_known_ratios() {
        assert!(
            (friction_angle_deg(3.0) - 30.0).abs() < 1e-12,
            "σ1/σ3 = 3 is 30°"
        );
        assert_eq!(friction_angle_deg(1.0), 0.0);
        let s45 = std::f64::consts::FRAC_1_SQRT_2;
        assert!((friction_angle_deg((1.0 + s45) / (1.0 - s45)) - 45.0).abs() < 1e-9);
    }

    #[test]
    fn the_stiffness_number_of_the_paper_falls_with_pressure() {
        let c = Config::default();
        // kn 1e6 N/m, p 100 kPa, d 3.75 mm: 2667, the README's "about 2700".
        assert!((stiffness_number(&c) - 1e6 / (1e5 * 3.75e-3)).abs() < 1e-9);
        let mut deep = c.clone();
        deep.shear.confining_pressure *= 4.0;
        assert!((stiffness_number(&deep) * 4.0 - stiffness_number(&c)).abs() < 1e-9);
    }

    #[test]
    fn inertial_number_and_the_sample_volume_of_the_paper_config() {
        let c = Config::default();
        let d = 0.5 * (c.sample.d_min + c.sample.d_max);
        assert_eq!(mean_diameter(&c), d);
        // Doubling the strain per step doubles I; quadrupling the pressure halves it.
        let mut fast = c.clone();
        fast.shear.strain_per_step *= 2.0;
        fast.shear.confining_pressure *= 4.0;
        assert!((inertial_number(&fast) / inertial_number(&c) - 1.0).abs() < 1e-12);
        let one = Config {
            sample: crate::config::SampleConfig {
                particles: 1,
                ..c.sample.clone()
            },
            ..c.clone()
        };
        let sphere = std::f64::consts::PI / 6.0 * d.powi(3);
        assert!((solid_volume_of_mean(&one) / sphere - 1.0).abs() < 1e-12);
        let pv = pressure_volume(&one, 0.5);
        assert!((pv / (c.shear.confining_pressure * 1.5 * sphere) - 1.0).abs() < 1e-12);
    }
}
