//! The run directory and the sample's sidecar: every file a run leaves for others to read, its
//! type, its writer and its reader. A run directory holds `identity.json` (`Identity`: what the
//! run is, written first), `config.toml`, `series.csv` (`Row`), `summary.json` (`Outcome`: a
//! `Summary` or a `Failure`) and, while a shear is under way, `shear.checkpoint` (whose progress
//! block is `ShearProgress`); a finished one-path shear keeps `end.checkpoint`, its state at its
//! last row (the same framing and progress block), which `triax shear --extend` goes on from; and for a `probes` program `probes/pK/` per probe (`probe_dir`);
//! a sample file has its `PrepareInfo` and its `Identity` beside it.
//! report/, the studies and `triax paper` read runs only through here.

pub mod identity;
mod prepare;
mod progress;
mod row;
mod seal;
mod stages;
mod summary;

pub use identity::{
    read_identity, write_identity, Difference, Engine, Extension, Identity, IDENTITY_FILE,
};
pub use prepare::{read_prepare_info, sidecar, write_prepare_info, PrepareInfo};
pub use progress::{HeldSums, PrepareProgress, ShearProgress, StageMark};
pub use row::{
    dilatancy_at, paper_columns_csv, read_rows, read_series, read_series_rows, series_csv, Column,
    Row, Series, SeriesWriter,
};
pub use stages::{probe_dir, read_probe, write_probe, ProbeSummary, StageSummary, PROBES_DIR};
pub(crate) use summary::nan_if_null;
pub use summary::{
    read_outcome, read_status, write_outcome, Failure, Headline, Held, MicroSummary, Outcome,
    Stationarity, Status, Summary,
};

/// Stress path of the shear phase: its names, labels and axes are `stress_path`.
pub use crate::stress_path::StressPath;

/// The files of a run directory.
pub const CONFIG_FILE: &str = "config.toml";
pub const SERIES_FILE: &str = "series.csv";
pub const SUMMARY_FILE: &str = "summary.json";
pub const CHECKPOINT_FILE: &str = "shear.checkpoint";
/// A finished shear's state at its last row, as the checkpoint a run going on would write there.
pub const END_CHECKPOINT_FILE: &str = "end.checkpoint";
pub const VTK_DIR: &str = "vtk";

/// Whether `dir` holds (some of) a shear run's files.
pub fn holds_run(dir: &std::path::Path) -> bool {
    [
        IDENTITY_FILE,
        CONFIG_FILE,
        SERIES_FILE,
        SUMMARY_FILE,
        CHECKPOINT_FILE,
        END_CHECKPOINT_FILE,
    ]
    .iter()
    .any(|f| dir.join(f).exists())
}

/// Remove the run in `dir`, in an order that a crash at any point leaves no mix of it and the run
/// that replaces it: its finished mark (summary.json) and checkpoint first, its identity last.
pub fn clear_run(dir: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    let gone = |p: std::path::PathBuf| match std::fs::remove_file(&p) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("cannot remove {}", p.display()))
        }
        _ => Ok(()),
    };
    for f in [
        SUMMARY_FILE,
        CHECKPOINT_FILE,
        END_CHECKPOINT_FILE,
        SERIES_FILE,
        CONFIG_FILE,
    ] {
        gone(dir.join(f))?;
    }
    for sub in [VTK_DIR, PROBES_DIR] {
        let sub = dir.join(sub);
        if sub.exists() {
            std::fs::remove_dir_all(&sub)
                .with_context(|| format!("cannot remove {}", sub.display()))?;
        }
    }
    gone(dir.join(IDENTITY_FILE))
}

/// The stress path of the run in `dir`: its summary's (`outcome`, as `read_outcome` read it),
/// else its identity's (a run still going, or stopped before its summary: identity.json is its
/// first file); None where neither names one.
pub fn read_path(
    dir: &std::path::Path,
    outcome: Option<&Outcome>,
) -> anyhow::Result<Option<StressPath>> {
    if let Some(p) = outcome.and_then(Outcome::path) {
        return Ok(Some(p));
    }
    Ok(read_identity(&dir.join(IDENTITY_FILE))?.and_then(|id| id.path))
}

/// The config a run was made with (its config.toml); None where the directory has none (a run
/// written by hand) or where it no longer reads (a run of an older triax whose keys have moved).
/// A config.toml that says other values than the run's identity.json records (edited after the
/// run) is bad input: the identity is what the run was made with.
pub fn read_config(dir: &std::path::Path) -> anyhow::Result<Option<crate::config::Config>> {
    use crate::error::{Class, ResultExt};
    let file = dir.join(CONFIG_FILE);
    let Some(cfg) = file
        .exists()
        .then(|| crate::config::Config::load(Some(&file), &[]).ok())
        .flatten()
    else {
        return Ok(None);
    };
    let Some(id) = read_identity(&dir.join(IDENTITY_FILE))? else {
        return Ok(Some(cfg));
    };
    let differences = id.config_differences(&cfg);
    if differences.is_empty() {
        return Ok(Some(cfg));
    }
    let said: Vec<String> = differences
        .iter()
        .map(|d| {
            format!(
                "{} = {} in config.toml, {} in {IDENTITY_FILE}",
                d.key, d.here, d.there
            )
        })
        .collect();
    Err(anyhow::anyhow!(
        "{} was changed after its run: {} ({IDENTITY_FILE}, written as the run started, records \
         what it was made with); restore config.toml, or run the run's command again with \
         --overwrite to make the run with the new values",
        file.display(),
        said.join("; ")
    ))
    .class(Class::BadInput)
}
