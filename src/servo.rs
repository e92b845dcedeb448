//! Host-side stress servo. Each axis of the cell is strain-driven (a fixed engineering strain
//! per step, e.g. x1 in CTC and PSC, or x2 = 0 in PSC), stress-driven toward a target, or strained
//! to keep the cell's volume. A stress-driven axis turns its stress error into a strain increment
//! through the packing's own affine stiffness (from the engine's sums), so one set of gains works
//! from 25 kPa to 100 kPa and for any sample size. The targets come from the stress path each
//! interval (`protocol::paths`), so a target tied to the measured stresses is held the same way.

/// How one axis of the cell is controlled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Axis {
    /// Engineering compressive strain per step, relative to the length at the start of the phase.
    Strain(f64),
    /// Target stress (Pa, compression positive).
    Stress(f64),
    /// Target cell volume (m³): the `Volume` axes share the strain that keeps it, given the
    /// others' rates, and close any drift in the proportional time `Gains::tau`.
    Volume(f64),
}

/// Servo gains. Defaults were chosen so that a dense 100 kPa packing holds its lateral stresses within
/// the bar (mean ≤ 1 kPa, max ≤ 5 kPa) at 2e-7 axial strain per step; see tests/protocol.rs.
#[derive(Clone, Copy, Debug)]
pub struct Gains {
    /// Proportional time constant (steps): a stress error e gives e/(K·tau) strain per step, K the
    /// affine stiffness. Must exceed the stress-wave transit time across the cell (~100 steps here).
    pub tau: f64,
    /// Integral time (steps), 0 for none. The integral supplies the steady lateral strain rate that
    /// dilatancy demands, so the proportional part need not hold a standing error.
    pub integral: f64,
    /// Largest strain increment per step in either direction (–).
    pub max_strain_per_step: f64,
}

pub struct Servo {
    gains: Gains,
    /// Cell lengths at the start of the phase (m).
    length0: [f64; 3],
    /// Accumulated integral term per axis (strain per step).
    integral: [f64; 3],
}

impl Servo {
    pub fn new(gains: Gains, length0: [f64; 3]) -> Self {
        Servo {
            gains,
            length0,
            integral: [0.0; 3],
        }
    }

    /// The same servo with its integral terms set (a run resumed from a checkpoint).
    pub fn with_integral(mut self, integral: [f64; 3]) -> Self {
        self.integral = integral;
        self
    }

    /// Accumulated integral terms (strain per step), for checkpoints.
    pub fn integral(&self) -> [f64; 3] {
        self.integral
    }

    /// Cell length rates (m/s) to hold `axes` for the next `interval` steps, from the current
    /// stresses and affine stiffnesses (Pa per unit strain).
    pub fn update(
        &mut self,
        axes: [Axis; 3],
        stress: [f64; 3],
        stiffness: [f64; 3],
        length: [f64; 3],
        interval: u32,
        dt: f64,
    ) -> [f64; 3] {
        let g = self.gains;
        let mut rate: [f64; 3] = std::array::from_fn(|k| {
            let strain_per_step = match axes[k] {
                Axis::Volume(_) => return 0.0,
                // Rate relative to the initial length: the engineering strain grows exactly linearly.
                Axis::Strain(rate) => return -rate * self.length0[k] / dt,
                Axis::Stress(target) => {
                    let error = target - stress[k];
                    if stiffness[k] <= 0.0 {
                        // No contacts: nothing resists, close the cell at the largest rate.
                        g.max_strain_per_step * error.signum()
                    } else {
                        let unit = error / stiffness[k];
                        let p = unit / g.tau;
                        let total = p + self.integral[k];
                        let clamped = total.clamp(-g.max_strain_per_step, g.max_strain_per_step);
                        // Anti-windup: integrate only while the output is not saturated.
                        if g.integral > 0.0 && clamped == total {
                            self.integral[k] += unit * interval as f64 / (g.tau * g.integral);
                        }
                        clamped
                    }
                }
            };
            -strain_per_step * length[k] / dt
        });
        hold_volume(&mut rate, axes, length, g.tau * dt);
        rate
    }
}

