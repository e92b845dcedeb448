//! The charts: one figure of labelled curves on linear or log axes, with markers, tags and
//! error bars, as PNG + SVG within a file budget (`write_xy`, `write_errorbars`; the paper's
//! figures in `figures` draw through the same `Figure`).
mod axes;
mod draw;
mod file;
mod joins;

pub use axes::format_number;
pub(super) use file::write_png_svg;

use anyhow::Result;
use plotters::prelude::*;
use std::path::Path;

/// A figure's size in pixels at 100 dpi (8 × 6 in), and the SVG's size: a PNG at `dpi` is
/// `WIDTH·dpi/100` × `HEIGHT·dpi/100`, fonts and lines scaled with it.
pub const WIDTH: u32 = 800;
pub const HEIGHT: u32 = 600;
/// The PNGs' resolution unless told (`triax report --dpi`): 1200 × 900 px.
pub const DEFAULT_DPI: u32 = 150;
/// The resolutions a PNG may have (dpi): below, text is unreadable; above, a figure takes
/// seconds and megabytes.
pub const DPI_RANGE: std::ops::RangeInclusive<u32> = 50..=600;
pub const FILE_BUDGET_BYTES: u64 = 200 * 1024;
const FONT: &str = "sans-serif";

pub(super) const CTC_COLOR: RGBColor = RGBColor(31, 90, 180);
pub(super) const PSC_COLOR: RGBColor = RGBColor(200, 40, 30);
pub(super) const FIT_COLOR: RGBColor = RGBColor(40, 40, 40);
/// The colours of `write_xy`'s and `write_errorbars`' curves in order: the paper's first, then
/// more for charts with one curve per lever or per run.
const PALETTE: [RGBColor; 8] = [
    CTC_COLOR,
    PSC_COLOR,
    FIT_COLOR,
    RGBColor(20, 140, 60),
    RGBColor(170, 60, 170),
    RGBColor(230, 130, 20),
    RGBColor(0, 150, 160),
    RGBColor(140, 90, 40),
];
/// The markers' shapes in order, so curves of one colour still differ in print.
const MARKERS: [Marker; 3] = [Marker::Circle, Marker::Cross, Marker::Triangle];
/// The lines' patterns in order, as the markers' shapes.
const DASHES: [Dash; 3] = [Dash::Solid, Dash::Dashed, Dash::Dotted];

/// How the k-th curve of a chart looks: its colour, line pattern and marker shape. The colours
/// cycle fastest; each round of them moves the patterns and shapes on by one, so that no two of
/// the first `PALETTE.len()` × 3 curves look alike (a study draws a curve per run).
fn look(k: usize) -> (RGBColor, Dash, Marker) {
    let (colour, round) = (k % PALETTE.len(), k / PALETTE.len());
    let turn = colour + round;
    (
        PALETTE[colour],
        DASHES[turn % DASHES.len()],
        MARKERS[turn % MARKERS.len()],
    )
}

/// A line's pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dash {
    Solid,
    Dashed,
    Dotted,
}
/// Marker size (px).
const MARKER_SIZE: i32 = 5;

/// How an axis places its values. Linear ticks keep plotters' own labels (the paper's
/// figures: 50.0, 100.0), log ticks read as `format_number` writes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    Linear,
    /// Base-10 logarithmic, in whole decades. A value ≤ 0 has no place on it: such a point is
    /// not drawn, breaks its line as a NaN does, and leaves the axis' range alone.
    Log10,
}

/// One axis of a figure: its label, unit included, and its scale.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub label: String,
    pub scale: Scale,
}

impl Axis {
    pub fn linear(label: impl Into<String>) -> Self {
        Axis {
            label: label.into(),
            scale: Scale::Linear,
        }
    }

    pub fn log(label: impl Into<String>) -> Self {
        Axis {
            label: label.into(),
            scale: Scale::Log10,
        }
    }
}

/// How a curve of `write_xy` is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A line through the points (the paper's figures).
    Line,
    /// A marker on every point, joined by a thin line.
    MarkedLine,
    /// A marker on every point, nothing between them.
    Markers,
}

/// A labelled curve for `write_xy`.
#[derive(Clone, Debug)]
pub struct XyCurve {
    pub label: String,
    pub style: Style,
    pub points: Vec<(f64, f64)>,
    /// A short text beside each point, in the points' order (empty: none).
    pub tags: Vec<String>,
}

