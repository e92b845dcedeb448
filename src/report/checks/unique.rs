//! Conclusion (v): one relation between σ1/σ3 and the strong fabric ratio for both paths
//! (ε1 ≤ 1 %), as one pooled fit.
use super::{
    fmt_opt, Check, CheckSpec, Comparison, CONCLUSION_V, UNIQUE_FIT_DEGREE,
    UNIQUE_FIT_RELATIVE_RMS_MAX, UNIQUE_FIT_TO_EPS1,
};
use crate::records::Series;
use crate::report::stats;

/// The points (Hs11/Hs33, σ1/σ3) with ε1 ≤ 1 %, as plotted in Fig. 12.
pub fn macro_micro_points(s: &Series) -> (Vec<f64>, Vec<f64>) {
    let keep = |e: f64| e <= UNIQUE_FIT_TO_EPS1;
    (
        stats::select_by(&s.eps1, &s.strong_fabric_ratio(), keep),
        stats::select_by(&s.eps1, &s.ratio, keep),
    )
}

/// The common fit of σ1/σ3 against Hs11/Hs33 through both paths' points, with
/// the degree lowered when a short run has too few points for a quadratic.
pub fn pooled_macro_micro_fit(ctc: &Series, psc: &Series) -> Option<Vec<f64>> {
    let (mut x, mut y) = macro_micro_points(ctc);
    let (px, py) = macro_micro_points(psc);
    x.extend(px);
    y.extend(py);
    (0..=UNIQUE_FIT_DEGREE)
        .rev()
        .find_map(|degree| stats::polyfit(&x, &y, degree))
}

/// (v) Both paths lie close to one pooled fit of σ1/σ3 vs Hs11/Hs33 (ε1 ≤ 1 %).
pub fn unique_macro_micro(ctc: &Series, psc: &Series) -> Check {
    let (cx, cy) = macro_micro_points(ctc);
    let (px, py) = macro_micro_points(psc);
    let span = stats::finite_range(&[cy.as_slice(), py.as_slice()].concat())
        .map(|(lo, hi)| hi - lo)
        .filter(|s| *s > 0.0);
    let fit = pooled_macro_micro_fit(ctc, psc);
    let relative = |x: &[f64], y: &[f64]| -> Option<f64> {
        Some(stats::rms_residual(x, y, fit.as_ref()?)? / span?)
    };
    let (rc, rp) = (relative(&cx, &cy), relative(&px, &py));
    let worst = match (rc, rp) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    };
    CheckSpec {
        name: "v-unique-relation",
        conclusion: CONCLUSION_V,
        measure: format!(
            "worst path's RMS residual from one pooled degree-≤{UNIQUE_FIT_DEGREE} fit of σ1/σ3 vs \
             Hs11/Hs33 (ε1 ≤ {} %), relative to the σ1/σ3 range",
            UNIQUE_FIT_TO_EPS1 * 100.0
        ),
        comparison: Comparison::AtMost,
        threshold: UNIQUE_FIT_RELATIVE_RMS_MAX,
        why_threshold:
            "two curves whose scatter about a shared curve is under a tenth of the plotted \
                        stress-ratio range read as one curve on Fig. 12, while a systematic offset \
                        between paths of that size would be visible.",
    }
    .evaluate(
        worst,
        format!(
            "RMS residual over the σ1/σ3 range: CTC {}, PSC {}; range {}",
            fmt_opt(rc, 3),
            fmt_opt(rp, 3),
            fmt_opt(span, 3)
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::checks::tests::synthetic;

    #[test]
    fn unique_relation_holds_for_same_curve_and_fails_for_offset() {
        let ctc = synthetic(400, 0.1, false);
        let psc = synthetic(400, 0.1, true);
        // Both follow σ1/σ3 = 1 + 6 (Hs ratio − 1) exactly, so one fit serves both.
        let c = unique_macro_micro(&ctc, &psc);
        assert!(c.holds && c.value < 1e-6, "{c:?}");
        // The detail names what each path's number is, and the range it is relative to.
        assert!(
            c.detail
                .starts_with("RMS residual over the σ1/σ3 range: CTC 0.000, PSC 0.000; range "),
            "{}",
            c.detail
        );
        let mut shifted = psc.clone();
        shifted.ratio.iter_mut().for_each(|r| *r += 2.0);
        let c = unique_macro_micro(&ctc, &shifted);
        assert!(!c.holds && c.value > 0.1, "{c:?}");
    }
}
