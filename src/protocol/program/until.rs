//! Where a stage stops: a condition on a quantity measured at each series row (`Until`), read
//! from the config's `until = { quantity = "q", below = 0.0 }` (`UntilSpec`). A stage is tested
//! at its rows only, so it ends on a row: its last row is its end state.

use crate::measure::Invariants;
use crate::records::{Row, StageMark};
use serde::{Deserialize, Serialize};

crate::named! {
    /// A quantity a stage can stop on (`until.quantity`), measured at a series row.
    pub enum Quantity("quantity") {
        /// Axial strain ε1 from the start of shear (–).
        Eps1 = "eps1",
        /// Volumetric strain εv = (V0 − V)/V0 (–).
        Epsv = "epsv",
        /// Deviatoric strain εq (`Invariants::eps_q`, –).
        Epsq = "epsq",
        /// Mean stress p (Pa).
        P = "p",
        /// Deviator stress along x1, signed: q of `Invariants` with the sign of σ1 − (σ2 + σ3)/2
        /// (Pa; negative in extension).
        Q = "q",
        /// q/p, q signed as above (–).
        Qp = "q/p",
        /// σ1/σ3 of the cell axes (–).
        Ratio = "ratio",
        /// b = (σ2 − σ3)/(σ1 − σ3) of the sorted principal stresses (–).
        B = "b",
        /// The stress of axis x1, x2 or x3 (Pa).
        S1 = "s1",
        S2 = "s2",
        S3 = "s3",
        /// Steps since the stage began.
        Steps = "steps",
    }
}

impl Quantity {
    /// What its values measure, and so which units a bound on it may be written in
    /// (`until = { quantity = "q", above = "50 kPa" }`).
    pub fn unit_quantity(self) -> crate::config::units::Quantity {
        use crate::config::units::Quantity as U;
        match self {
            Quantity::Eps1 | Quantity::Epsv | Quantity::Epsq => U::Fraction,
            Quantity::P | Quantity::Q | Quantity::S1 | Quantity::S2 | Quantity::S3 => U::Pressure,
            Quantity::Qp | Quantity::Ratio | Quantity::B | Quantity::Steps => U::Number,
        }
    }
}

/// Which way a bound is crossed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Bound {
    /// Stop once the quantity is ≥ the value.
    Above,
    /// Stop once the quantity is ≤ the value.
    Below,
}

/// Where a stage (or a `Session::advance`) stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Until {
    /// At the run's end, `shear.max_axial_strain` (the one-shot shear).
    End,
    /// Once `quantity` has crossed `value` (`Bound`).
    Reach {
        quantity: Quantity,
        bound: Bound,
        value: f64,
    },
    /// Once |ε1| has moved `by` (–) past the stage's peak of `quantity` (its largest value).
    PastPeak { quantity: Quantity, by: f64 },
}

/// The config's form of `Until`: a quantity and exactly one of `above`, `below`, `past_peak`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UntilSpec {
    pub quantity: Quantity,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub above: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub below: Option<f64>,
    /// Δε1 past the peak (–).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub past_peak: Option<f64>,
}

impl UntilSpec {
    /// The condition it states; an error naming the keys when it states none or several.
    pub fn until(&self) -> anyhow::Result<Until> {
        let q = self.quantity;
        let u = match (self.above, self.below, self.past_peak) {
            (Some(v), None, None) => Until::Reach {
                quantity: q,
                bound: Bound::Above,
                value: v,
            },
            (None, Some(v), None) => Until::Reach {
                quantity: q,
                bound: Bound::Below,
                value: v,
            },
            (None, None, Some(by)) => Until::PastPeak { quantity: q, by },
            _ => anyhow::bail!(
                "until on {q} states {} of above, below, past_peak: give exactly one",
                [self.above, self.below, self.past_peak]
                    .iter()
                    .filter(|v| v.is_some())
                    .count()
            ),
        };
        if let Until::Reach { value, .. } | Until::PastPeak { by: value, .. } = u {
            if !value.is_finite() {
                anyhow::bail!("until on {q}: the value {value} is not a finite number");
            }
        }
        Ok(u)
    }
}

/// The deviator q of principal stresses `s` (Pa) signed along x1: `Invariants::q` with the sign
/// of σ1 − (σ2 + σ3)/2 (negative in extension).
pub fn signed_q(s: [f64; 3]) -> f64 {
    Invariants::of(s, [0.0; 3], 0.0)
        .q
        .copysign(s[0] - 0.5 * (s[1] + s[2]))
}

