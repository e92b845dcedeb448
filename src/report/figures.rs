//! The paper's figures 2–12 as PNG + SVG, both stress paths on each.

use super::checks;
use super::stats;
use crate::records::{self, Series};
use anyhow::{anyhow, Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::sync::Once;

pub const WIDTH: u32 = 800;
pub const HEIGHT: u32 = 600;
/// One point per horizontal pixel is all an 800 px figure can show; thinning
/// to that keeps long runs' SVGs well under the 200 KB budget.
const MAX_POINTS_PER_CURVE: usize = 700;
/// Below this a curve stops looking like the data, so thinning stops there.
const MIN_POINTS_PER_CURVE: usize = 80;
pub const FILE_BUDGET_BYTES: u64 = 200 * 1024;
const FONT: &str = "sans-serif";
/// Bundled so figures render identically on headless machines without fonts.
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

const CTC_COLOR: RGBColor = RGBColor(31, 90, 180);
const PSC_COLOR: RGBColor = RGBColor(200, 40, 30);
const FIT_COLOR: RGBColor = RGBColor(40, 40, 40);

/// One line on a figure; NaN points break it into separate segments.
struct Curve {
    label: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

struct Figure<'a> {
    stem: &'a str,
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    curves: Vec<Curve>,
}

/// Registers the bundled font once per process; plotters' font table is global.
fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES)
            .map_err(|_| anyhow!("bundled font is not a valid TrueType file"));
    });
    result
}

/// Writes all figures into `out_dir`; returns the PNG file names in figure order.
pub fn write_figures(ctc: &Series, psc: &Series, out_dir: &Path) -> Result<Vec<String>> {
    register_font()?;
    let mut names = Vec::new();
    for fig in figures(ctc, psc) {
        let png = out_dir.join(format!("{}.png", fig.stem));
        let svg = out_dir.join(format!("{}.svg", fig.stem));
        write_within_budget(&fig, &png, |p, n| {
            render(BitMapBackend::new(p, (WIDTH, HEIGHT)), &fig, n)
        })?;
        write_within_budget(&fig, &svg, |p, n| {
            render(SVGBackend::new(p, (WIDTH, HEIGHT)), &fig, n)
        })?;
        names.push(format!("{}.png", fig.stem));
    }
    Ok(names)
}

/// One figure of labelled (x, y) curves, PNG + SVG in `out_dir`, in the style of the paper's
/// figures (for `triax sweep`).
pub fn write_xy(
    out_dir: &Path,
    stem: &'static str,
    title: &'static str,
    x_label: &'static str,
    y_label: &'static str,
    curves: Vec<(String, Vec<(f64, f64)>)>,
) -> Result<()> {
    register_font()?;
    let colors = [CTC_COLOR, PSC_COLOR, FIT_COLOR];
    let fig = Figure {
        stem,
        title,
        x_label,
        y_label,
        curves: curves
            .into_iter()
            .enumerate()
            .map(|(k, (label, points))| Curve {
                label,
                color: colors[k % colors.len()],
                dashed: k % 2 == 1,
                points,
            })
            .collect(),
    };
    let png = out_dir.join(format!("{stem}.png"));
    let svg = out_dir.join(format!("{stem}.svg"));
    write_within_budget(&fig, &png, |p, n| {
        render(BitMapBackend::new(p, (WIDTH, HEIGHT)), &fig, n)
    })?;
    write_within_budget(&fig, &svg, |p, n| {
        render(SVGBackend::new(p, (WIDTH, HEIGHT)), &fig, n)
    })
}

/// A labelled series of (x, mean, standard deviation) points.
pub type ErrorSeries = (String, Vec<(f64, f64, f64)>);

