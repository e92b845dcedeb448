//! Conclusion (i) on the PSC run: b rises to an interior peak, falls with σ1/σ3 after the
//! peaks, and peaks within 1 % of strain of σ1/σ3.
use super::{
    fmt_opt, Check, CheckSpec, Comparison, B_CORRELATION_FROM_EPS1, CONCLUSION_I, CORRELATION_MIN,
};
use crate::records::Series;
use crate::report::stats;

/// Half-width (ε1) of the moving average that finds the peaks of b and σ1/σ3 in (i): 0.1 %, a
/// tenth of the paper's 1 % peak offset, so it smooths the row-to-row noise, not the peaks.
pub const PEAK_SMOOTHING_HALF: f64 = 0.001;
/// b's drop from its (smoothed) peak to the end, over its noise, that makes the peak interior.
pub const B_DROP_OVER_NOISE_MIN: f64 = 3.0;
/// Largest strain between the peaks of b and σ1/σ3 (percent of ε1).
pub const PEAK_OFFSET_MAX_PERCENT: f64 = 1.0;

/// What (i) reads off the PSC run: the smoothed peaks of b and σ1/σ3 and how b falls after its.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BPeak {
    /// ε1 of the smoothed maxima of b and of σ1/σ3.
    pub eps1_b: f64,
    pub eps1_ratio: f64,
    /// Whether b's maximum lies before the last row (else b rises to the end: no interior peak).
    pub interior: bool,
    /// (smoothed peak − smoothed end value) of b over its noise, the RMS of b about its smooth.
    pub drop_over_noise: f64,
    /// Pearson r of b with σ1/σ3 from the later of the two peaks on (None with < 3 rows there).
    pub post_peak_r: Option<f64>,
    /// The former check: Pearson r over the whole run beyond `B_CORRELATION_FROM_EPS1`.
    pub whole_run_r: Option<f64>,
}

/// Moving average of sorted pairs over ±`half` in x.
fn smooth(pairs: &[(f64, f64)], half: f64) -> Vec<f64> {
    let (mut lo, mut hi, mut sum) = (0usize, 0usize, 0.0);
    pairs
        .iter()
        .map(|&(x, _)| {
            while hi < pairs.len() && pairs[hi].0 <= x + half {
                sum += pairs[hi].1;
                hi += 1;
            }
            while pairs[lo].0 < x - half {
                sum -= pairs[lo].1;
                lo += 1;
            }
            sum / (hi - lo) as f64
        })
        .collect()
}

/// Index of the largest value (the first of equals).
fn argmax(v: &[f64]) -> usize {
    (0..v.len()).fold(0, |k, i| if v[i] > v[k] { i } else { k })
}

/// The peaks of b and σ1/σ3 on `psc` beyond `B_CORRELATION_FROM_EPS1` (None with < 3 rows).
pub fn b_peak(psc: &Series) -> Option<BPeak> {
    let keep = |e: f64| e > B_CORRELATION_FROM_EPS1;
    let eps = stats::select_by(&psc.eps1, &psc.eps1, keep);
    let b_all = stats::select_by(&psc.eps1, &psc.b, keep);
    let ratio_all = stats::select_by(&psc.eps1, &psc.ratio, keep);
    let b = stats::finite_sorted_pairs(&eps, &b_all);
    let ratio = stats::finite_sorted_pairs(&eps, &ratio_all);
    if b.len() < 3 || ratio.len() < 3 {
        return None;
    }
    let (bs, rs) = (
        smooth(&b, PEAK_SMOOTHING_HALF),
        smooth(&ratio, PEAK_SMOOTHING_HALF),
    );
    let (kb, kr) = (argmax(&bs), argmax(&rs));
    let noise = (b
        .iter()
        .zip(&bs)
        .map(|(p, s)| (p.1 - s).powi(2))
        .sum::<f64>()
        / b.len() as f64)
        .sqrt();
    let drop = bs[kb] - bs[bs.len() - 1];
    let from = b[kb].0.max(ratio[kr].0);
    let after = |e: f64| e >= from;
    Some(BPeak {
        eps1_b: b[kb].0,
        eps1_ratio: ratio[kr].0,
        interior: kb + 1 < b.len(),
        // A floor of 1e-12 on the noise: an exactly flat or smooth b still gives a finite ratio.
        drop_over_noise: drop / noise.max(1e-12),
        post_peak_r: stats::pearson(
            &stats::select_by(&eps, &b_all, after),
            &stats::select_by(&eps, &ratio_all, after),
        ),
        whole_run_r: stats::pearson(&b_all, &ratio_all),
    })
}