impl Quantity {
    /// Its value at `row`, `mark` the stage's start.
    pub fn at(self, row: &Row, mark: &StageMark) -> f64 {
        let inv = || Invariants::of_row(row);
        let signed_q = || signed_q([row.s1, row.s2, row.s3]);
        match self {
            Quantity::Eps1 => row.eps1,
            Quantity::Epsv => row.epsv,
            Quantity::Epsq => inv().eps_q,
            Quantity::P => inv().p,
            Quantity::Q => signed_q(),
            Quantity::Qp => signed_q() / inv().p,
            Quantity::Ratio => row.ratio,
            Quantity::B => inv().b,
            Quantity::S1 => row.s1,
            Quantity::S2 => row.s2,
            Quantity::S3 => row.s3,
            Quantity::Steps => row.step.saturating_sub(mark.start_step) as f64,
        }
    }
}

impl Until {
    /// Whether the stage stops at `row`; `mark` keeps the stage's peak (updated here).
    pub fn met(&self, row: &Row, mark: &mut StageMark) -> bool {
        match *self {
            Until::End => false,
            Until::Reach {
                quantity,
                bound,
                value,
            } => {
                let x = quantity.at(row, mark);
                match bound {
                    Bound::Above => x >= value,
                    Bound::Below => x <= value,
                }
            }
            Until::PastPeak { quantity, by } => {
                let x = quantity.at(row, mark);
                // The first value seen (peak NaN) or a larger one.
                if mark.peak.is_nan() || x > mark.peak {
                    mark.peak = x;
                    mark.eps1_at_peak = row.eps1;
                }
                (row.eps1 - mark.eps1_at_peak).abs() >= by
            }
        }
    }
}

impl std::fmt::Display for Until {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Until::End => write!(f, "the end (shear.max_axial_strain)"),
            Until::Reach {
                quantity,
                bound: Bound::Above,
                value,
            } => write!(f, "{quantity} ≥ {value}"),
            Until::Reach {
                quantity,
                bound: Bound::Below,
                value,
            } => write!(f, "{quantity} ≤ {value}"),
            Until::PastPeak { quantity, by } => write!(f, "Δε1 {by} past the peak of {quantity}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(step: u64, eps1: f64, s: [f64; 3]) -> Row {
        Row {
            step,
            eps1,
            s1: s[0],
            s2: s[1],
            s3: s[2],
            ratio: s[0] / s[2],
            ..Row::unmeasured()
        }
    }

    #[test]
    fn q_is_signed_along_x1_and_steps_count_from_the_stage_start() {
        let mark = StageMark::begin(2, 1000);
        let ext = row(1500, -0.001, [80e3, 100e3, 100e3]);
        assert!((Quantity::Q.at(&ext, &mark) + 20e3).abs() < 1e-9);
        assert!((Quantity::P.at(&ext, &mark) - 280e3 / 3.0).abs() < 1e-9);
        assert_eq!(Quantity::Steps.at(&ext, &mark), 500.0);
        let cmp = row(1500, 0.001, [130e3, 100e3, 100e3]);
        assert!((Quantity::Q.at(&cmp, &mark) - 30e3).abs() < 1e-9);
    }

    #[test]
    fn past_the_peak_waits_for_its_strain_beyond_the_largest_value() {
        let u = UntilSpec {
            quantity: Quantity::Q,
            above: None,
            below: None,
            past_peak: Some(0.002),
        }
        .until()
        .unwrap();
        let mut mark = StageMark::default();
        let q = |q: f64| [100e3 + q, 100e3, 100e3];
        let seen: Vec<bool> = [
            (0.000, 0.0),
            (0.001, 50e3),
            (0.002, 60e3),
            (0.003, 55e3),
            (0.004, 50e3),
        ]
        .iter()
        .map(|&(e, dq)| u.met(&row(0, e, q(dq)), &mut mark))
        .collect();
        assert_eq!(seen, [false, false, false, false, true]);
        assert_eq!(mark.eps1_at_peak, 0.002);
        let two = UntilSpec {
            quantity: Quantity::Q,
            above: Some(1.0),
            below: Some(0.0),
            past_peak: None,
        };
        assert!(format!("{}", two.until().unwrap_err()).contains("give exactly one"));
    }
}
