//! The per-stage sections of a program run's summary (`Summary::stages`).

use crate::measure::Invariants;
use crate::stress_path::StressPath;

/// One stage of a program as run: what it was, where it ended and why.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageSummary {
    /// Counted from 1 over the expanded program (the series' `stage` column).
    pub stage: u64,
    /// Where it comes from in the config (`program.stage.2.stage.1`).
    pub origin: String,
    /// The pass of its group (from 1), none outside a group.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle: Option<u32>,
    pub path: StressPath,
    /// Its axes, as x1/x2/x3 controls.
    pub axes: String,
    /// Its stop condition, as text.
    pub until: String,
    /// Why it ended: "until met", "shear.max_axial_strain reached" (|ε1| at the program's
    /// limit), "program.max_steps reached" or "not reached" (a run stopped in it).
    pub stopped: String,
    /// Its rows (the first the row it began at, the previous stage's last) and steps.
    pub rows: usize,
    pub start_step: u64,
    pub end_step: u64,
    /// The state at its last row.
    pub end: Invariants,
    /// Its secant modulus Δq/Δε1 from its first row to its last (Pa; q signed along x1, see
    /// `protocol::program::Quantity::Q`): an unloading stage's unload–reload modulus.
    #[serde(default = "nan", deserialize_with = "super::nan_if_null")]
    pub secant_modulus: f64,
    /// Its secant shear modulus Δq/(3Δεq) (Pa).
    #[serde(default = "nan", deserialize_with = "super::nan_if_null")]
    pub shear_modulus: f64,
    /// K0 = (σ2 + σ3)/(2σ1) at its last row, of a stage whose lateral axes are held at zero
    /// strain (K0 compression); none otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k0: Option<f64>,
}

/// One strain probe of a `probes` program: its direction in the Rendulic plane and the strain
/// and stress increments it gave (σ3, ε3: the mean of the two lateral axes).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProbeSummary {
    /// θ: ε1 along cos θ, √2·ε3 along sin θ (degrees).
    pub direction_deg: f64,
    pub deps1: f64,
    pub deps3: f64,
    /// Pa.
    pub dsig1: f64,
    pub dsig3: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// The directory a program's probes run in, under its run directory `run`.
pub const PROBES_DIR: &str = "probes";

/// The run directory of probe `k` (from 1) of the run in `run`: `run/probes/pK`, holding its
/// series.csv, its summary.json (a `ProbeSummary`, written last: the probe is finished) and,
/// while it is under way, its shear.checkpoint.
pub fn probe_dir(run: &std::path::Path, k: usize) -> std::path::PathBuf {
    run.join(PROBES_DIR).join(format!("p{k}"))
}

/// The summary of the finished probe in `dir`, its seals checked as a run's summary's are; None
/// where it has not finished.
pub fn read_probe(dir: &std::path::Path) -> anyhow::Result<Option<ProbeSummary>> {
    use anyhow::Context;
    let Some(text) = super::summary::summary_text(dir)? else {
        return Ok(None);
    };
    super::seal::check_seals(dir, &text)?;
    let path = dir.join(super::SUMMARY_FILE);
    serde_json::from_str(&text)
        .map(Some)
        .with_context(|| format!("{} is no probe summary", path.display()))
}

/// Write the summary of the finished probe in `dir` (atomically: it marks the probe done),
/// sealed over its series.csv as a run's summary is (`seal::write_sealed`, the one writer).
pub fn write_probe(dir: &std::path::Path, probe: &ProbeSummary) -> anyhow::Result<()> {
    super::seal::write_sealed(dir, probe)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_probes_summary_is_sealed_as_a_runs_is() {
        // A probe's summary.json went out unsealed: an edited dsig1 read back as the probe's.
        let d = crate::output::scratch_dir("probe-seal");
        std::fs::write(d.join(super::super::SERIES_FILE), "step,eps1\n0,0\n").unwrap();
        let probe = ProbeSummary {
            direction_deg: 45.0,
            deps1: 1e-4,
            deps3: -2e-5,
            dsig1: 2.5e3,
            dsig3: 1.0e2,
        };
        write_probe(&d, &probe).unwrap();
        assert_eq!(read_probe(&d).unwrap(), Some(probe));
        let file = d.join(super::super::SUMMARY_FILE);
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.contains("\"series_digest\""), "{text}");
        std::fs::write(&file, text.replace("2500.0", "9500.0")).unwrap();
        let e = format!("{:#}", read_probe(&d).unwrap_err());
        assert!(e.contains("was changed after its run"), "{e}");
        // Its series is checked against it where it is read, as a run's.
        std::fs::write(&file, &text).unwrap();
        std::fs::write(d.join(super::super::SERIES_FILE), "step,eps1\n0,1\n").unwrap();
        let e = format!("{:#}", super::super::read_series(&d).unwrap_err());
        assert!(e.contains("is not the series"), "{e}");
        std::fs::remove_dir_all(&d).ok();
    }
}
