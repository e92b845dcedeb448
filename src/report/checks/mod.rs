//! The paper's five conclusions (section 7), each turned into a number computed
//! from the two series and compared with a stated threshold.

mod b;
mod dilatancy;
mod micro;
mod unique;

pub use dilatancy::{rowe_fit, rowe_fit_rows, ROWE_CHECK};
pub use unique::{macro_micro_points, pooled_macro_micro_fit};

use crate::records::Series;
use b::b_resembles_ratio;
use dilatancy::dilatancy_path_independent;
use micro::{path_independent_micro, psc_fabric_larger, strong_fabric_tracks_ratio};
use serde::Serialize;
use unique::unique_macro_micro;

/// Points of the common ε1 grid used to compare the two paths; finer than any
/// feature of the curves at the paper's scale, coarse enough to be cheap.
pub const GRID_POINTS: usize = 200;
/// Correlations at or above this count as "resembles" / "similar shape".
pub const CORRELATION_MIN: f64 = 0.8;
/// b is 0/0 at the isotropic start, so its correlation is taken beyond this ε1.
pub const B_CORRELATION_FROM_EPS1: f64 = 0.001;
pub const CN_DIFFERENCE_MAX: f64 = 0.3;
pub const SLIDING_DIFFERENCE_MAX: f64 = 0.03;
/// Fabric starts isotropic on both paths, so differences are judged beyond this ε1.
pub const FABRIC_FROM_EPS1: f64 = 0.01;
/// Fig. 12 shows the macro–micro relation only up to this ε1.
pub const UNIQUE_FIT_TO_EPS1: f64 = 0.01;
pub const UNIQUE_FIT_DEGREE: usize = 2;
pub const UNIQUE_FIT_RELATIVE_RMS_MAX: f64 = 0.10;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Comparison {
    #[serde(rename = ">=")]
    AtLeast,
    #[serde(rename = "<=")]
    AtMost,
    #[serde(rename = ">")]
    Above,
}

impl Comparison {
    /// A NaN value (not computable from the data) never holds.
    pub fn holds(self, value: f64, threshold: f64) -> bool {
        match self {
            Comparison::AtLeast => value >= threshold,
            Comparison::AtMost => value <= threshold,
            Comparison::Above => value > threshold,
        }
    }

    pub fn symbol(self) -> &'static str {
        match self {
            Comparison::AtLeast => "≥",
            Comparison::AtMost => "≤",
            Comparison::Above => ">",
        }
    }
}

/// One measurable check. `value` is NaN (JSON null) when the runs do not
/// contain what it needs, e.g. a run that stops before ε1 = 1 %.
#[derive(Clone, Debug, Serialize)]
pub struct Check {
    /// Roman numeral of the paper's conclusion plus a short key, e.g. "iii-strong".
    pub name: String,
    pub conclusion: String,
    pub measure: String,
    pub value: f64,
    pub comparison: Comparison,
    pub threshold: f64,
    pub holds: bool,
    /// Secondary numbers behind the verdict.
    pub detail: String,
    pub why_threshold: String,
}

struct CheckSpec<'a> {
    name: &'a str,
    conclusion: &'a str,
    measure: String,
    comparison: Comparison,
    threshold: f64,
    why_threshold: &'a str,
}

impl CheckSpec<'_> {
    fn evaluate(self, value: Option<f64>, detail: String) -> Check {
        let value = value.unwrap_or(f64::NAN);
        Check {
            name: self.name.to_string(),
            conclusion: self.conclusion.to_string(),
            measure: self.measure,
            value,
            comparison: self.comparison,
            threshold: self.threshold,
            holds: self.comparison.holds(value, self.threshold),
            detail,
            why_threshold: self.why_threshold.to_string(),
        }
    }
}

const CONCLUSION_I: &str =
    "The b value–axial strain curve resembles the stress ratio–axial strain curve for PSC.";
const CONCLUSION_II: &str =
    "The evolution of the coordination number and the sliding contact fraction is independent of the stress path.";
const CONCLUSION_III: &str =
    "The fabric ratio that develops during PSC is larger than during CTC, regardless of the type of contact.";
const CONCLUSION_IV: &str =
    "The fabric ratio–axial strain curve has the shape of the stress ratio–axial strain curve when strong contacts are used.";
const CONCLUSION_V: &str =
    "A unique relationship between stress ratio and (strong-contact) fabric ratio exists regardless of the stress path.";