impl XyCurve {
    /// A curve without tags.
    pub fn new(label: impl Into<String>, style: Style, points: Vec<(f64, f64)>) -> Self {
        XyCurve {
            label: label.into(),
            style,
            points,
            tags: Vec::new(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Marker {
    Circle,
    Cross,
    Triangle,
    /// An open circle: the rows beside those a figure's filled circles single out (Fig. 16's
    /// rows outside the fit); not in `MARKERS`' round.
    Ring,
}

/// One curve on a figure; NaN points break it into separate segments.
pub(super) struct Curve {
    label: String,
    color: RGBColor,
    dash: Dash,
    style: Style,
    marker: Marker,
    pub(super) points: Vec<(f64, f64)>,
    tags: Vec<String>,
}

impl Curve {
    /// A line in the paper's style: no markers, no tags.
    pub(super) fn line(
        label: String,
        color: RGBColor,
        dashed: bool,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Curve {
            label,
            color,
            dash: if dashed { Dash::Dashed } else { Dash::Solid },
            style: Style::Line,
            marker: Marker::Circle,
            points,
            tags: Vec::new(),
        }
    }

    /// A marker on every point, nothing between them (a scatter of rows).
    pub(super) fn markers(label: String, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Curve {
            style: Style::Markers,
            ..Curve::line(label, color, false, points)
        }
    }

    /// `markers` as open circles (rows set apart from a scatter's filled ones).
    pub(super) fn rings(label: String, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Curve {
            marker: Marker::Ring,
            ..Curve::markers(label, color, points)
        }
    }
}

pub(super) struct Figure<'a> {
    pub(super) stem: &'a str,
    pub(super) title: String,
    pub(super) x: Axis,
    pub(super) y: Axis,
    pub(super) curves: Vec<Curve>,
    pub(super) decor: Decor,
}

/// What a figure carries besides its curves: caption lines under the plot (what was run) and
/// the PNG's resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct Decor {
    pub caption: Vec<String>,
    pub dpi: u32,
}

impl Default for Decor {
    fn default() -> Self {
        Decor {
            caption: Vec::new(),
            dpi: DEFAULT_DPI,
        }
    }
}

/// A length of the figure (px at 100 dpi) in pixels at scale `s` (dpi / 100).
fn px(v: f64, s: f64) -> i32 {
    (v * s).round() as i32
}

fn upx(v: f64, s: f64) -> u32 {
    px(v, s).max(1) as u32
}

/// `write_xy` with a caption and a resolution; the PNG's file name (`STEM.png`), for a report's
/// list of figures.
pub fn write_xy_decorated(
    out_dir: &Path,
    (stem, title): (&str, &str),
    (x, y): (&Axis, &Axis),
    curves: Vec<XyCurve>,
    decor: &Decor,
) -> Result<String> {
    let curves = curves
        .into_iter()
        .enumerate()
        .map(|(k, c)| Curve::nth(k, c))
        .collect();
    write_png_svg(
        out_dir,
        &Figure {
            stem,
            title: title.to_string(),
            x: x.clone(),
            y: y.clone(),
            curves,
            decor: decor.clone(),
        },
    )?;
    Ok(format!("{stem}.png"))
}

/// One figure of labelled (x, y) curves, PNG + SVG in `out_dir` (for `triax sweep` and studies):
/// curve k in the k-th colour, line pattern and marker shape (`look`).
pub fn write_xy(
    out_dir: &Path,
    (stem, title): (&str, &str),
    (x, y): (&Axis, &Axis),
    curves: Vec<XyCurve>,
) -> Result<()> {
    write_xy_decorated(out_dir, (stem, title), (x, y), curves, &Decor::default()).map(|_| ())
}

impl Curve {
    /// `c` drawn as the k-th curve of a figure (`look`): a line in its pattern, marks in its
    /// shape.
    fn nth(k: usize, c: XyCurve) -> Curve {
        let (color, dash, marker) = look(k);
        Curve {
            label: c.label,
            color,
            dash: if c.style == Style::Line {
                dash
            } else {
                Dash::Solid
            },
            style: c.style,
            marker,
            points: c.points,
            tags: c.tags,
        }
    }
}

/// A labelled series of (x, mean, standard deviation) points.
pub type ErrorSeries = (String, Vec<(f64, f64, f64)>);

/// Points with error bars: per series, a marker on each mean, the means joined by a line, and a
/// vertical bar of ± one standard deviation at each point ((x, mean, sd) triples), then `lines`
/// drawn as `write_xy` draws them; PNG + SVG in `out_dir` (for studies).
pub fn write_errorbars(
    out_dir: &Path,
    (stem, title): (&str, &str),
    (x, y): (&Axis, &Axis),
    series: Vec<ErrorSeries>,
    lines: Vec<XyCurve>,
) -> Result<()> {
    let mut curves = Vec::new();
    let n = series.len();
    for (k, (label, pts)) in series.into_iter().enumerate() {
        let (color, _, marker) = look(k);
        let mut bars = Vec::new();
        for &(x, m, sd) in &pts {
            // Each bar is its own segment: NaN separates them.
            bars.extend([(x, m - sd), (x, m + sd), (f64::NAN, f64::NAN)]);
        }
        let means = pts.iter().map(|&(x, m, _)| (x, m)).collect();
        curves.push(Curve {
            style: Style::MarkedLine,
            marker,
            ..Curve::line(label, color, false, means)
        });
        curves.push(Curve::line(String::new(), color, false, bars));
    }
    // Curves without bars (fits, references) after the series, in the colours that follow.
    curves.extend(
        lines
            .into_iter()
            .enumerate()
            .map(|(j, c)| Curve::nth(n + j, c)),
    );
    write_chart(out_dir, stem, title, x, y, curves)
}

/// The chart of `curves` on axes `x`, `y` as STEM.png and STEM.svg in `out_dir`.
fn write_chart(
    out_dir: &Path,
    stem: &str,
    title: &str,
    x: &Axis,
    y: &Axis,
    curves: Vec<Curve>,
) -> Result<()> {
    let (x, y) = (x.clone(), y.clone());
    write_png_svg(
        out_dir,
        &Figure {
            stem,
            title: title.to_string(),
            x,
            y,
            curves,
            decor: Decor::default(),
        },
    )
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Reads width and height from a PNG's IHDR chunk after checking the magic.
    pub(crate) fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
        const MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";
        if bytes.len() < 24 || &bytes[..8] != MAGIC || &bytes[12..16] != b"IHDR" {
            return None;
        }
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        Some((be(&bytes[16..20]), be(&bytes[20..24])))
    }

    #[test]
    fn more_curves_than_colours_still_look_apart() {
        let n = PALETTE.len() * 3;
        for k in 0..n {
            for j in 0..k {
                let (a, b) = (look(j), look(k));
                let same_colour = a.0 == b.0;
                assert!(!(same_colour && a.1 == b.1), "lines {j} and {k} look alike");
                assert!(
                    !(same_colour && a.2 == b.2),
                    "markers {j} and {k} look alike"
                );
            }
        }
        // The paper's pair first: CTC solid, PSC dashed.
        assert_eq!((look(0).0, look(0).1), (CTC_COLOR, Dash::Solid));
        assert_eq!((look(1).0, look(1).1), (PSC_COLOR, Dash::Dashed));
    }

    #[test]
    fn a_png_has_the_pixels_of_its_dpi() {
        let dir = crate::output::scratch_dir("report-dpi");
        let curves = || {
            vec![XyCurve::new(
                "a",
                Style::MarkedLine,
                vec![(0.0, 1.0), (1.0, 2.0)],
            )]
        };
        let (x, y) = (Axis::linear("x (–)"), Axis::linear("y (–)"));
        for (dpi, size) in [(100, (800, 600)), (300, (2400, 1800))] {
            let decor = Decor {
                caption: vec!["what was run".into()],
                dpi,
            };
            let name = write_xy_decorated(&dir, ("dpi", "dpi"), (&x, &y), curves(), &decor);
            assert_eq!(name.unwrap(), "dpi.png");
            let png = std::fs::read(dir.join("dpi.png")).unwrap();
            assert_eq!(png_size(&png), Some(size), "{dpi} dpi");
            // The SVG is vector, at the figure's 800 × 600.
            let svg = std::fs::read_to_string(dir.join("dpi.svg")).unwrap();
            assert!(
                svg.contains("width=\"800\"") && svg.contains("what was run"),
                "{dpi} dpi"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn marked_curves_on_log_axes_render_with_non_positive_points() {
        let dir = crate::output::scratch_dir("report-log");
        let curve = |style, points: Vec<(f64, f64)>| XyCurve {
            label: format!("{style:?}"),
            style,
            tags: points.iter().map(|p| format_number(p.0)).collect(),
            points,
        };
        let curves = vec![
            curve(
                Style::MarkedLine,
                vec![(1.0, 0.1), (10.0, 0.0), (100.0, 1e-3)],
            ),
            curve(Style::Markers, vec![(-1.0, 1.0), (3.0, 2e-4)]),
            curve(Style::Line, vec![(2.0, 0.05), (20.0, 0.005)]),
        ];
        let (x, y) = (Axis::log("wall time (s)"), Axis::log("error (–)"));
        write_xy(&dir, ("log_axes", "log axes"), (&x, &y), curves).unwrap();
        let png = std::fs::read(dir.join("log_axes.png")).unwrap();
        assert_eq!(png_size(&png), Some((1200, 900)), "at the default 150 dpi");
        assert!(dir.join("log_axes.svg").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
