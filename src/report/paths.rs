//! The report of runs along any stress paths (`triax report` given anything but one CTC and
//! one PSC run): each run's principal state at its peak and end, how closely it held its path,
//! and four figures in invariants that read the same for every path — σI/σIII and εv against
//! the deviatoric strain εq, the stress path in q–p, and b against εq.

use super::plot::{write_xy_decorated, Axis, Decor, Style, XyCurve};
use super::series::Run;
use crate::measure::Invariants;
use crate::records::{Held, Series};
use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;

/// One run's line of the report (also in report.json).
#[derive(Clone, Debug, serde::Serialize)]
pub struct PathState {
    /// The run's label (its curves').
    pub label: String,
    pub path: String,
    pub dir: String,
    pub peak: Invariants,
    pub end: Invariants,
    pub held: Held,
    pub servo_mean_dev_pa: f64,
}

impl PathState {
    /// From the summary where there is one, else from the series' own rows.
    pub fn of(run: &Run) -> Self {
        let rows: Vec<Invariants> = invariants(run);
        let from_rows_peak = Invariants::peak(rows.iter().copied());
        let s = run.summary.as_ref();
        let pick = |v: Option<Invariants>, fallback: Invariants| {
            v.filter(|v| v.ratio.is_finite()).unwrap_or(fallback)
        };
        PathState {
            label: run.label.clone(),
            path: run.path.label().to_string(),
            dir: run.dir.display().to_string(),
            peak: pick(s.map(|s| s.peak), from_rows_peak),
            end: pick(s.map(|s| s.end), rows.last().copied().unwrap_or_default()),
            held: s.map(|s| s.held.clone()).unwrap_or_default(),
            servo_mean_dev_pa: s.map_or(f64::NAN, |s| s.servo_mean_dev_pa),
        }
    }
}

/// The invariants of every row of a run.
pub(super) fn invariants(run: &Run) -> Vec<Invariants> {
    series_invariants(&run.series)
}

/// The invariants of every row of a series.
pub(super) fn series_invariants(s: &Series) -> Vec<Invariants> {
    (0..s.eps1.len())
        .map(|k| {
            Invariants::of(
                [s.s1[k], s.s2[k], s.s3[k]],
                [s.eps1[k], s.eps2[k], s.eps3[k]],
                s.epsv[k],
            )
        })
        .collect()
}

/// The states table (markdown), any path.
pub fn markdown(states: &[PathState]) -> String {
    let mut md = String::from(
        "## States along each path\n\n\
         | run | peak σI/σIII | peak φ (°) | ε1 at peak (%) | b at peak | Lode θ at peak (°) \
         | p at peak (kPa) | q at peak (kPa) | end φ (°) | end εv (%) | end εq (%) \
         | held: mean \\|b − b_t\\| | mean \\|p/p_t − 1\\| | max \\|εv\\| |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let g = |v: f64| {
        if v.is_finite() {
            format!("{v:.2e}")
        } else {
            "–".into()
        }
    };
    for s in states {
        let (p, e) = (&s.peak, &s.end);
        let _ = writeln!(
            md,
            "| {} | {:.3} | {:.2} | {:.2} | {:.3} | {:.1} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} | {} | {} | {} |",
            s.label,
            p.ratio,
            p.phi_deg,
            100.0 * p.eps1,
            p.b,
            p.lode_deg,
            p.p / 1e3,
            p.q / 1e3,
            e.phi_deg,
            100.0 * e.epsv,
            100.0 * e.eps_q,
            g(s.held.b_mean_error),
            g(s.held.p_mean_error),
            g(s.held.epsv_max),
        );
    }
    md.push('\n');
    md
}

/// A figure against εq: its stem, its title, its y axis and the y of a state.
type AgainstEq = (
    &'static str,
    &'static str,
    &'static str,
    fn(&Invariants) -> f64,
);

