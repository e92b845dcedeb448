//! The work of the commands on files: the console (log lines and progress bars), output
//! directories, a preparation into a sample file and a shear into a run directory, each with its
//! checkpoints and `--resume`. `main.rs` only parses and dispatches to these (and the study runner
//! reuses them).

use crate::config::Config;
use crate::engine::{Backend, EngineSpec, State};
use crate::error::{class_of, Class, ResultExt};
use crate::lock::DirLock;
use crate::protocol::{self, PrepareInfo, ShearProgress, ShearStart, Summary};
use crate::{checkpoint, output, records, sample, vtk};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// All progress bars share one terminal area, so CTC and PSC running side by side do not fight.
fn bars() -> &'static indicatif::MultiProgress {
    static BARS: std::sync::OnceLock<indicatif::MultiProgress> = std::sync::OnceLock::new();
    BARS.get_or_init(indicatif::MultiProgress::new)
}

/// A progress line on stderr, `[triax] ...`, above any progress bars.
pub fn log(msg: &str) {
    bars().suspend(|| eprintln!("[triax] {msg}"));
}

fn progress_bar(label: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(1000);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:40}] {percent}% eta {eta}")
            .unwrap()
            .progress_chars("=> "),
    );
    pb.set_prefix(label.to_string());
    bars().add(pb)
}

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

/// Prepare a sample into `out` (and its sidecar), checkpointing to `OUT.checkpoint`, holding
/// the lock `OUT.lock` throughout; with `resume`, continue from that checkpoint (or start afresh
/// where there is none, so that a requeued job can always pass `--resume`).
pub fn prepare_to(
    cfg: &Config,
    spec: &EngineSpec,
    out: &Path,
    resume: bool,
) -> Result<(sample::SampleFile, PrepareInfo)> {
    spec.preflight()?;
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        make_out_dir(dir)?;
    }
    crate::memory::check_here(cfg.sample.particles as u64)?;
    let _lock = DirLock::file(&lock_path_for(out), "prepare")?;
    let ckpt = checkpoint::path_for(out);
    let initial;
    let start = if resume && ckpt.exists() {
        let c = checkpoint::load(&ckpt, "prepare", cfg)?;
        let progress = serde_json::from_str(&c.progress)
            .with_context(|| {
                format!(
                    "checkpoint {} has a bad progress block; delete it to start the run afresh",
                    ckpt.display()
                )
            })
            .class(Class::BadInput)?;
        protocol::Start::Resume(Box::new((c.state, progress)))
    } else {
        if resume {
            log(&format!(
                "--resume: no checkpoint {} to resume from; starting afresh",
                ckpt.display()
            ));
        }
        initial = sample::generate(cfg);
        protocol::Start::Fresh(&initial)
    };
    let (state, info) = protocol::prepare(cfg, spec, start, Some(&ckpt), &log)?;
    sample::save(out, &state, cfg)?;
    records::write_prepare_info(out, &info)?;
    // The sample supersedes its checkpoint.
    std::fs::remove_file(&ckpt).ok();
    log(&format!(
        "prepared: e0 = {:.4}, cn0 = {:.3}, σ = {:.2?} kPa, {} steps, {:.1} s -> {}",
        info.e0,
        info.cn0,
        info.stress.map(|s| s / 1e3),
        info.steps,
        info.wall_seconds,
        out.display()
    ));
    Ok((
        sample::SampleFile {
            state,
            config: cfg.clone(),
        },
        info,
    ))
}

/// `--vtk-every N [--vtk-contacts]`.
#[derive(Clone, Copy, Debug)]
pub struct VtkArgs {
    pub every: u64,
    pub contacts: bool,
}

impl VtkArgs {
    pub fn new(every: Option<u64>, contacts: bool) -> Option<Self> {
        every.map(|every| VtkArgs { every, contacts })
    }
}

/// What to do with an earlier run in a shear's directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resume {
    /// Start afresh (whatever is there is replaced).
    No,
    /// Keep a finished run, continue a checkpointed one, else start afresh (`triax paper --resume`).
    IfAny,
    /// Keep a finished run or continue a checkpointed one; where there is neither, start afresh
    /// and say so (`triax shear --resume`: a requeued job can always pass it).
    Required,
}

