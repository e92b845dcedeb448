//! Strain probes (`program.builtin = "probes"`): from one state, `program.directions` strain
//! increments of magnitude `program.probe_strain` in the Rendulic plane (ε1 along cos θ, √2·ε3
//! along sin θ, ε2 = ε3), each a session of its own from that same state; their stress
//! increments are the response envelope.
//!
//! A run with a checkpoint runs each probe as a branch of its own: in the run directory
//! `records::probe_dir` names (its series.csv, its summary, its own checkpoint while under way),
//! so that `--resume` keeps a finished probe, continues one under way from its checkpoint and
//! starts the others from the shared state (the run's checkpoint at its stages' end).

use crate::config::Config;
use crate::engine::{EngineSpec, State};
use crate::error::{Class, ResultExt};
use crate::protocol::paths::Loading;
use crate::protocol::program::{Bound, Quantity, Until};
use crate::protocol::{Session, ShearOutputs, ShearRun, ShearStart};
use crate::records::{self, ProbeSummary, Row, ShearProgress, StressPath};
use crate::stress_path::{Control, PathDefinition};
use anyhow::{Context, Result};
use std::path::Path;

/// A `probes` program's directions and strain per probe: `program.directions` (default 8) and
/// `program.probe_strain` (default 1e-4).
pub fn settings(p: &crate::config::program::ProgramConfig) -> (u32, f64) {
    (p.directions.unwrap_or(8), p.probe_strain.unwrap_or(1e-4))
}

/// The response of `state` to `directions` strain probes of `strain` (–) each, at
/// `shear.strain_per_step` along the probe: each probe a branch in `run_dir` (the run's
/// directory, see the module doc), or in process where the run has none.
pub fn probes(
    spec: &EngineSpec,
    cfg: &Config,
    state: &State,
    (directions, strain): (u32, f64),
    run_dir: Option<&Path>,
    log: &dyn Fn(&str),
) -> Result<Vec<ProbeSummary>> {
    let steps = (strain / cfg.shear.strain_per_step).round();
    let mut out = Vec::new();
    for k in 0..directions {
        let theta = 2.0 * std::f64::consts::PI * k as f64 / directions as f64;
        let loading = probe_loading(cfg, theta);
        let probe = match run_dir {
            None => increments(
                theta,
                &probe(
                    spec,
                    cfg,
                    ShearStart::Fresh(state),
                    loading,
                    steps,
                    (None, None),
                )?,
            ),
            Some(run) => branch(
                spec,
                cfg,
                state,
                (loading, steps, theta),
                &records::probe_dir(run, k as usize + 1),
                log,
            )?,
        };
        out.push(probe);
    }
    log(&format!(
        "probes: {directions} directions of {strain:e} from one state"
    ));
    Ok(out)
}

/// The loading of the probe along θ: ε1 along cos θ, ε2 = ε3 along sin θ/√2, at
/// `shear.strain_per_step` in all.
fn probe_loading(cfg: &Config, theta: f64) -> Loading {
    let rate = cfg.shear.strain_per_step;
    let d = [
        theta.cos(),
        theta.sin() / 2f64.sqrt(),
        theta.sin() / 2f64.sqrt(),
    ];
    let ctl = d.map(|x| {
        if x < 0.0 {
            Control::Extend
        } else {
            Control::Compress
        }
    });
    Loading {
        axes: PathDefinition {
            x1: ctl[0],
            x2: ctl[1],
            x3: ctl[2],
        },
        rate: d.map(|x| x.abs() * rate),
        confining: cfg.shear.confining_pressure,
        b: None,
        held: cfg.shear.confining_pressure,
    }
}

/// The increments of a probe along θ over its rows.
fn increments(theta: f64, rows: &[Row]) -> ProbeSummary {
    let (a, z) = (&rows[0], &rows[rows.len() - 1]);
    ProbeSummary {
        direction_deg: theta.to_degrees(),
        deps1: z.eps1 - a.eps1,
        deps3: 0.5 * (z.eps2 + z.eps3 - a.eps2 - a.eps3),
        dsig1: z.s1 - a.s1,
        dsig3: 0.5 * (z.s2 + z.s3 - a.s2 - a.s3),
    }
}

/// One probe as a branch in `dir`: its summary read back where it has finished; else run from
/// its checkpoint (where it has one) or from `state`, into its series.csv, and its summary
/// written.
fn branch(
    spec: &EngineSpec,
    cfg: &Config,
    state: &State,
    (loading, steps, theta): (Loading, f64, f64),
    dir: &Path,
    log: &dyn Fn(&str),
) -> Result<ProbeSummary> {
    if let Some(done) = records::read_probe(dir)? {
        log(&format!("probe {}: finished already, kept", dir.display()));
        return Ok(done);
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let ckpt = dir.join(records::CHECKPOINT_FILE);
    let resumed = ckpt.exists().then(|| resumed(&ckpt, cfg)).transpose()?;
    let mut series = records::SeriesWriter::create(&dir.join(records::SERIES_FILE))?;
    let start = match resumed {
        Some((s, progress)) => {
            log(&format!(
                "probe {}: continuing from its checkpoint at step {}",
                dir.display(),
                progress.step
            ));
            // series.csv again as it was at the checkpoint.
            for row in progress.rows()?.iter().take(progress.emitted) {
                series.row(row)?;
            }
            ShearStart::Resume(Box::new((s, progress)))
        }
        None => ShearStart::Fresh(state),
    };
    let mut sink = |row: &Row| series.row(row);
    let rows = probe(
        spec,
        cfg,
        start,
        loading,
        steps,
        (Some(&mut sink), Some(&ckpt)),
    )?;
    let summary = increments(theta, &rows);
    records::write_probe(dir, &summary)?;
    // The finished probe supersedes its checkpoint.
    std::fs::remove_file(&ckpt).ok();
    Ok(summary)
}

/// The checkpoint `ckpt` of a probe under way.
fn resumed(ckpt: &Path, cfg: &Config) -> Result<(State, ShearProgress)> {
    let c = crate::checkpoint::load(ckpt, "shear", cfg)?;
    let progress: ShearProgress = serde_json::from_str(&c.progress)
        .with_context(|| format!("checkpoint {} has a bad progress block", ckpt.display()))
        .class(Class::BadInput)?;
    Ok((c.state, progress))
}

/// Where a probe's rows and checkpoints go (none: nowhere).
type ProbeOutputs<'o> = (
    Option<&'o mut dyn FnMut(&Row) -> Result<()>>,
    Option<&'o Path>,
);

/// The rows of one probe along `loading` from `start`, `steps` steps long.
fn probe(
    spec: &EngineSpec,
    cfg: &Config,
    start: ShearStart,
    loading: Loading,
    steps: f64,
    (sink, checkpoint): ProbeOutputs,
) -> Result<Vec<Row>> {
    let mut none = |_: &Row| Ok(());
    let run = ShearRun::new(
        cfg,
        start,
        StressPath::Custom,
        ShearOutputs::rows(sink.unwrap_or(&mut none), checkpoint),
    );
    let mut s = Session::open(spec, vec![run], &|_| {})?;
    s.set_end(u64::MAX);
    s.set_path(loading, 1);
    s.advance(&Until::Reach {
        quantity: Quantity::Steps,
        bound: Bound::Above,
        value: steps,
    })?;
    Ok(s.finish(&|_| {})?.remove(0).rows)
}
