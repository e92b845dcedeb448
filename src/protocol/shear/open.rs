//! Opening a shear batch: each run from its sample or its checkpoint.

use super::{total_steps, RunState, ShearRun, ShearStart};
use crate::config::Config;
use crate::engine::{Batch, EngineSpec, State};
use crate::records::{ShearProgress, StressPath};
use anyhow::Result;

/// The batch of `runs` (each from its sample or its checkpoint) and the state of each run on it.
pub(super) fn open_batch<'a>(
    spec: &EngineSpec,
    runs: Vec<ShearRun<'a>>,
    phys: crate::engine::Physics,
    log: &dyn Fn(&str),
) -> Result<(Box<dyn Batch>, Vec<RunState<'a>>)> {
    let mut resumed = Vec::with_capacity(runs.len());
    let mut fresh = Vec::with_capacity(runs.len());
    let mut pending = Vec::with_capacity(runs.len());
    for run in runs {
        let ShearRun {
            cfg,
            start,
            path,
            progress,
            outputs,
        } = run;
        match start {
            ShearStart::Fresh(sample) => {
                fresh.push(Some(sample));
                resumed.push(None);
            }
            ShearStart::Resume(r) => {
                let (state, st) = *r;
                check_resumed(&st, path, cfg, log)?;
                fresh.push(None);
                resumed.push(Some((state, st)));
            }
        }
        pending.push((cfg, path, progress, outputs));
    }
    let states: Vec<&State> = fresh
        .iter()
        .zip(&resumed)
        .map(|(f, r)| f.unwrap_or_else(|| &r.as_ref().unwrap().0))
        .collect();
    let mut batch = spec.create_batch(&states, phys)?;
    let info = batch.info();
    let mut out = Vec::with_capacity(pending.len());
    for (s, ((cfg, path, progress, outputs), r)) in pending.into_iter().zip(&resumed).enumerate() {
        let progress_block = r.as_ref().map(|(_, st)| st.clone());
        let run = RunState::new(
            cfg,
            path,
            progress,
            outputs,
            states[s],
            progress_block,
            batch.as_mut(),
            s,
        )?;
        let shared = match batch.systems_in_engine() {
            1 => String::new(),
            k => format!(", one engine for {k} systems"),
        };
        log(&format!(
            "shear {}: {} spheres on {} ({}){shared}",
            run.name, run.reference.particles, info.backend, info.device
        ));
        out.push(run);
    }
    Ok((batch, out))
}

/// A checkpoint resumes the path it was written for (bad input otherwise).
pub fn check_resumed_path(st: &ShearProgress, path: StressPath) -> Result<()> {
    if st.path != path {
        return Err(crate::error::tag(
            anyhow::anyhow!(
                "the checkpoint is of a {} shear, not {}",
                st.path.name(),
                path.name()
            ),
            crate::error::Class::BadInput,
        ));
    }
    Ok(())
}

fn check_resumed(
    st: &ShearProgress,
    path: StressPath,
    cfg: &Config,
    log: &dyn Fn(&str),
) -> Result<()> {
    check_resumed_path(st, path)?;
    let of = match cfg.program {
        Some(_) => format!("in stage {}", st.mark.stage),
        None => format!("of {}", total_steps(cfg)),
    };
    log(&format!(
        "shear {}: resuming at step {} {of}",
        crate::protocol::program::run_name(cfg, path),
        st.step
    ));
    Ok(())
}
