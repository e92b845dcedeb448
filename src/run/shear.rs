//! Shears into run directories: each directory decided, opened (identity, config, series) and
//! run in batches that share an engine, with checkpoints and `--resume`.

use super::finished::finished_line;
use super::{effective_config, engine_of, extend, log, make_out_dir};
use crate::config::Config;
use crate::earlier::{self, Decision, Earlier, Found, Resume};
use crate::engine::{EngineSpec, State};
use crate::error::{class_of, Class, ResultExt};
use crate::lock::DirLock;
use crate::protocol::{self, ShearStart};
use crate::records::{self, Identity, ShearProgress, Summary};
use crate::{checkpoint, console, output, sample, vtk};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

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

/// The checkpoint of the shear run in `dir`.
pub fn shear_checkpoint(dir: &Path) -> PathBuf {
    dir.join(records::CHECKPOINT_FILE)
}

/// Where the config of `triax shear` comes from.
#[derive(Clone, Copy, Debug)]
pub enum ShearConfig<'a> {
    /// `--config FILE` (None: the built-in paper config, as `--config configs/paper.toml`).
    File(Option<&'a Path>),
    /// No `--config`: the sample's own embedded config.
    Sample,
}

/// The config of `triax shear` of `sample` (the CLI's and the Python package's): `source` with
/// the `--set` overrides `sets`, then the sample's own `[sample]` and `[prepare]`
/// (`effective_config`); its warnings said.
pub fn shear_config(
    source: ShearConfig,
    sets: &[String],
    sample: &sample::SampleFile,
) -> Result<Config> {
    let sets = &shear_sets(sets, sample)?;
    let base = match source {
        ShearConfig::File(path) => Config::load(path, sets)?,
        ShearConfig::Sample => sample.config.with_sets(sets)?,
    };
    let cfg = effective_config(&base, sample)?;
    super::log_warnings("", &cfg);
    super::log_sample_warnings("", &cfg, &sample.config);
    Ok(cfg)
}

/// `sets` less those of `[sample]` and `[prepare]` keys, which a shear takes from its saved
/// sample (they made it: `effective_config`): each that would change them is said in a note with
/// the sample's value, so that none is refused on a value the run never uses (too few particles)
/// or dropped unsaid. An unknown key stays, to be refused as one.
fn shear_sets(sets: &[String], sample: &sample::SampleFile) -> Result<Vec<String>> {
    // The sample's own sections as a shear takes them (its sphere count its state's).
    let own = effective_config(&sample.config, sample)?;
    let keys = records::identity::config_keys(&own);
    let mut kept = Vec::new();
    for set in sets {
        let key = set.split_once('=').map_or(set.as_str(), |(k, _)| k).trim();
        let sample_decides = key.starts_with("sample.") || key.starts_with("prepare.");
        if !(sample_decides && crate::config::keys::find(key).is_some()) {
            kept.push(set.clone());
            continue;
        }
        if own.with_sets(std::slice::from_ref(set)).ok().as_ref() != Some(&own) {
            let has = keys.get(key).map_or("its default", String::as_str);
            log(&format!(
                "note: --set {set} left out: {key} is the sample's: {has} (a shear takes the \
                 [sample] and [prepare] that made its sample; prepare another to change them)"
            ));
        }
    }
    Ok(kept)
}

/// The stress path of a shear of `cfg` (the CLI's and the Python package's): the one given, or
/// with a `[program]` its first loading stage's; exactly one of the two (bad input naming the
/// argument `arg`, `--path` or `path`, otherwise).
pub fn shear_path(
    cfg: &Config,
    given: Option<records::StressPath>,
    arg: &str,
) -> Result<records::StressPath> {
    let bad = |msg: String| crate::error::tag(anyhow::anyhow!("{msg}"), Class::BadInput);
    match (cfg.program.is_some(), given) {
        (false, Some(p)) => Ok(p),
        (false, None) => Err(bad(format!(
            "{arg} is required (ctc, psc, …), unless the config has a [program]"
        ))),
        (true, None) => Ok(protocol::program::first_loading(cfg, records::StressPath::Ctc)?.0),
        (true, Some(p)) => Err(bad(format!(
            "{arg} {p} with a config of a [program]: its stages name their paths; leave out {arg}"
        ))),
    }
}