/// Points with error bars: per series, the means joined by a line and a vertical bar of ± one
/// standard deviation at each point ((x, mean, sd) triples), PNG + SVG in `out_dir` (for studies).
pub fn write_errorbars(
    out_dir: &Path,
    stem: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: Vec<ErrorSeries>,
) -> Result<()> {
    register_font()?;
    let colors = [CTC_COLOR, PSC_COLOR, FIT_COLOR];
    let mut curves = Vec::new();
    for (k, (label, pts)) in series.into_iter().enumerate() {
        let color = colors[k % colors.len()];
        let mut bars = Vec::new();
        for &(x, m, sd) in &pts {
            // Each bar is its own segment: NaN separates them.
            bars.extend([(x, m - sd), (x, m + sd), (f64::NAN, f64::NAN)]);
        }
        curves.push(Curve {
            label,
            color,
            dashed: false,
            points: pts.iter().map(|&(x, m, _)| (x, m)).collect(),
        });
        curves.push(Curve {
            label: String::new(),
            color,
            dashed: false,
            points: bars,
        });
    }
    let fig = Figure {
        stem,
        title,
        x_label,
        y_label,
        curves,
    };
    let png = out_dir.join(format!("{stem}.png"));
    let svg = out_dir.join(format!("{stem}.svg"));
    write_within_budget(&fig, &png, |p, n| {
        render(BitMapBackend::new(p, (WIDTH, HEIGHT)), &fig, n)
    })?;
    write_within_budget(&fig, &svg, |p, n| {
        render(SVGBackend::new(p, (WIDTH, HEIGHT)), &fig, n)
    })
}

/// Renders with at most `MAX_POINTS_PER_CURVE` points per curve, halving that
/// while the file exceeds the budget: noisy series compress poorly in PNG and
/// every point costs bytes in SVG, and fewer points trims exactly that. Rendered under a
/// temporary name (same extension, which picks the format) and renamed when done.
fn write_within_budget(
    fig: &Figure,
    path: &Path,
    render_with: impl Fn(&Path, usize) -> Result<()>,
) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let tmp = path.with_extension(format!("partial.{ext}"));
    let mut max_points = MAX_POINTS_PER_CURVE;
    loop {
        render_with(&tmp, max_points)?;
        let size = std::fs::metadata(&tmp)
            .with_context(|| format!("{}: {} was not written", fig.stem, tmp.display()))?
            .len();
        if size <= FILE_BUDGET_BYTES || max_points <= MIN_POINTS_PER_CURVE {
            return std::fs::rename(&tmp, path)
                .with_context(|| format!("cannot rename to {}", path.display()));
        }
        max_points /= 2;
    }
}

fn percent(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| x * 100.0).collect()
}

/// Figures whose x axis is ε1 (%) and that show one quantity per path.
fn per_path_figure(
    stem: &'static str,
    title: &'static str,
    y_label: &'static str,
    ctc: &Series,
    psc: &Series,
    quantity: impl Fn(&Series) -> Vec<f64>,
) -> Figure<'static> {
    let curve = |path: records::Path, s: &Series| Curve {
        label: path.label().to_string(),
        color: path_color(path),
        dashed: path == records::Path::Psc,
        points: zip_points(&percent(&s.eps1), &quantity(s)),
    };
    Figure {
        stem,
        title,
        x_label: "Axial strain ε₁ (%)",
        y_label,
        curves: vec![
            curve(records::Path::Ctc, ctc),
            curve(records::Path::Psc, psc),
        ],
    }
}

fn path_color(path: records::Path) -> RGBColor {
    match path {
        records::Path::Ctc => CTC_COLOR,
        records::Path::Psc => PSC_COLOR,
    }
}

fn zip_points(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    x.iter().zip(y).map(|(&a, &b)| (a, b)).collect()
}

fn figures(ctc: &Series, psc: &Series) -> Vec<Figure<'static>> {
    vec![
        per_path_figure(
            "fig02_stress_ratio",
            "Fig. 2  Stress ratio vs axial strain",
            "Stress ratio σ₁/σ₃ (–)",
            ctc,
            psc,
            |s| s.ratio.clone(),
        ),
        strains_figure(ctc, psc),
        per_path_figure(
            "fig04_volumetric_strain",
            "Fig. 4  Volumetric strain (compression +)",
            "Volumetric strain εᵥ (%)",
            ctc,
            psc,
            |s| percent(&s.epsv),
        ),
        per_path_figure(
            "fig05_dilatancy_index",
            "Fig. 5  Dilatancy index DI = −dεᵥ/dε₁",
            "Dilatancy index DI (–)",
            ctc,
            psc,
            |s| s.di.clone(),
        ),
        per_path_figure(
            "fig06_b_value",
            "Fig. 6  b = (σ₂ − σ₃)/(σ₁ − σ₃)",
            "b value (–)",
            ctc,
            psc,
            |s| s.b.clone(),
        ),
        per_path_figure(
            "fig07_coordination_number",
            "Fig. 7  Coordination number",
            "Coordination number CN (–)",
            ctc,
            psc,
            |s| s.cn.clone(),
        ),
        per_path_figure(
            "fig08_sliding_fraction",
            "Fig. 8  Sliding contact fraction",
            "Sliding contacts (%)",
            ctc,
            psc,
            |s| percent(&s.sliding_fraction),
        ),
        per_path_figure(
            "fig09_fabric_ratio_all",
            "Fig. 9  Fabric ratio, all contacts",
            "Fabric ratio H₁₁/H₃₃ (–)",
            ctc,
            psc,
            Series::fabric_ratio,
        ),
        per_path_figure(
            "fig10_fabric_ratio_strong",
            "Fig. 10  Fabric ratio, strong contacts",
            "Strong-contact fabric ratio Hˢ₁₁/Hˢ₃₃ (–)",
            ctc,
            psc,
            Series::strong_fabric_ratio,
        ),
        per_path_figure(
            "fig11_fabric_ratio_weak",
            "Fig. 11  Fabric ratio, weak contacts",
            "Weak-contact fabric ratio Hʷ₁₁/Hʷ₃₃ (–)",
            ctc,
            psc,
            Series::weak_fabric_ratio,
        ),
        macro_micro_figure(ctc, psc),
    ]
}