/// The five any-path figures of `runs` (the four in invariants and the stress–dilatancy) into `out_dir`, with `decor`'s caption and resolution;
/// their PNG names.
pub fn write_figures(runs: &[Run], decor: &Decor, out_dir: &Path) -> Result<Vec<String>> {
    let all: Vec<(String, Vec<Invariants>)> = runs
        .iter()
        .map(|r| (r.label.clone(), invariants(r)))
        .collect();
    let curves = |f: &dyn Fn(&Invariants) -> (f64, f64)| -> Vec<XyCurve> {
        all.iter()
            .map(|(label, v)| XyCurve::new(label.clone(), Style::Line, v.iter().map(f).collect()))
            .collect()
    };
    let eq = Axis::linear("deviatoric strain εq (%)");
    let against_eq: [AgainstEq; 3] = [
        (
            "paths_ratio",
            "Principal stress ratio against deviatoric strain",
            "σI/σIII (–)",
            |v| v.ratio,
        ),
        (
            "paths_volume",
            "Volumetric strain against deviatoric strain (compression positive)",
            "εv (%)",
            |v| 100.0 * v.epsv,
        ),
        (
            "paths_b",
            "Intermediate stress ratio b of the principal stresses",
            "b (–)",
            |v| v.b,
        ),
    ];
    let mut names = Vec::new();
    for (stem, title, y, f) in against_eq {
        let c = curves(&|v| (100.0 * v.eps_q, f(v)));
        let axes = (&eq, &Axis::linear(y));
        names.push(write_xy_decorated(out_dir, (stem, title), axes, c, decor)?);
    }
    let p = Axis::linear("mean stress p (kPa)");
    let q = Axis::linear("deviator stress q (kPa)");
    let pq = ("paths_pq", "Stress paths in the q–p plane");
    let c = curves(&|v| (v.p / 1e3, v.q / 1e3));
    names.push(write_xy_decorated(out_dir, pq, (&p, &q), c, decor)?);
    names.push(stress_dilatancy(runs, decor, out_dir)?);
    Ok(names)
}

/// Rowe's stress–dilatancy of every run: σI/σIII against D = 1 − dεv/dε1 (ε1 the driven
/// axis), each with its K over the post-peak dilating rows in its label.
fn stress_dilatancy(runs: &[Run], decor: &Decor, out_dir: &Path) -> Result<String> {
    use crate::measure::dilatancy;
    let curves = runs
        .iter()
        .map(|r| {
            let s = &r.series;
            let ratio: Vec<f64> = invariants(r).iter().map(|v| v.ratio).collect();
            let k = dilatancy::rowe_fit(&s.eps1, &ratio, &s.di)
                .map_or_else(|| "K n/a".to_string(), |f| format!("K = {:.3}", f.k));
            let points =
                s.di.iter()
                    .zip(&ratio)
                    .map(|(&di, &r)| (dilatancy::rate(di), r))
                    .collect();
            XyCurve::new(format!("{} ({k})", r.label), Style::Markers, points)
        })
        .collect();
    let stem = "paths_stress_dilatancy";
    let axes = (
        &Axis::linear("D = 1 − dεv/dε1 (–)"),
        &Axis::linear("σI/σIII (–)"),
    );
    let title = "Stress–dilatancy: σI/σIII against D (K over the post-peak dilating rows)";
    write_xy_decorated(out_dir, (stem, title), axes, curves, decor)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every column says where along the path it is read: "b", "p (kPa)" alone beside "end φ"
    /// left a referee to guess that they are the peak's.
    #[test]
    fn the_states_table_says_where_each_column_is_read() {
        let md = markdown(&[]);
        let header = md.lines().find(|l| l.starts_with("| run")).unwrap();
        let cells: Vec<&str> = header.split(" | ").map(str::trim).collect();
        for cell in &cells[1..11] {
            assert!(
                cell.contains("peak") || cell.contains("end"),
                "{cell}: {header}"
            );
        }
        assert_eq!(
            md.lines().nth(3).unwrap().matches("---").count(),
            cells.len()
        );
    }
}