/// All checks, in the order of the paper's conclusions, the abstract's dilatancy claim last.
pub fn conclusion_checks(ctc: &Series, psc: &Series) -> Vec<Check> {
    let mut checks = b_resembles_ratio(psc);
    checks.extend(path_independent_micro(ctc, psc));
    checks.extend(psc_fabric_larger(ctc, psc));
    checks.extend(strong_fabric_tracks_ratio(ctc, psc));
    checks.push(unique_macro_micro(ctc, psc));
    checks.push(dilatancy_path_independent(ctc, psc));
    checks
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "n/a".to_string(), |v| format!("{v:.digits$}"))
}

/// Whether a check is converged below the paper's 8000 spheres (`conditions::PAPER_PARTICLES`): b is not (at
/// 1000 spheres its peak wanders to 4.5–7 % between seeds, post-peak r −0.61 to 0.70), so
/// the (i) checks are not; the others read averages over every contact or row.
pub fn reliable_below_paper_size(name: &str) -> bool {
    !name.starts_with("i-")
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A synthetic run: stress ratio and strong fabric peaking near ε1 = peak,
    /// all-contact fabric rising monotonically, CN dropping by about 1.
    /// `psc_like` raises the peak and the anisotropy like the paper's PSC.
    pub(crate) fn synthetic(n: usize, eps1_end: f64, psc_like: bool) -> Series {
        let gain = if psc_like { 1.2 } else { 1.0 };
        let mut s = Series::default();
        for i in 0..n {
            let e = eps1_end * i as f64 / (n.max(2) - 1) as f64;
            let hump = (e / 0.02) * (-(e / 0.02 - 1.0)).exp(); // peak 1 at ε1 = 2 %
            let ratio = 1.0 + gain * 3.0 * hump;
            s.eps1.push(e);
            s.eps2.push(if psc_like { 0.0 } else { -0.3 * e });
            s.eps3.push(if psc_like { -0.8 * e } else { -0.3 * e });
            s.epsv.push(0.002 * hump - 0.3 * e);
            s.ratio.push(ratio);
            let b = if i == 0 {
                f64::NAN
            } else if psc_like {
                0.1 + 0.3 * hump
            } else {
                0.0
            };
            s.b.push(b);
            // Principal stresses of that ratio and b at σ3 = 100 kPa.
            let (s1, s3) = (ratio * 1e5, 1e5);
            s.s1.push(s1);
            s.s2.push(s3 + if b.is_finite() { b * (s1 - s3) } else { 0.0 });
            s.s3.push(s3);
            s.di.push(if i == 0 { f64::NAN } else { 0.3 * hump });
            s.void_ratio.push(0.57 + 0.3 * e);
            s.cn.push(4.9 + (-e / 0.005).exp());
            s.sliding_fraction.push(0.1 * hump);
            s.h33.push(0.33);
            s.h11.push(0.33 * (1.0 + gain * 10.0 * e));
            s.hs33.push(0.15);
            s.hs11.push(0.15 * (1.0 + gain * 0.5 * hump));
            s.hw33.push(0.18);
            s.hw11.push(0.18 * (1.0 + gain * 5.0 * e));
            // Micromechanics: anisotropies that add up to 0.9 hump, a weak share of 3 %, an
            // exponential force pdf.
            s.a_c.push(0.3 * hump);
            s.a_n.push(0.4 * hump);
            s.a_t.push(0.2 * hump / 1.5);
            s.sff_qp.push(0.4 * 0.9 * hump);
            s.weak_share.push(0.03);
            for (k, bin) in s.pdf_columns_mut().into_iter().enumerate() {
                bin.push((-(k as f64 + 0.5) * 0.25).exp());
            }
        }
        s
    }

    pub(super) fn find<'a>(checks: &'a [Check], name: &str) -> &'a Check {
        checks.iter().find(|c| c.name == name).expect(name)
    }

    #[test]
    fn only_the_b_checks_are_marked_unreliable_below_the_paper_size() {
        let checks = conclusion_checks(&synthetic(50, 0.1, false), &synthetic(50, 0.1, true));
        let unreliable: Vec<&str> = checks
            .iter()
            .filter(|c| !reliable_below_paper_size(&c.name))
            .map(|c| c.name.as_str())
            .collect();
        assert_eq!(unreliable, ["i-b-peak", "i-b-post-peak", "i-b-peak-offset"]);
    }

    #[test]
    fn all_checks_survive_tiny_and_nan_runs() {
        let ctc = synthetic(3, 0.005, false);
        let mut psc = synthetic(3, 0.005, true);
        psc.ratio[1] = f64::NAN;
        let checks = conclusion_checks(&ctc, &psc);
        assert_eq!(checks.len(), 12);
        assert!(checks
            .iter()
            .all(|c| c.holds == c.comparison.holds(c.value, c.threshold)));
        let empty = conclusion_checks(&Series::default(), &Series::default());
        assert!(empty.iter().all(|c| !c.holds));
    }
}
