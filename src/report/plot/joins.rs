//! Thick lines with round joins, in both formats. On a bitmap plotters fills a thick polyline as
//! one polygon whose corners are the offset lines' intersections; at a sharp turn (a noisy curve
//! doubling back) the inner corner lies far off the line and the PNG shows a false spike. Here
//! each segment is its own rectangle and each joint a disc of the line's width. An SVG polyline
//! is joined by the viewer, with SVG's default miter joins (spikes up to 4 widths long at such a
//! turn): each gets `stroke-linejoin="round"`, so that the SVG twin draws what the PNG does.
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};

/// `DB` drawing thick paths segment by segment with round joins; all else as `DB` does.
pub(super) struct RoundJoins<DB>(pub(super) DB);

type Drawn<DB> = Result<(), DrawingErrorKind<<DB as DrawingBackend>::ErrorType>>;

impl<DB: DrawingBackend> DrawingBackend for RoundJoins<DB> {
    type ErrorType = DB::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> Drawn<DB> {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> Drawn<DB> {
        self.0.present()
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> Drawn<DB> {
        self.0.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Drawn<DB> {
        self.0.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Drawn<DB> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Drawn<DB> {
        let width = style.stroke_width();
        if width <= 1 {
            return self.0.draw_path(path, style);
        }
        let points: Vec<BackendCoord> = path.into_iter().collect();
        for pair in points.windows(2).filter(|p| p[0] != p[1]) {
            self.0.draw_path(pair.iter().copied(), style)?;
        }
        // A disc as wide as the line at each joint (2r + 1 pixels across).
        let radius = width / 2;
        for &joint in points.iter().skip(1).take(points.len().saturating_sub(2)) {
            self.0.draw_circle(joint, radius, style, true)?;
        }
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Drawn<DB> {
        self.0.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Drawn<DB> {
        self.0.fill_polygon(vert, style)
    }

    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Drawn<DB> {
        self.0.draw_text(text, style, pos)
    }

    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.0.estimate_text_size(text, style)
    }

    fn blit_bitmap(&mut self, pos: BackendCoord, size: (u32, u32), src: &[u8]) -> Drawn<DB> {
        self.0.blit_bitmap(pos, size, src)
    }
}

/// `svg` (as plotters writes it) with every polyline's joins round.
pub(super) fn round_svg_joins(svg: &str) -> String {
    svg.replace("<polyline ", "<polyline stroke-linejoin=\"round\" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::prelude::*;

    /// A noisy curve as the PNG has it: short segments, each turning sharply back (px).
    fn zigzag() -> Vec<(i32, i32)> {
        (0..8).map(|k| (100 + 14 * (k % 2), 100 + k)).collect()
    }

    /// The pixels a 5 px line along `zigzag` paints, with and without round joins.
    fn painted(round: bool) -> Vec<(i32, i32)> {
        let size = (240u32, 160u32);
        let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
        {
            let bitmap = BitMapBackend::with_buffer(&mut buf, size);
            let path = PathElement::new(zigzag(), Color::stroke_width(&BLACK, 5));
            if round {
                RoundJoins(bitmap).into_drawing_area().draw(&path).unwrap();
            } else {
                bitmap.into_drawing_area().draw(&path).unwrap();
            }
        }
        (0..size.1 as i32)
            .flat_map(|y| (0..size.0 as i32).map(move |x| (x, y)))
            .filter(|&(x, y)| buf[3 * (y as usize * size.0 as usize + x as usize)] < 128)
            .collect()
    }

    /// The distance of `p` from the segment `a`–`b` (px).
    fn distance(p: (i32, i32), a: (f64, f64), b: (f64, f64)) -> f64 {
        let (px, py) = (p.0 as f64, p.1 as f64);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let t = (((px - a.0) * dx + (py - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        (px - a.0 - t * dx).hypot(py - a.1 - t * dy)
    }

    #[test]
    fn a_thick_line_that_doubles_back_paints_no_spike() {
        let line: Vec<(f64, f64)> = zigzag()
            .into_iter()
            .map(|(x, y)| (x as f64, y as f64))
            .collect();
        let off_line = |pixels: &[(i32, i32)]| {
            pixels
                .iter()
                .map(|&p| {
                    line.windows(2)
                        .map(|s| distance(p, s[0], s[1]))
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(0.0, f64::max)
        };
        let (round, miter) = (painted(true), painted(false));
        // The strip the zigzag sweeps, 14 px wide and 7 + 5 px high, is painted.
        assert!(
            round.len() > 14 * 10,
            "the line is drawn: {} px",
            round.len()
        );
        // Half the width, and a pixel for the rounding of the rectangles' corners.
        assert!(
            off_line(&round) <= 3.6,
            "{} px off the line",
            off_line(&round)
        );
        // plotters' own polygon reaches far off it at the sharp turns.
        assert!(off_line(&miter) > 10.0, "{} px off", off_line(&miter));
    }

    #[test]
    fn every_svg_polyline_is_joined_round() {
        let mut svg = String::new();
        {
            let backend = SVGBackend::with_string(&mut svg, (240, 160));
            let path = PathElement::new(zigzag(), Color::stroke_width(&BLACK, 5));
            backend.into_drawing_area().draw(&path).unwrap();
        }
        let lines = svg.matches("<polyline").count();
        assert!(lines > 0, "{svg}");
        assert!(
            !svg.contains("stroke-linejoin"),
            "plotters' own: the viewer's miter joins"
        );
        let round = round_svg_joins(&svg);
        assert_eq!(
            round
                .matches("<polyline stroke-linejoin=\"round\" ")
                .count(),
            lines
        );
    }
}
