//! The paper's figures 2–12 and the micromechanical ones, 13–16, as PNG + SVG, both stress
//! paths on each (Fig. 13: one figure per path), drawn by `plot`.

use super::checks;
use super::plot::*;
use super::stats;
use crate::records::Series;
use anyhow::Result;
use plotters::prelude::*;
use std::path::Path;

/// Writes all figures into `out_dir`, the runs' curves labelled `labels` (CTC's, PSC's), each
/// with `decor`'s caption and resolution; returns the PNG file names in figure order.
pub fn write_figures(
    (ctc, psc): (&Series, &Series),
    labels: [&str; 2],
    decor: &Decor,
    out_dir: &Path,
) -> Result<Vec<String>> {
    let sides = [CTC.labelled(labels[0]), PSC.labelled(labels[1])];
    let mut names = Vec::new();
    for mut fig in figures(ctc, psc, &sides) {
        fig.decor = decor.clone();
        write_png_svg(out_dir, &fig)?;
        names.push(format!("{}.png", fig.stem));
    }
    Ok(names)
}

/// "ε₁ ≤ 5 %" of a figure drawn to ε1 = `limit` (a fraction), or to the strain the runs
/// reached where that is less.
fn strain_window(limit: f64, ctc: &Series, psc: &Series) -> String {
    let reached = [ctc, psc]
        .iter()
        .filter_map(|s| stats::finite_range(&s.eps1).map(|r| r.1))
        .fold(f64::NAN, f64::max);
    let shown = if reached < limit { reached } else { limit };
    format!("ε₁ ≤ {} %", format_number(100.0 * shown))
}

fn percent(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| x * 100.0).collect()
}

/// Figures whose x axis is ε1 (%) and that show one quantity per path.
fn per_path_figure(
    (stem, title, y_label): (&'static str, &'static str, &'static str),
    (ctc, psc): (&Series, &Series),
    sides: &[Side; 2],
    quantity: impl Fn(&Series) -> Vec<f64>,
) -> Figure<'static> {
    let curve = |side: &Side, s: &Series| {
        let points = zip_points(&percent(&s.eps1), &quantity(s));
        Curve::line(side.label.clone(), side.color, side.dashed, points)
    };
    Figure {
        stem,
        title: title.to_string(),
        x: Axis::linear("Axial strain ε₁ (%)"),
        y: Axis::linear(y_label),
        curves: vec![curve(&sides[0], ctc), curve(&sides[1], psc)],
        decor: Decor::default(),
    }
}

/// How the report draws each of its two runs: the label of its curves (its path's unless
/// `--label` says), colour and dash.
#[derive(Clone)]
struct Side {
    label: String,
    color: RGBColor,
    dashed: bool,
}

impl Side {
    fn labelled(&self, label: &str) -> Side {
        Side {
            label: label.to_string(),
            ..self.clone()
        }
    }
}

const CTC: Side = Side {
    label: String::new(),
    color: CTC_COLOR,
    dashed: false,
};

const PSC: Side = Side {
    label: String::new(),
    color: PSC_COLOR,
    dashed: true,
};

fn zip_points(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    x.iter().zip(y).map(|(&a, &b)| (a, b)).collect()
}

