//! Figures 2–12 and a paper-vs-ours report for the CTC/PSC comparison of
//! Sazzad & Suzuki, computed from the `series.csv` / `summary.json` of a CTC
//! and a PSC run directory.
//!
//! Why `plotters` (bitmap + SVG backends, `ab_glyph` text): it is pure Rust and
//! renders both PNG and SVG headlessly; with `ab_glyph` and the bundled DejaVu
//! Sans (`include_bytes!`) it needs no system fonts, fontconfig or display at run time.

mod checks;
mod compare;
mod figures;
pub use figures::{
    format_number, write_errorbars, write_xy, Axis, ErrorSeries, Scale, Style, XyCurve,
};
mod markdown;
mod series;
mod stats;

pub use crate::records::Series;
pub use checks::{Check, Comparison};
pub use compare::TableRow;
pub use series::{load_run, Run};

use anyhow::{bail, Context, Result};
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
}

#[derive(Clone, Debug, Serialize)]
pub struct RunInfo {
    pub path: String,
    pub dir: String,
    pub rows: usize,
    pub eps1_max: Option<f64>,
    pub backend: Option<String>,
    pub wall_seconds: Option<f64>,
}

impl RunInfo {
    fn of(run: &Run) -> Self {
        RunInfo {
            path: run.path.label().to_string(),
            dir: run.dir.display().to_string(),
            rows: run.series.len(),
            eps1_max: stats::finite_range(&run.series.eps1).map(|r| r.1),
            backend: run.summary.as_ref().map(|s| s.backend.clone()),
            wall_seconds: run.summary_value(|s| s.wall_seconds),
        }
    }
}

/// Reads the CTC and PSC run directories among `run_dirs` and writes the
/// figures (PNG + SVG), `report.md` and `report.json` into `out_dir`.
pub fn write_report(run_dirs: &[PathBuf], out_dir: &Path) -> Result<ReportSummary> {
    let (ctc, psc) = pick_runs(run_dirs)?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let figures = figures::write_figures(&ctc.series, &psc.series, out_dir)?;
    let table = compare::table(&ctc, &psc);
    let checks = checks::conclusion_checks(&ctc.series, &psc.series);
    let differences = compare::differences(&ctc, &psc, &table, &checks);
    let summary = ReportSummary {
        runs: vec![RunInfo::of(&ctc), RunInfo::of(&psc)],
        table,
        checks,
        differences,
        figures,
    };
    write_file(&out_dir.join("report.md"), &markdown::render(&summary))?;
    write_file(
        &out_dir.join("report.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(summary)
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    crate::output::write_atomic(path, text.as_bytes())
}

/// Exactly one CTC and one PSC run are needed: the whole report compares them.
fn pick_runs(run_dirs: &[PathBuf]) -> Result<(Run, Run)> {
    let mut ctc = None;
    let mut psc = None;
    for dir in run_dirs {
        let run = load_run(dir)?;
        let slot = if run.path == crate::records::Path::Ctc {
            &mut ctc
        } else if run.path == crate::records::Path::Psc {
            &mut psc
        } else {
            bail!(
                "the report compares CTC and PSC; {} is a {} run",
                dir.display(),
                run.path.label()
            );
        };
        if let Some(previous) = slot.replace(run) {
            bail!(
                "two {} runs given ({} and {})",
                previous.path,
                previous.dir.display(),
                dir.display()
            );
        }
    }
    match (ctc, psc) {
        (Some(c), Some(p)) => Ok((c, p)),
        (None, _) => bail!("no CTC run among the given directories"),
        (_, None) => bail!("no PSC run among the given directories"),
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
                ..crate::records::Summary::unknown(crate::records::Path::Ctc)
            }),
        );
        // No summary: identified by the directory name.
        write_run(&b, &synthetic(300, 0.12, true), None);
        let summary = write_report(&[b.clone(), a.clone()], &out).unwrap();
        assert_eq!(summary.runs[0].path, "CTC");
        assert_eq!(summary.runs[0].backend.as_deref(), Some("cpu"));
        assert_eq!(summary.runs[1].backend, None);
        assert!((summary.table[0].ours.unwrap() - 0.58).abs() < 1e-12);
        assert_eq!(summary.checks.len(), 9);
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(md.contains("](fig02_stress_ratio.png)") && md.contains("HOLDS"));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(json["checks"].as_array().unwrap().len(), 9);
        assert!(out.join("fig12_ratio_vs_strong_fabric.svg").exists());
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn needs_one_run_of_each_path() {
        let base = std::env::temp_dir().join(format!("triax-report-pick-{}", std::process::id()));
        let a = base.join("ctc1");
        let b = base.join("ctc2");
        write_run(&a, &synthetic(3, 0.01, false), None);
        write_run(&b, &synthetic(3, 0.01, false), None);
        assert!(pick_runs(std::slice::from_ref(&a)).is_err());
        assert!(pick_runs(&[a, b]).is_err());
        std::fs::remove_dir_all(&base).unwrap();
    }
}