/// Fig. 3: the three principal strains up to ε1 = 5 %, colour by component,
/// solid CTC and dashed PSC as on the other figures.
fn strains_figure(ctc: &Series, psc: &Series) -> Figure<'static> {
    const LIMIT: f64 = 0.05;
    let component_colors = [
        RGBColor(30, 30, 30),
        RGBColor(20, 140, 60),
        RGBColor(170, 60, 170),
    ];
    let mut curves = Vec::new();
    for (path, s) in [(records::Path::Ctc, ctc), (records::Path::Psc, psc)] {
        let x = stats::select_by(&s.eps1, &s.eps1, |e| e <= LIMIT);
        let components = [("ε₁", &s.eps1), ("ε₂", &s.eps2), ("ε₃", &s.eps3)];
        for ((name, values), color) in components.into_iter().zip(component_colors) {
            let y = stats::select_by(&s.eps1, values, |e| e <= LIMIT);
            curves.push(Curve {
                label: format!("{path} {name}"),
                color,
                dashed: path == records::Path::Psc,
                points: zip_points(&percent(&x), &percent(&y)),
            });
        }
    }
    Figure {
        stem: "fig03_strains",
        title: "Fig. 3  Principal strains (ε₁ ≤ 5 %)",
        x_label: "Axial strain ε₁ (%)",
        y_label: "Strain (%)",
        curves,
    }
}

/// Fig. 12: σ1/σ3 against Hs11/Hs33 up to ε1 = 1 %, with the pooled fit that
/// check (v) measures both paths against.
fn macro_micro_figure(ctc: &Series, psc: &Series) -> Figure<'static> {
    let mut curves: Vec<Curve> = [(records::Path::Ctc, ctc), (records::Path::Psc, psc)]
        .into_iter()
        .map(|(path, s)| {
            let (x, y) = checks::macro_micro_points(s);
            Curve {
                label: path.label().to_string(),
                color: path_color(path),
                dashed: path == records::Path::Psc,
                points: zip_points(&x, &y),
            }
        })
        .collect();
    let xs: Vec<f64> = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .collect();
    if let (Some(fit), Some((lo, hi))) = (
        checks::pooled_macro_micro_fit(ctc, psc),
        stats::finite_range(&xs),
    ) {
        let points = (0..=50)
            .map(|i| lo + (hi - lo) * i as f64 / 50.0)
            .map(|x| (x, stats::polyval(&fit, x)))
            .collect();
        curves.push(Curve {
            label: "pooled fit (check v)".to_string(),
            color: FIT_COLOR,
            dashed: false,
            points,
        });
    }
    Figure {
        stem: "fig12_ratio_vs_strong_fabric",
        title: "Fig. 12  Stress ratio vs strong-contact fabric (ε₁ ≤ 1 %)",
        x_label: "Strong-contact fabric ratio Hˢ₁₁/Hˢ₃₃ (–)",
        y_label: "Stress ratio σ₁/σ₃ (–)",
        curves,
    }
}

/// Splits a curve at non-finite points into drawable runs.
fn finite_segments(points: &[(f64, f64)], max_points: usize) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !(p.0.is_finite() && p.1.is_finite()))
        .filter(|seg| !seg.is_empty())
        .map(|seg| thin(seg, max_points))
        .collect()
}

