//! The drawing: a figure's title, caption, mesh, curves, markers, tags and legend on one backend.
use super::axes::{drawable, AxisCoord};
use super::file::finite_segments;
use super::{px, upx, Curve, Dash, Figure, Marker, Style, FONT, MARKER_SIZE};
use anyhow::{anyhow, Result};
use plotters::chart::SeriesAnno;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;

/// The legend goes into the plot corner farthest from any curve, so it hides
/// as little of them as possible whatever their shape (points and ranges as
/// placed along the axes, `Scale::place`).
fn legend_corner(
    curves: &[Vec<(f64, f64)>],
    x: &Range<f64>,
    y: &Range<f64>,
) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::UpperRight, (1.0, 1.0)),
        (SeriesLabelPosition::UpperLeft, (0.0, 1.0)),
        (SeriesLabelPosition::LowerRight, (1.0, 0.0)),
        (SeriesLabelPosition::LowerLeft, (0.0, 0.0)),
    ];
    // Plot-relative coordinates, so distances along x and y weigh the same.
    let samples: Vec<(f64, f64)> = curves
        .iter()
        .flat_map(|c| along_lines(c))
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

pub(super) fn render<DB: DrawingBackend>(
    backend: DB,
    fig: &Figure,
    max_points: usize,
    s: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let root = backend.into_drawing_area();
    root.fill(&WHITE)
        .map_err(|e| anyhow!("drawing {}: {e}", fig.stem))?;
    let plot = caption(&root, &fig.decor.caption, s)
        .and_then(|plot| title(&plot, &fig.title, s))
        .map_err(|e| anyhow!("drawing {}: {e}", fig.stem))?;
    draw(&plot, fig, max_points, s).map_err(|e| anyhow!("drawing {}: {e}", fig.stem))?;
    root.present()
        .map_err(|e| anyhow!("writing {}: {e}", fig.stem))
}

/// Caption lines (px at 100 dpi) and their font size.
const CAPTION_LINE: f64 = 17.0;
const CAPTION_FONT: f64 = 13.0;

/// The caption's lines at the foot of `root`, left-aligned in grey; the area above them, for
/// the plot.
fn caption<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lines: &[String],
    s: f64,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    if lines.is_empty() {
        return Ok(root.clone());
    }
    let height = root.dim_in_pixel().1 as i32;
    let foot = px(CAPTION_LINE * lines.len() as f64 + 8.0, s);
    let (plot, below) = root.split_vertically(height - foot);
    let font = TextStyle::from((FONT, CAPTION_FONT * s).into_font()).color(&RGBColor(90, 90, 90));
    for (k, line) in lines.iter().enumerate() {
        let y = px(2.0 + CAPTION_LINE * k as f64, s);
        below.draw(&Text::new(line.clone(), (px(18.0, s), y), font.clone()))?;
    }
    Ok(plot)
}

/// Title lines (px at 100 dpi), their font size and the space beside them.
const TITLE_LINE: f64 = 31.0;
const TITLE_FONT: f64 = 26.0;
const TITLE_SIDE: f64 = 18.0;

/// The title's font, each line centred on its point.
fn title_font(s: f64) -> TextStyle<'static> {
    TextStyle::from((FONT, TITLE_FONT * s).into_font()).pos(Pos::new(HPos::Center, VPos::Top))
}

/// `title` in the lines it takes on `root`: broken at spaces where it is wider than the figure
/// (a study's partial reading notes a long why), so that no line runs off the image.
fn title_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    s: f64,
) -> Vec<String> {
    let (font, width) = (
        title_font(s),
        root.dim_in_pixel().0 as i32 - 2 * px(TITLE_SIDE, s),
    );
    let fits = |line: &str| {
        root.estimate_text_size(line, &font)
            .map_or(true, |(w, _)| w as i32 <= width)
    };
    wrap(title, fits)
}

