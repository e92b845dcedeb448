//! Loading one run directory (`series.csv` + `summary.json`, through `records`) for the report.

use crate::error::{Class, ResultExt};
use crate::records::{self, Outcome, Series, Summary};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// The report's readings of a series beyond its columns.
impl Series {
    /// Fabric anisotropy H11/H33 over all contacts.
    pub fn fabric_ratio(&self) -> Vec<f64> {
        elementwise_ratio(&self.h11, &self.h33)
    }

    /// Fabric anisotropy of the strong contacts, Hs11/Hs33.
    pub fn strong_fabric_ratio(&self) -> Vec<f64> {
        elementwise_ratio(&self.hs11, &self.hs33)
    }

    /// Fabric anisotropy of the weak contacts, Hw11/Hw33.
    pub fn weak_fabric_ratio(&self) -> Vec<f64> {
        elementwise_ratio(&self.hw11, &self.hw33)
    }
}

/// `a / b` per element; a zero denominator gives NaN so plots and checks skip it
/// instead of drawing an infinite spike.
pub fn elementwise_ratio(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| if y == 0.0 { f64::NAN } else { x / y })
        .collect()
}

/// One loaded run: its stress path, the label of its curves, the series, the summary of a
/// finished run and its config.
#[derive(Clone, Debug)]
pub struct Run {
    pub path: records::StressPath,
    /// Its curves' name in the figures: the path's label, a program's name
    /// (`program::run_name`), unless told (`triax report --label`).
    pub label: String,
    pub dir: PathBuf,
    pub series: Series,
    /// None for a run without a summary or a failed one.
    pub summary: Option<Summary>,
    /// None where the directory has no config.toml that reads (`records::read_config`).
    pub config: Option<crate::config::Config>,
}

impl Run {
    /// A number of the summary, if there is one and it is finite.
    pub fn summary_value(&self, value: fn(&Summary) -> f64) -> Option<f64> {
        self.summary.as_ref().map(value).filter(|v| v.is_finite())
    }
}

/// Reads `DIR/series.csv` and `DIR/summary.json`; the stress path is the one the run's records
/// name (`records::read_path`: its summary's, else its identity's). A missing summary is
/// tolerated: every value taken from it has a fallback computed from the series.
pub fn load_run(dir: &Path) -> Result<Run> {
    if !dir.is_dir() {
        return Err(anyhow::anyhow!(
            "{} is not a run directory: it does not exist (give the --out of a triax shear or a \
             run of triax paper)",
            dir.display()
        ))
        .class(Class::BadInput);
    }
    let outcome = records::read_outcome(dir)?;
    let path = records::read_path(dir, outcome.as_ref())?
        .with_context(|| not_a_run(dir))
        .class(Class::BadInput)?;
    let config = records::read_config(dir)?;
    // A program's run is named as its run was (`program k0`), not by its first stage's path.
    let label = match config.as_ref().filter(|c| c.program.is_some()) {
        Some(c) => crate::protocol::program::run_name(c, path),
        None => path.label().to_string(),
    };
    Ok(Run {
        path,
        label,
        dir: dir.to_path_buf(),
        series: records::read_series(dir)?,
        summary: outcome.as_ref().and_then(Outcome::summary).cloned(),
        config,
    })
}