/// (i) as the paper states it, on the PSC run: b rises to an interior peak and falls
/// (`i-b-peak`), falls with σ1/σ3 after the peaks (`i-b-post-peak`), and peaks within 1 % of
/// strain of σ1/σ3 (`i-b-peak-offset`). The former whole-run correlation is in the detail.
pub fn b_resembles_ratio(psc: &Series) -> Vec<Check> {
    let peak = b_peak(psc);
    let whole = format!(
        "whole-run Pearson r (the former check, ε1 > {} %) = {}",
        B_CORRELATION_FROM_EPS1 * 100.0,
        fmt_opt(peak.and_then(|p| p.whole_run_r), 3)
    );
    let at = |e: Option<f64>| fmt_opt(e.map(|e| 100.0 * e), 2);
    // Said smoothed: the report's table gives the raw σI/σIII peak, which may lie rows apart.
    let peaks = format!(
        "smoothed over ±{} %, b peaks at ε1 = {} %, σ1/σ3 at {} %",
        PEAK_SMOOTHING_HALF * 100.0,
        at(peak.map(|p| p.eps1_b)),
        at(peak.map(|p| p.eps1_ratio))
    );
    // The post-peak correlation's window, so its r can be read against Fig. 6 and Fig. 2.
    let window = match peak {
        Some(p) => format!(
            "r over ε1 ≥ {} % (from {}'s peak, the later of the two); {whole}",
            at(Some(p.eps1_b.max(p.eps1_ratio))),
            if p.eps1_b >= p.eps1_ratio {
                "b"
            } else {
                "σ1/σ3"
            }
        ),
        None => whole,
    };
    let shape = match peak {
        None => "fewer than 3 rows with b defined".to_string(),
        Some(p) if !p.interior => {
            format!("{peaks}: b is largest at the end of the run, no interior maximum")
        }
        Some(p) => format!(
            "{peaks}; b's drop from its peak to the end is {:.1}× its noise",
            p.drop_over_noise
        ),
    };
    let interior_drop = peak.map(|p| if p.interior { p.drop_over_noise } else { 0.0 });
    let offset = peak.map(|p| 100.0 * (p.eps1_b - p.eps1_ratio).abs());
    let why = "the paper claims a qualitative likeness: b rises to a peak and falls after it \
               as σ1/σ3 does; its peak trails the ratio's (in the 8000-sphere run by 0.6 %), so \
               a correlation over the whole run (the former check) fails on the lag alone.";
    vec![
        CheckSpec {
            name: "i-b-peak",
            conclusion: CONCLUSION_I,
            measure: format!(
                "b's drop from its interior maximum to the end over its noise (PSC, ±{} % smoothing)",
                PEAK_SMOOTHING_HALF * 100.0
            ),
            comparison: Comparison::AtLeast,
            threshold: B_DROP_OVER_NOISE_MIN,
            why_threshold: why,
        }
        .evaluate(interior_drop, shape),
        CheckSpec {
            name: "i-b-post-peak",
            conclusion: CONCLUSION_I,
            measure: "Pearson r of b with σ1/σ3 after the later of their peaks (PSC)".to_string(),
            comparison: Comparison::AtLeast,
            threshold: CORRELATION_MIN,
            why_threshold: why,
        }
        .evaluate(peak.and_then(|p| p.post_peak_r), window),
        CheckSpec {
            name: "i-b-peak-offset",
            conclusion: CONCLUSION_I,
            measure: format!(
                "|ε1 at b's peak − ε1 at σ1/σ3's peak| (PSC, ±{} % smoothing, % strain)",
                PEAK_SMOOTHING_HALF * 100.0
            ),
            comparison: Comparison::AtMost,
            threshold: PEAK_OFFSET_MAX_PERCENT,
            why_threshold: why,
        }
        .evaluate(offset, peaks),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::checks::tests::{find, synthetic};

    /// The synthetic PSC with b = 0.1 + 0.3 hump(ε1 − `lag`) plus a small deterministic noise.
    fn psc_with_b_lagging(lag: f64) -> Series {
        let mut psc = synthetic(500, 0.1, true);
        for (i, (b, e)) in psc.b.iter_mut().zip(&psc.eps1).enumerate().skip(1) {
            let x = (e - lag).max(0.0) / 0.02;
            *b = 0.1 + 0.3 * x * (1.0 - x).exp() + 0.002 * (1.7 * i as f64).sin();
        }
        psc
    }

    #[test]
    fn b_lagging_the_ratio_by_a_third_of_a_percent_holds_every_part_of_i() {
        let psc = psc_with_b_lagging(0.003);
        let checks = b_resembles_ratio(&psc);
        assert_eq!(checks.len(), 3);
        assert!(checks.iter().all(|c| c.holds), "{checks:#?}");
        let offset = find(&checks, "i-b-peak-offset");
        assert!((offset.value - 0.3).abs() < 0.1, "{offset:?}");
        let post = &find(&checks, "i-b-post-peak").detail;
        assert!(post.contains("former check"), "{post}");
        // It says where its window starts: at b's peak, the later one.
        let b_peak_at = b_peak(&psc).unwrap().eps1_b;
        let from = format!(
            "r over ε1 ≥ {:.2} % (from b's peak, the later of the two)",
            100.0 * b_peak_at
        );
        assert!(post.starts_with(&from), "{post}");
    }

    /// A one-row spike of σ1/σ3 at 4 % is the raw peak (the one summary.json and the report's
    /// table give); (i) reads the smoothed one, at 2 %, and must say so, or a reader sees two
    /// peaks of one curve disagree.
    #[test]
    fn the_peaks_of_i_are_said_to_be_smoothed() {
        let mut psc = psc_with_b_lagging(0.003);
        let spike = psc.eps1.iter().position(|e| *e >= 0.04).unwrap();
        psc.ratio[spike] = 10.0;
        let checks = b_resembles_ratio(&psc);
        let offset = find(&checks, "i-b-peak-offset");
        assert!(offset.detail.contains("σ1/σ3 at 2.00 %"), "{offset:?}");
        assert!(
            offset.detail.starts_with("smoothed over ±0.1 %"),
            "{offset:?}"
        );
        assert!(offset.measure.contains("±0.1 % smoothing"), "{offset:?}");
        let peak = find(&checks, "i-b-peak");
        assert!(peak.detail.starts_with("smoothed over ±0.1 %"), "{peak:?}");
    }

    #[test]
    fn a_flat_b_fails_i_for_having_no_peak() {
        let mut psc = synthetic(500, 0.1, true);
        psc.b.iter_mut().skip(1).for_each(|b| *b = 0.25);
        let checks = b_resembles_ratio(&psc);
        let peak = find(&checks, "i-b-peak");
        assert!(!peak.holds && peak.value == 0.0, "{peak:?}");
        // A constant b has no correlation at all: not computable, so it does not hold either.
        let post = find(&checks, "i-b-post-peak");
        assert!(!post.holds && post.value.is_nan(), "{post:?}");
    }

    #[test]
    fn a_b_rising_to_the_end_fails_i_for_having_no_interior_maximum() {
        let mut psc = synthetic(500, 0.1, true);
        psc.b = psc.eps1.iter().map(|e| 0.1 + 3.0 * e).collect();
        let checks = b_resembles_ratio(&psc);
        let peak = find(&checks, "i-b-peak");
        assert!(!peak.holds && peak.value == 0.0, "{peak:?}");
        assert!(peak.detail.contains("no interior maximum"), "{peak:?}");
        // Its peak is at the end, 8 % from the ratio's at 2 %.
        let offset = find(&checks, "i-b-peak-offset");
        assert!(!offset.holds && offset.value > 7.0, "{offset:?}");
    }

    #[test]
    fn b_peaking_far_after_the_ratio_fails_only_the_offset() {
        let checks = b_resembles_ratio(&psc_with_b_lagging(0.02));
        assert!(find(&checks, "i-b-peak").holds, "{checks:#?}");
        let offset = find(&checks, "i-b-peak-offset");
        assert!(
            !offset.holds && (offset.value - 2.0).abs() < 0.2,
            "{offset:?}"
        );
    }
}
