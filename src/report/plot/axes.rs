//! The axes: their ranges, linear or log10 coordinates, grid lines and tick labels.
use super::Scale;
use crate::report::stats;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::ops::Range;

/// Axis range over the finite values with 5 % padding; a flat or empty series
/// still gets a non-degenerate range so the axes always draw.
pub(super) fn axis_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let values: Vec<f64> = values.collect();
    let Some((lo, hi)) = stats::finite_range(&values) else {
        return 0.0..1.0;
    };
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        let half = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - half)..(hi + half);
    }
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

/// Log-axis range: the whole decades around the positive finite values, so both ends carry a
/// decade tick; 1..10 without any.
fn log_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let positive: Vec<f64> = values.filter(|&v| v > 0.0).collect();
    let Some((lo, hi)) = stats::finite_range(&positive) else {
        return 1.0..10.0;
    };
    let lo = lo.log10().floor();
    // At least one decade, for a single point on a decade too.
    let hi = hi.log10().ceil().max(lo + 1.0);
    // A hair past the decades, so rounding in plotters' tick search keeps both end ticks.
    10f64.powf(lo) * (1.0 - 1e-9)..10f64.powf(hi) * (1.0 + 1e-9)
}

impl Scale {
    /// Where `v` lies along the axis, in the units it is even in (decades on a log axis); NaN
    /// where the axis has no place for it.
    pub(super) fn place(self, v: f64) -> f64 {
        match self {
            Scale::Linear => v,
            Scale::Log10 if v > 0.0 => v.log10(),
            Scale::Log10 => f64::NAN,
        }
    }

    /// Whether the axis has no place for `v` (NaN is not refused: it stays a gap).
    fn refuses(self, v: f64) -> bool {
        self == Scale::Log10 && v <= 0.0
    }

    pub(super) fn range(self, values: impl Iterator<Item = f64>) -> Range<f64> {
        match self {
            Scale::Linear => axis_range(values),
            Scale::Log10 => log_range(values),
        }
    }

    pub(super) fn coord(self, range: Range<f64>) -> AxisCoord {
        match self {
            Scale::Linear => AxisCoord::Linear(range.into()),
            Scale::Log10 => AxisCoord::Log10(range.log_scale().into()),
        }
    }
}

/// The points as the axes can draw them: a point with a coordinate a log axis refuses becomes
/// NaN, so it breaks its line and leaves the ranges alone (`Scale::Log10`).
pub(super) fn drawable(points: &[(f64, f64)], x: Scale, y: Scale) -> Vec<(f64, f64)> {
    points
        .iter()
        .map(|&(a, b)| {
            if x.refuses(a) || y.refuses(b) {
                (f64::NAN, f64::NAN)
            } else {
                (a, b)
            }
        })
        .collect()
}

/// A number as a reader takes it in: three significant digits at most, no trailing zeros, and a
/// power of ten (2×10⁻⁵, 10⁶) outside 0.001 ≤ |v| < 100 000.
pub fn format_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    // The exponent after rounding to three digits, so 9.9999e-4 (a computed tick) reads 0.001
    // and 9.999e-5 reads 10⁻⁴, not 10×10⁻⁵.
    let text = format!("{v:.2e}");
    let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    if (-3..5).contains(&exponent) {
        let decimals = (2 - exponent).max(0) as usize;
        return trim_zeros(format!("{v:.decimals$}"));
    }
    let digits = "⁰¹²³⁴⁵⁶⁷⁸⁹";
    let power: String = exponent
        .to_string()
        .chars()
        .map(|c| match c.to_digit(10) {
            Some(d) => digits.chars().nth(d as usize).unwrap_or(c),
            None => '⁻',
        })
        .collect();
    match trim_zeros(mantissa.to_string()).as_str() {
        "1" => format!("10{power}"),
        "-1" => format!("-10{power}"),
        m => format!("{m}×10{power}"),
    }
}