/// `text` in lines that each `fits`, broken at spaces; a word wider than a line has its own.
fn wrap(text: &str, fits: impl Fn(&str) -> bool) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(line) if fits(&format!("{line} {word}")) => {
                line.push(' ');
                line.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// The title at the head of `root`, centred, in as many lines as it takes; the area below it,
/// for the plot.
fn title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    s: f64,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let lines = title_lines(root, title, s);
    let (top, plot) = root.split_vertically(px(TITLE_LINE * lines.len() as f64 + 12.0, s));
    let centre = top.dim_in_pixel().0 as i32 / 2;
    for (k, line) in lines.into_iter().enumerate() {
        let y = px(12.0 + TITLE_LINE * k as f64, s);
        top.draw(&Text::new(line, (centre, y), title_font(s)))?;
    }
    Ok(plot)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    max_points: usize,
    s: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (sx, sy) = (fig.x.scale, fig.y.scale);
    let points: Vec<Vec<(f64, f64)>> = fig
        .curves
        .iter()
        .map(|c| drawable(&c.points, sx, sy))
        .collect();
    let all = || points.iter().flatten();
    // x spans every sampled strain, even where y is NaN, so a run whose first
    // rows are undefined (b at the isotropic start) keeps its axis from ε1 = 0.
    let x_range = sx.range(all().map(|p| p.0));
    let y_range = sy.range(all().filter(|p| p.0.is_finite()).map(|p| p.1));
    let mut chart = ChartBuilder::on(root)
        .margin(px(18.0, s))
        .x_label_area_size(px(55.0, s))
        .y_label_area_size(px(80.0, s))
        .build_cartesian_2d(sx.coord(x_range.clone()), sy.coord(y_range.clone()))?;
    chart
        .configure_mesh()
        .x_desc(&fig.x.label)
        .y_desc(&fig.y.label)
        .label_style((FONT, 15.0 * s))
        .axis_desc_style((FONT, 19.0 * s))
        .max_light_lines(2)
        .light_line_style(RGBColor(238, 238, 238))
        .axis_style(BLACK.stroke_width(upx(1.0, s)))
        .draw()?;
    for (curve, points) in fig.curves.iter().zip(&points) {
        draw_curve(&mut chart, curve, points, max_points, s)?;
    }
    let placed: Vec<Vec<(f64, f64)>> = points
        .iter()
        .map(|c| c.iter().map(|p| (sx.place(p.0), sy.place(p.1))).collect())
        .collect();
    let x_placed = sx.place(x_range.start)..sx.place(x_range.end);
    let y_placed = sy.place(y_range.start)..sy.place(y_range.end);
    chart
        .configure_series_labels()
        .position(legend_corner(&placed, &x_placed, &y_placed))
        .label_font((FONT, 16.0 * s))
        .legend_area_size(px(30.0, s))
        .margin(px(5.0, s))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<AxisCoord, AxisCoord>>;
type DrawResult<T, DB> = Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Draws every finite segment of a curve (`points`, the curve's as the axes take them) and its
/// tags; only the first segment carries the legend entry, and a curve with no finite point still
/// gets one so the legend keeps the same layout for short runs.
fn draw_curve<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    curve: &Curve,
    points: &[(f64, f64)],
    max_points: usize,
    s: f64,
) -> DrawResult<(), DB> {
    let mut segments = finite_segments(points, max_points);
    if segments.is_empty() {
        segments.push(Vec::new());
    }
    let look = Look {
        style: curve.style,
        dash: curve.dash,
        marker: curve.marker,
        color: curve.color,
        s,
    };
    for (i, segment) in segments.into_iter().enumerate() {
        let anno = draw_segment(chart, look, segment)?;
        // A curve without a label (error bars beside their curve) has no legend entry.
        if i == 0 && !curve.label.is_empty() {
            anno.label(curve.label.clone())
                .legend(move |p| legend_mark(p, look));
        }
    }
    draw_tags(chart, curve, points, s)
}

/// How a curve's line and marks are drawn, at scale `s` (dpi / 100).
#[derive(Clone, Copy)]
struct Look {
    style: Style,
    dash: Dash,
    marker: Marker,
    color: RGBColor,
    s: f64,
}

/// The line's width (px at 100 dpi): the paper's 2, thinner between markers so they stand out.
fn line_width(style: Style, s: f64) -> u32 {
    if style == Style::Line {
        upx(2.0, s)
    } else {
        upx(1.0, s)
    }
}

/// One finite run of a curve, as its look says; returns the last series drawn, for the legend.
fn draw_segment<'a, 'b, DB: DrawingBackend + 'a>(
    chart: &'b mut Chart<'a, DB>,
    l: Look,
    segment: Vec<(f64, f64)>,
) -> DrawResult<&'b mut SeriesAnno<'a, DB>, DB> {
    match l.style {
        Style::Line => return draw_line(chart, l, segment),
        Style::MarkedLine => {
            draw_line(chart, l, segment.clone())?;
        }
        Style::Markers => {}
    }
    chart.draw_series(
        segment
            .into_iter()
            .map(move |p| marker_at(p, l.marker, l.color, l.s)),
    )
}

fn draw_line<'a, 'b, DB: DrawingBackend + 'a>(
    chart: &'b mut Chart<'a, DB>,
    l: Look,
    points: Vec<(f64, f64)>,
) -> DrawResult<&'b mut SeriesAnno<'a, DB>, DB> {
    let s = l.s;
    let line = l.color.stroke_width(line_width(l.style, s));
    match dash_gap(l.dash, s) {
        Some((dash, gap)) => chart.draw_series(DashedLineSeries::new(points, dash, gap, line)),
        None => chart.draw_series(LineSeries::new(points, line)),
    }
}

/// The lengths of a pattern's dashes and gaps at scale `s` (None: solid).
fn dash_gap(dash: Dash, s: f64) -> Option<(u32, u32)> {
    match dash {
        Dash::Solid => None,
        Dash::Dashed => Some((upx(9.0, s), upx(5.0, s))),
        Dash::Dotted => Some((upx(2.0, s), upx(4.0, s))),
    }
}

