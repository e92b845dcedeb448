//! `triax report`: figures and report.md from run directories.

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use triax::error::{Class, ResultExt};
use triax::lock;
use triax::records;

const EXAMPLES: &str = "Examples:
  triax report out/paper/ctc out/paper/psc
  triax report out/runs/a out/runs/b --out out/compare";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct ReportArgs {
    /// Run directories (one CTC and one PSC for the paper's report; any runs otherwise).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Where to write the figures and report (default: the parent of the first run directory).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The curves' label of each run, in the runs' order (repeat it, once per run; default:
    /// the path, with the directory's name where two runs share one).
    #[arg(long = "label", value_name = "TEXT")]
    labels: Vec<String>,
    /// The PNGs' resolution in dots per inch of an 8 × 6 in figure (SVGs are vector).
    #[arg(long, default_value_t = triax::report::DEFAULT_DPI)]
    dpi: u32,
    /// Also report runs that did not finish (interrupted, killed, still running or failed), as
    /// far as they got, instead of refusing them.
    #[arg(long)]
    partial: bool,
}

/// The runs of `dirs` that did not finish, each as `DIR (why, and how far it got)`, and whether
/// one of them failed (else each is resumable): an interrupted one, one with rows and no summary
/// (still running, said with its PID, or killed), a failed one. What cannot be read is left to the report to name.
fn unfinished(dirs: &[PathBuf]) -> (Vec<String>, bool) {
    let (mut out, mut failed) = (Vec::new(), false);
    for dir in dirs {
        let why = match records::read_outcome(dir) {
            Ok(Some(records::Outcome::Interrupted(_))) => "interrupted".to_string(),
            Ok(Some(records::Outcome::Failed(f))) => {
                failed = true;
                format!("failed: {}", f.error)
            }
            Ok(None) if dir.join(records::SERIES_FILE).exists() => match lock::holder_of(dir) {
                Some(holder) => format!("still running: pid {holder}"),
                None => "no summary.json and no process writing it: killed".to_string(),
            },
            _ => continue,
        };
        let reached = records::read_series(dir)
            .ok()
            .and_then(|s| s.eps1.last().copied())
            .map_or(String::new(), |e| format!(", at ε1 = {:.2} %", 100.0 * e));
        out.push(format!("{} ({why}{reached})", dir.display()));
    }
    (out, failed)
}

impl ReportArgs {
    pub fn run(self) -> Result<()> {
        let runs = &self.runs;
        let (unfinished, failed) = unfinished(runs);
        if !unfinished.is_empty() && !self.partial {
            // A failed run is the physical failure's to report (exit 4); the others resume (5).
            let class = if failed {
                Class::Physical
            } else {
                Class::Interrupted
            };
            return Err(anyhow::anyhow!(
                "{}: not finished, so its end, peak and figures would be those of a shorter run; \
                 finish it (an interrupted or killed run: its command again with --resume), or \
                 pass --partial to report it as far as it got",
                unfinished.join(", ")
            ))
            .class(class);
        }
        for u in &unfinished {
            println!("partial: {u}: reported as far as it got");
        }
        let options = triax::report::ReportOptions {
            labels: self.labels,
            dpi: Some(self.dpi),
        };
        let out = self.out.unwrap_or_else(|| match runs[0].parent() {
            // `triax report ctc`: its parent is the working directory, said as ".".
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        });
        let report = triax::report::write_report_with(runs, &out, &options)?;
        if let Some(why) = &report.reduced {
            println!(
                "reduced run: indicative ({why}): the paper's checks are for 8000 spheres to 10 %"
            );
        }
        for c in &report.checks {
            println!(
                "{}: {} ({})",
                if c.holds { "HOLDS" } else { "DOES NOT HOLD" },
                c.name,
                c.detail
            );
        }
        println!(
            "wrote {} figures and report.md to {}",
            report.figures.len(),
            out.display()
        );
        Ok(())
    }
}