fn figures(ctc: &Series, psc: &Series, sides: &[Side; 2]) -> Vec<Figure<'static>> {
    let runs = (ctc, psc);
    vec![
        per_path_figure(
            (
                "fig02_stress_ratio",
                "Fig. 2  Stress ratio vs axial strain",
                "Stress ratio σ₁/σ₃ (–)",
            ),
            runs,
            sides,
            |s| s.ratio.clone(),
        ),
        strains_figure(ctc, psc, sides),
        per_path_figure(
            (
                "fig04_volumetric_strain",
                "Fig. 4  Volumetric strain (compression +)",
                "Volumetric strain εᵥ (%)",
            ),
            runs,
            sides,
            |s| percent(&s.epsv),
        ),
        per_path_figure(
            (
                "fig05_dilatancy_index",
                "Fig. 5  Dilatancy index DI = −dεᵥ/dε₁",
                "Dilatancy index DI (–)",
            ),
            runs,
            sides,
            |s| s.di.clone(),
        ),
        per_path_figure(
            (
                "fig06_b_value",
                "Fig. 6  b = (σ₂ − σ₃)/(σ₁ − σ₃)",
                "b value (–)",
            ),
            runs,
            sides,
            |s| s.b.clone(),
        ),
        per_path_figure(
            (
                "fig07_coordination_number",
                "Fig. 7  Coordination number",
                "Coordination number CN (–)",
            ),
            runs,
            sides,
            |s| s.cn.clone(),
        ),
        per_path_figure(
            (
                "fig08_sliding_fraction",
                "Fig. 8  Sliding contact fraction",
                "Sliding contacts (%)",
            ),
            runs,
            sides,
            |s| percent(&s.sliding_fraction),
        ),
        per_path_figure(
            (
                "fig09_fabric_ratio_all",
                "Fig. 9  Fabric ratio, all contacts",
                "Fabric ratio H₁₁/H₃₃ (–)",
            ),
            runs,
            sides,
            Series::fabric_ratio,
        ),
        per_path_figure(
            (
                "fig10_fabric_ratio_strong",
                "Fig. 10  Fabric ratio, strong contacts",
                "Strong-contact fabric ratio Hˢ₁₁/Hˢ₃₃ (–)",
            ),
            runs,
            sides,
            Series::strong_fabric_ratio,
        ),
        per_path_figure(
            (
                "fig11_fabric_ratio_weak",
                "Fig. 11  Fabric ratio, weak contacts",
                "Weak-contact fabric ratio Hʷ₁₁/Hʷ₃₃ (–)",
            ),
            runs,
            sides,
            Series::weak_fabric_ratio,
        ),
        macro_micro_figure(ctc, psc, sides),
        sff_figure("fig13_sff_ctc", ctc, &sides[0]),
        sff_figure("fig13_sff_psc", psc, &sides[1]),
        per_path_figure(
            (
                "fig14_weak_share",
                "Fig. 14  Weak contacts' share of the deviator (from ε₁ = 0.1 %)",
                "Weak share σ'ʷ : σ' / σ' : σ' (%)",
            ),
            runs,
            sides,
            weak_share_shown,
        ),
        pdf_figure(ctc, psc, sides),
        stress_dilatancy_figure(ctc, psc, sides),
    ]
}

/// Colours of the micromechanical figures' quantities (one figure per path).
const QUANTITY_COLORS: [RGBColor; 5] = [
    RGBColor(31, 90, 180),
    RGBColor(200, 40, 30),
    RGBColor(20, 140, 60),
    RGBColor(170, 60, 170),
    RGBColor(30, 30, 30),
];

/// Fig. 14 shows the weak share from ε1 = 0.1 % on: before, the deviator it divides by is
/// still near zero and the share of it noise (tens of % either way in the first rows).
const WEAK_SHARE_FROM_EPS1: f64 = 0.001;

/// The weak share of each row (%), NaN (not drawn) before `WEAK_SHARE_FROM_EPS1`.
fn weak_share_shown(s: &Series) -> Vec<f64> {
    s.eps1
        .iter()
        .zip(&s.weak_share)
        .map(|(e, w)| match e.abs() >= WEAK_SHARE_FROM_EPS1 {
            true => 100.0 * w,
            false => f64::NAN,
        })
        .collect()
}

