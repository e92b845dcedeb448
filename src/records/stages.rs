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

/// The summary of the finished probe in `dir`; None where it has not finished.
pub fn read_probe(dir: &std::path::Path) -> anyhow::Result<Option<ProbeSummary>> {
    use anyhow::Context;
    let path = dir.join(super::SUMMARY_FILE);
    match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .with_context(|| format!("{} is no probe summary", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", path.display())),
    }
}

/// Write the summary of the finished probe in `dir` (atomically: it marks the probe done).
pub fn write_probe(dir: &std::path::Path, probe: &ProbeSummary) -> anyhow::Result<()> {
    crate::output::write_json(&dir.join(super::SUMMARY_FILE), probe)
}
