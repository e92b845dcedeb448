//! Whether a run has reached a steady (critical) state: the change of q/p and of the void ratio
//! over the last `WINDOW` of axial strain, each the slope of a least-squares line through the
//! window's rows times the window's width (a row-to-row noise of ±0.05 in q/p would make an
//! end-minus-start difference meaningless), each with its standard error: the rows of a run are
//! strongly correlated (q/p wanders over a few per cent of strain), so the error counts the
//! window's independent stretches, not its rows.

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

/// A drift over its bound counts as resolved from the run's own fluctuation beyond this many
/// standard errors.
pub const RESOLVED_SE: f64 = 2.0;

/// Whether a run judged not stationary drifts by more than `RESOLVED_SE` standard errors in a
/// quantity that is over its bound (false for a stationary or unjudged run): a drift that is
/// within its error is not told from the run's fluctuation at this size.
pub fn drift_resolved(st: &Stationarity) -> bool {
    let over = |d: f64, se: f64, max: f64| d.abs() > max && d.abs() > RESOLVED_SE * se;
    st.stationary == Some(false)
        && (over(st.qp_change, st.qp_change_se, st.qp_change_max)
            || over(st.e_change, st.e_change_se, st.e_change_max))
}

/// Fewest independent stretches a window's error is counted over: with fewer, the lag-1
/// correlation that estimates them is itself unreliable, and this keeps the error finite.
const MIN_EFFECTIVE_ROWS: f64 = 3.0;

/// The least-squares line through (x, y): its slope and the slope's standard error (None with
/// < 3 points or no spread in x). The error is the ordinary one times √(n / n_eff), n_eff =
/// n (1 − ρ)/(1 + ρ) with ρ the residuals' lag-1 correlation (the AR(1) count of independent
/// rows, not below `MIN_EFFECTIVE_ROWS`; ρ < 0 counts as 0).
fn slope(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let n = x.len() as f64;
    if x.len() < 3 {
        return None;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let s = sxy / sxx;
    let res: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| b - my - s * (a - mx))
        .collect();
    let ss: f64 = res.iter().map(|r| r * r).sum();
    let rho = match ss > 0.0 {
        true => (res.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / ss).clamp(0.0, 1.0),
        false => 0.0,
    };
    let n_eff = (n * (1.0 - rho) / (1.0 + rho)).max(MIN_EFFECTIVE_ROWS);
    let se = (ss / (n - 2.0) / sxx).sqrt() * (n / n_eff).sqrt();
    Some((s, se))
}

/// The stationarity of a run's rows, judged after their one peak (`Invariants::peak`), as the
/// run's summary judges it: a reading over runs of several builds judges each by this build.
pub fn of_rows(rows: &[Row]) -> Stationarity {
    let peak =
        crate::measure::Invariants::peak(rows.iter().map(crate::measure::Invariants::of_row));
    stationarity(rows, peak.eps1)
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
    let change =
        |y: &[f64]| slope(&x, y).map_or((f64::NAN, f64::NAN), |(s, se)| (s * WINDOW, se * WINDOW));
    let ((dqp, dqp_se), (de, de_se)) = (change(&qp), change(&e));
    let judged = from > eps1_at_peak.abs() && dqp.is_finite() && de.is_finite();
    Stationarity {
        from_eps1: from,
        qp_change: dqp,
        qp_change_se: dqp_se,
        e_change: de,
        e_change_se: de_se,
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

    /// Rows every 0.1 % to ε1 = 0.5 with q/p = 1 + `wander`(k) and e = 0.7.
    fn wandering(wander: impl Fn(usize) -> f64) -> Vec<Row> {
        let mut r = rows(0.5, 0.0, 0.0);
        for (k, row) in r.iter_mut().enumerate() {
            let eta = 1.0 + wander(k);
            row.s1 = 1e5 * (3.0 + 2.0 * eta) / (3.0 - eta);
        }
        r
    }

    #[test]
    fn a_slow_wander_has_a_larger_error_than_row_noise_of_the_same_size() {
        // The same amplitude (0.02) as a zigzag row to row and as a wave of 4 % of strain: the
        // wave's rows are correlated, so its drift is known far less well.
        let zigzag = stationarity(&wandering(|k| if k % 2 == 0 { 0.02 } else { -0.02 }), 0.02);
        let wave = stationarity(
            &wandering(|k| 0.02 * (k as f64 * 0.001 / 0.04 * std::f64::consts::TAU).sin()),
            0.02,
        );
        assert!(zigzag.qp_change_se.is_finite() && wave.qp_change_se.is_finite());
        assert!(
            wave.qp_change_se > 3.0 * zigzag.qp_change_se,
            "{wave:?} against {zigzag:?}"
        );
        // A flat e has no error: its slope is exact.
        assert!(zigzag.e_change_se.abs() < 1e-12, "{zigzag:?}");
    }

    #[test]
    fn a_drift_over_its_bound_is_resolved_only_beyond_two_errors() {
        // q/p falling 0.04 over the window under a row zigzag: over the bound and far beyond
        // its error.
        let falling = stationarity(&rows(0.5, -0.4, 0.0), 0.02);
        assert_eq!(falling.stationary, Some(false));
        assert!(drift_resolved(&falling), "{falling:?}");
        // The same drift with an error of 0.03: over the bound, within two errors.
        let noisy = Stationarity {
            qp_change_se: 0.03,
            ..falling.clone()
        };
        assert!(!drift_resolved(&noisy), "{noisy:?}");
        // A stationary or unjudged run has no drift to resolve.
        let steady = stationarity(&rows(0.5, 0.0, 0.0), 0.02);
        assert!(!drift_resolved(&steady));
        assert!(!drift_resolved(&Stationarity::default()));
    }

    #[test]
    fn of_rows_judges_after_the_rows_own_peak() {
        // A peak of q/p at ε1 = 45 %: the window (40–50 %) reaches back over it.
        let late = wandering(|k| if k == 450 { 0.5 } else { 0.0 });
        assert_eq!(of_rows(&late).stationary, None);
        let early = wandering(|k| if k == 20 { 0.5 } else { 0.0 });
        assert_eq!(of_rows(&early).stationary, Some(true));
    }
}
