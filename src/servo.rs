//! Host-side stress servo. Each axis of the cell is either strain-driven (a fixed engineering strain
//! per step, e.g. x1 in CTC and PSC, or x2 = 0 in PSC) or stress-driven toward a target. A stress-driven
//! axis turns its stress error into a strain increment through the packing's own affine stiffness
//! (from the engine's sums), so one set of gains works from 25 kPa to 100 kPa and for any sample size.

/// How one axis of the cell is controlled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Axis {
    /// Engineering compressive strain per step, relative to the length at the start of the phase.
    Strain(f64),
    /// Target stress (Pa, compression positive).
    Stress(f64),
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
    axes: [Axis; 3],
    gains: Gains,
    /// Cell lengths at the start of the phase (m).
    length0: [f64; 3],
    /// Accumulated integral term per axis (strain per step).
    integral: [f64; 3],
}

impl Servo {
    pub fn new(axes: [Axis; 3], gains: Gains, length0: [f64; 3]) -> Self {
        Servo {
            axes,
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

    pub fn axes(&self) -> [Axis; 3] {
        self.axes
    }

    /// Cell length rates (m/s) to hold for the next `interval` steps, from the current stresses and
    /// affine stiffnesses (Pa per unit strain).
    pub fn update(
        &mut self,
        stress: [f64; 3],
        stiffness: [f64; 3],
        length: [f64; 3],
        interval: u32,
        dt: f64,
    ) -> [f64; 3] {
        let g = self.gains;
        std::array::from_fn(|k| {
            let strain_per_step = match self.axes[k] {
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
        })
    }
}
