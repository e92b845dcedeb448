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

impl ContactLaw {
    /// Evaluate the contact over one step of length `dt`, updating the tangential force history `ft`
    /// (the tangential force on `i`, N). Returns `None` and clears the history when the spheres do not
    /// overlap: a contact that opens forgets its tangential spring.
    #[inline(always)]
    pub fn evaluate(&self, k: &PairKinematics, dt: f64, ft: &mut [f64; 3]) -> Option<ContactForce> {
        let d2 = dot(k.branch, k.branch);
        let rsum = k.ri + k.rj;
        if d2 >= rsum * rsum {
            *ft = [0.0; 3];
            return None;
        }
        let d = d2.sqrt();
        let n = scale(k.branch, 1.0 / d);
        let overlap = rsum - d;
        let fn_mag = self.kn * overlap;

        // Relative velocity of j's surface point w.r.t. i's at the contact:
        // v_j − v_i − (r_i ω_i + r_j ω_j) × n.
        let wsum = add(scale(k.omega_i, k.ri), scale(k.omega_j, k.rj));
        let vrel = sub(k.dv, cross(wsum, n));
        let vt = sub(vrel, scale(n, dot(vrel, n)));

        // Rotate the old spring into the current tangent plane, keeping its magnitude.
        let old_mag2 = dot(*ft, *ft);
        let mut f = sub(*ft, scale(n, dot(*ft, n)));
        let proj_mag2 = dot(f, f);
        if proj_mag2 > 0.0 {
            f = scale(f, (old_mag2 / proj_mag2).sqrt());
        }
        // Incremental spring: i is dragged along with j's surface.
        f = add(f, scale(vt, self.kt * dt));
        let cap = self.friction * fn_mag;
        let mag2 = dot(f, f);
        let sliding = mag2 > cap * cap;
        if sliding {
            f = if mag2 > 0.0 {
                scale(f, cap / mag2.sqrt())
            } else {
                f
            };
        }
        *ft = f;
        Some(ContactForce {
            force: add(scale(n, -fn_mag), f),
            n_cross_ft: cross(n, f),
            sliding,
        })
    }
}