/// "2.50" → "2.5", "3.00" → "3"; a text without a decimal point is left alone.
fn trim_zeros(text: String) -> String {
    if !text.contains('.') {
        return text;
    }
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// An axis' coordinate, linear or log10: one type, so every figure draws on one chart type.
pub(super) enum AxisCoord {
    Linear(RangedCoordf64),
    Log10(LogCoord<f64>),
}

impl Ranged for AxisCoord {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        match self {
            AxisCoord::Linear(c) => c.map(value, limit),
            AxisCoord::Log10(c) => c.map(value, limit),
        }
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        match self {
            AxisCoord::Linear(c) => c.key_points(hint),
            // Light grid lines at 2…9 × each decade, the log paper a reader knows.
            AxisCoord::Log10(c) if hint.weight().allow_light_points() => log_grid(c.range()),
            AxisCoord::Log10(c) => log_labels(c.key_points(hint)),
        }
    }

    fn range(&self) -> Range<f64> {
        match self {
            AxisCoord::Linear(c) => c.range(),
            AxisCoord::Log10(c) => c.range(),
        }
    }
}

/// The labelled ticks of a log axis: plotters' own, but where it labels every 1…9 × a decade
/// (an axis of about one decade), 1, 2 and 5 × only: 900 and 1000 ran into each other.
fn log_labels(points: Vec<f64>) -> Vec<f64> {
    let mantissa = |v: f64| {
        let m = v / 10f64.powf(v.log10().floor());
        if m >= 9.999 {
            m / 10.0
        } else {
            m
        }
    };
    let near = |m: f64, k: f64| (m - k).abs() < 1e-6;
    let whole = |v: &f64| near(mantissa(*v), mantissa(*v).round());
    if points.len() <= 6 || !points.iter().all(whole) {
        return points;
    }
    points
        .into_iter()
        .filter(|&v| [1.0, 2.0, 5.0].iter().any(|&k| near(mantissa(v), k)))
        .collect()
}

/// 1…9 × every decade within `range`; the decades alone past 8 of them, where the lines would
/// crowd.
fn log_grid(range: Range<f64>) -> Vec<f64> {
    let (lo, hi) = (
        range.start.log10().floor() as i32,
        range.end.log10().ceil() as i32,
    );
    let steps: &[f64] = if hi - lo > 8 {
        &[1.0]
    } else {
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
    };
    (lo..=hi)
        .flat_map(|k| steps.iter().map(move |m| m * 10f64.powi(k)))
        .filter(|v| range.contains(v))
        .collect()
}

/// Linear ticks as plotters writes them (so the paper's figures keep their look) but for a zero
/// that rounding left negative, log ticks by `format_number` (plotters would write 0.0001 and
/// 1e-5 side by side).
impl ValueFormatter<f64> for AxisCoord {
    fn format_ext(&self, value: &f64) -> String {
        match self {
            AxisCoord::Linear(_) => clean_zero(RangedCoordf64::format(value)),
            AxisCoord::Log10(_) => format_number(*value),
        }
    }
}

