//! Small numeric helpers on plain vectors: correlation, interpolation onto a
//! common strain grid, and least-squares polynomials. NaN samples are skipped
//! everywhere because the simulator writes NaN where a quantity is undefined.

/// The (x, y) pairs where both are finite, sorted by x (interpolation needs order).
pub fn finite_sorted_pairs(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let mut pairs: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(&a, &b)| (a, b))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    pairs
}

/// Pearson correlation over the pairs where both are finite; `None` with fewer
/// than 3 pairs or a constant series, where a correlation says nothing.
pub fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let pairs = finite_sorted_pairs(x, y);
    if pairs.len() < 3 {
        return None;
    }
    let n = pairs.len() as f64;
    let mx = pairs.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pairs.iter().map(|p| p.1).sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for &(a, b) in &pairs {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    let denom = (sxx * syy).sqrt();
    (denom > 0.0).then(|| sxy / denom)
}

/// Keeps the elements of `values` whose `key` satisfies `keep`, e.g. the part
/// of a series beyond some axial strain.
pub fn select_by(key: &[f64], values: &[f64], keep: impl Fn(f64) -> bool) -> Vec<f64> {
    key.iter()
        .zip(values)
        .filter(|(&k, _)| keep(k))
        .map(|(_, &v)| v)
        .collect()
}

/// Mean and sample standard deviation of `v` (sd 0 for one value; both NaN for none).
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = match v.len() {
        0 => f64::NAN,
        1 => 0.0,
        _ => (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    };
    (m, sd)
}

/// Linear interpolation in sorted pairs; `None` outside their x range.
pub fn interpolate(pairs: &[(f64, f64)], x: f64) -> Option<f64> {
    let first = pairs.first()?;
    let last = pairs.last()?;
    if x < first.0 || x > last.0 {
        return None;
    }
    let upper = pairs.partition_point(|p| p.0 < x).min(pairs.len() - 1);
    if upper == 0 || pairs[upper].0 == x {
        return Some(pairs[upper].1);
    }
    let (x0, y0) = pairs[upper - 1];
    let (x1, y1) = pairs[upper];
    Some(y0 + (y1 - y0) * (x - x0) / (x1 - x0))
}

/// `n` evenly spaced points over the x range both series cover; empty if they
/// do not overlap, since comparing outside the overlap would be extrapolation.
pub fn common_grid(a: &[(f64, f64)], b: &[(f64, f64)], n: usize) -> Vec<f64> {
    let (Some(a0), Some(a1), Some(b0), Some(b1)) = (a.first(), a.last(), b.first(), b.last())
    else {
        return Vec::new();
    };
    let lo = a0.0.max(b0.0);
    let hi = a1.0.min(b1.0);
    if hi < lo || n == 0 {
        return Vec::new();
    }
    if n == 1 || hi == lo {
        return vec![lo];
    }
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

/// `y_a(x) − y_b(x)` on a common grid of `n` points, for the two series given
/// as (x, y) columns. Each entry is (x, difference).
pub fn differences_on_grid(
    xa: &[f64],
    ya: &[f64],
    xb: &[f64],
    yb: &[f64],
    n: usize,
) -> Vec<(f64, f64)> {
    let a = finite_sorted_pairs(xa, ya);
    let b = finite_sorted_pairs(xb, yb);
    common_grid(&a, &b, n)
        .into_iter()
        .filter_map(|x| Some((x, interpolate(&a, x)? - interpolate(&b, x)?)))
        .collect()
}

/// Largest |y_a − y_b| on the common grid; `None` if the series do not overlap.
pub fn max_abs_difference(xa: &[f64], ya: &[f64], xb: &[f64], yb: &[f64], n: usize) -> Option<f64> {
    differences_on_grid(xa, ya, xb, yb, n)
        .iter()
        .map(|d| d.1.abs())
        .reduce(f64::max)
}

/// Mean of `y_a − y_b` over grid points with x ≥ `x_min`, and the fraction of
/// those points where `y_a ≥ y_b`; `None` if no grid point reaches `x_min`.
pub fn mean_difference_above(
    xa: &[f64],
    ya: &[f64],
    xb: &[f64],
    yb: &[f64],
    x_min: f64,
    n: usize,
) -> Option<(f64, f64)> {
    let diffs: Vec<f64> = differences_on_grid(xa, ya, xb, yb, n)
        .into_iter()
        .filter(|d| d.0 >= x_min)
        .map(|d| d.1)
        .collect();
    if diffs.is_empty() {
        return None;
    }
    let count = diffs.len() as f64;
    let mean = diffs.iter().sum::<f64>() / count;
    let fraction = diffs.iter().filter(|d| **d >= 0.0).count() as f64 / count;
    Some((mean, fraction))
}

/// Least-squares polynomial `c0 + c1 x + …` of the given degree through the
/// finite pairs, via the normal equations (fine for the degrees ≤ 3 used here).
/// `None` with too few distinct points for that degree.
pub fn polyfit(x: &[f64], y: &[f64], degree: usize) -> Option<Vec<f64>> {
    let pairs = finite_sorted_pairs(x, y);
    let m = degree + 1;
    if pairs.len() < m {
        return None;
    }
    let mut a = vec![vec![0.0; m + 1]; m];
    for &(px, py) in &pairs {
        let powers: Vec<f64> = (0..m).map(|k| px.powi(k as i32)).collect();
        for r in 0..m {
            for c in 0..m {
                a[r][c] += powers[r] * powers[c];
            }
            a[r][m] += powers[r] * py;
        }
    }
    solve_augmented(a)
}

/// Gaussian elimination with partial pivoting on an augmented m×(m+1) matrix.
fn solve_augmented(mut a: Vec<Vec<f64>>) -> Option<Vec<f64>> {
    let m = a.len();
    let scale = a.iter().flatten().fold(0.0_f64, |s, v| s.max(v.abs()));
    for col in 0..m {
        let pivot = (col..m).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        // A pivot this small means the points cannot pin down the coefficients.
        if a[pivot][col].abs() <= scale * 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        let pivot_row = a[col].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot_row[col];
                for (v, p) in row.iter_mut().zip(&pivot_row).skip(col) {
                    *v -= f * p;
                }
            }
        }
    }
    Some((0..m).map(|i| a[i][m] / a[i][i]).collect())
}

