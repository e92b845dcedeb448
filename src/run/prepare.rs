//! A preparation into a sample file, with its checkpoint, lock and identity.

use super::{engine_of, lock_path_for, log, make_out_dir};
use crate::config::Config;
use crate::earlier::{self, Decision, Earlier, Found, Resume};
use crate::engine::{EngineSpec, State};
use crate::error::{Class, ResultExt};
use crate::lock::DirLock;
use crate::protocol;
use crate::records::{self, Identity, PrepareInfo, PrepareProgress};
use crate::{checkpoint, console, sample};
use anyhow::{Context, Result};
use std::path::Path;

/// Whether a difference in `key` makes another preparation: the shear's keys do not.
fn counts_for_a_preparation(key: &str) -> bool {
    !records::identity::shear_only(key)
}

/// Prepare a sample into `out` (and its sidecar), checkpointing to `OUT.checkpoint`, holding
/// the lock `OUT.lock` throughout, its identity (config and engine) in `OUT.identity.json`
/// before it starts. With `earlier.resume`, keep a finished sample of this identity or continue
/// its checkpoint (or start afresh where there is neither, so that a requeued job can always pass
/// `--resume`); a sample of another identity is refused unless `earlier.overwrite`.
pub fn prepare_to(
    cfg: &Config,
    spec: &EngineSpec,
    out: &Path,
    earlier: Earlier,
) -> Result<(sample::SampleFile, PrepareInfo)> {
    spec.preflight()?;
    // The engine first: no output is made for a run that has none.
    let new = Identity::preparation(cfg, engine_of(spec)?);
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        make_out_dir(dir)?;
    }
    crate::memory::check_here(cfg.sample.particles as u64)?;
    let lock = DirLock::file(&lock_path_for(out), "prepare")?;
    let Some(identity) = decide_sample(out, new, earlier)? else {
        let kept = (sample::load(out)?, records::read_prepare_info(out)?);
        lock.release();
        return Ok(kept);
    };
    let ckpt = checkpoint::path_for(out);
    let initial;
    let start = match prepare_checkpoint(&ckpt, cfg, earlier)? {
        Some(resumed) => protocol::Start::Resume(resumed),
        None => {
            initial = sample::generate(cfg);
            protocol::Start::Fresh(&initial)
        }
    };
    records::write_identity(&earlier::sample_identity_file(out), &identity)?;
    let bar = console::Progress::new();
    let tick = |t: &console::Tick| bar.tick(t);
    let prepared = protocol::prepare(cfg, spec, start, Some(&ckpt), &log, &tick);
    bar.finish();
    let (state, mut info) = prepared?;
    if identity.engines.len() > 1 {
        (info.backend, info.device) = identity.engines_text();
    }
    save_prepared(out, &state, &info, cfg)?;
    // Ended normally: the lock file beside the sample would only puzzle its reader.
    lock.release();
    let config = cfg.clone();
    Ok((sample::SampleFile { state, config }, info))
}

/// What becomes of the sample file `out` holds (`earlier::decide`): None where it is kept, else
/// the identity of the preparation to run (an earlier one's files removed where it is replaced).
fn decide_sample(out: &Path, new: Identity, earlier: Earlier) -> Result<Option<Identity>> {
    let found = Found::sample(out)?;
    Ok(
        match earlier::decide(&found, &new, earlier, &counts_for_a_preparation)? {
            Decision::Keep => {
                log(&format!(
                    "prepare: finished already, keeping {}",
                    out.display()
                ));
                None
            }
            Decision::Continue(id) => Some(id),
            Decision::Fresh { replace } => {
                if replace {
                    log(&match earlier.overwrite {
                        true => format!("prepare: replacing the sample {}", out.display()),
                        false => format!(
                            "prepare: {} is this same sample: preparing it again (--resume keeps it)",
                            out.display()
                        ),
                    });
                    let files = [
                        records::sidecar(out),
                        checkpoint::path_for(out),
                        earlier::sample_identity_file(out),
                    ];
                    for f in files {
                        std::fs::remove_file(f).ok();
                    }
                }
                Some(new)
            }
        },
    )
}

/// The preparation's checkpoint `ckpt` to resume from, where there is one.
fn prepare_checkpoint(
    ckpt: &Path,
    cfg: &Config,
    earlier: Earlier,
) -> Result<Option<Box<(State, PrepareProgress)>>> {
    if !ckpt.exists() {
        if earlier.resume != Resume::No {
            log(&format!(
                "--resume: no checkpoint {} to resume from; starting afresh",
                ckpt.display()
            ));
        }
        return Ok(None);
    }
    let c = checkpoint::load(ckpt, "prepare", cfg)?;
    let progress = serde_json::from_str(&c.progress)
        .with_context(|| {
            format!(
                "checkpoint {} has a bad progress block; delete it to start the run afresh",
                ckpt.display()
            )
        })
        .class(Class::BadInput)?;
    Ok(Some(Box::new((c.state, progress))))
}

/// The prepared sample into `out`, with its sidecar; its checkpoint goes.
fn save_prepared(out: &Path, state: &State, info: &PrepareInfo, cfg: &Config) -> Result<()> {
    crate::lock::check_held()?;
    sample::save(out, state, cfg)?;
    records::write_prepare_info(out, info)?;
    // The sample supersedes its checkpoint.
    std::fs::remove_file(checkpoint::path_for(out)).ok();
    log(&format!(
        "prepared: e0 = {:.4}, cn0 = {:.3}, σ = {:.2?} kPa, {} steps, {:.1} s -> {}",
        info.e0,
        info.cn0,
        info.stress.map(|s| s / 1e3),
        info.steps,
        info.wall_seconds,
        out.display()
    ));
    Ok(())
}