/// "-0.0" (a tick a hair below zero) as "0.0"; any other text as it is.
fn clean_zero(text: String) -> String {
    match text.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_range_handles_flat_empty_and_nan() {
        assert_eq!(axis_range([].into_iter()), 0.0..1.0);
        assert_eq!(axis_range([f64::NAN].into_iter()), 0.0..1.0);
        assert_eq!(axis_range([0.0, 0.0].into_iter()), -1.0..1.0);
        let r = axis_range([2.0, 2.0].into_iter());
        assert!(r.start < 2.0 && r.end > 2.0);
        let r = axis_range([0.0, f64::NAN, 10.0].into_iter());
        assert_eq!(r, -0.5..10.5);
    }

    #[test]
    fn numbers_read_at_a_glance() {
        let cases = [
            (0.0, "0"),
            (50.0, "50"),
            (400.0, "400"),
            (27000.0, "27000"),
            (0.5, "0.5"),
            (-0.5, "-0.5"),
            (0.1234, "0.123"),
            (0.001, "0.001"),
            (1e-4, "10⁻⁴"),
            (2.5e-5, "2.5×10⁻⁵"),
            (9.999e-5, "10⁻⁴"),
            (1e5, "10⁵"),
            (-3e6, "-3×10⁶"),
        ];
        for (v, text) in cases {
            assert_eq!(format_number(v), text, "{v}");
        }
    }

    #[test]
    fn a_log_axis_drops_what_it_has_no_place_for() {
        // The rule: a point with a coordinate ≤ 0 on a log axis becomes a gap (NaN), on a linear
        // axis it stays, and NaN stays NaN.
        let pts = [(1.0, 0.0), (2.0, -1.0), (3.0, 0.5), (f64::NAN, 2.0)];
        let on_log = drawable(&pts, Scale::Linear, Scale::Log10);
        assert!(on_log[0].0.is_nan() && on_log[1].0.is_nan());
        assert_eq!(on_log[2], (3.0, 0.5));
        assert!(on_log[3].0.is_nan() && on_log[3].1 == 2.0);
        assert_eq!(
            drawable(&pts[..3], Scale::Linear, Scale::Linear),
            pts[..3].to_vec()
        );
        // The range is whole decades around what is left; nothing left gives 1..10.
        let r = log_range([0.0, -5.0, 0.03, 2.0, f64::NAN].into_iter());
        assert!((r.start / 0.01 - 1.0).abs() < 1e-6 && (r.end / 10.0 - 1.0).abs() < 1e-6);
        let r = log_range([0.0, -1.0].into_iter());
        assert!((r.start - 1.0).abs() < 1e-6 && (r.end - 10.0).abs() < 1e-6);
        // One point on a decade still gets a decade of axis.
        let r = log_range([100.0].into_iter());
        assert!((r.start / 100.0 - 1.0).abs() < 1e-6 && (r.end / 1000.0 - 1.0).abs() < 1e-6);
        assert!(Scale::Log10.place(0.0).is_nan());
        assert_eq!(Scale::Log10.place(1000.0), 3.0);
    }

    #[test]
    fn a_zero_tick_has_no_sign() {
        assert_eq!(clean_zero("-0.0".into()), "0.0");
        assert_eq!(clean_zero("-0".into()), "0");
        assert_eq!(clean_zero("-0.05".into()), "-0.05");
        assert_eq!(clean_zero("-10".into()), "-10");
        assert_eq!(clean_zero("0.0".into()), "0.0");
    }

    #[test]
    fn a_log_axis_of_one_decade_labels_1_2_and_5_times_it() {
        let decade: Vec<f64> = (1..=10).map(|k| 100.0 * k as f64).collect();
        assert_eq!(log_labels(decade), [100.0, 200.0, 500.0, 1000.0]);
        // Decades, a few ticks, and ticks between whole multiples stay as plotters puts them.
        let decades: Vec<f64> = (0..9).map(|k| 10f64.powi(k)).collect();
        assert_eq!(log_labels(decades.clone()), decades);
        assert_eq!(log_labels(vec![100.0, 200.0, 300.0]), [100.0, 200.0, 300.0]);
        let fine: Vec<f64> = (0..8).map(|k| 150.0 + 5.0 * k as f64).collect();
        assert_eq!(log_labels(fine.clone()), fine);
    }

    #[test]
    fn log_grid_lines_fill_each_decade() {
        let lines = log_grid(log_range([1.5, 50.0].into_iter()));
        assert_eq!(lines.len(), 19, "{lines:?}");
        assert!((lines[0] - 1.0).abs() < 1e-9 && (lines[18] - 100.0).abs() < 1e-9);
        assert!((lines[10] - 20.0).abs() < 1e-9);
    }
}
