//! `triax sweep`: speed against accuracy, a study of time steps and engines (`study::sweep`).

use super::common::Common;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use triax::engine::BackendChoice;
use triax::run::log;
use triax::study::{self, sweep};

const EXAMPLES: &str = "Examples:
  triax sweep --out out/sweep
  triax sweep --sample out/paper/sample.bin --dts 0.5,1,2 --backends cpu,gpu --out out/sweep";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct SweepArgs {
    /// Sample to shear (default: the committed 1000-sphere sample).
    #[arg(long, default_value = "tests/data/sample1000.bin")]
    sample: PathBuf,
    /// Time steps, comma-separated: a bare number is µs, or with a unit as in the config
    /// (2us, 2µs, 0.002ms, 2e-6s); the smallest is the reference.
    #[arg(long, value_delimiter = ',', default_value = "0.25,0.5,1,2,4,8", value_parser = time_step)]
    dts: Vec<f64>,
    /// Engines, comma-separated (the `--adapter` flag picks the GPU).
    #[arg(long, value_delimiter = ',', value_enum, default_value = "cpu")]
    backends: Vec<BackendChoice>,
    /// Axial strain of each run (a fraction, or a percentage: 0.3%).
    #[arg(long, default_value_t = 0.003, value_parser = super::common::fraction)]
    strain: f64,
    /// Output directory: sweep.csv, sweep.md, the two charts, and the study underneath
    /// (sweep.toml, study/).
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    #[command(flatten)]
    common: Common,
}

/// One of `--dts` in seconds: a bare number is µs (as it always was), a number with a time unit
/// is read as the config reads one (`config::units`).
fn time_step(text: &str) -> Result<f64, String> {
    use triax::config::units::{parse, Quantity};
    if let Ok(us) = text.trim().parse::<f64>() {
        return Ok(us * 1e-6);
    }
    parse(Quantity::Time, text).map_err(|e| {
        format!(
            "{e}: a time step is a bare number of µs or a number with a unit of time ({})",
            Quantity::Time.accepted()
        )
    })
}

impl SweepArgs {
    pub fn run(self) -> Result<()> {
        let (common, out) = (&self.common, &self.out);
        let dts = &self.dts;
        // One run at a time, so that the wall times compare (the jobs are given: no GPU check).
        // The children get the backend decided here (`--backend cpu|gpu`).
        let local = study::Local::new(Some(1), common.threads.count, &common.spec()?, false);
        let exe = std::env::current_exe()?;
        let runs = sweep::run(
            &self.sample,
            &common.sets,
            dts,
            &self.backends,
            self.strain,
            out,
            &local,
            &exe,
        )?;
        let sample_name = self.sample.display().to_string();
        let md = sweep::write_outputs(out, &sample_name, &runs, self.strain)?;
        print!("{md}");
        log(&format!(
            "sweep: wrote sweep.csv, sweep.md, speed_accuracy.png, precision.png to {} (the runs: {})",
            out.display(),
            out.join("study").display()
        ));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::time_step;

    #[test]
    fn a_time_step_is_bare_microseconds_or_a_time_with_its_unit() {
        assert_eq!(time_step("0.25"), Ok(0.25 * 1e-6));
        for t in ["2us", "2µs", "0.002ms", "2e-6s", "2000ns"] {
            let dt = time_step(t).unwrap();
            assert!((dt - 2e-6).abs() < 1e-18, "{t}: {dt}");
        }
        let e = time_step("2mm").unwrap_err();
        assert!(
            e.contains("mm is a unit of length") && e.contains("µs"),
            "{e}"
        );
    }
}