pub fn polyval(coefficients: &[f64], x: f64) -> f64 {
    coefficients.iter().rev().fold(0.0, |acc, c| acc * x + c)
}

/// Root-mean-square of `y − p(x)` over the finite pairs; `None` if there are none.
pub fn rms_residual(x: &[f64], y: &[f64], coefficients: &[f64]) -> Option<f64> {
    let pairs = finite_sorted_pairs(x, y);
    if pairs.is_empty() {
        return None;
    }
    let sum: f64 = pairs
        .iter()
        .map(|&(px, py)| (py - polyval(coefficients, px)).powi(2))
        .sum();
    Some((sum / pairs.len() as f64).sqrt())
}

/// (min, max) of the finite values.
pub fn finite_range(values: &[f64]) -> Option<(f64, f64)> {
    values
        .iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, &v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// A straight-line fit y = a + b x with the standard errors of a and b.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Line {
    pub intercept: f64,
    pub slope: f64,
    pub intercept_se: f64,
    pub slope_se: f64,
}

/// Least squares through `pts` (at least three for the errors; NaN below).
pub fn fit_line(pts: &[(f64, f64)]) -> Line {
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let s2 = pts
        .iter()
        .map(|p| (p.1 - intercept - slope * p.0).powi(2))
        .sum::<f64>()
        / (n - 2.0);
    Line {
        intercept,
        slope,
        intercept_se: (s2 * (1.0 / n + mx * mx / sxx)).sqrt(),
        slope_se: (s2 / sxx).sqrt(),
    }
}