/// One shear run for `shear_runs_to`: its config, sample, path and run directory.
pub struct RunTarget<'a> {
    pub cfg: &'a Config,
    pub sample: &'a sample::SampleFile,
    pub path: records::StressPath,
    pub out: PathBuf,
}

/// Shear each target's sample along its path into its run directory (identity.json first, then
/// config.toml, series.csv as it goes, summary.json, optional ParaView snapshots), checkpointing
/// to OUT/shear.checkpoint. Each run's config is its effective one (`effective_config`); the runs
/// may differ in their `[shear]` section and in their sample. What a directory already holds is
/// decided by `earlier` (`earlier::decide`): a finished run of the same identity kept, a
/// checkpointed one continued, another run refused unless overwritten. The runs left share one
/// batch of the engine (`protocol::shear`) where they can (`protocol::ShareKey`, in the order
/// given), the others run in batches of their own. Summaries in the order of `targets` (finished
/// runs included); when a run fails, the others still finish, its summary says why, and the
/// first failure is returned.
pub fn shear_runs_to(
    spec: &EngineSpec,
    targets: &[RunTarget],
    vtk: Option<VtkArgs>,
    earlier: Earlier,
) -> Result<Vec<Summary>> {
    spec.preflight()?;
    let engine = engine_of(spec)?;
    let cfgs = targets
        .iter()
        .map(|t| effective_config(t.cfg, t.sample))
        .collect::<Result<Vec<_>>>()?;
    let targets: Vec<RunTarget> = targets
        .iter()
        .zip(&cfgs)
        .map(|(t, cfg)| RunTarget {
            cfg,
            sample: t.sample,
            path: t.path,
            out: t.out.clone(),
        })
        .collect();
    for t in &targets {
        // The path's axes (a program's stages) can be held: refused before any output.
        crate::protocol::program::first_loading(t.cfg, t.path)?;
    }
    // Every directory is decided before any is changed.
    let decided = targets
        .iter()
        .map(|t| decide_run(t, &engine, earlier))
        .collect::<Result<Vec<_>>>()?;
    let mut summaries: Vec<Option<Summary>> = vec![None; targets.len()];
    let batches = open_runs(&targets, decided, vtk, earlier, &mut summaries)?;
    let mut first_error = None;
    for batch in batches {
        if let Err(e) = run_batch(spec, &targets, batch, vtk, earlier, &mut summaries) {
            first_error.get_or_insert(e);
        }
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(summaries.into_iter().flatten().collect()),
    }
}