/// The stress–force–fabric decomposition of one run (the explanation of Fig. 12): a_c, a_n,
/// a_t, the relation's q/p = (2/5)(a_c + a_n + (3/2) a_t) (dashed) and the measured q/p.
fn sff_figure(stem: &'static str, s: &Series, side: &Side) -> Figure<'static> {
    let x = percent(&s.eps1);
    let qp: Vec<f64> = (0..s.len())
        .map(|k| {
            let v = crate::measure::Invariants::of([s.s1[k], s.s2[k], s.s3[k]], [0.0; 3], 0.0);
            v.q / v.p
        })
        .collect();
    let quantities: [(&str, &[f64], bool); 5] = [
        ("a_c (contact normals)", &s.a_c, false),
        ("a_n (normal force)", &s.a_n, false),
        ("a_t (tangential force)", &s.a_t, false),
        ("(2/5)(a_c + a_n + 3/2 a_t)", &s.sff_qp, true),
        ("q/p measured", &qp, false),
    ];
    let curves = quantities
        .into_iter()
        .zip(QUANTITY_COLORS)
        .map(|((label, y, dashed), color)| {
            Curve::line(label.to_string(), color, dashed, zip_points(&x, y))
        })
        .collect();
    Figure {
        stem,
        title: format!("Fig. 13  Stress–force–fabric decomposition, {}", side.label),
        x: Axis::linear("Axial strain ε₁ (%)"),
        y: Axis::linear("Anisotropy, q/p (–)"),
        curves,
        decor: Decor::default(),
    }
}

/// The rows of `s` the pdf figure shows: the start, the peak of σI/σIII (the summary's rule) and
/// the last row at or before ε1 = 10 % (the paper's end), each with its label.
fn pdf_rows(s: &Series) -> Vec<(String, usize)> {
    let defined = |k: &usize| s.fn_pdf_00.get(*k).is_some_and(|v| v.is_finite());
    let at = crate::measure::Invariants::peak(super::paths::series_invariants(s)).eps1;
    let peak = s.eps1.iter().position(|e| *e == at);
    let end = (0..s.len()).rev().find(|&k| s.eps1[k] <= 0.1 + 1e-9);
    [("start", Some(0)), ("peak", peak), ("end", end)]
        .into_iter()
        .filter_map(|(name, k)| k.filter(defined).map(|k| (name, k)))
        .map(|(name, k)| {
            (
                format!("{name} (ε₁ = {} %)", format_number(100.0 * s.eps1[k])),
                k,
            )
        })
        .collect()
}

/// The pdf of fn/⟨fn⟩ of both paths at the start, the peak and the end (log scale: the
/// exponential tail of the strong forces is a straight line).
fn pdf_figure(ctc: &Series, psc: &Series, sides: &[Side; 2]) -> Figure<'static> {
    use crate::measure::micro::{PDF_BINS, PDF_BIN_WIDTH};
    let centres: Vec<f64> = (0..PDF_BINS)
        .map(|k| (k as f64 + 0.5) * PDF_BIN_WIDTH)
        .collect();
    let mut curves = Vec::new();
    for (side, s) in sides.iter().zip([ctc, psc]) {
        for ((label, k), color) in pdf_rows(s)
            .into_iter()
            .zip(QUANTITY_COLORS.into_iter().skip(2))
        {
            let points = zip_points(&centres, &s.pdf_at(k));
            curves.push(Curve::line(
                format!("{} {label}", side.label),
                color,
                side.dashed,
                points,
            ));
        }
    }
    Figure {
        stem: "fig15_normal_force_pdf",
        title: "Fig. 15  Normal-force distribution".to_string(),
        x: Axis::linear("fn/⟨fn⟩ (–)"),
        y: Axis::log("Probability density (–)"),
        curves,
        decor: Decor::default(),
    }
}

/// Rowe's stress–dilatancy: σ1/σ3 against D = 1 − dεv/dε1 for every row of each path, the
/// rows of each path's fit filled and the others open, with the line R = K D of the fit
/// (check abstract-rowe-k).
fn stress_dilatancy_figure(ctc: &Series, psc: &Series, sides: &[Side; 2]) -> Figure<'static> {
    let mut curves = Vec::new();
    for (side, s) in sides.iter().zip([ctc, psc]) {
        let d: Vec<f64> =
            s.di.iter()
                .map(|&di| crate::measure::dilatancy::rate(di))
                .collect();
        let points = zip_points(&d, &s.ratio);
        let fitted = checks::rowe_fit_rows(s);
        let (inside, outside): (Vec<_>, Vec<_>) = (0..points.len())
            .map(|k| (fitted.contains(&k), points[k]))
            .partition(|(used, _)| *used);
        let label = |what: &str| format!("{} {what}", side.label);
        curves.push(Curve::rings(
            label("rows"),
            side.color,
            outside.into_iter().map(|p| p.1).collect(),
        ));
        curves.push(Curve::markers(
            label("rows of the fit (post-peak, dilating)"),
            side.color,
            inside.into_iter().map(|p| p.1).collect(),
        ));
        if let (Some(fit), Some((lo, hi))) = (checks::rowe_fit(s), stats::finite_range(&d)) {
            let line = vec![(lo, fit.k * lo), (hi, fit.k * hi)];
            let label = format!("{} K = {:.3}", side.label, fit.k);
            curves.push(Curve::line(label, side.color, true, line));
        }
    }
    Figure {
        stem: "fig16_stress_dilatancy",
        title: "Fig. 16  Stress–dilatancy: σ₁/σ₃ = K D, fitted over the filled rows".to_string(),
        x: Axis::linear("D = 1 − dεᵥ/dε₁ (–)"),
        y: Axis::linear("Stress ratio σ₁/σ₃ (–)"),
        curves,
        decor: Decor::default(),
    }
}