/// Set the rates of the `Volume` axes of `axes` so that the volume's rate, d ln V/dt = Σ ṙ/L, is
/// the relaxation ln(V_target/V)/`relax` of its drift, the axes sharing it equally.
fn hold_volume(rate: &mut [f64; 3], axes: [Axis; 3], length: [f64; 3], relax: f64) {
    let volume_axes = || {
        (0..3).filter_map(|k| match axes[k] {
            Axis::Volume(v) => Some((k, v)),
            _ => None,
        })
    };
    let Some((_, target)) = volume_axes().next() else {
        return;
    };
    let n = volume_axes().count() as f64;
    let others: f64 = (0..3)
        .filter(|&k| !matches!(axes[k], Axis::Volume(_)))
        .map(|k| rate[k] / length[k])
        .sum();
    let volume = length.iter().product::<f64>();
    let each = ((target / volume).ln() / relax - others) / n;
    for (k, _) in volume_axes() {
        rate[k] = each * length[k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GAINS: Gains = Gains {
        tau: 10.0,
        integral: 4.0,
        max_strain_per_step: 1e-4,
    };

    #[test]
    fn a_strain_axis_moves_at_its_rate_of_the_initial_length() {
        let mut s = Servo::new(GAINS, [2.0, 1.0, 1.0]);
        let r = s.update(
            [Axis::Strain(2e-7); 3],
            [0.0; 3],
            [1e6; 3],
            [1.5, 1.0, 1.0],
            10,
            1e-6,
        );
        assert_eq!(r[0], -2e-7 * 2.0 / 1e-6);
        assert_eq!(s.integral(), [0.0; 3]);
    }

    /// One update, over 10 steps of 1 s in a unit cube, of a fresh servo that holds every axis
    /// at the stress `target` (Pa): the rates (m/s) and the servo.
    fn held_at(target: f64, stress: [f64; 3], stiffness: [f64; 3]) -> ([f64; 3], Servo) {
        let mut s = Servo::new(GAINS, [1.0; 3]);
        let r = s.update(
            [Axis::Stress(target); 3],
            stress,
            stiffness,
            [1.0; 3],
            10,
            1.0,
        );
        (r, s)
    }

    #[test]
    fn a_stress_axis_closes_on_its_target_and_integrates() {
        // 10 Pa short at 1e6 Pa per unit strain: 1e-5 strain in tau = 10 steps, compressing.
        let (r, s) = held_at(100.0, [90.0, 100.0, 110.0], [1e6; 3]);
        assert!((r[0] + 1e-6).abs() < 1e-18, "{r:?}");
        assert_eq!(r[1], 0.0);
        assert!((r[2] - 1e-6).abs() < 1e-18);
        // unit × interval / (tau × integral) = 1e-5 × 10 / 40.
        assert!((s.integral()[0] - 2.5e-6).abs() < 1e-18);
    }

    #[test]
    fn saturation_stops_the_integral_and_no_contacts_close_at_the_largest_rate() {
        let (r, s) = held_at(1e5, [0.0, 0.0, 2e5], [1e6, 0.0, 1e6]);
        assert_eq!(r, [-1e-4, -1e-4, 1e-4]);
        assert_eq!(
            s.integral(),
            [0.0; 3],
            "anti-windup: saturated axes do not integrate"
        );
        let back = Servo::new(GAINS, [1.0; 3]).with_integral([1.0, 2.0, 3.0]);
        assert_eq!(back.integral(), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn volume_axes_cancel_the_driven_strain_and_close_a_drift() {
        let mut s = Servo::new(GAINS, [1.0; 3]);
        let axes = [Axis::Strain(1e-6), Axis::Volume(1.0), Axis::Volume(1.0)];
        let (dt, length) = (1e-3, [0.9, 1.0 / 0.9f64.sqrt(), 1.0 / 0.9f64.sqrt()]);
        let r = s.update(axes, [0.0; 3], [1e6; 3], length, 10, dt);
        let dlnv: f64 = (0..3).map(|k| r[k] / length[k]).sum();
        // Zero to the rounding of V = L1·L2·L3 (~1e-16) over tau·dt = 0.01 s.
        assert!(
            dlnv.abs() < 1e-12,
            "at V = V0 the volume rate is zero: {dlnv}"
        );
        assert_eq!(r[1], r[2]);
        // 1e-6 too small: the volume grows back in tau.
        let small = length.map(|l| l * (1.0 - 1e-6f64).cbrt());
        let r = s.update(axes, [0.0; 3], [1e6; 3], small, 10, dt);
        let dlnv: f64 = (0..3).map(|k| r[k] / small[k]).sum();
        let want = 1e-6 / (GAINS.tau * dt);
        assert!((dlnv - want).abs() < 1e-6 * want, "{dlnv} vs {want}");
    }
}