/// Every k-th point plus the last, so the curve keeps its end.
fn thin(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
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

/// Axis range over the finite values with 5 % padding; a flat or empty series
/// still gets a non-degenerate range so the axes always draw.
fn axis_range(values: impl Iterator<Item = f64>) -> Range<f64> {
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

/// The legend goes into the plot corner farthest from any curve, so it hides
/// as little of them as possible whatever their shape.
fn legend_corner(curves: &[Curve], x: &Range<f64>, y: &Range<f64>) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::UpperRight, (1.0, 1.0)),
        (SeriesLabelPosition::UpperLeft, (0.0, 1.0)),
        (SeriesLabelPosition::LowerRight, (1.0, 0.0)),
        (SeriesLabelPosition::LowerLeft, (0.0, 0.0)),
    ];
    // Plot-relative coordinates, so distances along x and y weigh the same.
    let samples: Vec<(f64, f64)> = curves
        .iter()
        .flat_map(|c| along_lines(&c.points))
        .map(|p| {
            (
                (p.0 - x.start) / (x.end - x.start),
                (p.1 - y.start) / (y.end - y.start),
            )
        })
        .collect();
    let clearance = |corner: (f64, f64)| {
        samples
            .iter()
            .map(|p| (p.0 - corner.0).hypot(p.1 - corner.1))
            .fold(f64::INFINITY, f64::min)
    };
    corners
        .into_iter()
        .map(|(position, corner)| (position, clearance(corner)))
        // Keeps the earlier corner on ties, so an empty plot gets UpperRight.
        .reduce(|best, next| if next.1 > best.1 { next } else { best })
        .map_or(SeriesLabelPosition::UpperRight, |c| c.0)
}

