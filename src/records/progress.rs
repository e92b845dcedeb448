//! The progress blocks of checkpoints: with the engine state, everything a killed run needs to
//! go on exactly where it was.

use super::{read_rows, Row, StressPath};
use crate::cell::Cell;
use crate::engine::Sums;
use anyhow::Result;

/// Where a preparation stands at a restart boundary: a checkpoint's progress block.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrepareProgress {
    /// Steps done before the hold, of which in the quench.
    pub steps: u64,
    pub quench_steps: u64,
    /// Index of the current stage in `stage_list`; its length once the stages are done.
    pub stage: usize,
    /// The stage loop's state: cell held still, FIRE polish under way since this step.
    pub holding: bool,
    pub polish_from: Option<u64>,
    /// The newest readback, which the next decision is made on.
    pub sums: Sums,
    pub cell: Cell,
    pub wall_seconds: f64,
    /// Holds that found the packing moving so far (each followed by a new minimisation).
    #[serde(default)]
    pub holds_failed: u32,
    /// Stopped in the quench (at one of its restart boundaries), `steps` into it.
    #[serde(default)]
    pub quenching: bool,
}

/// What a shear has done when it reaches a restart boundary: the progress block of its
/// checkpoint. With the engine state it is everything the run needs to go on exactly.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ShearProgress {
    pub path: StressPath,
    /// Steps done.
    pub step: u64,
    /// Cell lengths (m), solid volume (m³), void ratio and coordination at the start of shear.
    pub length0: [f64; 3],
    pub solid_volume: f64,
    pub e0: f64,
    pub cn0: f64,
    /// Cell-length rates of the next interval (m/s) and the servo's integral terms.
    pub rate: [f64; 3],
    pub integral: [f64; 3],
    /// Every row so far as series.csv text (its numbers round-trip exactly, NaN included); the
    /// first `emitted` of them are in series.csv already.
    pub rows_csv: String,
    pub emitted: usize,
    /// Running servo-deviation and off-diagonal-stress statistics (see `Summary`).
    pub dev_sum: f64,
    pub dev_max: f64,
    pub dev_count: u64,
    pub offdiag: f64,
    /// Wall time of the shear so far (s).
    pub wall_seconds: f64,
    /// How closely the path's own constraints are held so far (see `Held`).
    #[serde(default)]
    pub held: HeldSums,
    /// The program stage under way and what its stop has seen (a run of one path: stage 1).
    #[serde(default)]
    pub mark: StageMark,
    /// The leg under way where a session's driver changed it (`Session::set_path` outside a
    /// program: the Python `Experiment`), which the resumed run goes on along; absent while the
    /// run is on its first path and in a program, whose stages say their legs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loading: Option<crate::protocol::paths::Loading>,
}

/// Where the program stage under way began and what its stop condition has seen so far: with
/// the stage's index this is all a resumed program needs to go on with the stage
/// (`protocol::program::Until::met`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageMark {
    /// The stage, counted from 1 over the expanded program.
    pub stage: u64,
    /// The step at which it began.
    pub start_step: u64,
    /// The largest value of its `past-peak` quantity so far and ε1 there (NaN: none yet).
    #[serde(deserialize_with = "super::nan_if_null")]
    pub peak: f64,
    #[serde(deserialize_with = "super::nan_if_null")]
    pub eps1_at_peak: f64,
    /// Every stage is done: the checkpoint is a `probes` program's shared state, which its
    /// probes branch from (absent from the checkpoints of a program under way).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub done: bool,
}

impl Default for StageMark {
    fn default() -> Self {
        StageMark::begin(1, 0)
    }
}

impl StageMark {
    /// Stage `stage` beginning at step `start_step`.
    pub fn begin(stage: u64, start_step: u64) -> Self {
        StageMark {
            stage,
            start_step,
            peak: f64::NAN,
            eps1_at_peak: f64::NAN,
            done: false,
        }
    }
}

/// Running sums of a path's constraint errors from |ε1| = `SERVO_MEASURED_FROM` on: |b − b_target|
/// where the path holds b, |p/p_target − 1| where it holds the mean stress, |εv| where it holds
/// the volume.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeldSums {
    pub b_error_sum: f64,
    pub b_count: u64,
    pub p_error_sum: f64,
    pub p_error_max: f64,
    pub p_count: u64,
    pub epsv_max: f64,
}

impl HeldSums {
    /// Add one reading's errors (None where the path does not hold that quantity or b is
    /// undefined).
    pub fn add(&mut self, b_error: Option<f64>, p_error: Option<f64>, epsv: Option<f64>) {
        if let Some(e) = b_error.filter(|e| e.is_finite()) {
            self.b_error_sum += e.abs();
            self.b_count += 1;
        }
        if let Some(e) = p_error {
            self.p_error_sum += e.abs();
            self.p_error_max = self.p_error_max.max(e.abs());
            self.p_count += 1;
        }
        if let Some(e) = epsv {
            self.epsv_max = self.epsv_max.max(e.abs());
        }
    }
}

impl ShearProgress {
    /// The rows of `rows_csv`.
    pub fn rows(&self) -> Result<Vec<Row>> {
        read_rows(self.rows_csv.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prepare_progress_reads_back_equal() {
        let p = PrepareProgress {
            steps: 20_000,
            quench_steps: 900,
            stage: 1,
            holding: true,
            polish_from: Some(19_000),
            sums: Sums {
                n_contacts: 3000,
                kinetic_energy: 1.0 / 3.0,
                ..Sums::default()
            },
            cell: Cell {
                length: [1.0, 2.0, 0.1 + 0.2],
            },
            wall_seconds: 2.5,
            holds_failed: 1,
            quenching: true,
        };
        let back: PrepareProgress =
            serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
    }
}
