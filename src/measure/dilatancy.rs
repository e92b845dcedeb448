//! Rowe's stress–dilatancy, R = σ1/σ3 = K·D with D = 1 − dεv/dε1 (compression positive): in a
//! conventional triaxial test D = −2 dε3/dε1, in plane strain (ε2 = 0) D = −dε3/dε1, Rowe's
//! own forms. The series' dilatancy index is DI = −dεv/dε1, so D = 1 + DI.

/// D = 1 − dεv/dε1 of a row whose dilatancy index is `di` (–).
pub fn rate(di: f64) -> f64 {
    1.0 + di
}

/// Rowe's K of a run and the rows it rests on.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RoweFit {
    /// K of R = K·D, fitted through the origin (least squares, K = Σ R D / Σ D²) (–).
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub k: f64,
    /// Rows of the fit, and the ε1 it starts from: the peak of σ1/σ3 (–).
    pub rows: usize,
    #[serde(deserialize_with = "crate::records::nan_if_null")]
    pub from_eps1: f64,
}

impl Default for RoweFit {
    /// Nothing fitted.
    fn default() -> Self {
        RoweFit {
            k: f64::NAN,
            rows: 0,
            from_eps1: f64::NAN,
        }
    }
}

/// Fewest rows a fit of K rests on.
pub const FIT_ROWS_MIN: usize = 3;

/// K over the post-peak dilating range (`fit_rows`), where Rowe's minimum-energy argument
/// applies (at the peak and on the way to critical state; before the peak the sample is mostly
/// compacting or elastic). None with fewer than `FIT_ROWS_MIN` such rows.
pub fn rowe_fit(eps1: &[f64], ratio: &[f64], di: &[f64]) -> Option<RoweFit> {
    let (peak, rows) = fit_rows(ratio, di)?;
    let (mut rd, mut dd) = (0.0, 0.0);
    for &k in &rows {
        let d = rate(di[k]);
        rd += ratio[k] * d;
        dd += d * d;
    }
    (rows.len() >= FIT_ROWS_MIN).then(|| RoweFit {
        k: rd / dd,
        rows: rows.len(),
        from_eps1: eps1[peak],
    })
}

/// The row of the peak of σ1/σ3 and the rows K is fitted over: from that peak on, those whose
/// sample still dilates (DI > 0); None without a finite σ1/σ3.
pub fn fit_rows(ratio: &[f64], di: &[f64]) -> Option<(usize, Vec<usize>)> {
    let peak = (0..ratio.len())
        .filter(|&k| ratio[k].is_finite())
        .max_by(|&a, &b| ratio[a].total_cmp(&ratio[b]))?;
    let rows = (peak..ratio.len())
        .filter(|&k| di[k] > 0.0 && ratio[k].is_finite())
        .collect();
    Some((peak, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_of_a_run_that_follows_rowe_after_its_peak() {
        // R peaks at row 3, then R = 1.7 D while dilating; the compacting rows (DI ≤ 0) and
        // those before the peak are left out whatever they hold.
        let eps1: Vec<f64> = (0..10).map(|k| k as f64 * 0.01).collect();
        let di = [-0.5, -0.1, 0.2, 0.6, 0.5, 0.4, 0.3, 0.2, -0.1, 0.0];
        let mut ratio: Vec<f64> = di.iter().map(|d| 1.7 * rate(*d)).collect();
        ratio[0] = 1.0;
        ratio[8] = 1.6;
        ratio[9] = 1.5;
        let fit = rowe_fit(&eps1, &ratio, &di).unwrap();
        assert!((fit.k - 1.7).abs() < 1e-12, "{fit:?}");
        assert_eq!((fit.rows, fit.from_eps1), (5, 0.03));
        assert_eq!(fit_rows(&ratio, &di), Some((3, vec![3, 4, 5, 6, 7])));
        // Nothing dilates after the peak: no fit.
        assert_eq!(rowe_fit(&eps1, &ratio, &[-0.1; 10]), None);
    }
}
