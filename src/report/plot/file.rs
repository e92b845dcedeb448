//! The files: the bundled font, and each figure as PNG + SVG within the file budget, its
//! curves thinned until it fits.
use super::draw::render;
use super::joins::{round_svg_joins, RoundJoins};
use super::{upx, Figure, FILE_BUDGET_BYTES, FONT, HEIGHT, WIDTH};
use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// One point per horizontal pixel is all an 800 px figure can show; thinning
/// to that keeps long runs' SVGs well under the 200 KB budget.
const MAX_POINTS_PER_CURVE: usize = 700;
/// Below this a curve stops looking like the data, so thinning stops there.
const MIN_POINTS_PER_CURVE: usize = 80;
/// Bundled so figures render identically on headless machines without fonts.
static FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font once per process; plotters' font table is global.
pub(super) fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES)
            .map_err(|_| anyhow!("bundled font is not a valid TrueType file"));
    });
    result
}

/// `fig` as STEM.png (at its dpi) and STEM.svg in `out_dir`, each within the file budget.
pub(in crate::report) fn write_png_svg(out_dir: &Path, fig: &Figure) -> Result<()> {
    register_font()?;
    let png = out_dir.join(format!("{}.png", fig.stem));
    let svg = out_dir.join(format!("{}.svg", fig.stem));
    let s = fig.decor.dpi as f64 / 100.0;
    let size = (upx(WIDTH as f64, s), upx(HEIGHT as f64, s));
    write_within_budget(fig, &png, |p, n| {
        render(RoundJoins(BitMapBackend::new(p, size)), fig, n, s)
    })?;
    write_within_budget(fig, &svg, |p, n| {
        let mut text = String::new();
        render(
            SVGBackend::with_string(&mut text, (WIDTH, HEIGHT)),
            fig,
            n,
            1.0,
        )?;
        std::fs::write(p, round_svg_joins(&text))
            .with_context(|| format!("cannot write {}", p.display()))
    })
}

/// Renders with at most `MAX_POINTS_PER_CURVE` points per curve, halving that
/// while the file exceeds the budget: noisy series compress poorly in PNG and
/// every point costs bytes in SVG, and fewer points trims exactly that. Rendered through the
/// atomic writer (its temporary name keeps the extension, which picks the format).
fn write_within_budget(
    fig: &Figure,
    path: &Path,
    render_with: impl Fn(&Path, usize) -> Result<()>,
) -> Result<()> {
    crate::output::write_via(path, |tmp| {
        let mut max_points = MAX_POINTS_PER_CURVE;
        loop {
            render_with(tmp, max_points)?;
            let size = std::fs::metadata(tmp)
                .with_context(|| format!("{}: {} was not written", fig.stem, tmp.display()))?
                .len();
            if size <= FILE_BUDGET_BYTES || max_points <= MIN_POINTS_PER_CURVE {
                return Ok(());
            }
            max_points /= 2;
        }
    })
}

/// Splits a curve at non-finite points into drawable runs.
pub(super) fn finite_segments(points: &[(f64, f64)], max_points: usize) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !(p.0.is_finite() && p.1.is_finite()))
        .filter(|seg| !seg.is_empty())
        .map(|seg| thin(seg, max_points))
        .collect()
}

/// Every k-th point plus the last, so the curve keeps its end.
pub(super) fn thin(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max {
        return points.to_vec();
    }
    let step = points.len().div_ceil(max);
    let mut out: Vec<(f64, f64)> = points.iter().step_by(step).copied().collect();
    if let Some(&last) = points.last() {
        if out.last() != Some(&last) {
            out.push(last);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_split_at_nan_and_thin_keeps_ends() {
        let pts = [(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0), (3.0, 4.0)];
        assert_eq!(
            finite_segments(&pts, 100),
            vec![vec![(0.0, 1.0)], vec![(2.0, 3.0), (3.0, 4.0)]]
        );
        let many: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, 0.0)).collect();
        let thinned = thin(&many, 700);
        assert!(thinned.len() <= 701);
        assert_eq!(thinned.first(), Some(&(0.0, 0.0)));
        assert_eq!(thinned.last(), Some(&(9999.0, 0.0)));
    }
}