/// Fig. 3: the three principal strains up to ε1 = 5 % (or the end of the runs), colour by
/// component, solid CTC and dashed PSC as on the other figures.
fn strains_figure(ctc: &Series, psc: &Series, sides: &[Side; 2]) -> Figure<'static> {
    const LIMIT: f64 = 0.05;
    let component_colors = [
        RGBColor(30, 30, 30),
        RGBColor(20, 140, 60),
        RGBColor(170, 60, 170),
    ];
    let mut curves = Vec::new();
    for (side, s) in sides.iter().zip([ctc, psc]) {
        let x = stats::select_by(&s.eps1, &s.eps1, |e| e <= LIMIT);
        let components = [("ε₁", &s.eps1), ("ε₂", &s.eps2), ("ε₃", &s.eps3)];
        for ((name, values), color) in components.into_iter().zip(component_colors) {
            let y = stats::select_by(&s.eps1, values, |e| e <= LIMIT);
            curves.push(Curve::line(
                format!("{} {name}", side.label),
                color,
                side.dashed,
                zip_points(&percent(&x), &percent(&y)),
            ));
        }
    }
    Figure {
        stem: "fig03_strains",
        title: format!(
            "Fig. 3  Principal strains ({})",
            strain_window(LIMIT, ctc, psc)
        ),
        x: Axis::linear("Axial strain ε₁ (%)"),
        y: Axis::linear("Strain (%)"),
        curves,
        decor: Decor::default(),
    }
}

