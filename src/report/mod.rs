//! Figures 2–12 and a paper-vs-ours report for the CTC/PSC comparison of
//! Sazzad & Suzuki, computed from the `series.csv` / `summary.json` of a CTC
//! and a PSC run directory.
//!
//! Why `plotters` (bitmap + SVG backends, `ab_glyph` text): it is pure Rust and
//! renders both PNG and SVG headlessly; with `ab_glyph` and the bundled DejaVu
//! Sans (`include_bytes!`) it needs no system fonts, fontconfig or display at run time.

mod checks;
mod compare;
mod conditions;
mod figures;
mod plot;
pub use conditions::Conditions;
pub use plot::{
    format_number, write_errorbars, write_xy, Axis, Decor, ErrorSeries, Scale, Style, XyCurve,
    DEFAULT_DPI, DPI_RANGE,
};
mod markdown;
mod paths;
mod program;
mod series;
pub(crate) mod stats;

pub use crate::records::Series;
pub use checks::{Check, Comparison};
pub use compare::TableRow;
pub use paths::PathState;
pub use series::{load_run, Run};

use anyhow::Result;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What the report found, also written as `report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct ReportSummary {
    pub runs: Vec<RunInfo>,
    pub table: Vec<TableRow>,
    pub checks: Vec<Check>,
    /// "Where we differ" sentences, most basic (sample state) first.
    pub differences: Vec<String>,
    /// PNG file names in `out_dir`; each has an `.svg` twin.
    pub figures: Vec<String>,
    /// Each run's principal state at peak and end and the path's held errors: the report of
    /// any set of runs other than the paper's pair (empty for the pair).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub states: Vec<PathState>,
    /// What was run, the caption under every figure (`conditions::caption`).
    pub conditions: Vec<String>,
    /// Why the paper's checks are only indicative ("N = 1000 < 8000, ε1 = 2 % < 10 %"), where
    /// they are: fewer spheres than the paper's or a shear short of its 10 %.
    pub reduced: Option<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct RunInfo {
    /// The label of its curves.
    pub label: String,
    pub path: String,
    pub dir: String,
    pub rows: usize,
    pub eps1_max: Option<f64>,
    pub backend: Option<String>,
    pub wall_seconds: Option<f64>,
    pub conditions: Conditions,
}

impl RunInfo {
    fn of(run: &Run) -> Self {
        let conditions = Conditions::of(run);
        RunInfo {
            label: run.label.clone(),
            path: run.path.label().to_string(),
            dir: run.dir.display().to_string(),
            rows: run.series.len(),
            // The strain reached, extension (negative ε1) included.
            eps1_max: conditions.eps1_reached,
            backend: run.summary.as_ref().map(|s| s.backend.clone()),
            wall_seconds: run.summary_value(|s| s.wall_seconds),
            conditions,
        }
    }
}

/// How `triax report` draws its runs.
#[derive(Clone, Debug, Default)]
pub struct ReportOptions {
    /// The runs' curve labels in their order (`--label`); none: each run's path (or program),
    /// with its directory's name where two runs share it.
    pub labels: Vec<String>,
    /// The PNGs' resolution (`--dpi`, within `DPI_RANGE`); None: `DEFAULT_DPI`.
    pub dpi: Option<u32>,
}

/// Bad input (exit code 2) with `msg`.
fn bad(msg: String) -> anyhow::Error {
    crate::error::tag(anyhow::anyhow!(msg), crate::error::Class::BadInput)
}

/// Each run's label: `labels` in order where given (one per run), else its own (`load_run`:
/// its path's or its program's), with its directory's name where another run has the same.
fn label_runs(runs: &mut [Run], labels: &[String]) -> Result<()> {
    if !labels.is_empty() {
        if labels.len() != runs.len() {
            return Err(bad(format!(
                "--label given {} times for {} runs: give one per run, in the runs' order",
                labels.len(),
                runs.len()
            )));
        }
        for (r, l) in runs.iter_mut().zip(labels) {
            r.label = l.clone();
        }
        return Ok(());
    }
    let own: Vec<String> = runs.iter().map(|r| r.label.clone()).collect();
    for r in runs.iter_mut() {
        if own.iter().filter(|&l| *l == r.label).count() > 1 {
            let name = r.dir.file_name().map(|n| n.to_string_lossy().into_owned());
            r.label = format!("{} ({})", r.label, name.unwrap_or_default());
        }
    }
    Ok(())
}

fn decor_of(runs: &[&Run], dpi: Option<u32>) -> Result<Decor> {
    let dpi = dpi.unwrap_or(DEFAULT_DPI);
    if !DPI_RANGE.contains(&dpi) {
        return Err(bad(format!(
            "--dpi {dpi}: must be within {}–{} (default {DEFAULT_DPI}: 1200 × 900 px)",
            DPI_RANGE.start(),
            DPI_RANGE.end()
        )));
    }
    let labelled: Vec<(&Run, &str)> = runs.iter().map(|r| (*r, r.label.as_str())).collect();
    Ok(Decor {
        caption: conditions::caption(&labelled),
        dpi,
    })
}

/// The report of `run_dirs` into `out_dir` (figures as PNG + SVG, `report.md`, `report.json`):
/// for one CTC and one PSC run, the paper's (figures 2–12, the table, the nine checks); for any
/// other set of runs, the states along each path and its four figures (`paths`).
pub fn write_report(run_dirs: &[PathBuf], out_dir: &Path) -> Result<ReportSummary> {
    write_report_with(run_dirs, out_dir, &ReportOptions::default())
}

/// `write_report` with the runs' labels and the PNGs' resolution of `options`.
pub fn write_report_with(
    run_dirs: &[PathBuf],
    out_dir: &Path,
    options: &ReportOptions,
) -> Result<ReportSummary> {
    let mut runs: Vec<Run> = run_dirs
        .iter()
        .map(|d| load_run(d))
        .collect::<Result<_>>()?;
    label_runs(&mut runs, &options.labels)?;
    let decor = decor_of(&runs.iter().collect::<Vec<_>>(), options.dpi)?;
    // An output directory that cannot be written is bad input, found before any figure.
    crate::run::make_out_dir(out_dir)?;
    let (summary, md) = match paper_pair(&runs) {
        Some((ctc, psc)) => {
            let summary = paper_report(ctc, psc, &decor, out_dir)?;
            let md = markdown::render(&summary);
            (summary, md)
        }
        None => {
            let states: Vec<PathState> = runs.iter().map(PathState::of).collect();
            let mut figures = paths::write_figures(&runs, &decor, out_dir)?;
            figures.extend(program::write_figures(&runs, &decor, out_dir)?);
            let summary = ReportSummary {
                runs: runs.iter().map(RunInfo::of).collect(),
                table: Vec::new(),
                checks: Vec::new(),
                differences: Vec::new(),
                figures,
                states,
                conditions: decor.caption.clone(),
                reduced: None,
            };
            let tables = paths::markdown(&summary.states) + &program::markdown(&runs);
            let md = markdown::render_paths(&summary, &tables);
            (summary, md)
        }
    };
    write_file(&out_dir.join("report.md"), &md)?;
    write_file(
        &out_dir.join("report.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(summary)
}

fn paper_report(ctc: &Run, psc: &Run, decor: &Decor, out_dir: &Path) -> Result<ReportSummary> {
    let labels = [ctc.label.as_str(), psc.label.as_str()];
    let figures = figures::write_figures((&ctc.series, &psc.series), labels, decor, out_dir)?;
    let table = compare::table(ctc, psc);
    let checks = checks::conclusion_checks(&ctc.series, &psc.series);
    let reduced = conditions::reduced(&[ctc, psc]);
    let differences = compare::differences((ctc, psc), &table, &checks, reduced.as_deref());
    Ok(ReportSummary {
        runs: vec![RunInfo::of(ctc), RunInfo::of(psc)],
        table,
        checks,
        differences,
        figures,
        states: Vec::new(),
        conditions: decor.caption.clone(),
        reduced,
    })
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    crate::output::write_atomic(path, text.as_bytes())
}

/// The paper's pair: exactly one CTC and one PSC run (in either order).
fn paper_pair(runs: &[Run]) -> Option<(&Run, &Run)> {
    use crate::records::StressPath::{Ctc, Psc};
    match runs {
        [a, b] if a.path == Ctc && b.path == Psc => Some((a, b)),
        [a, b] if a.path == Psc && b.path == Ctc => Some((b, a)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use checks::tests::synthetic;
    use std::fmt::Write as _;

    const HEADER: &str = "step,time,eps1,eps2,eps3,epsv,s1,s2,s3,ratio,b,di,void_ratio,cn,n_contacts,sliding_fraction,h11,h22,h33,hs11,hs22,hs33,hw11,hw22,hw33,kinetic_energy,unbalanced";

    /// Writes a synthetic series as the simulator would, NaN included.
    fn write_run(dir: &Path, s: &Series, summary: Option<crate::records::Summary>) {
        std::fs::create_dir_all(dir).unwrap();
        let mut csv = format!("{HEADER}\n");
        for i in 0..s.len() {
            let s3 = 1e5;
            let s1 = s.ratio[i] * s3;
            writeln!(
                csv,
                "{i},{i},{},{},{},{},{s1},{},{s3},{},{},{},{},{},1000,{},{},0.33,{},{},0.15,{},{},0.18,{},0,0",
                s.eps1[i], s.eps2[i], s.eps3[i], s.epsv[i], s3, s.ratio[i], s.b[i], s.di[i],
                s.void_ratio[i], s.cn[i], s.sliding_fraction[i], s.h11[i], s.h33[i], s.hs11[i],
                s.hs33[i], s.hw11[i], s.hw33[i]
            )
            .unwrap();
        }
        std::fs::write(dir.join("series.csv"), csv).unwrap();
        if let Some(summary) = summary {
            let outcome = crate::records::Outcome::Ok(Box::new(summary));
            crate::records::write_outcome(dir, &outcome).unwrap();
        }
    }

    /// A run's identity.json naming its stress path: what a run without a summary (one still
    /// going, or stopped before it wrote one) has.
    fn write_identity(dir: &Path, path: crate::records::StressPath) {
        use crate::records;
        let engine = records::Engine {
            backend: "cpu".into(),
            device: "cpu".into(),
        };
        let id = records::Identity::shear(&crate::config::Config::default(), path, None, engine);
        records::write_identity(&dir.join(records::IDENTITY_FILE), &id).unwrap();
    }

    #[test]
    fn end_to_end_report_on_synthetic_runs() {
        let base = std::env::temp_dir().join(format!("triax-report-e2e-{}", std::process::id()));
        let (a, b, out) = (base.join("run_a"), base.join("psc_run"), base.join("out"));
        write_run(
            &a,
            &synthetic(400, 0.12, false),
            Some(crate::records::Summary {
                e0: 0.58,
                backend: "cpu".into(),
                ..crate::records::Summary::unknown(crate::records::StressPath::Ctc)
            }),
        );
        // No summary: its path is its identity's.
        write_run(&b, &synthetic(300, 0.12, true), None);
        write_identity(&b, crate::records::StressPath::Psc);
        let summary = write_report(&[b.clone(), a.clone()], &out).unwrap();
        assert_eq!(summary.runs[0].path, "CTC");
        assert_eq!(summary.runs[0].backend.as_deref(), Some("cpu"));
        assert_eq!(summary.runs[1].backend, None);
        assert!((summary.table[0].ours.unwrap() - 0.58).abs() < 1e-12);
        assert_eq!(summary.checks.len(), 12);
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(md.contains("](fig02_stress_ratio.png)") && md.contains("HOLDS"));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(json["checks"].as_array().unwrap().len(), 12);
        assert!(out.join("fig12_ratio_vs_strong_fabric.svg").exists());
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn runs_of_one_path_are_told_apart_and_labels_count_once_per_run() {
        let run = |dir: &str| Run {
            path: crate::records::StressPath::Ctc,
            label: "CTC".into(),
            dir: PathBuf::from("study").join(dir),
            series: synthetic(5, 0.01, false),
            summary: None,
            config: None,
        };
        let mut runs = vec![run("dense"), run("loose")];
        label_runs(&mut runs, &[]).unwrap();
        assert_eq!(
            (runs[0].label.as_str(), runs[1].label.as_str()),
            ("CTC (dense)", "CTC (loose)")
        );
        label_runs(&mut runs, &["a".into(), "b".into()]).unwrap();
        assert_eq!(runs[1].label, "b");
        let e = label_runs(&mut runs, &["a".into()]).unwrap_err();
        assert_eq!(crate::error::class_of(&e), crate::error::Class::BadInput);
        assert!(
            format!("{e:#}").contains("--label given 1 times for 2 runs"),
            "{e:#}"
        );
        let mut one = vec![run("x")];
        label_runs(&mut one, &[]).unwrap();
        assert_eq!(one[0].label, "CTC");
        for dpi in [10, 5000] {
            let e = decor_of(&[&one[0]], Some(dpi)).unwrap_err();
            assert_eq!(crate::error::class_of(&e), crate::error::Class::BadInput);
            assert!(format!("{e:#}").contains("--dpi"), "{e:#}");
        }
        assert_eq!(decor_of(&[&one[0]], None).unwrap().dpi, DEFAULT_DPI);
    }

    #[test]
    fn any_other_set_of_runs_gets_the_paths_report() {
        let base = std::env::temp_dir().join(format!("triax-report-paths-{}", std::process::id()));
        let (a, b, out) = (base.join("ctc1"), base.join("ctc2"), base.join("out"));
        write_run(&a, &synthetic(50, 0.05, false), None);
        write_run(&b, &synthetic(50, 0.05, false), None);
        write_identity(&a, crate::records::StressPath::Ctc);
        write_identity(&b, crate::records::StressPath::Ctc);
        let one = write_report(std::slice::from_ref(&a), &out).unwrap();
        assert!(one.checks.is_empty() && one.states.len() == 1);
        let two = write_report(&[a, b], &out).unwrap();
        assert_eq!(two.states.len(), 2);
        assert!(two.figures.contains(&"paths_pq.png".to_string()));
        assert!(two
            .figures
            .contains(&"paths_stress_dilatancy.png".to_string()));
        // The synthetic series peaks where its σ1/σ3 does: the state read from the rows.
        let peak = synthetic(50, 0.05, false)
            .ratio
            .iter()
            .cloned()
            .fold(0.0, f64::max);
        assert!((two.states[0].peak.ratio - peak).abs() < 1e-9);
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(md.contains("States along each path") && md.contains("](paths_b.png)"));
        std::fs::remove_dir_all(&base).unwrap();
    }
}
