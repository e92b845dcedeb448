//! Failure criteria in the deviatoric (π) plane: Mohr–Coulomb, Matsuoka–Nakai and Lade–Duncan,
//! each fitted through one friction angle in triaxial compression (b = 0) and read at any b.
//! All three depend on stress ratios only, so a state is written at unit mean stress: with
//! t = σ1 − σ3, σ3 = 1 − t(1 + b)/3, σ2 = σ3 + bt, σ1 = σ3 + t (compression positive).

crate::named! {
    /// A failure criterion of cohesionless soil.
    pub enum Criterion("failure criterion") {
        /// sin φ = (σ1 − σ3)/(σ1 + σ3) the same at every b.
        MohrCoulomb = "mohr-coulomb",
        /// I1·I2/I3 constant (Matsuoka & Nakai 1974).
        MatsuokaNakai = "matsuoka-nakai",
        /// I1³/I3 constant (Lade & Duncan 1975).
        LadeDuncan = "lade-duncan",
    }
}

impl Criterion {
    pub fn label(self) -> &'static str {
        match self {
            Criterion::MohrCoulomb => "Mohr–Coulomb",
            Criterion::MatsuokaNakai => "Matsuoka–Nakai",
            Criterion::LadeDuncan => "Lade–Duncan",
        }
    }

    /// The criterion's invariant of principal stresses `s` (MC: sin φ).
    fn value(self, s: [f64; 3]) -> f64 {
        let i1 = s[0] + s[1] + s[2];
        let i2 = s[0] * s[1] + s[1] * s[2] + s[2] * s[0];
        let i3 = s[0] * s[1] * s[2];
        match self {
            Criterion::MohrCoulomb => (s[0] - s[2]) / (s[0] + s[2]),
            Criterion::MatsuokaNakai => i1 * i2 / i3,
            Criterion::LadeDuncan => i1.powi(3) / i3,
        }
    }

    /// The failure state at `b` of the criterion fitted through friction angle `phi_c_deg` in
    /// triaxial compression: principal stresses at unit mean stress, σ1 ≥ σ2 ≥ σ3.
    pub fn failure_state(self, phi_c_deg: f64, b: f64) -> [f64; 3] {
        let level = self.value(state(t_of_phi(phi_c_deg, 0.0), 0.0));
        // Each value grows with t from isotropy (t = 0) to σ3 = 0 (t = 3/(1 + b)): bisect.
        let (mut lo, mut hi) = (0.0, 3.0 / (1.0 + b));
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.value(state(mid, b)) < level {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        state(0.5 * (lo + hi), b)
    }

    /// The friction angle (degrees) the criterion fitted through `phi_c_deg` at b = 0 gives at `b`.
    pub fn phi_at(self, phi_c_deg: f64, b: f64) -> f64 {
        let s = self.failure_state(phi_c_deg, b);
        ((s[0] - s[2]) / (s[0] + s[2])).asin().to_degrees()
    }
}

/// Principal stresses at unit mean stress with σ1 − σ3 = `t` and intermediate ratio `b`.
pub fn state(t: f64, b: f64) -> [f64; 3] {
    let s3 = 1.0 - t * (1.0 + b) / 3.0;
    [s3 + t, s3 + b * t, s3]
}

/// The t = σ1 − σ3 (at unit mean stress) of friction angle `phi_deg` at `b`: from
/// sin φ = t/(2σ3 + t), σ3 = 1 − t(1 + b)/3.
fn t_of_phi(phi_deg: f64, b: f64) -> f64 {
    let s = phi_deg.to_radians().sin();
    2.0 * s / (1.0 - s + 2.0 * s * (1.0 + b) / 3.0)
}

/// b of Lode angle θ (degrees, 0 in compression, 60 in extension): tan θ = √3 b/(2 − b).
pub fn b_of_lode(theta_deg: f64) -> f64 {
    let t = theta_deg.to_radians().tan();
    2.0 * t / (3f64.sqrt() + t)
}

/// A state's point in the π-plane, normalised by its mean stress: radius q/p at angle θ (the
/// Lode angle) from the σ1 axis, as (x, y) = (q/p)(sin θ, cos θ).
pub fn pi_point(q_over_p: f64, lode_deg: f64) -> (f64, f64) {
    let t = lode_deg.to_radians();
    (q_over_p * t.sin(), q_over_p * t.cos())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::Invariants;

    #[test]
    fn every_criterion_passes_through_its_compression_point() {
        for &c in Criterion::ALL {
            assert!((c.phi_at(35.0, 0.0) - 35.0).abs() < 1e-9, "{c}");
            let s = c.failure_state(35.0, 0.4);
            let inv = Invariants::of(s, [0.0; 3], 0.0);
            assert!(
                (inv.p - 1.0).abs() < 1e-12 && (inv.b - 0.4).abs() < 1e-9,
                "{c}: {inv:?}"
            );
        }
    }

    #[test]
    fn the_criteria_order_as_published() {
        // Mohr–Coulomb keeps φ; Matsuoka–Nakai and Lade–Duncan raise it above b = 0, MN back to
        // φ_c at b = 1 (it meets MC at both meridians), LD above it there.
        let (mc, mn, ld) = (
            Criterion::MohrCoulomb,
            Criterion::MatsuokaNakai,
            Criterion::LadeDuncan,
        );
        assert!((mc.phi_at(35.0, 0.5) - 35.0).abs() < 1e-9);
        assert!((mn.phi_at(35.0, 1.0) - 35.0).abs() < 1e-6);
        assert!(mn.phi_at(35.0, 0.5) > 38.0 && ld.phi_at(35.0, 0.5) > mn.phi_at(35.0, 0.5));
        assert!(ld.phi_at(35.0, 1.0) > 35.5);
    }

    #[test]
    fn lode_and_b_are_one_relation() {
        for b in [0.0, 0.25, 0.5, 1.0] {
            let inv = Invariants::of(state(0.5, b), [0.0; 3], 0.0);
            assert!((b_of_lode(inv.lode_deg) - b).abs() < 1e-12, "b = {b}");
        }
        let (x, y) = pi_point(1.0, 60.0);
        assert!((x - 0.75f64.sqrt()).abs() < 1e-15 && (y - 0.5).abs() < 1e-15);
    }
}