/// Fig. 12: σ1/σ3 against Hs11/Hs33 up to ε1 = 1 % (or the end of the runs), with the pooled
/// fit that check (v) measures both paths against.
fn macro_micro_figure(ctc: &Series, psc: &Series, sides: &[Side; 2]) -> Figure<'static> {
    let mut curves: Vec<Curve> = sides
        .iter()
        .zip([ctc, psc])
        .map(|(side, s)| {
            let (x, y) = checks::macro_micro_points(s);
            let label = side.label.clone();
            Curve::line(label, side.color, side.dashed, zip_points(&x, &y))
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
        curves.push(Curve::line(
            "pooled fit (check v)".to_string(),
            FIT_COLOR,
            false,
            points,
        ));
    }
    Figure {
        stem: "fig12_ratio_vs_strong_fabric",
        title: format!(
            "Fig. 12  Stress ratio vs strong-contact fabric ({})",
            strain_window(checks::UNIQUE_FIT_TO_EPS1, ctc, psc)
        ),
        x: Axis::linear("Strong-contact fabric ratio Hˢ₁₁/Hˢ₃₃ (–)"),
        y: Axis::linear("Stress ratio σ₁/σ₃ (–)"),
        curves,
        decor: Decor::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::checks::tests::synthetic;
    use crate::report::plot::tests::png_size;

    fn assert_valid_figures(rows: usize) {
        let dir = std::env::temp_dir().join(format!(
            "triax-report-figures-{}-{rows}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let ctc = synthetic(rows, 0.1, false);
        let psc = synthetic(rows, 0.1, true);
        let names = write_figures((&ctc, &psc), ["CTC", "PSC"], &Decor::default(), &dir).unwrap();
        assert_eq!(names.len(), 16);
        assert!(names[0].starts_with("fig02_") && names[10].starts_with("fig12_"));
        assert!(names[15].starts_with("fig16_stress_dilatancy"));
        for name in &names {
            let png = std::fs::read(dir.join(name)).unwrap();
            assert_eq!(png_size(&png), Some((1200, 900)), "{name}: at 150 dpi");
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
        let dir = crate::output::scratch_dir("report-noisy");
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
        let decor = Decor::default();
        for name in write_figures((&runs[0], &runs[1]), ["CTC", "PSC"], &decor, &dir).unwrap() {
            for file in [name.clone(), name.replace(".png", ".svg")] {
                let size = std::fs::metadata(dir.join(&file)).unwrap().len();
                assert!(size <= FILE_BUDGET_BYTES, "{file}: {size} bytes");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The texts of an SVG, in order.
    pub(crate) fn svg_texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| t.split_once('>'))
            .filter_map(|(_, rest)| rest.split_once("</text>"))
            .map(|(text, _)| text.trim().to_string())
            .collect()
    }

    fn title(figs: &[Figure], stem: &str) -> String {
        figs.iter().find(|f| f.stem == stem).unwrap().title.clone()
    }

    #[test]
    fn titles_say_the_strain_the_runs_reached() {
        let sides = [CTC.labelled("CTC"), PSC.labelled("PSC")];
        let of = |end: f64| {
            figures(
                &synthetic(50, end, false),
                &synthetic(50, end, true),
                &sides,
            )
        };
        let short = of(0.02);
        assert_eq!(
            title(&short, "fig03_strains"),
            "Fig. 3  Principal strains (ε₁ ≤ 2 %)"
        );
        assert!(title(&short, "fig12_ratio_vs_strong_fabric").ends_with("(ε₁ ≤ 1 %)"));
        let long = of(0.12);
        assert_eq!(
            title(&long, "fig03_strains"),
            "Fig. 3  Principal strains (ε₁ ≤ 5 %)"
        );
        let tiny = of(0.002);
        assert!(title(&tiny, "fig12_ratio_vs_strong_fabric").ends_with("(ε₁ ≤ 0.2 %)"));
    }

    #[test]
    fn every_figure_is_titled_by_its_number() {
        let sides = [CTC.labelled("CTC"), PSC.labelled("PSC")];
        let (ctc, psc) = (synthetic(50, 0.02, false), synthetic(50, 0.02, true));
        for f in figures(&ctc, &psc, &sides) {
            let n: u32 = f.stem[3..5].parse().unwrap();
            let head = format!("Fig. {n}  ");
            assert!(f.title.starts_with(&head), "{}: {}", f.stem, f.title);
        }
    }

    #[test]
    fn fig14_leaves_out_the_first_rows_and_fig16_marks_the_rows_of_the_fit() {
        let sides = [CTC.labelled("CTC"), PSC.labelled("PSC")];
        // σ1/σ3 = K (1 + DI) on the synthetic DI's hump, as Rowe's fit takes it.
        let with_k = |k: f64, psc_like: bool| {
            let mut s = synthetic(101, 0.1, psc_like);
            s.ratio = s.di.iter().map(|d| k * (1.0 + d)).collect();
            s.ratio[0] = 1.0;
            s
        };
        let (ctc, psc) = (with_k(1.6, false), with_k(1.8, true));
        let shown = weak_share_shown(&ctc);
        for (k, e) in ctc.eps1.iter().enumerate() {
            assert_eq!(
                shown[k].is_nan(),
                *e < WEAK_SHARE_FROM_EPS1,
                "row {k} at ε1 {e}"
            );
        }
        assert!(shown.iter().filter(|v| v.is_finite()).count() > 90);
        let figs = figures(&ctc, &psc, &sides);
        let fig16 = figs.iter().find(|f| f.stem == "fig16_stress_dilatancy");
        // Per path: the open rows, the fit's filled rows, the fit's line.
        let curves = &fig16.unwrap().curves;
        for (k, s) in [&ctc, &psc].into_iter().enumerate() {
            let (open, filled) = (&curves[3 * k].points, &curves[3 * k + 1].points);
            let fit = checks::rowe_fit(s).unwrap();
            assert!(fit.rows > 3 && fit.rows < s.len(), "{fit:?}");
            assert_eq!((filled.len(), open.len()), (fit.rows, s.len() - fit.rows));
            // The fit starts at the peak: its row is a filled one.
            let from = s.eps1.iter().position(|e| *e == fit.from_eps1).unwrap();
            let d = crate::measure::dilatancy::rate(s.di[from]);
            assert!(
                filled.contains(&(d, s.ratio[from])),
                "the peak row is fitted"
            );
        }
    }

    #[test]
    fn the_pdf_legend_says_at_which_strain_each_curve_is() {
        let labels: Vec<String> = pdf_rows(&synthetic(101, 0.12, false))
            .into_iter()
            .map(|(label, _)| label)
            .collect();
        // The synthetic σ1/σ3 peaks at ε1 = 2 %; the paper's end is the last row at 10 %.
        assert_eq!(
            labels,
            [
                "start (ε₁ = 0 %)",
                "peak (ε₁ = 2.04 %)",
                "end (ε₁ = 9.96 %)"
            ]
        );
    }

    /// Where σ2 dips below σ3 the principal σI/σIII peaks away from the axes' σ1/σ3: the pdf's
    /// "peak" is the principal one, at the ε1 of the summary and the report's table.
    #[test]
    fn the_pdf_peak_is_the_runs_principal_peak() {
        let mut s = synthetic(101, 0.12, false);
        let k = s.eps1.iter().position(|e| *e >= 0.05).unwrap();
        s.s2[k] = 0.5 * s.s3[k];
        let want = format!("peak (ε₁ = {} %)", format_number(100.0 * s.eps1[k]));
        assert_eq!(pdf_rows(&s)[1].0, want);
    }

    #[test]
    fn labels_caption_and_ticks_read_as_they_should() {
        let dir = crate::output::scratch_dir("report-decor");
        // A short run: strains either side of zero, where a tick a hair below 0 read "-0.0".
        let (ctc, psc) = (synthetic(21, 0.002, false), synthetic(21, 0.002, true));
        let decor = Decor {
            caption: vec!["N = 1000 · σ3 = 100 kPa".to_string()],
            dpi: 100,
        };
        let names = write_figures((&ctc, &psc), ["dense", "loose"], &decor, &dir).unwrap();
        for name in &names {
            let png = std::fs::read(dir.join(name)).unwrap();
            assert_eq!(png_size(&png), Some((WIDTH, HEIGHT)), "{name} at 100 dpi");
            let svg = std::fs::read_to_string(dir.join(name.replace(".png", ".svg"))).unwrap();
            let texts = svg_texts(&svg);
            assert!(
                texts.iter().any(|t| t == "N = 1000 · σ3 = 100 kPa"),
                "{name}: {texts:?}"
            );
            // Every figure names its runs by their labels (fig13's one each, in its title).
            assert!(
                texts
                    .iter()
                    .any(|t| t.contains("dense") || t.contains("loose")),
                "{name}: {texts:?}"
            );
            assert!(
                !texts.iter().any(|t| t.contains("CTC")),
                "{name}: {texts:?}"
            );
            let minus_zero = |t: &str| {
                t.strip_prefix('-')
                    .is_some_and(|r| r.chars().all(|c| c == '0' || c == '.'))
            };
            assert!(!texts.iter().any(|t| minus_zero(t)), "{name}: {texts:?}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn figures_survive_all_nan_columns() {
        let dir = crate::output::scratch_dir("report-nan");
        let mut ctc = synthetic(5, 0.004, false);
        ctc.b = vec![f64::NAN; 5];
        ctc.hs33 = vec![0.0; 5];
        let psc = synthetic(5, 0.004, true);
        let decor = Decor::default();
        let n = write_figures((&ctc, &psc), ["CTC", "PSC"], &decor, &dir).unwrap();
        assert_eq!(n.len(), 16);
        // A series written before the micromechanical columns: they are empty.
        let old = Series {
            a_c: Vec::new(),
            fn_pdf_00: Vec::new(),
            ..psc.clone()
        };
        assert_eq!(
            write_figures((&ctc, &old), ["CTC", "PSC"], &decor, &dir)
                .unwrap()
                .len(),
            16
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
