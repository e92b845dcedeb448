//! The work of the commands on files: output directories, a preparation into a sample file and
//! a shear into a run directory, each with its checkpoints and `--resume` (the console they
//! write to is `console`). The commands (`cli/` of the binary) and the study runner call these:
//! `prepare` (a sample file), `shear` (run directories), `paper` (the paper's sample and shears).

mod extend;
mod finished;
mod paper;
mod prepare;
mod shear;

use crate::config::Config;
pub use crate::earlier::{Earlier, Resume};
use crate::engine::EngineSpec;
use crate::error::{Class, ResultExt};
use crate::{records, sample};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

pub use crate::console::log;
pub use extend::max_strain_only;
pub use finished::servo_text;
pub use paper::{paper, paper_sample, shear_both, Paper, PaperSample, PAPER_PATHS, PAPER_SAMPLE};
pub use prepare::prepare_to;
pub use shear::{
    shear_checkpoint, shear_config, shear_driven_to, shear_path, shear_runs_to, RunTarget,
    ShearConfig, VtkArgs,
};

/// Create an output directory and check it can be written, before any work is done: an unwritable
/// one is bad input (exit code 2), not a failure after an hour of computing.
pub fn make_out_dir(dir: &Path) -> Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    // A probe of its own: neighbours (a study's preparations) check one directory at once.
    static PROBES: AtomicU64 = AtomicU64::new(0);
    let n = PROBES.fetch_add(1, Ordering::Relaxed);
    let probe = dir.join(format!(".triax-write-test.{}.{n}", std::process::id()));
    std::fs::create_dir_all(dir)
        .and_then(|_| std::fs::write(&probe, b""))
        .and_then(|_| std::fs::remove_file(&probe))
        .with_context(|| format!("output directory {} cannot be written", dir.display()))
        .class(Class::BadInput)
}

/// The lock file of a preparation into the sample file `out`: `OUT.lock`.
pub(crate) fn lock_path_for(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".lock");
    PathBuf::from(s)
}

/// The engine `spec` runs on, as a run's identity records it.
pub fn engine_of(spec: &EngineSpec) -> Result<records::Engine> {
    Ok(records::Engine {
        backend: spec.backend.to_string(),
        device: spec.device()?,
    })
}

/// The config a shear of `sample` runs with, and its config.toml and identity record: `cfg` with
/// the `[sample]` and `[prepare]` sections of the sample itself (its sphere count its state's),
/// said where they differ from `cfg`'s. The one place this is decided: a caller builds it once
/// and passes it on (a config it made passes through unchanged, so `shear_runs_to` can apply it
/// to whatever a library caller hands it).
pub fn effective_config(cfg: &Config, sample: &sample::SampleFile) -> Result<Config> {
    // A config that already has the sample's sections was validated with them (and a caller that
    // skipped validation, a test's hand-set rate, keeps its values).
    let counted = crate::config::SampleConfig {
        particles: sample.state.len(),
        ..sample.config.sample.clone()
    };
    let same = (cfg.sample == sample.config.sample || cfg.sample == counted)
        && cfg.prepare == sample.config.prepare;
    let mut c = if same {
        cfg.clone()
    } else {
        let (c, differ) = cfg.with_sample_of(&sample.config)?;
        if !differ.is_empty() {
            log(&sections_note(cfg, &sample.config, &differ));
        }
        c
    };
    // A tiled or hand-made sample's count is its state's, whatever its embedded config says.
    c.sample.particles = sample.state.len();
    Ok(c)
}

/// The note of a shear whose config's `differ` sections (`sample`, `prepare`) are not its
/// sample's: which keys, both values (a config file without a `[sample]` has the defaults: 8000
/// spheres), and that the sample's own are taken.
fn sections_note(cfg: &Config, sample: &Config, differ: &[&str]) -> String {
    const NAMED: usize = 3;
    let keys: Vec<String> = records::identity::differences_of(cfg, sample)
        .into_iter()
        .filter(|d| differ.iter().any(|s| d.key.starts_with(&format!("{s}."))))
        .map(|d| {
            // A key the TOML leaves out (its default: 0, none) reads as the default.
            let v = |v: String| {
                if v.starts_with('(') {
                    "default".into()
                } else {
                    v
                }
            };
            format!("{} {} (the config's {})", d.key, v(d.here), v(d.there))
        })
        .collect();
    let more = match keys.len().saturating_sub(NAMED) {
        0 => String::new(),
        n => format!(" and {n} more"),
    };
    format!(
        "note: the run takes its sample's own [{}] (they made the sample), not the config's: {}{more}",
        differ.join("] and ["),
        keys.iter().take(NAMED).cloned().collect::<Vec<_>>().join(", ")
    )
}

/// Say `cfg`'s warnings (`Config::warnings`), each line beginning with `who` ("" or "task 3: ").
pub fn log_warnings(who: &str, cfg: &Config) {
    for w in cfg.warnings() {
        log(&format!("{who}warning: {w}"));
    }
}

/// Warn where the shear's confining pressure is far from `sample_pressure`, the pressure its
/// sample was prepared at.
pub fn log_pressure_warning(who: &str, cfg: &Config, sample_pressure: f64) {
    if let Some(w) = crate::config::pressure_warning(cfg, sample_pressure) {
        log(&format!("{who}warning: {w}"));
    }
}

/// Warn where the shear of `cfg` is far from what made its sample (`sample`, its own config):
/// another confining pressure (`log_pressure_warning`), another contact law
/// (`config::law_warning`).
pub fn log_sample_warnings(who: &str, cfg: &Config, sample: &Config) {
    log_pressure_warning(who, cfg, sample.prepare.pressure);
    if let Some(w) = crate::config::law_warning(cfg, sample) {
        log(&format!("{who}warning: {w}"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shears_note_names_the_keys_its_config_has_apart_from_the_samples() {
        let mut sample = Config::default();
        sample.sample.particles = 1000;
        sample.prepare.friction = 0.01;
        let note = sections_note(&Config::default(), &sample, &["sample", "prepare"]);
        assert!(
            note.starts_with(
                "note: the run takes its sample's own [sample] and [prepare] (they made the \
                 sample), not the config's: "
            ) && note.contains("sample.particles 1000 (the config's 8000)")
                && note.contains("prepare.friction 0.01 (the config's default)"),
            "{note}"
        );
    }

    #[test]
    fn neighbours_check_one_output_directory_at_once() {
        let dir = std::env::temp_dir().join(format!("triax-outdir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let ok = std::thread::scope(|s| {
            let hs: Vec<_> = (0..8)
                .map(|_| s.spawn(|| (0..50).all(|_| make_out_dir(&dir).is_ok())))
                .collect();
            hs.into_iter().all(|h| h.join().unwrap())
        });
        assert!(ok, "a shared probe file made a neighbour's check fail");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "no probe left");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