/// Open the run directories of `targets` as `decided`: the summary of each finished one into
/// `summaries`, the others in batches that can share an engine (`protocol::ShareKey`, in the
/// order given).
fn open_runs(
    targets: &[RunTarget],
    decided: Vec<Decided>,
    vtk: Option<VtkArgs>,
    earlier: Earlier,
    summaries: &mut [Option<Summary>],
) -> Result<Vec<Group>> {
    let key = |t: &RunTarget, o: &Opened| {
        let step = o.resumed.as_ref().map_or(0, |r| r.1.step);
        protocol::ShareKey::new(t.cfg, t.sample.state.len(), step)
    };
    let mut groups: Vec<(_, Group)> = Vec::new();
    for (k, (t, d)) in targets.iter().zip(decided).enumerate() {
        match open_run(t, d, vtk, earlier)? {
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
    Ok(groups.into_iter().map(|(_, g)| g).collect())
}

/// Run one batch, its summaries into `summaries`. One run that fails (a blow-up, a full disk)
/// stops its whole batch: the batch's runs then run again one by one, each from its last
/// checkpoint, so that the others finish (bit for bit as in the batch) and the failure is the
/// failing run's alone. The first failure is returned.
fn run_batch(
    spec: &EngineSpec,
    targets: &[RunTarget],
    group: Group,
    vtk: Option<VtkArgs>,
    earlier: Earlier,
    summaries: &mut [Option<Summary>],
) -> Result<()> {
    let ks: Vec<usize> = group.iter().map(|(k, _)| *k).collect();
    match run_group(spec, targets, group, vtk, &mut to_the_end) {
        Ok(done) => {
            for (k, s) in done {
                summaries[k] = Some(s);
            }
            Ok(())
        }
        Err(e) if ks.len() > 1 && class_of(&e) != Class::Interrupted => {
            log(&format!(
                "a batch of {} shears failed ({e:#}); running them one by one",
                ks.len()
            ));
            let again = Earlier {
                resume: Resume::IfAny,
                overwrite: false,
                ..earlier
            };
            let mut first_error = None;
            for k in ks {
                match shear_runs_to(spec, &targets[k..k + 1], vtk, again) {
                    Ok(mut s) => summaries[k] = s.pop(),
                    Err(e) => {
                        first_error.get_or_insert(e);
                    }
                }
            }
            first_error.map_or(Ok(()), Err)
        }
        Err(e) => Err(e),
    }
}

/// Runs of one batch: (index into the targets, its opened directory).
type Group = Vec<(usize, Box<Opened>)>;

/// A run directory ready for its shear (identity.json and config.toml written, an earlier
/// summary removed, series.csv as it was at the checkpoint when resumed).
struct Opened {
    /// This process is the directory's one writer until the run ends.
    _lock: DirLock,
    path: records::StressPath,
    /// What the run is (its engines, which its summary names, included).
    identity: Identity,
    ckpt: PathBuf,
    /// The run directory.
    out: PathBuf,
    resumed: Option<(State, ShearProgress)>,
    series: records::SeriesWriter,
    collection: Option<vtk::Collection>,
    pb: console::Progress,
}

enum RunDir {
    /// A finished run of the same identity, kept.
    Finished(Box<Summary>),
    Going(Box<Opened>),
}

/// A run directory locked, and what becomes of what it holds.
struct Decided {
    lock: DirLock,
    new: Identity,
    decision: Decision,
    /// A finished run going on from its end (`--extend`; `decision` continues it).
    extend: Option<extend::Extended>,
}

/// Lock the run directory of `t` and decide what becomes of what it holds (`earlier::decide`),
/// changing nothing there.
fn decide_run(t: &RunTarget, engine: &records::Engine, earlier: Earlier) -> Result<Decided> {
    crate::study::refuse_study_dir(&t.out, "a shear")?;
    make_out_dir(&t.out)?;
    let lock = DirLock::acquire(&t.out, "shear")?;
    let new = Identity::shear(t.cfg, t.path, Some(&t.sample.state), engine.clone());
    let found = Found::run(&t.out)?;
    if let Some(ext) = extend::plan(&t.out, &found, &new, t.cfg, earlier)? {
        return Ok(Decided {
            lock,
            decision: Decision::Continue(ext.identity.clone()),
            new,
            extend: Some(ext),
        });
    }
    let decision = earlier::decide(&found, &new, earlier, &|_| true)?;
    Ok(Decided {
        lock,
        new,
        decision,
        extend: None,
    })
}

/// What an opened run directory starts from: a finished run's summary, kept; or the identity of
/// the run to go on with, continuing its checkpoint or not.
enum Settled {
    Kept(Box<Summary>),
    Open { identity: Identity, continues: bool },
}

/// Settle what the run directory of `t` holds as `d` decided: keep it, continue it, or clear it.
fn settle(t: &RunTarget, d: Decision, new: Identity, earlier: Earlier) -> Result<Settled> {
    let (name, out) = (protocol::program::run_name(t.cfg, t.path), t.out.as_path());
    Ok(match d {
        Decision::Keep => {
            log(&format!(
                "{name}: finished already, keeping {}",
                out.display()
            ));
            let Ok(Some(records::Outcome::Ok(s))) = records::read_outcome(out) else {
                return Err(anyhow::anyhow!("{}: its summary went", out.display()));
            };
            Settled::Kept(s)
        }
        Decision::Continue(identity) => Settled::Open {
            identity,
            continues: true,
        },
        Decision::Fresh { replace } => {
            if replace {
                log(&match earlier.overwrite {
                    true => format!("{name}: replacing the run in {}", out.display()),
                    // Minutes to hours of work redone to the same bytes, said.
                    false => format!(
                        "{name}: {} holds this same run{}: running it again",
                        out.display(),
                        match records::read_outcome(out) {
                            Ok(Some(records::Outcome::Ok(_))) => ", finished (--resume keeps it)",
                            _ if shear_checkpoint(out).exists() => " (--resume continues it)",
                            _ => "",
                        }
                    ),
                });
                records::clear_run(out)?;
            } else if earlier.resume == Resume::Required {
                log(&format!(
                    "{name}: --resume: neither a finished run nor a checkpoint in {}; starting afresh",
                    out.display()
                ));
            }
            Settled::Open {
                identity: new,
                continues: false,
            }
        }
    })
}

/// The shear checkpoint `ckpt` of a run along `path`, to resume from.
fn resumed_shear(
    ckpt: &Path,
    cfg: &Config,
    path: records::StressPath,
) -> Result<(State, ShearProgress)> {
    let c = checkpoint::load(ckpt, "shear", cfg)?;
    let progress: ShearProgress = serde_json::from_str(&c.progress)
        .with_context(|| format!("checkpoint {} has a bad progress block", ckpt.display()))
        .class(Class::BadInput)?;
    // Before series.csv is cut back to the checkpoint's rows.
    protocol::check_resumed_path(&progress, path)?;
    Ok((c.state, progress))
}

/// Set up the run directory of `t` as `d` decided (see `shear_runs_to`).
fn open_run(t: &RunTarget, d: Decided, vtk: Option<VtkArgs>, earlier: Earlier) -> Result<RunDir> {
    let (cfg, path, out) = (t.cfg, t.path, t.out.as_path());
    let ckpt = shear_checkpoint(out);
    if let Some(ext) = d.extend {
        log(&format!(
            "{}: extending {} from its end, step {}, to {} = {}",
            protocol::program::run_name(cfg, path),
            out.display(),
            ext.identity.extended.last().map_or(0, |e| e.from_step),
            "shear.max_axial_strain",
            cfg.shear.max_axial_strain
        ));
        extend::begin(out, cfg, ext)?;
    }
    let (identity, continues) = match settle(t, d.decision, d.new, earlier)? {
        Settled::Kept(s) => return Ok(RunDir::Finished(s)),
        Settled::Open {
            identity,
            continues,
        } => (identity, continues),
    };
    let resumed = continues
        .then(|| resumed_shear(&ckpt, cfg, path))
        .transpose()?;
    // What the run is, before anything of it is written.
    records::write_identity(&out.join(records::IDENTITY_FILE), &identity)?;
    output::write_atomic(&out.join(records::CONFIG_FILE), cfg.to_toml().as_bytes())?;
    // A summary left by an earlier run must not describe this one.
    std::fs::remove_file(out.join(records::SUMMARY_FILE)).ok();
    let pb = console::Progress::new();
    let mut series = records::SeriesWriter::create(&out.join(records::SERIES_FILE))?;
    let network = |v: VtkArgs| v.contacts.then_some(protocol::shear_physics(cfg).law);
    let vtk_dir = out.join(records::VTK_DIR);
    let collection = match &resumed {
        Some((_, progress)) => {
            // series.csv again as it was at the checkpoint: the rows it had handed on.
            for row in progress.rows()?.iter().take(progress.emitted) {
                series.row(row)?;
            }
            vtk.map(|v| vtk::Collection::resume(&vtk_dir, path.name(), network(v), progress.step))
                .transpose()?
        }
        None => vtk
            .map(|v| vtk::Collection::new(&vtk_dir, path.name(), network(v)))
            .transpose()?,
    };
    Ok(RunDir::Going(Box::new(Opened {
        _lock: d.lock,
        path,
        identity,
        ckpt,
        out: out.to_path_buf(),
        resumed,
        series,
        collection,
        pb,
    })))
}

/// How the runs of a batch are sheared once their directories are open: `protocol::shear` to
/// their end, or a session driven step by step (`shear_driven_to`).
type Drive<'d> = dyn for<'a> FnMut(&EngineSpec, Vec<protocol::ShearRun<'a>>) -> Result<Vec<protocol::ShearResult>>
    + 'd;

/// A batch sheared to its end.
fn to_the_end(
    spec: &EngineSpec,
    runs: Vec<protocol::ShearRun>,
) -> Result<Vec<protocol::ShearResult>> {
    protocol::shear(spec, runs, &log)
}

/// Shear `target` into its run directory as `shear_runs_to` does (the same identity, config,
/// series, checkpoints and summary), but with its session (`protocol::Session`) handed to
/// `drive` between its opening and its end: `drive` advances it as it likes (the Python
/// package's `Experiment`) and returns; the run then ends at its newest row. A finished run of
/// the same identity that `earlier` keeps is returned as it is, `drive` not called.
pub fn shear_driven_to(
    spec: &EngineSpec,
    target: &RunTarget,
    earlier: Earlier,
    drive: &mut dyn FnMut(&mut protocol::Session) -> Result<()>,
) -> Result<Summary> {
    spec.preflight()?;
    let engine = engine_of(spec)?;
    let cfg = effective_config(target.cfg, target.sample)?;
    let target = RunTarget {
        cfg: &cfg,
        sample: target.sample,
        path: target.path,
        out: target.out.clone(),
    };
    target.path.definition(cfg.shear.path, cfg.shear.b)?;
    let decided = decide_run(&target, &engine, earlier)?;
    let opened = match open_run(&target, decided, None, earlier)? {
        RunDir::Finished(s) => return Ok(*s),
        RunDir::Going(o) => o,
    };
    let mut session = |spec: &EngineSpec, runs: Vec<protocol::ShearRun>| {
        let mut s = protocol::Session::open(spec, runs, &log)?;
        drive(&mut s)?;
        s.finish(&log)
    };
    let targets = std::slice::from_ref(&target);
    let mut done = run_group(spec, targets, vec![(0, opened)], None, &mut session)?;
    Ok(done.remove(0).1)
}

/// The runs of `group` (index into `targets`, directory) in one batch, sheared by `drive`; each
/// run's summary with its index. When the batch fails, every run of it gets the failure summary.
fn run_group(
    spec: &EngineSpec,
    targets: &[RunTarget],
    mut group: Group,
    vtk: Option<VtkArgs>,
    drive: &mut Drive,
) -> Result<Vec<(usize, Summary)>> {
    let result = shear_group(spec, targets, &mut group, vtk, drive);
    for (_, o) in &group {
        o.pb.finish();
    }
    let results = match result {
        Ok(r) => r,
        Err(e) => {
            // The rows made so far stay in series.csv; the summary says why the run stopped. The
            // run's own error is the one reported: a summary that cannot be written (a full
            // disk) is only logged. A run whose lock went writes nothing more.
            if crate::lock::check_held().is_err() {
                return Err(e);
            }
            for (k, o) in &group {
                let outcome = records::Outcome::of_error(&e, o.path, o.series.rows);
                if let Err(w) = records::write_outcome(&o.out, &outcome) {
                    let name = protocol::program::run_name(targets[*k].cfg, o.path);
                    log(&format!("{name}: no summary written: {w:#}"));
                }
            }
            return Err(e);
        }
    };
    crate::lock::check_held()?;
    let mut done = Vec::with_capacity(group.len());
    for ((k, o), result) in group.into_iter().zip(results) {
        if let Some(end) = &result.end {
            // Before the run is marked finished, so that its summary never goes with an older
            // end state. Without one (a full disk) the run is still finished, only not extended.
            if let Err(e) = extend::keep_end(&o.out, targets[k].cfg, end) {
                log(&format!(
                    "{}: its end state not kept: {e:#}",
                    o.out.display()
                ));
                std::fs::remove_file(o.out.join(records::END_CHECKPOINT_FILE)).ok();
            }
        }
        let mut s = result.summary;
        if o.identity.engines.len() > 1 {
            // Its rows are those of every engine it ran on.
            (s.backend, s.device) = o.identity.engines_text();
        }
        records::write_outcome(&o.out, &records::Outcome::Ok(Box::new(s.clone())))?;
        // The finished run supersedes its checkpoint.
        std::fs::remove_file(&o.ckpt).ok();
        log(&finished_line(&s, targets[k].cfg));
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
    drive: &mut Drive,
) -> Result<Vec<protocol::ShearResult>> {
    let starts: Vec<ShearStart> = group
        .iter_mut()
        .map(|(k, o)| match o.resumed.take() {
            Some(r) => ShearStart::Resume(Box::new(r)),
            None => ShearStart::Fresh(&targets[*k].sample.state),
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
            let progress = move |t: &console::Tick| pb.tick(t);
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
    drive(spec, runs)
}