/// y = M x through the origin: M and its standard error.
pub fn through_origin(pts: &[(f64, f64)]) -> (f64, f64) {
    let sxx: f64 = pts.iter().map(|p| p.0 * p.0).sum();
    let m = pts.iter().map(|p| p.0 * p.1).sum::<f64>() / sxx;
    let s2 = pts.iter().map(|p| (p.1 - m * p.0).powi(2)).sum::<f64>() / (pts.len() as f64 - 1.0);
    (m, (s2 / sxx).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn pearson_of_linear_and_anti_linear() {
        let x: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let y: Vec<f64> = x.iter().map(|v| 3.0 * v + 1.0).collect();
        let z: Vec<f64> = x.iter().map(|v| -0.5 * v).collect();
        assert!(close(pearson(&x, &y).unwrap(), 1.0, 1e-12));
        assert!(close(pearson(&x, &z).unwrap(), -1.0, 1e-12));
    }

    #[test]
    fn pearson_of_uncorrelated_is_near_zero() {
        // sin and cos over whole periods are orthogonal.
        let t: Vec<f64> = (0..400)
            .map(|i| i as f64 * std::f64::consts::TAU / 400.0)
            .collect();
        let s: Vec<f64> = t.iter().map(|v| v.sin()).collect();
        let c: Vec<f64> = t.iter().map(|v| v.cos()).collect();
        assert!(pearson(&s, &c).unwrap().abs() < 0.01);
    }

    #[test]
    fn pearson_skips_nan_and_rejects_degenerate() {
        let x = [1.0, f64::NAN, 2.0, 3.0, 4.0];
        let y = [2.0, 100.0, 4.0, 6.0, f64::NAN];
        assert!(close(pearson(&x, &y).unwrap(), 1.0, 1e-12));
        assert_eq!(pearson(&[1.0, 2.0], &[1.0, 2.0]), None);
        assert_eq!(pearson(&[1.0, 2.0, 3.0], &[5.0, 5.0, 5.0]), None);
    }

    #[test]
    fn interpolate_inside_and_outside() {
        let p = [(0.0, 0.0), (1.0, 10.0), (2.0, 0.0)];
        assert_eq!(interpolate(&p, 0.5), Some(5.0));
        assert_eq!(interpolate(&p, 1.0), Some(10.0));
        assert_eq!(interpolate(&p, 0.0), Some(0.0));
        assert_eq!(interpolate(&p, 2.0), Some(0.0));
        assert_eq!(interpolate(&p, 2.1), None);
        assert_eq!(interpolate(&[], 0.0), None);
    }

    #[test]
    fn grid_covers_only_the_overlap() {
        let a = [(0.0, 0.0), (2.0, 0.0)];
        let b = [(1.0, 0.0), (3.0, 0.0)];
        assert_eq!(common_grid(&a, &b, 3), vec![1.0, 1.5, 2.0]);
        let c = [(5.0, 0.0), (6.0, 0.0)];
        assert!(common_grid(&a, &c, 3).is_empty());
    }

    #[test]
    fn known_offset_between_series() {
        let xa: Vec<f64> = (0..101).map(|i| i as f64 * 0.001).collect();
        let xb: Vec<f64> = (0..77).map(|i| i as f64 * 0.0013).collect();
        let ya: Vec<f64> = xa.iter().map(|x| 6.0 - 10.0 * x).collect();
        let yb: Vec<f64> = xb.iter().map(|x| 6.0 - 10.0 * x - 0.25).collect();
        assert!(close(
            max_abs_difference(&xa, &ya, &xb, &yb, 200).unwrap(),
            0.25,
            1e-9
        ));
        let (mean, frac) = mean_difference_above(&xa, &ya, &xb, &yb, 0.05, 200).unwrap();
        assert!(close(mean, 0.25, 1e-9));
        assert_eq!(frac, 1.0);
        assert_eq!(mean_difference_above(&xa, &ya, &xb, &yb, 0.5, 200), None);
    }

    #[test]
    fn polyfit_recovers_a_quadratic() {
        let x: Vec<f64> = (0..30).map(|i| 1.0 + i as f64 * 0.05).collect();
        let y: Vec<f64> = x.iter().map(|v| 2.0 - 3.0 * v + 0.5 * v * v).collect();
        let c = polyfit(&x, &y, 2).unwrap();
        assert!(close(c[0], 2.0, 1e-8) && close(c[1], -3.0, 1e-8) && close(c[2], 0.5, 1e-8));
        assert!(rms_residual(&x, &y, &c).unwrap() < 1e-9);
        assert_eq!(polyfit(&[1.0, 2.0], &[1.0, 2.0], 2), None);
        // Three copies of one x cannot fix a line's slope.
        assert_eq!(polyfit(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0], 1), None);
    }

    #[test]
    fn range_skips_nan() {
        assert_eq!(finite_range(&[2.0, f64::NAN, -1.0]), Some((-1.0, 2.0)));
    }

    #[test]
    fn a_line_and_its_errors() {
        let exact = fit_line(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]);
        assert!((exact.slope - 2.0).abs() < 1e-12 && (exact.intercept - 1.0).abs() < 1e-12);
        assert!(exact.slope_se < 1e-12);
        // Residuals ±0.1 about y = x: the slope's error is √(s²/Sxx) = √(0.04/2)/… > 0.
        let noisy = fit_line(&[(0.0, 0.1), (1.0, 0.9), (2.0, 2.1), (3.0, 2.9)]);
        assert!(
            (noisy.slope - 0.96).abs() < 1e-9 && noisy.slope_se > 0.01,
            "{noisy:?}"
        );
        let (m, se) = through_origin(&[(1.0, 1.2), (2.0, 2.4), (4.0, 4.8)]);
        assert!((m - 1.2).abs() < 1e-12 && se < 1e-12);
    }
}