/// A marker at `p` (data or pixel coordinates), at scale `s`.
fn marker_at<DB: DrawingBackend, C: Clone + 'static>(
    p: C,
    marker: Marker,
    color: RGBColor,
    s: f64,
) -> DynElement<'static, DB, C> {
    let size = px(MARKER_SIZE as f64, s);
    match marker {
        Marker::Circle => Circle::new(p, size, color.filled()).into_dyn(),
        Marker::Cross => Cross::new(p, size, color.stroke_width(upx(2.0, s))).into_dyn(),
        Marker::Ring => Circle::new(p, size, color.stroke_width(upx(1.5, s))).into_dyn(),
        Marker::Triangle => {
            TriangleMarker::new(p, px(MARKER_SIZE as f64 + 1.0, s), color.filled()).into_dyn()
        }
    }
}

/// A curve's sample in the legend, at pixel `(x, y)`: its line, or its marker where it has one
/// (colour and shape tell the curves apart).
fn legend_mark<DB: DrawingBackend>(
    (x, y): (i32, i32),
    l: Look,
) -> DynElement<'static, DB, (i32, i32)> {
    let s = l.s;
    let line = l.color.stroke_width(line_width(l.style, s));
    let ends = vec![(x, y), (x + px(24.0, s), y)];
    match (l.style, dash_gap(l.dash, s)) {
        (Style::Line, Some((dash, gap))) => {
            DashedPathElement::new(ends, dash, gap, line).into_dyn()
        }
        (Style::Line, None) => PathElement::new(ends, line).into_dyn(),
        _ => marker_at((x + px(12.0, s), y), l.marker, l.color, s),
    }
}

/// Each tag just above right of its point, in the curve's colour, where the point is drawn.
fn draw_tags<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    curve: &Curve,
    points: &[(f64, f64)],
    s: f64,
) -> DrawResult<(), DB> {
    if curve.tags.is_empty() {
        return Ok(());
    }
    let font = TextStyle::from((FONT, 13.0 * s).into_font()).color(&curve.color);
    let tagged = points
        .iter()
        .zip(&curve.tags)
        .filter(|(p, _)| p.0.is_finite() && p.1.is_finite());
    let at = (px(MARKER_SIZE as f64 + 2.0, s), px(-17.0, s));
    chart.draw_series(
        tagged.map(|(&p, tag)| EmptyElement::at(p) + Text::new(tag.clone(), at, font.clone())),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_title_wider_than_the_figure_is_wrapped_to_it() {
        assert_eq!(
            wrap("ab cd ef g", |l: &str| l.len() <= 5),
            ["ab cd", "ef g"]
        );
        assert_eq!(
            wrap("abcdefgh ij", |l: &str| l.len() <= 5),
            ["abcdefgh", "ij"]
        );
        super::super::file::register_font().unwrap();
        let long = "q against p: drained CTC, constant volume (CV), q = M p (partial: 10 of 24 \
                    tasks finished, 1 failed; pending 3, 7, 9 and 11 more)";
        for s in [1.0, 1.5, 3.0] {
            let size = (super::upx(800.0, s), super::upx(600.0, s));
            let mut buf = vec![0u8; (size.0 * size.1 * 3) as usize];
            let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
            let lines = title_lines(&root, long, s);
            assert!(lines.len() >= 2, "{lines:?}");
            assert_eq!(lines.join(" "), long);
            for l in &lines {
                let (w, _) = root.estimate_text_size(l, &title_font(s)).unwrap();
                assert!(w < size.0, "{l}: {w} px of {}", size.0);
            }
            // A short title stays one line.
            assert_eq!(title_lines(&root, "e against p", s), ["e against p"]);
        }
    }

    #[test]
    fn legend_avoids_the_crowded_corner() {
        // An L along the left and bottom edges leaves only the upper right free.
        let l_shape: Vec<(f64, f64)> = (0..=10)
            .map(|i| (0.0, i as f64 / 10.0))
            .chain((0..=10).map(|i| (i as f64 / 10.0, 0.0)))
            .collect();
        let corner = legend_corner(&[l_shape], &(0.0..1.0), &(0.0..1.0));
        assert!(matches!(corner, SeriesLabelPosition::UpperRight));
        // A falling diagonal leaves the upper right and lower left equally free.
        let falling = vec![(0.0, 1.0), (1.0, 0.0)];
        let corner = legend_corner(&[falling], &(0.0..1.0), &(0.0..1.0));
        assert!(matches!(corner, SeriesLabelPosition::UpperRight));
        // A rising curve ending top right, sparse like a 3-row run, sends it up left.
        let rising = vec![(0.0, 0.3), (0.5, 0.6), (1.0, 1.0)];
        let flat = vec![(0.0, 0.0), (1.0, 0.0)];
        let corner = legend_corner(&[rising, flat], &(0.0..1.0), &(0.0..1.0));
        assert!(matches!(corner, SeriesLabelPosition::UpperLeft));
    }
}