/// The samples plus points along the lines between them, so a sparse curve
/// (three rows) still counts as passing near the corners its lines cross.
fn along_lines(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    const STEPS: usize = 8;
    let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let mut out: Vec<(f64, f64)> = points.iter().copied().filter(finite).collect();
    for pair in points.windows(2).filter(|w| w.iter().all(finite)) {
        let (a, b) = (pair[0], pair[1]);
        out.extend((1..STEPS).map(|k| {
            let t = k as f64 / STEPS as f64;
            (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
        }));
    }
    out
}

fn render<DB: DrawingBackend>(backend: DB, fig: &Figure, max_points: usize) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let root = backend.into_drawing_area();
    draw(&root, fig, max_points).map_err(|e| anyhow!("drawing {}: {e}", fig.stem))?;
    root.present()
        .map_err(|e| anyhow!("writing {}: {e}", fig.stem))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    max_points: usize,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let all = || fig.curves.iter().flat_map(|c| c.points.iter());
    // x spans every sampled strain, even where y is NaN, so a run whose first
    // rows are undefined (b at the isotropic start) keeps its axis from ε1 = 0.
    let x_range = axis_range(all().map(|p| p.0));
    let y_range = axis_range(all().filter(|p| p.0.is_finite()).map(|p| p.1));
    let mut chart = ChartBuilder::on(root)
        .caption(fig.title, (FONT, 26))
        .margin(18)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(x_range.clone(), y_range.clone())?;
    chart
        .configure_mesh()
        .x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 19))
        .max_light_lines(2)
        .light_line_style(RGBColor(238, 238, 238))
        .draw()?;
    for curve in &fig.curves {
        draw_curve(&mut chart, curve, max_points)?;
    }
    chart
        .configure_series_labels()
        .position(legend_corner(&fig.curves, &x_range, &y_range))
        .label_font((FONT, 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws every finite segment of a curve; only the first carries the legend
/// entry, and a curve with no finite point still gets one so the legend keeps
/// the same layout for short runs.
fn draw_curve<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    curve: &Curve,
    max_points: usize,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = curve.color.stroke_width(2);
    let mut segments = finite_segments(&curve.points, max_points);
    if segments.is_empty() {
        segments.push(Vec::new());
    }
    for (i, segment) in segments.into_iter().enumerate() {
        let anno = if curve.dashed {
            chart.draw_series(DashedLineSeries::new(segment, 9, 5, style))?
        } else {
            chart.draw_series(LineSeries::new(segment, style))?
        };
        // A curve without a label (error bars beside their curve) has no legend entry.
        if i == 0 && !curve.label.is_empty() {
            let dashed = curve.dashed;
            anno.label(curve.label.clone()).legend(move |(x, y)| {
                let ends = vec![(x, y), (x + 24, y)];
                if dashed {
                    DashedPathElement::new(ends, 7, 4, style).into_dyn()
                } else {
                    PathElement::new(ends, style).into_dyn()
                }
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::checks::tests::synthetic;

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

    #[test]
    fn legend_avoids_the_crowded_corner() {
        // An L along the left and bottom edges leaves only the upper right free.
        let curve = |points| Curve {
            label: String::new(),
            color: BLACK,
            dashed: false,
            points,
        };
        let l_shape: Vec<(f64, f64)> = (0..=10)
            .map(|i| (0.0, i as f64 / 10.0))
            .chain((0..=10).map(|i| (i as f64 / 10.0, 0.0)))
            .collect();
        let corner = legend_corner(&[curve(l_shape)], &(0.0..1.0), &(0.0..1.0));
        assert!(matches!(corner, SeriesLabelPosition::UpperRight));
        // A falling diagonal leaves the upper right and lower left equally free.
        let falling = vec![(0.0, 1.0), (1.0, 0.0)];
        let corner = legend_corner(&[curve(falling)], &(0.0..1.0), &(0.0..1.0));
        assert!(matches!(corner, SeriesLabelPosition::UpperRight));
        // A rising curve ending top right, sparse like a 3-row run, sends it up left.
        let rising = vec![(0.0, 0.3), (0.5, 0.6), (1.0, 1.0)];
        let flat = vec![(0.0, 0.0), (1.0, 0.0)];
        let corner = legend_corner(&[curve(rising), curve(flat)], &(0.0..1.0), &(0.0..1.0));
        assert!(matches!(corner, SeriesLabelPosition::UpperLeft));
    }

    /// Reads width and height from a PNG's IHDR chunk after checking the magic.
    fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
        const MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";
        if bytes.len() < 24 || &bytes[..8] != MAGIC || &bytes[12..16] != b"IHDR" {
            return None;
        }
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        Some((be(&bytes[16..20]), be(&bytes[20..24])))
    }

    fn assert_valid_figures(rows: usize) {
        let dir = std::env::temp_dir().join(format!(
            "triax-report-figures-{}-{rows}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let ctc = synthetic(rows, 0.1, false);
        let psc = synthetic(rows, 0.1, true);
        let names = write_figures(&ctc, &psc, &dir).unwrap();
        assert_eq!(names.len(), 11);
        assert!(names[0].starts_with("fig02_") && names[10].starts_with("fig12_"));
        for name in &names {
            let png = std::fs::read(dir.join(name)).unwrap();
            assert_eq!(png_size(&png), Some((WIDTH, HEIGHT)), "{name}");
            assert!(png.len() <= 200 * 1024, "{name}: {} bytes", png.len());
            let svg = std::fs::read_to_string(dir.join(name.replace(".png", ".svg"))).unwrap();
            assert!(
                svg.starts_with("<svg") || svg.starts_with("<?xml"),
                "{name}"
            );
            assert!(svg.len() <= 200 * 1024, "{name} svg: {} bytes", svg.len());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn figures_from_three_rows_are_valid() {
        assert_valid_figures(3);
    }

    #[test]
    fn figures_from_a_thousand_rows_are_valid() {
        assert_valid_figures(1000);
    }

    #[test]
    fn noisy_long_runs_stay_within_the_file_budget() {
        let dir = std::env::temp_dir().join(format!("triax-report-noisy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Deterministic pseudo-random noise of 20 % of the signal on every column.
        let mut state = 12345u64;
        let mut noise = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut runs = [synthetic(20_000, 0.1, false), synthetic(20_000, 0.1, true)];
        for s in &mut runs {
            for col in [
                &mut s.ratio,
                &mut s.cn,
                &mut s.sliding_fraction,
                &mut s.hs11,
                &mut s.b,
            ] {
                col.iter_mut().for_each(|v| *v *= 1.0 + 0.2 * noise());
            }
        }
        for name in write_figures(&runs[0], &runs[1], &dir).unwrap() {
            for file in [name.clone(), name.replace(".png", ".svg")] {
                let size = std::fs::metadata(dir.join(&file)).unwrap().len();
                assert!(size <= FILE_BUDGET_BYTES, "{file}: {size} bytes");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn figures_survive_all_nan_columns() {
        let dir = std::env::temp_dir().join(format!("triax-report-nan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut ctc = synthetic(5, 0.004, false);
        ctc.b = vec![f64::NAN; 5];
        ctc.hs33 = vec![0.0; 5];
        let psc = synthetic(5, 0.004, true);
        assert_eq!(write_figures(&ctc, &psc, &dir).unwrap().len(), 11);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
