//! What the servo holds along a stress path (`stress_path`: the paths' names and axes): each
//! interval, `Loading::targets` turns the measured principal stresses into the servo's targets —
//! a driven strain, a fixed stress, a stress tied to the others (constant b, constant mean
//! stress), zero strain or the volume — and `measured_b` reads back the b a path holds.

use crate::config::ShearConfig as Shear;
use crate::servo::Axis;
use crate::stress_path::{Control, PathDefinition};

/// One leg of a shear: the path's axes and the settings its controls read. A one-path shear has
/// one (`Loading::of` its `[shear]`); a program has one per stage (`protocol::program`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Loading {
    pub axes: PathDefinition,
    /// Strain per step of each driven (`compress`, `extend`) axis (–, > 0): one rate for all
    /// in a stage, one per axis in a probe (`program::probes`).
    pub rate: [f64; 3],
    /// The stress of `confined` axes and the mean stress of `mean` axes (Pa).
    pub confining: f64,
    /// b of a `b` axis (–; there wherever a `b` axis is, checked by `StressPath::definition`).
    pub b: Option<f64>,
    /// The stress of a `held` axis (Pa).
    pub held: f64,
}

impl Loading {
    /// The loading of a one-path shear along `axes`: `[shear]`'s rate, confining pressure and b
    /// (a `held` axis at the confining pressure).
    pub fn of(sh: &Shear, axes: PathDefinition) -> Self {
        Loading {
            axes,
            rate: [sh.strain_per_step; 3],
            confining: sh.confining_pressure,
            b: sh.b,
            held: sh.confining_pressure,
        }
    }

    /// The servo's targets for the next interval, from the measured principal stresses `sigma`
    /// (Pa) and the cell's volume at the start of shear `v0` (m³).
    pub fn targets(&self, sigma: [f64; 3], v0: f64) -> [Axis; 3] {
        use Control::*;
        let (c, p, b) = (self.confining, self.confining, self.b.unwrap_or(f64::NAN));
        let ctl = self.axes.controls();
        // The stress of each lateral axis that is not tied to the other: fixed or measured.
        let known = |k: usize| match ctl[k] {
            Confined => c,
            Held => self.held,
            _ => sigma[k],
        };
        let target = |k: usize| -> Axis {
            let other = 3 - k;
            match ctl[k] {
                Compress => Axis::Strain(self.rate[k]),
                Extend => Axis::Strain(-self.rate[k]),
                NoStrain => Axis::Strain(0.0),
                Confined => Axis::Stress(c),
                Held => Axis::Stress(self.held),
                Volume => Axis::Volume(v0),
                // σk + σo = 3p − σ1, and σk = σo when both are mean; else σo is known.
                Mean if ctl[other] == Mean => Axis::Stress((3.0 * p - sigma[0]) / 2.0),
                Mean if ctl[other] == B => Axis::Stress(tt_minor(sigma[0], p, b)),
                Mean => Axis::Stress(3.0 * p - sigma[0] - known(other)),
                B if ctl[other] == Mean => {
                    let minor = tt_minor(sigma[0], p, b);
                    Axis::Stress(minor + b * (sigma[0] - minor))
                }
                B => Axis::Stress(known(other) + b * (sigma[0] - known(other))),
            }
        };
        [target(0), target(1), target(2)]
    }
}

impl PathDefinition {
    /// The b its `b` axis holds, as measured from `sigma`: (σB − σm)/(σ1 − σm), m the third
    /// axis (NaN near isotropy, see `measure::b_value`); None without a `b` axis.
    pub fn measured_b(&self, sigma: [f64; 3]) -> Option<f64> {
        let k = match (self.x2, self.x3) {
            (Control::B, _) => 1,
            (_, Control::B) => 2,
            _ => return None,
        };
        Some(crate::measure::b_value([sigma[0], sigma[k], sigma[3 - k]]))
    }
}

/// The minor stress of a constant-b, constant-p state with major stress `s1`: from
/// σ1 + σ2 + σ3 = 3p and σ2 = σ3 + b(σ1 − σ3).
fn tt_minor(s1: f64, p: f64, b: f64) -> f64 {
    (3.0 * p - (1.0 + b) * s1) / (2.0 - b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stress_path::StressPath;

    fn targets_of(sh: &Shear, path: StressPath, sigma: [f64; 3]) -> [Axis; 3] {
        let axes = path.definition(sh.path, sh.b).unwrap();
        Loading::of(sh, axes).targets(sigma, 1.0)
    }

    fn stress(a: Axis) -> f64 {
        match a {
            Axis::Stress(s) => s,
            other => panic!("{other:?} is not a stress target"),
        }
    }

    #[test]
    fn ctc_and_psc_drive_x1_and_confine_x3() {
        let sh = Shear::default();
        let (e, p) = (sh.strain_per_step, sh.confining_pressure);
        let t = |path: StressPath| {
            let axes = path.definition(sh.path, sh.b).unwrap();
            Loading::of(&sh, axes).targets([3e5, 1e5, 1e5], 1.0)
        };
        assert_eq!(
            t(StressPath::Ctc),
            [Axis::Strain(e), Axis::Stress(p), Axis::Stress(p)]
        );
        assert_eq!(
            t(StressPath::Psc),
            [Axis::Strain(e), Axis::Strain(0.0), Axis::Stress(p)]
        );
        assert_eq!(t(StressPath::Cte)[0], Axis::Strain(-e));
        assert_eq!(t(StressPath::Cv)[1..], [Axis::Volume(1.0); 2]);
    }

    #[test]
    fn tied_targets_hold_b_and_the_mean_stress() {
        let mut sh = Shear::default();
        let p = sh.confining_pressure;
        let s1 = 2.2e5;
        for b in [0.0, 0.3, 0.4, 1.0] {
            sh.b = Some(b);
            let t = targets_of(&sh, StressPath::Tt, [s1, 0.0, 0.0]);
            let (s2, s3) = (stress(t[1]), stress(t[2]));
            assert!(((s1 + s2 + s3) / 3.0 - p).abs() < 1e-9 * p, "b = {b}");
            assert!(((s2 - s3) / (s1 - s3) - b).abs() < 1e-12, "b = {b}");
        }
        let t = targets_of(&sh, StressPath::TcP, [s1, 0.0, 0.0]);
        assert_eq!(stress(t[1]), stress(t[2]));
        assert!(((s1 + 2.0 * stress(t[1])) / 3.0 - p).abs() < 1e-9 * p);
        // b at fixed σ3 ties x2 to the measured σ1 and the confining pressure.
        sh.path = Some(PathDefinition {
            x1: Control::Compress,
            x2: Control::B,
            x3: Control::Confined,
        });
        sh.b = Some(0.5);
        let t = targets_of(&sh, StressPath::Custom, [s1, 0.0, 0.0]);
        assert_eq!(stress(t[1]), p + 0.5 * (s1 - p));
    }
}
