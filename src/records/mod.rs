//! The run directory and the sample's sidecar: every file a run leaves for others to read, its
//! type, its writer and its reader. A run directory holds `config.toml`, `series.csv` (`Row`),
//! `summary.json` (`Outcome`: a `Summary` or a `Failure`) and, while a shear is under way,
//! `shear.checkpoint` (whose progress block is `ShearProgress`); a sample file has its
//! `PrepareInfo` beside it. report/, the studies and `triax paper` read runs only through here.

mod prepare;
mod progress;
mod row;
mod summary;

pub use prepare::{read_prepare_info, sidecar, write_prepare_info, PrepareInfo};
pub use progress::{PrepareProgress, ShearProgress};
pub use row::{dilatancy_at, read_rows, read_series, series_csv, Row, Series, SeriesWriter};
pub use summary::{read_outcome, read_status, write_outcome, Failure, Outcome, Status, Summary};

crate::named! {
    /// Stress path of the shear phase (its control, axis by axis, is `protocol::paths`).
    pub enum Path("stress path") {
        /// Conventional triaxial compression: σ2 = σ3 = confining pressure.
        Ctc = "ctc",
        /// Plane-strain compression: ε2 = 0, σ3 = confining pressure.
        Psc = "psc",
    }
}

impl Path {
    /// How figures and reports write it.
    pub fn label(self) -> &'static str {
        match self {
            Path::Ctc => "CTC",
            Path::Psc => "PSC",
        }
    }
}

/// The files of a run directory.
pub const CONFIG_FILE: &str = "config.toml";
pub const SERIES_FILE: &str = "series.csv";
pub const SUMMARY_FILE: &str = "summary.json";
pub const CHECKPOINT_FILE: &str = "shear.checkpoint";
