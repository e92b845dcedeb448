//! Whether a run has reached a steady (critical) state: the change of q/p and of the void ratio
//! over the last `WINDOW` of axial strain, each the slope of a least-squares line through the
//! window's rows times the window's width (a row-to-row noise of ±0.05 in q/p would make an
//! end-minus-start difference meaningless).

use crate::records::{Row, Stationarity};

/// The strain window at the end of a run over which it must be stationary: 10 % of ε1.
pub const WINDOW: f64 = 0.10;
/// Largest |Δ(q/p)| over the window that counts as stationary (–): the 8000-sphere runs to 30 %
/// still lost ~0.02 per 5 % of strain, twice this.
pub const QP_CHANGE_MAX: f64 = 0.02;
/// Largest |Δe| over the window that counts as stationary (–): below the 0.008 between the
/// dense and loose samples' e at 25–30 % at 8000 spheres (0.695 / 0.703), which a steady state
/// must resolve.
pub const E_CHANGE_MAX: f64 = 0.005;

/// Slope of the least-squares line through (x, y) (None with < 3 points or no spread in x).
fn slope(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len() as f64;
    if x.len() < 3 {
        return None;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The stationarity of a run's rows: judged only where the window starts after the peak of
/// σI/σIII at `eps1_at_peak` (a window over the peak measures the softening, not a steady state).
/// A run shorter than the window has no last `WINDOW` of strain: unmeasured (every number NaN,
/// nothing judged), not a window reaching below ε1 = 0.
pub fn stationarity(rows: &[Row], eps1_at_peak: f64) -> Stationarity {
    let end = rows.last().map_or(f64::NAN, |r| r.eps1.abs());
    let from = end - WINDOW;
    if from.is_nan() || from < 0.0 {
        return Stationarity {
            qp_change_max: QP_CHANGE_MAX,
            e_change_max: E_CHANGE_MAX,
            ..Stationarity::default()
        };
    }
    let window: Vec<&Row> = rows.iter().filter(|r| r.eps1.abs() >= from).collect();
    let x: Vec<f64> = window.iter().map(|r| r.eps1.abs()).collect();
    let qp: Vec<f64> = window
        .iter()
        .map(|r| {
            let v = crate::measure::Invariants::of_row(r);
            v.q / v.p
        })
        .collect();
    let e: Vec<f64> = window.iter().map(|r| r.void_ratio).collect();
    let change = |y: &[f64]| slope(&x, y).map_or(f64::NAN, |s| s * WINDOW);
    let (dqp, de) = (change(&qp), change(&e));
    let judged = from > eps1_at_peak.abs() && dqp.is_finite() && de.is_finite();
    Stationarity {
        from_eps1: from,
        qp_change: dqp,
        e_change: de,
        qp_change_max: QP_CHANGE_MAX,
        e_change_max: E_CHANGE_MAX,
        stationary: judged.then(|| dqp.abs() <= QP_CHANGE_MAX && de.abs() <= E_CHANGE_MAX),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows to ε1 = `end` every 0.1 %, q/p = 1 + `qp_slope` ε1 and e = 0.7 + `e_slope` ε1 (σ3
    /// = 100 kPa, σ2 = σ3), with a row-to-row zigzag of ±0.03 in q/p.
    fn rows(end: f64, qp_slope: f64, e_slope: f64) -> Vec<Row> {
        let n = (end / 0.001).round() as usize;
        (0..=n)
            .map(|k| {
                let e1 = k as f64 * 0.001;
                let eta = 1.0 + qp_slope * e1 + if k % 2 == 0 { 0.03 } else { -0.03 };
                // q/p = η with σ2 = σ3: σ1/σ3 = (3 + 2η)/(3 − η).
                let s1 = 1e5 * (3.0 + 2.0 * eta) / (3.0 - eta);
                Row {
                    eps1: e1,
                    s1,
                    s2: 1e5,
                    s3: 1e5,
                    void_ratio: 0.7 + e_slope * e1,
                    ..Row::unmeasured()
                }
            })
            .collect()
    }

    #[test]
    fn a_steady_end_is_stationary_and_a_softening_one_is_not() {
        let steady = stationarity(&rows(0.5, 0.0, 0.0), 0.02);
        assert_eq!(steady.stationary, Some(true), "{steady:?}");
        assert!((steady.from_eps1 - 0.4).abs() < 1e-12 && steady.qp_change.abs() < 1e-3);
        // q/p falling 0.02 per 5 %, as the 8000-sphere runs to 30 % still did: 0.04 per window.
        let falling = stationarity(&rows(0.5, -0.4, 0.0), 0.02);
        assert_eq!(falling.stationary, Some(false), "{falling:?}");
        assert!((falling.qp_change + 0.04).abs() < 1e-3, "{falling:?}");
        // Still dilating by 0.01 over the window.
        let dilating = stationarity(&rows(0.5, 0.0, 0.1), 0.02);
        assert_eq!(dilating.stationary, Some(false), "{dilating:?}");
        assert!((dilating.e_change - 0.01).abs() < 1e-9, "{dilating:?}");
        // A 10 % run's window reaches back to its peak: nothing judged.
        assert_eq!(stationarity(&rows(0.1, 0.0, 0.0), 0.02).stationary, None);
    }

    #[test]
    fn a_run_shorter_than_the_window_is_unmeasured_not_a_window_below_zero() {
        let short = stationarity(&rows(0.05, 0.0, 0.0), 0.0);
        assert!(short.from_eps1.is_nan(), "{short:?}");
        assert!(
            short.qp_change.is_nan() && short.e_change.is_nan(),
            "{short:?}"
        );
        assert_eq!(short.stationary, None);
        assert_eq!(stationarity(&[], 0.0).stationary, None);
        // Exactly the window long: measured from ε1 = 0.
        let full = stationarity(&rows(0.1, 0.0, 0.0), -1.0);
        assert!(full.from_eps1.abs() < 1e-12, "{full:?}");
        assert!(full.qp_change.is_finite(), "{full:?}");
    }
}