/// The checkpoint of the shear run in `dir`.
pub fn shear_checkpoint(dir: &Path) -> PathBuf {
    dir.join(records::CHECKPOINT_FILE)
}

/// One shear run for `shear_runs_to`: its config, sample, path and run directory.
pub struct RunTarget<'a> {
    pub cfg: &'a Config,
    pub sample: &'a State,
    pub path: records::Path,
    pub out: PathBuf,
}

/// Shear each target's sample along its path into its run directory (config.toml, series.csv as
/// it goes, summary.json, optional ParaView snapshots), checkpointing to OUT/shear.checkpoint.
/// The runs may differ in their config's `[shear]` section and in their sample. With `resume`, a
/// finished run is kept and a checkpointed one continues; the runs left share one batch of the
/// engine (`protocol::shear`) where they can (`protocol::ShareKey`, in the order given), the
/// others run in batches of their own. Summaries in the order of `targets` (finished runs
/// included); when a run fails, the others still finish, its summary says why, and the first
/// failure is returned.
pub fn shear_runs_to(
    spec: &EngineSpec,
    targets: &[RunTarget],
    vtk: Option<VtkArgs>,
    resume: Resume,
) -> Result<Vec<Summary>> {
    spec.preflight()?;
    for t in targets {
        t.path.definition(t.cfg.shear.path, t.cfg.shear.b)?;
    }
    let mut summaries: Vec<Option<Summary>> = vec![None; targets.len()];
    let key = |t: &RunTarget, o: &Opened| {
        let step = o.resumed.as_ref().map_or(0, |r| r.1.step);
        protocol::ShareKey::new(t.cfg, t.sample.len(), step)
    };
    let mut groups: Vec<(_, Group)> = Vec::new();
    for (k, t) in targets.iter().enumerate() {
        match open_run(t.cfg, t.path, &t.out, vtk, resume)? {
            RunDir::Finished(s) => summaries[k] = Some(*s),
            RunDir::Going(o) => {
                let kk = key(t, &o);
                match groups.iter_mut().find(|(g, _)| *g == kk) {
                    Some((_, g)) => g.push((k, o)),
                    None => groups.push((kk, vec![(k, o)])),
                }
            }
        }
    }
    let mut first_error = None;
    for (_, group) in groups {
        let ks: Vec<usize> = group.iter().map(|(k, _)| *k).collect();
        match run_group(spec, targets, group, vtk) {
            Ok(done) => {
                for (k, s) in done {
                    summaries[k] = Some(s);
                }
            }
            // One run that fails (a blow-up, a full disk) stops its whole batch: run the batch's
            // runs again one by one, each from its last checkpoint, so that the others finish
            // (bit for bit as in the batch) and the failure is the failing run's alone.
            Err(e) if ks.len() > 1 && class_of(&e) != Class::Interrupted => {
                log(&format!(
                    "a batch of {} shears failed ({e:#}); running them one by one",
                    ks.len()
                ));
                for k in ks {
                    match shear_runs_to(spec, &targets[k..k + 1], vtk, Resume::IfAny) {
                        Ok(mut s) => summaries[k] = s.pop(),
                        Err(e) => {
                            first_error.get_or_insert(e);
                        }
                    }
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(summaries.into_iter().flatten().collect()),
    }
}

/// Runs of one batch: (index into the targets, its opened directory).
type Group = Vec<(usize, Box<Opened>)>;

/// A run directory ready for its shear (config.toml written, an earlier summary removed,
/// series.csv as it was at the checkpoint when resumed).
struct Opened {
    /// This process is the directory's one writer until the run ends.
    _lock: DirLock,
    path: records::Path,
    ckpt: PathBuf,
    /// The run directory.
    out: PathBuf,
    resumed: Option<(State, ShearProgress)>,
    series: records::SeriesWriter,
    collection: Option<vtk::Collection>,
    pb: indicatif::ProgressBar,
}

enum RunDir {
    /// A finished run that `resume` keeps.
    Finished(Box<Summary>),
    Going(Box<Opened>),
}

/// Set up the run directory `out` of a shear along `path` (see `shear_to`).
fn open_run(
    cfg: &Config,
    path: records::Path,
    out: &Path,
    vtk: Option<VtkArgs>,
    resume: Resume,
) -> Result<RunDir> {
    make_out_dir(out)?;
    let lock = DirLock::acquire(out, "shear")?;
    let ckpt = shear_checkpoint(out);
    if resume != Resume::No {
        if let Ok(Some(records::Outcome::Ok(s))) = records::read_outcome(out) {
            log(&format!(
                "{}: finished already, keeping {}",
                path.name(),
                out.display()
            ));
            return Ok(RunDir::Finished(s));
        }
    }
    let resumed = match resume {
        Resume::No => None,
        Resume::IfAny if !ckpt.exists() => None,
        Resume::Required if !ckpt.exists() => {
            log(&format!(
                "{}: --resume: neither a finished run nor a checkpoint in {}; starting afresh",
                path.name(),
                out.display()
            ));
            None
        }
        _ => {
            let c = checkpoint::load(&ckpt, "shear", cfg)?;
            let progress: ShearProgress = serde_json::from_str(&c.progress)
                .with_context(|| {
                    format!(
                        "checkpoint {} has a bad progress block; delete it to start the run afresh",
                        ckpt.display()
                    )
                })
                .class(Class::BadInput)?;
            // Before series.csv is cut back to the checkpoint's rows.
            protocol::check_resumed_path(&progress, path)?;
            Some((c.state, progress))
        }
    };
    output::write_atomic(&out.join(records::CONFIG_FILE), cfg.to_toml().as_bytes())?;
    // A summary left by an earlier run must not describe this one.
    std::fs::remove_file(out.join(records::SUMMARY_FILE)).ok();
    let pb = progress_bar(path.name());
    let mut series = records::SeriesWriter::create(&out.join(records::SERIES_FILE))?;
    let network = |v: VtkArgs| v.contacts.then_some(protocol::shear_physics(cfg).law);
    let vtk_dir = out.join("vtk");
    let collection = match &resumed {
        Some((_, progress)) => {
            // series.csv again as it was at the checkpoint: the rows it had handed on.
            for row in progress.rows()?.iter().take(progress.emitted) {
                series.row(row)?;
            }
            vtk.map(|v| vtk::Collection::resume(&vtk_dir, path.name(), network(v), progress.step))
                .transpose()?
        }
        None => {
            std::fs::remove_file(&ckpt).ok();
            vtk.map(|v| vtk::Collection::new(&vtk_dir, path.name(), network(v)))
                .transpose()?
        }
    };
    Ok(RunDir::Going(Box::new(Opened {
        _lock: lock,
        path,
        ckpt,
        out: out.to_path_buf(),
        resumed,
        series,
        collection,
        pb,
    })))
}

/// The runs of `group` (index into `targets`, directory) in one batch; each run's summary with
/// its index. When the batch fails, every run of it gets the failure summary.
fn run_group(
    spec: &EngineSpec,
    targets: &[RunTarget],
    mut group: Group,
    vtk: Option<VtkArgs>,
) -> Result<Vec<(usize, Summary)>> {
    let result = shear_group(spec, targets, &mut group, vtk);
    for (_, o) in &group {
        o.pb.finish_and_clear();
    }
    let results = match result {
        Ok(r) => r,
        Err(e) => {
            // The rows made so far stay in series.csv; the summary says why the run stopped. The
            // run's own error is the one reported: a summary that cannot be written (a full
            // disk) is only logged.
            for (_, o) in &group {
                let outcome = records::Outcome::of_error(&e, o.path, o.series.rows);
                if let Err(w) = records::write_outcome(&o.out, &outcome) {
                    log(&format!("{}: no summary written: {w:#}", o.path.name()));
                }
            }
            return Err(e);
        }
    };
    let mut done = Vec::with_capacity(group.len());
    for ((k, o), result) in group.into_iter().zip(results) {
        let s = result.summary;
        records::write_outcome(&o.out, &records::Outcome::Ok(Box::new(s.clone())))?;
        // The finished run supersedes its checkpoint.
        std::fs::remove_file(&o.ckpt).ok();
        log_finished(&s);
        done.push((k, s));
    }
    Ok(done)
}

/// The shears of `group`, each streaming into its run directory.
fn shear_group(
    spec: &EngineSpec,
    targets: &[RunTarget],
    group: &mut Group,
    vtk: Option<VtkArgs>,
) -> Result<Vec<protocol::ShearResult>> {
    let starts: Vec<ShearStart> = group
        .iter_mut()
        .map(|(k, o)| match o.resumed.take() {
            Some(r) => ShearStart::Resume(Box::new(r)),
            None => ShearStart::Fresh(targets[*k].sample),
        })
        .collect();
    let cfgs: Vec<&Config> = group.iter().map(|(k, _)| targets[*k].cfg).collect();
    let mut parts: Vec<_> = group
        .iter_mut()
        .map(|(_, o)| {
            let Opened {
                path,
                ckpt,
                series,
                collection,
                pb,
                ..
            } = &mut **o;
            let sink = move |row: &records::Row| series.row(row);
            let take = move |step: u64, eps1: f64, s: &State, f: &[[f64; 3]]| {
                collection
                    .as_mut()
                    .map_or(Ok(()), |c| c.add(step, eps1, s, f))
            };
            let pb = &*pb;
            let progress = move |f: f64| pb.set_position((f * 1000.0) as u64);
            (*path, &**ckpt, sink, take, progress)
        })
        .collect();
    let runs = parts
        .iter_mut()
        .zip(starts)
        .zip(cfgs)
        .map(
            |(((path, ckpt, sink, take, progress), start), cfg)| protocol::ShearRun {
                cfg,
                start,
                path: *path,
                progress: &*progress,
                outputs: protocol::ShearOutputs {
                    sink,
                    snapshots: vtk.map(|v| protocol::Snapshots {
                        every_rows: v.every,
                        take,
                    }),
                    checkpoint: Some(*ckpt),
                },
            },
        )
        .collect();
    protocol::shear(spec, runs, &log)
}

fn log_finished(s: &Summary) {
    let (pk, h) = (&s.peak, &s.held);
    let mut held = String::new();
    for (name, v) in [
        ("|b − b_target|", h.b_mean_error),
        ("|p/p_target − 1|", h.p_mean_error),
        ("max |εv|", h.epsv_max),
    ] {
        if v.is_finite() {
            held += &format!(", {name} {v:.2e}");
        }
    }
    log(&format!(
        "{}: peak σI/σIII = {:.3} (φ {:.1}°) at ε1 = {:.2} %, b(peak) = {:.3}, end σI/σIII = {:.3}, b(end) = {:.3}, servo mean/max dev {:.0}/{:.0} Pa{held}, {:.1} s ({:.2e} particle-steps/s)",
        s.path.name(),
        pk.ratio,
        pk.phi_deg,
        100.0 * pk.eps1,
        pk.b,
        s.end.ratio,
        s.end.b,
        s.servo_mean_dev_pa,
        s.servo_max_dev_pa,
        s.wall_seconds,
        s.particle_steps_per_second
    ));
}

/// CTC and PSC from the same sample into OUT/ctc and OUT/psc. On the GPU the two run as one
/// batch of the engine (`shear_runs_to`). On the CPU they run side by side, each on half the
/// threads: two independent runs scale better than one run on twice the threads. Results do not
/// depend on either, so this changes only the wall time.
pub fn shear_both(
    cfg: &Config,
    spec: &EngineSpec,
    state: &State,
    out: &Path,
    vtk: Option<VtkArgs>,
    resume: Resume,
) -> Result<Vec<Summary>> {
    let paths = [records::Path::Ctc, records::Path::Psc];
    let target = |path: records::Path| RunTarget {
        cfg,
        sample: state,
        path,
        out: out.join(path.name()),
    };
    if spec.backend != Backend::Cpu {
        let targets: Vec<_> = paths.iter().map(|&p| target(p)).collect();
        return shear_runs_to(spec, &targets, vtk, resume);
    }
    let total = if spec.threads == 0 {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    } else {
        spec.threads
    };
    let half = EngineSpec {
        backend: Backend::Cpu,
        threads: (total / 2).max(1),
        adapter: None,
    };
    std::thread::scope(|s| {
        let runs: Vec<_> = paths
            .iter()
            .map(|&p| {
                let half = &half;
                let t = target(p);
                s.spawn(move || shear_runs_to(half, std::slice::from_ref(&t), vtk, resume))
            })
            .collect();
        let mut summaries = Vec::new();
        for h in runs {
            summaries.extend(h.join().expect("shear thread panicked")?);
        }
        Ok(summaries)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