/// Why `dir` is no run directory: none of its records names a stress path; where its
/// subdirectories are runs (the --out of `triax paper`, a study's runs/), they are named.
fn not_a_run(dir: &Path) -> String {
    let is_run = |d: &Path| {
        let outcome = records::read_outcome(d).ok().flatten();
        matches!(records::read_path(d, outcome.as_ref()), Ok(Some(_)))
    };
    // A study's runs are a level down, in runs/.
    let mut runs: Vec<PathBuf> = [dir.to_path_buf(), dir.join("runs")]
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flatten()
        .filter_map(|e| Some(e.ok()?.path()))
        .filter(|d| d.is_dir() && is_run(d))
        .collect();
    runs.sort();
    let (summary, identity) = (records::SUMMARY_FILE, records::IDENTITY_FILE);
    match runs.len() {
        0 => format!(
            "{} is not a run directory: neither a {summary} nor an {identity} there names a \
             stress path (give the --out of a triax shear, or a run of triax paper: OUT/ctc)",
            dir.display()
        ),
        n => {
            let named: Vec<String> = runs
                .iter()
                .take(4)
                .map(|r| r.display().to_string())
                .collect();
            let more = if n > 4 {
                format!(" and {} more", n - 4)
            } else {
                String::new()
            };
            format!(
                "{} is not a run directory but holds runs: give them, e.g. triax report {}{more}",
                dir.display(),
                named.join(" ")
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_of_runs_is_refused_naming_its_runs() {
        let dir = crate::output::scratch_dir("report-not-a-run");
        let bad = |d: &Path| format!("{:#}", load_run(d).unwrap_err());
        let engine = records::Engine {
            backend: "cpu".into(),
            device: "cpu".into(),
        };
        // A paper's --out (its ctc/ and psc/), and a study's (its runs/tNNNN/).
        for (name, path) in [
            ("psc", records::StressPath::Psc),
            ("ctc", records::StressPath::Ctc),
            ("study/runs/t0000", records::StressPath::Cv),
        ] {
            let run = dir.join(name);
            std::fs::create_dir_all(&run).unwrap();
            let cfg = crate::config::Config::default();
            let id = records::Identity::shear(&cfg, path, None, engine.clone());
            records::write_identity(&run.join(records::IDENTITY_FILE), &id).unwrap();
        }
        let e = bad(&dir);
        let (ctc, psc) = (dir.join("ctc"), dir.join("psc"));
        assert!(
            e.contains(&format!(
                "holds runs: give them, e.g. triax report {} {}",
                ctc.display(),
                psc.display()
            )),
            "{e}"
        );
        let study = dir.join("study");
        let e = bad(&study);
        let task = study.join("runs/t0000");
        assert!(
            e.contains(&format!("triax report {}", task.display())),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn fabric_ratios_per_row() {
        let s = Series {
            hs11: vec![0.15, 0.2],
            hs33: vec![0.15, 0.1],
            ..Series::default()
        };
        assert_eq!(s.strong_fabric_ratio(), vec![1.0, 2.0]);
    }

    #[test]
    fn a_run_without_a_summary_takes_its_path_from_its_identity_not_its_name() {
        let dir = crate::output::scratch_dir("series-psc");
        let cfg = crate::config::Config::default();
        let engine = records::Engine {
            backend: "cpu".into(),
            device: "cpu".into(),
        };
        let id = records::Identity::shear(&cfg, records::StressPath::Ctc, None, engine);
        records::write_identity(&dir.join(records::IDENTITY_FILE), &id).unwrap();
        // A directory named for PSC that holds a CTC run.
        assert_eq!(
            records::read_path(&dir, None).unwrap(),
            Some(records::StressPath::Ctc)
        );
        std::fs::remove_file(dir.join(records::IDENTITY_FILE)).unwrap();
        assert_eq!(records::read_path(&dir, None).unwrap(), None);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_directory_that_is_no_run_is_bad_input_naming_it() {
        use crate::error::class_of;
        let dir = crate::output::scratch_dir("series-none");
        // Exit 1 ("other") before: the user's argument is what is wrong.
        let Err(err) = load_run(&dir) else {
            panic!("an empty directory is no run")
        };
        assert_eq!(class_of(&err), Class::BadInput, "{err:#}");
        assert!(
            format!("{err:#}").contains("is not a run directory: neither a summary.json"),
            "{err:#}"
        );
        std::fs::remove_dir_all(&dir).ok();
        let Err(err) = load_run(&dir) else {
            panic!("a missing directory is no run")
        };
        assert_eq!(class_of(&err), Class::BadInput, "{err:#}");
        assert!(format!("{err:#}").contains("it does not exist"), "{err:#}");
    }

    #[test]
    fn zero_denominator_gives_nan() {
        let r = elementwise_ratio(&[1.0, 2.0], &[0.0, 4.0]);
        assert!(r[0].is_nan());
        assert_eq!(r[1], 0.5);
    }
}
