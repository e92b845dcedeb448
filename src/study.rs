//! Studies: grids of element tests. A study file names a base config and the overrides to vary;
//! `expand` turns it into tasks (one shear each) and preparations (one per distinct sample, shared
//! by every shear that starts from it); a study directory holds the plan as plain files, so that
//! the local runner, a Slurm array task and `collect` all read the same thing:
//!
//! ```text
//! DIR/study.toml      the study file as given
//! DIR/base.toml       the base config with the command line's --set values applied
//! DIR/preps.csv       prep, sample, overrides
//! DIR/tasks.csv       task, prep, path, backend, dir, overrides
//! DIR/samples/pK.bin  the preparations' samples (+ .json sidecars, checkpoints while running)
//! DIR/runs/tNNNN/     each task's run directory (config.toml, series.csv, summary.json)
//! DIR/study.csv       one row per task (`collect`), and the study's figures
//! ```
//!
//! Overrides are `key=value;key=value` with TOML values, exactly as `--set` takes them.

use crate::config::Config;
use crate::engine::{Backend, EngineSpec};
use crate::error::{Class, ResultExt};
use crate::protocol::{Path as StressPath, Summary};
use crate::run::{self, Resume};
use anyhow::{anyhow, bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A study file (TOML).
#[derive(Clone, Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// Name of the study (job names, figure titles); default: the file's stem.
    #[serde(default)]
    pub name: Option<String>,
    /// Base config, relative to the study file; default: the built-in paper config.
    #[serde(default)]
    pub base: Option<String>,
    /// A saved sample, relative to the study file, that every task shears instead of preparing
    /// one: its own config (with `--set`) is then the base, `base` must be absent and every key is
    /// a shear key (e.g. `triax sweep`'s time steps on one sample).
    #[serde(default)]
    pub sample: Option<String>,
    /// Every combination of these values is a task: `"key" = [v1, v2, ...]`. Keys are config keys,
    /// `path` (`"ctc"` / `"psc"`) or `backend` (`"cpu"` / `"gpu"` / `"auto"`).
    #[serde(default)]
    pub grid: toml::Table,
    /// Override sets, each crossed with the grid (e.g. a pressure with its matching preparation
    /// pressure); none means one empty set.
    #[serde(default)]
    pub list: Vec<toml::Table>,
    #[serde(default)]
    pub slurm: SlurmConfig,
    /// Config keys that, in this study, change the shear only: tasks that differ in them share a
    /// sample, prepared with the base value (e.g. `run.dt` to compare time steps from one sample).
    /// `shear.*` and `material.friction` always do.
    #[serde(default)]
    pub shear_only_keys: Vec<String>,
    /// The task every other is measured against (`collect` adds the errors to study.csv and
    /// draws the speed–accuracy charts); none for a study without one.
    #[serde(default)]
    pub reference_task: Option<usize>,
}

/// Resources of each Slurm array task.
#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmConfig {
    /// CPUs per task (default 2); also the task's `--threads`.
    pub cpus_per_task: u32,
    /// GPUs per task (default 0): with 1 or more, `--gres=gpu:N` and the GPU backend.
    pub gpus_per_task: u32,
    /// Time limit per task, Slurm's format (default "04:00:00").
    pub time: String,
    /// Partition (default: the cluster's default).
    pub partition: Option<String>,
    /// Most array tasks running at once (default 16): `--array=0-K%M`.
    pub max_parallel: u32,
}

impl Default for SlurmConfig {
    fn default() -> Self {
        SlurmConfig {
            cpus_per_task: 2,
            gpus_per_task: 0,
            time: "04:00:00".into(),
            partition: None,
            max_parallel: 16,
        }
    }
}

/// One override, `key=value` with a TOML value.
pub type Override = (String, String);

/// One shear of a study.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    pub id: usize,
    pub prep: usize,
    pub path: StressPath,
    /// `None`: the backend the runner was started with.
    pub backend: Option<Backend>,
    pub overrides: Vec<Override>,
}

/// One preparation of a study: the overrides that make its sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Prep {
    pub id: usize,
    pub overrides: Vec<Override>,
}

/// A study expanded: what to prepare and what to shear.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub name: String,
    /// The study file's `reference_task`.
    pub reference: Option<usize>,
    /// The base config (study base + command-line `--set`), as TOML.
    pub base: String,
    pub preps: Vec<Prep>,
    pub tasks: Vec<Task>,
    /// The study file's `sample`: `write_plan` copies it in as preparation 0 (None once written).
    pub source: Option<PathBuf>,
}

/// Keys of a config that do not change the prepared sample: the shear's and the friction
/// (preparation is frictionless, paper §3).
fn shear_only(key: &str) -> bool {
    key.starts_with("shear.") || key == "material.friction"
}

fn sets(o: &[Override]) -> Vec<String> {
    o.iter().map(|(k, v)| format!("{k}={v}")).collect()
}

pub fn overrides_text(o: &[Override]) -> String {
    sets(o).join(";")
}

pub fn parse_overrides(s: &str) -> Result<Vec<Override>> {
    s.split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            p.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .ok_or_else(|| anyhow!("override '{p}' is not key=value"))
        })
        .collect()
}

/// The config of a set of overrides on the base.
pub fn config_of(base: &str, o: &[Override]) -> Result<Config> {
    Config::from_toml(base, &sets(o))
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("{s:?}"),
        other => other.to_string(),
    }
}

/// Expand a study file: the grid's product crossed with the list. Every task's config is built
/// (and so validated) here, before anything runs; a bad key or value names the task's overrides.
pub fn expand(file: &StudyFile, name: &str, base: &str) -> Result<Plan> {
    let mut combos: Vec<Vec<Override>> = vec![Vec::new()];
    for (key, values) in &file.grid {
        let toml::Value::Array(values) = values else {
            bail!("study grid: '{key}' must be an array of values");
        };
        if values.is_empty() {
            bail!("study grid: '{key}' has no values");
        }
        combos = combos
            .iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((key.clone(), value_text(v)));
                    c
                })
            })
            .collect();
    }
    let lists: Vec<Vec<Override>> = if file.list.is_empty() {
        vec![Vec::new()]
    } else {
        file.list
            .iter()
            .map(|t| t.iter().map(|(k, v)| (k.clone(), value_text(v))).collect())
            .collect()
    };
    let mut preps: Vec<Prep> = Vec::new();
    let mut prep_keys: Vec<String> = Vec::new();
    let mut tasks = Vec::new();
    for l in &lists {
        for g in &combos {
            let mut path = StressPath::Ctc;
            let mut backend = None;
            let mut cfg_over = Vec::new();
            for (k, v) in g.iter().chain(l) {
                let bare = v.trim_matches('"');
                match k.as_str() {
                    "path" => path = bare.parse().context("study")?,
                    "backend" => backend = Some(bare.parse().context("study")?),
                    _ => cfg_over.push((k.clone(), v.clone())),
                }
            }
            config_of(base, &cfg_over).with_context(|| {
                format!("study task {}: {}", tasks.len(), overrides_text(&cfg_over))
            })?;
            // Two tasks share a preparation when their configs agree outside the shear's keys.
            let prep_over: Vec<Override> = cfg_over
                .iter()
                .filter(|(k, _)| {
                    file.sample.is_none() && !shear_only(k) && !file.shear_only_keys.contains(k)
                })
                .cloned()
                .collect();
            let mut key_cfg = config_of(base, &prep_over)?;
            key_cfg.shear = Default::default();
            key_cfg.material.friction = 0.0;
            let key = key_cfg.to_toml();
            let prep = match prep_keys.iter().position(|k| *k == key) {
                Some(p) => p,
                None => {
                    prep_keys.push(key);
                    preps.push(Prep {
                        id: preps.len(),
                        overrides: prep_over,
                    });
                    preps.len() - 1
                }
            };
            tasks.push(Task {
                id: tasks.len(),
                prep,
                path,
                backend,
                overrides: cfg_over,
            });
        }
    }
    Ok(Plan {
        name: name.to_string(),
        reference: file.reference_task,
        base: base.to_string(),
        preps,
        tasks,
        source: None,
    })
}

/// Read a study file and expand it with the command line's `--set` values applied to its base.
pub fn load(path: &Path, cli_sets: &[String]) -> Result<(StudyFile, Plan)> {
    (|| -> Result<(StudyFile, Plan)> {
        let text = std::fs::read_to_string(path).context("cannot read it")?;
        let file: StudyFile = toml::from_str(&text).map_err(|e| anyhow!("{}", e.message()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let (base, source) = match &file.sample {
            Some(sample) => {
                if file.base.is_some() {
                    bail!("a study names a base config or a sample, not both");
                }
                let source = dir.join(sample);
                let loaded = crate::sample::load(&source)
                    .with_context(|| format!("its sample {}", source.display()))?;
                let base = Config::from_toml(&loaded.config.to_toml(), cli_sets)?;
                (base, Some(source))
            }
            None => {
                let base_path = file.base.as_ref().map(|b| dir.join(b));
                (Config::load(base_path.as_deref(), cli_sets)?, None)
            }
        };
        let name = file.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into())
        });
        let mut plan = expand(&file, &name, &base.to_toml())?;
        plan.source = source;
        Ok((file, plan))
    })()
    .with_context(|| format!("study {}", path.display()))
    .class(Class::BadInput)
}

pub fn sample_path(dir: &Path, prep: usize) -> PathBuf {
    dir.join("samples").join(format!("p{prep}.bin"))
}

pub fn task_dir(dir: &Path, task: usize) -> PathBuf {
    dir.join("runs").join(format!("t{task:04}"))
}

fn backend_name(b: Option<Backend>) -> &'static str {
    b.map_or("", Backend::name)
}

/// Write the plan into `dir` (study.toml, base.toml, preps.csv, tasks.csv). A directory that
/// holds another study's plan is refused, so a re-run never mixes two studies' tasks.
pub fn write_plan(dir: &Path, study_text: &str, plan: &Plan) -> Result<()> {
    run::make_out_dir(dir)?;
    let mut preps = csv::Writer::from_writer(Vec::new());
    preps.write_record(["prep", "sample", "overrides"])?;
    for p in &plan.preps {
        preps.write_record([
            p.id.to_string(),
            format!("samples/p{}.bin", p.id),
            overrides_text(&p.overrides),
        ])?;
    }
    let mut tasks = csv::Writer::from_writer(Vec::new());
    tasks.write_record(["task", "prep", "path", "backend", "dir", "overrides"])?;
    for t in &plan.tasks {
        tasks.write_record([
            t.id.to_string(),
            t.prep.to_string(),
            t.path.name().to_string(),
            backend_name(t.backend).to_string(),
            format!("runs/t{:04}", t.id),
            overrides_text(&t.overrides),
        ])?;
    }
    let files = [
        ("base.toml", plan.base.clone().into_bytes()),
        ("preps.csv", preps.into_inner()?),
        ("tasks.csv", tasks.into_inner()?),
    ];
    for (name, bytes) in &files {
        if let Ok(old) = std::fs::read(dir.join(name)) {
            if old != *bytes {
                return Err(anyhow!(
                    "{} holds another study (its {name} differs); use another --out or remove it",
                    dir.display()
                ))
                .class(Class::BadInput);
            }
        }
    }
    crate::output::write_atomic(&dir.join("study.toml"), study_text.as_bytes())?;
    for (name, bytes) in &files {
        crate::output::write_atomic(&dir.join(name), bytes)?;
    }
    std::fs::create_dir_all(dir.join("samples"))?;
    std::fs::create_dir_all(dir.join("runs"))?;
    if let Some(src) = &plan.source {
        if !prep_done(dir, 0) {
            let to = sample_path(dir, 0);
            crate::output::write_atomic(&to, &std::fs::read(src)?)?;
            // The sidecar last: it is what marks the preparation done. A sample saved without
            // one (a copied .bin) gets an empty one: nothing here reads it.
            let info = std::fs::read(run::sidecar(src)).unwrap_or_else(|_| b"{}".to_vec());
            crate::output::write_atomic(&run::sidecar(&to), &info)?;
        }
    }
    Ok(())
}

/// Read the plan back from a study directory (what a Slurm array task or `collect` sees).
pub fn read_plan(dir: &Path) -> Result<Plan> {
    (|| -> Result<Plan> {
        let base = std::fs::read_to_string(dir.join("base.toml")).context("no base.toml")?;
        let mut preps = Vec::new();
        let mut r = csv::Reader::from_path(dir.join("preps.csv")).context("no preps.csv")?;
        for rec in r.records() {
            let rec = rec?;
            preps.push(Prep {
                id: rec[0].parse()?,
                overrides: parse_overrides(&rec[2])?,
            });
        }
        let mut tasks = Vec::new();
        let mut r = csv::Reader::from_path(dir.join("tasks.csv")).context("no tasks.csv")?;
        for rec in r.records() {
            let rec = rec?;
            tasks.push(Task {
                id: rec[0].parse()?,
                prep: rec[1].parse()?,
                path: rec[2].parse().context("tasks.csv")?,
                backend: match &rec[3] {
                    "" => None,
                    name => Some(name.parse().context("tasks.csv")?),
                },
                overrides: parse_overrides(&rec[5])?,
            });
        }
        // The study file's name (else the directory's) and reference task.
        let file = std::fs::read_to_string(dir.join("study.toml"))
            .ok()
            .and_then(|t| toml::from_str::<StudyFile>(&t).ok())
            .unwrap_or_default();
        let name = file
            .name
            .or_else(|| dir.file_name().map(|s| s.to_string_lossy().into_owned()))
            .unwrap_or_default();
        Ok(Plan {
            name,
            reference: file.reference_task,
            base,
            preps,
            tasks,
            source: None,
        })
    })()
    .with_context(|| format!("{} is not a study directory", dir.display()))
    .class(Class::BadInput)
}

/// Whether a task's run has finished (its summary says ok).
pub fn task_done(dir: &Path, task: usize) -> bool {
    run::run_summary(&task_dir(dir, task)).0.as_deref() == Some("ok")
}

/// Whether a preparation's sample exists.
pub fn prep_done(dir: &Path, prep: usize) -> bool {
    run::sidecar(&sample_path(dir, prep)).exists()
}

/// Run preparation `prep` of the study in `dir` (resuming its checkpoint if there is one).
pub fn run_prep(dir: &Path, prep: usize, spec: &EngineSpec) -> Result<()> {
    let plan = read_plan(dir)?;
    let p = plan
        .preps
        .get(prep)
        .ok_or_else(|| anyhow!("the study in {} has no preparation {prep}", dir.display()))
        .class(Class::BadInput)?;
    if prep_done(dir, prep) {
        run::log(&format!("study: preparation {prep} is done"));
        return Ok(());
    }
    let cfg = config_of(&plan.base, &p.overrides)?;
    let out = sample_path(dir, prep);
    let resume = crate::checkpoint::path_for(&out).exists();
    run::prepare_to(&cfg, spec, &out, resume)?;
    Ok(())
}

/// Run task `task` of the study in `dir`: its shear from its preparation's sample (keeping a
/// finished run, resuming a checkpointed one).
pub fn run_task(dir: &Path, task: usize, spec: &EngineSpec) -> Result<Summary> {
    let mut s = run_tasks(dir, &[task], spec)?;
    Ok(s.remove(0))
}

/// A study job for a runner: a preparation, a task, or several tasks sheared together as the
/// systems of one engine (`group_tasks`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Job {
    Prep(usize),
    Task(usize),
    Tasks(Vec<usize>),
}

impl Job {
    /// The `triax study` arguments that run it.
    pub fn args(&self, dir: &Path) -> Vec<String> {
        let (what, k) = match self {
            Job::Prep(k) => ("prep", k.to_string()),
            Job::Task(k) => ("task", k.to_string()),
            Job::Tasks(ks) => (
                "tasks",
                ks.iter()
                    .map(|k| k.to_string())
                    .collect::<Vec<_>>()
                    .join(","),
            ),
        };
        vec![
            "study".into(),
            what.into(),
            dir.to_string_lossy().into_owned(),
            k,
        ]
    }

    fn label(&self) -> String {
        match self {
            Job::Prep(k) => format!("preparation p{k}"),
            Job::Task(k) => format!("task t{k:04}"),
            Job::Tasks(ks) => format!(
                "tasks {} (one engine)",
                ks.iter()
                    .map(|k| format!("t{k:04}"))
                    .collect::<Vec<_>>()
                    .join("+")
            ),
        }
    }

    fn log_name(&self) -> String {
        match self {
            Job::Prep(k) => format!("prep-{k}.log"),
            Job::Task(k) => format!("task-{k:04}.log"),
            Job::Tasks(ks) => format!("tasks-{:04}-{}.log", ks[0], ks.len()),
        }
    }
}

/// The task jobs of `tasks`, those that can share an engine grouped into `Job::Tasks` of at most
/// `engine::MAX_SYSTEMS_PER_ENGINE`: the same `protocol::batch_key`, samples of one size, the same
/// backend (what `run::shear_runs_to` batches). Pressures, stress paths and seeds of one study
/// group; points at different time steps (the time-step sweep) do not.
pub fn group_tasks(plan: &Plan, tasks: &[Job]) -> Result<Vec<Job>> {
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    let mut out = Vec::new();
    for j in tasks {
        let Job::Task(k) = j else {
            out.push(j.clone());
            continue;
        };
        let t = &plan.tasks[*k];
        let cfg = config_of(&plan.base, &t.overrides)?;
        let prep = plan.preps.iter().find(|p| p.id == t.prep);
        let particles = match prep {
            Some(p) => config_of(&plan.base, &p.overrides)?.sample.particles,
            None => cfg.sample.particles,
        };
        let key = format!(
            "{:?}|{particles}|{}",
            t.backend,
            crate::protocol::batch_key(&cfg)
        );
        match groups
            .iter_mut()
            .find(|(g, ks)| *g == key && ks.len() < crate::engine::MAX_SYSTEMS_PER_ENGINE)
        {
            Some((_, ks)) => ks.push(*k),
            None => groups.push((key, vec![*k])),
        }
    }
    out.extend(groups.into_iter().map(|(_, ks)| {
        if ks.len() == 1 {
            Job::Task(ks[0])
        } else {
            Job::Tasks(ks)
        }
    }));
    Ok(out)
}

/// Run the tasks `tasks` of the study in `dir` together (`run::shear_runs_to`: one engine for
/// those that can share one), keeping finished runs and resuming checkpointed ones.
pub fn run_tasks(dir: &Path, tasks: &[usize], spec: &EngineSpec) -> Result<Vec<Summary>> {
    let plan = read_plan(dir)?;
    let mut cfgs = Vec::with_capacity(tasks.len());
    let mut samples: Vec<(usize, crate::engine::State)> = Vec::new();
    let mut backend = None;
    for &task in tasks {
        let t = plan
            .tasks
            .get(task)
            .ok_or_else(|| anyhow!("the study in {} has no task {task}", dir.display()))
            .class(Class::BadInput)?;
        if backend.is_some() && backend != Some(t.backend) {
            return Err(anyhow!("tasks {tasks:?} ask for different backends"))
                .class(Class::BadInput);
        }
        backend = Some(t.backend);
        cfgs.push(config_of(&plan.base, &t.overrides)?);
        if !samples.iter().any(|(p, _)| *p == t.prep) {
            if !prep_done(dir, t.prep) {
                return Err(anyhow!(
                    "task {task}: its sample {} is not prepared yet (run preparation {} first)",
                    sample_path(dir, t.prep).display(),
                    t.prep
                ))
                .class(Class::BadInput);
            }
            samples.push((
                t.prep,
                crate::sample::load(&sample_path(dir, t.prep))?.state,
            ));
        }
    }
    let spec = match backend.flatten() {
        Some(b) if b != spec.backend => EngineSpec {
            backend: b,
            ..spec.clone()
        }
        .resolve(),
        _ => spec.clone(),
    };
    let targets: Vec<run::RunTarget> = tasks
        .iter()
        .zip(&cfgs)
        .map(|(&task, cfg)| {
            let t = &plan.tasks[task];
            run::RunTarget {
                cfg,
                sample: &samples.iter().find(|(p, _)| *p == t.prep).unwrap().1,
                path: t.path,
                out: task_dir(dir, task),
            }
        })
        .collect();
    run::shear_runs_to(&spec, &targets, None, Resume::IfAny)
}

/// What is left to do: preparations without a sample, then tasks without a finished run.
pub fn pending(dir: &Path, plan: &Plan) -> (Vec<Job>, Vec<Job>) {
    pending_of(dir, plan, None)
}

/// `pending`, for the tasks in `only` (and the preparations they need) if given.
pub fn pending_of(dir: &Path, plan: &Plan, only: Option<&[usize]>) -> (Vec<Job>, Vec<Job>) {
    let chosen = |t: &&Task| only.is_none_or(|o| o.contains(&t.id));
    let needed: Vec<usize> = plan.tasks.iter().filter(chosen).map(|t| t.prep).collect();
    let preps = plan
        .preps
        .iter()
        .filter(|p| needed.contains(&p.id) && !prep_done(dir, p.id))
        .map(|p| Job::Prep(p.id))
        .collect();
    let tasks = plan
        .tasks
        .iter()
        .filter(chosen)
        .filter(|t| !task_done(dir, t.id))
        .map(|t| Job::Task(t.id))
        .collect();
    (preps, tasks)
}

/// A task list like `0-5,9,12-13` (task ids, ranges inclusive).
pub fn parse_task_list(s: &str, tasks: usize) -> Result<Vec<usize>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let (a, b): (usize, usize) = (
            a.trim()
                .parse()
                .with_context(|| format!("--tasks: '{part}'"))?,
            b.trim()
                .parse()
                .with_context(|| format!("--tasks: '{part}'"))?,
        );
        if a > b || b >= tasks {
            bail!(
                "--tasks: '{part}' is not a range of task ids 0–{}",
                tasks.saturating_sub(1)
            );
        }
        out.extend(a..=b);
    }
    Ok(out)
}

/// How the local runner runs a study's jobs: `jobs` at a time, `threads` each, with `extra`
/// arguments (the backend and adapter the runner was started with) on every child.
#[derive(Clone, Debug)]
pub struct Local {
    pub jobs: usize,
    pub threads: usize,
    pub extra: Vec<String>,
    /// Tasks that can share an engine run as one job (`group_tasks`): on a GPU, where one engine
    /// advances them all in the same dispatches.
    pub share_engine: bool,
}

impl Local {
    /// Default jobs: one per core on the CPU, one when the children run on a GPU (`on_gpu`: the
    /// card is shared); threads: the cores shared out between the jobs unless `threads` (> 0)
    /// says. The children get `backend` and `adapter` as given.
    pub fn new(
        jobs: Option<usize>,
        threads: usize,
        backend: Backend,
        on_gpu: bool,
        adapter: Option<&str>,
    ) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let jobs = jobs.unwrap_or(if on_gpu { 1 } else { cores }).max(1);
        let threads = if threads > 0 {
            threads
        } else {
            (cores / jobs).max(1)
        };
        let mut extra = vec!["--backend".to_string(), backend.to_string()];
        if let Some(a) = adapter {
            extra.extend(["--adapter".to_string(), a.to_string()]);
        }
        Local {
            jobs,
            threads,
            extra,
            share_engine: on_gpu,
        }
    }

    /// Run `pending` (`pending_of`) of `plan` in `dir`: every preparation, then every task, as
    /// child processes of `exe` (this triax). A failed job is reported and the others go on; a
    /// task whose preparation failed is not started. Returns the failed jobs.
    pub fn run(
        &self,
        exe: &Path,
        dir: &Path,
        plan: &Plan,
        (preps, tasks): (Vec<Job>, Vec<Job>),
    ) -> Result<Vec<Job>> {
        let logs = dir.join("logs");
        std::fs::create_dir_all(&logs)?;
        let mut failed = self.batch(exe, dir, &preps, &logs)?;
        let bad_preps: Vec<usize> = failed
            .iter()
            .filter_map(|j| match j {
                Job::Prep(k) => Some(*k),
                _ => None,
            })
            .collect();
        let (runnable, blocked): (Vec<Job>, Vec<Job>) =
            tasks.iter().cloned().partition(|j| match j {
                Job::Task(t) => !bad_preps.contains(&plan.tasks[*t].prep),
                _ => true,
            });
        for j in &blocked {
            run::log(&format!(
                "study: {} not started: its preparation failed",
                j.label()
            ));
        }
        failed.extend(blocked);
        let runnable = if self.share_engine {
            group_tasks(plan, &runnable)?
        } else {
            runnable
        };
        failed.extend(self.batch(exe, dir, &runnable, &logs)?);
        Ok(failed)
    }
}

/// A task outlives a killed runner only to compete with the re-run that resumes it (two writers of
/// one run directory): on Linux the kernel sends each child SIGTERM when the runner dies, however
/// it dies. The child then stops where it is; its checkpoint (`run.checkpoint_minutes`) is what the
/// re-run resumes from.
fn die_with_parent(cmd: &mut std::process::Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: between fork and exec only async-signal-safe calls (prctl, getppid, _exit).
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The runner died before the prctl took hold.
                if libc::getppid() != parent {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

impl Local {
    /// `queue`, `jobs` at a time; the jobs that failed.
    fn batch(&self, exe: &Path, dir: &Path, queue: &[Job], logs: &Path) -> Result<Vec<Job>> {
        let Local {
            jobs,
            threads,
            ref extra,
            ..
        } = *self;
        use std::process::{Child, Command, Stdio};
        use std::time::Instant;
        let start = Instant::now();
        let mut next = 0;
        let mut running: Vec<(Job, Child, Instant)> = Vec::new();
        let mut failed = Vec::new();
        let mut finished = 0usize;
        while next < queue.len() || !running.is_empty() {
            while running.len() < jobs.max(1) && next < queue.len() {
                let job = queue[next].clone();
                next += 1;
                let log = std::fs::File::create(logs.join(job.log_name()))?;
                let mut cmd = Command::new(exe);
                cmd.args(job.args(dir))
                    .args(["--threads", &threads.to_string()])
                    .args(extra)
                    .stdin(Stdio::null())
                    .stdout(log.try_clone()?)
                    .stderr(log);
                die_with_parent(&mut cmd);
                let child = cmd
                    .spawn()
                    .with_context(|| format!("cannot start {}", exe.display()))?;
                run::log(&format!("study: started {}", job.label()));
                running.push((job, child, Instant::now()));
            }
            std::thread::sleep(std::time::Duration::from_millis(200));
            let mut k = 0;
            while k < running.len() {
                if let Some(status) = running[k].1.try_wait()? {
                    let (job, _, t0) = running.remove(k);
                    finished += 1;
                    let left = queue.len() - finished;
                    // Jobs finish `jobs` at a time, so the elapsed time per finished job is the pace.
                    let eta = start.elapsed().as_secs_f64() / finished as f64 * left as f64;
                    if status.success() {
                        run::log(&format!(
                            "study: {} done in {:.0} s ({finished}/{}, about {:.0} s left)",
                            job.label(),
                            t0.elapsed().as_secs_f64(),
                            queue.len(),
                            eta
                        ));
                    } else {
                        run::log(&format!(
                            "study: {} FAILED (exit code {}), see its log in {}",
                            job.label(),
                            status.code().unwrap_or(-1),
                            logs.display()
                        ));
                        failed.push(job);
                    }
                } else {
                    k += 1;
                }
            }
        }
        Ok(failed)
    }
}

/// The Slurm runner's two batch scripts: an array over the pending preparations, and an array
/// over the tasks that runs after it (`--dependency=afterok`, added at submission). Each array
/// task runs `triax study prep|task DIR $SLURM_ARRAY_TASK_ID`, which finds its parameters in
/// DIR/preps.csv or DIR/tasks.csv (finished ones return at once).
pub fn sbatch_scripts(
    exe: &Path,
    dir: &Path,
    plan: &Plan,
    slurm: &SlurmConfig,
) -> (String, String) {
    // With GPUs, one array index per group of tasks that share an engine (`task_groups`).
    let groups = (slurm.gpus_per_task > 0)
        .then(|| task_groups(plan).ok())
        .flatten();
    let script = |what: &str, count: usize| {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!("#SBATCH --job-name=triax-{}-{what}\n", plan.name);
        s += &format!(
            "#SBATCH --array=0-{}%{}\n",
            count.saturating_sub(1),
            slurm.max_parallel.max(1)
        );
        s += &format!("#SBATCH --cpus-per-task={}\n", slurm.cpus_per_task.max(1));
        if slurm.gpus_per_task > 0 {
            s += &format!("#SBATCH --gres=gpu:{}\n", slurm.gpus_per_task);
        }
        s += &format!("#SBATCH --time={}\n", slurm.time);
        if let Some(p) = &slurm.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        s += &format!("#SBATCH --output={}/logs/{what}-%a.log\n", dir.display());
        let backend = if slurm.gpus_per_task > 0 {
            "gpu"
        } else {
            "cpu"
        };
        s += &format!(
            "exec {} study {what} {} \"$SLURM_ARRAY_TASK_ID\" --threads {} --backend {backend}\n",
            exe.display(),
            dir.display(),
            slurm.cpus_per_task.max(1)
        );
        s
    };
    let tasks = match &groups {
        Some(g) => script("group", g.len()),
        None => script("task", plan.tasks.len()),
    };
    (script("prep", plan.preps.len()), tasks)
}

/// Every task of `plan` in the groups that share one engine (`group_tasks`), in a fixed order:
/// a Slurm array index on a GPU node runs one group (`triax study group DIR K`).
pub fn task_groups(plan: &Plan) -> Result<Vec<Vec<usize>>> {
    let all: Vec<Job> = plan.tasks.iter().map(|t| Job::Task(t.id)).collect();
    Ok(group_tasks(plan, &all)?
        .into_iter()
        .map(|j| match j {
            Job::Tasks(ks) => ks,
            Job::Task(k) => vec![k],
            Job::Prep(_) => unreachable!("group_tasks keeps the jobs it is given"),
        })
        .collect())
}

/// Run group `group` of `task_groups` of the study in `dir` (`run_tasks`).
pub fn run_task_group(dir: &Path, group: usize, spec: &EngineSpec) -> Result<Vec<Summary>> {
    let plan = read_plan(dir)?;
    let groups = task_groups(&plan)?;
    let tasks = groups
        .get(group)
        .ok_or_else(|| anyhow!("the study in {} has no task group {group}", dir.display()))
        .class(Class::BadInput)?;
    run_tasks(dir, tasks, spec)
}

/// The commands that submit a study to Slurm: the preparation array, then the task array after it.
pub fn sbatch_commands(dir: &Path) -> (Vec<String>, Vec<String>) {
    let prep = vec![
        "sbatch".into(),
        "--parsable".into(),
        dir.join("prep.sbatch").to_string_lossy().into_owned(),
    ];
    let task = vec![
        "sbatch".into(),
        "--parsable".into(),
        "--dependency=afterok:PREP_JOB_ID".into(),
        dir.join("study.sbatch").to_string_lossy().into_owned(),
    ];
    (prep, task)
}

/// Write DIR/prep.sbatch and DIR/study.sbatch (and DIR/logs) for the study in `out` (`dir`, its
/// absolute path, is what the scripts name); returns the two submit commands.
pub fn write_sbatch(
    exe: &Path,
    out: &Path,
    dir: &Path,
    plan: &Plan,
    slurm: &SlurmConfig,
) -> Result<(Vec<String>, Vec<String>)> {
    let (prep_sh, task_sh) = sbatch_scripts(exe, dir, plan, slurm);
    crate::output::write_atomic(&out.join("prep.sbatch"), prep_sh.as_bytes())?;
    crate::output::write_atomic(&out.join("study.sbatch"), task_sh.as_bytes())?;
    std::fs::create_dir_all(out.join("logs"))?;
    Ok(sbatch_commands(dir))
}

/// Submit the preparation array, then the task array depending on it; their job ids.
pub fn submit(prep_cmd: &[String], task_cmd: &[String]) -> Result<(String, String)> {
    let sbatch = |args: &[String]| -> Result<String> {
        let o = std::process::Command::new(&args[0])
            .args(&args[1..])
            .output()
            .with_context(|| format!("cannot run {} (is Slurm installed?)", args[0]))?;
        if !o.status.success() {
            bail!(
                "{} failed: {}",
                args.join(" "),
                String::from_utf8_lossy(&o.stderr).trim()
            );
        }
        // --parsable prints "jobid" or "jobid;cluster".
        Ok(String::from_utf8_lossy(&o.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or("")
            .to_string())
    };
    let prep_id = sbatch(prep_cmd)?;
    let task_cmd: Vec<String> = task_cmd
        .iter()
        .map(|a| a.replace("PREP_JOB_ID", &prep_id))
        .collect();
    let task_id = sbatch(&task_cmd)?;
    Ok((prep_id, task_id))
}

/// One row of study.csv.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StudyRow {
    pub task: usize,
    pub prep: usize,
    pub path: String,
    pub overrides: String,
    pub status: String,
    pub particles: usize,
    pub e0: f64,
    pub cn0: f64,
    pub peak_ratio: f64,
    pub eps1_at_peak: f64,
    /// Mobilised friction angle at the peak and at the end: sin φ = (σ1 − σ3)/(σ1 + σ3) (degrees).
    pub phi_peak_deg: f64,
    pub phi_end_deg: f64,
    pub ratio_at_end: f64,
    pub b_at_peak: f64,
    pub b_at_end: f64,
    pub servo_mean_dev_pa: f64,
    pub wall_seconds: f64,
    pub particle_steps_per_second: f64,
    /// Inertial number I = ε̇ d √(ρ/p) of the shear (ε̇ the axial strain rate, d the mean
    /// diameter, p the confining pressure).
    pub inertial_number: f64,
    /// Against the study's reference task (NaN without one): |peak/peak_ref − 1|, and the RMS
    /// differences of σ1/σ3 and εv over ε1 ≤ 3 % relative to the reference's range there.
    pub peak_error: f64,
    pub ratio_rms_error: f64,
    pub epsv_rms_error: f64,
    /// Largest kinetic energy over ε1 ≤ 3 %, relative to p·V of the sample (a quasi-static test
    /// keeps it far below 1e-4).
    pub kinetic_energy_max: f64,
}

impl StudyRow {
    /// A task's row before anything is known of its run (every measurement NaN).
    fn pending(t: &Task, status: String) -> Self {
        let nan = f64::NAN;
        StudyRow {
            task: t.id,
            prep: t.prep,
            path: t.path.name().into(),
            overrides: overrides_text(&t.overrides),
            status,
            particles: 0,
            e0: nan,
            cn0: nan,
            peak_ratio: nan,
            eps1_at_peak: nan,
            phi_peak_deg: nan,
            phi_end_deg: nan,
            ratio_at_end: nan,
            b_at_peak: nan,
            b_at_end: nan,
            servo_mean_dev_pa: nan,
            wall_seconds: nan,
            particle_steps_per_second: nan,
            inertial_number: nan,
            peak_error: nan,
            ratio_rms_error: nan,
            epsv_rms_error: nan,
            kinetic_energy_max: nan,
        }
    }
}

/// φ from σ1/σ3: sin φ = (R − 1)/(R + 1).
pub fn friction_angle_deg(ratio: f64) -> f64 {
    ((ratio - 1.0) / (ratio + 1.0)).asin().to_degrees()
}

/// Merge every task's summary into DIR/study.csv (unfinished tasks as rows with their status) and
/// draw the study's figure: peak friction angle against the first numeric key the tasks vary
/// (other than the seed), one line per path, mean ± standard deviation over the rest.
pub fn collect(dir: &Path) -> Result<Vec<StudyRow>> {
    let plan = read_plan(dir)?;
    let mut rows = Vec::new();
    for t in &plan.tasks {
        let (status, s) = run::run_summary(&task_dir(dir, t.id));
        let mut row = StudyRow::pending(t, status.unwrap_or_else(|| "pending".into()));
        if let Some(s) = s {
            row.particles = s.particles;
            row.e0 = s.e0;
            row.cn0 = s.cn0;
            row.peak_ratio = s.peak_ratio;
            row.eps1_at_peak = s.eps1_at_peak;
            row.phi_peak_deg = friction_angle_deg(s.peak_ratio);
            row.phi_end_deg = friction_angle_deg(s.ratio_at_end);
            row.ratio_at_end = s.ratio_at_end;
            row.b_at_peak = s.b_at_peak;
            row.b_at_end = s.b_at_end;
            row.servo_mean_dev_pa = s.servo_mean_dev_pa;
            row.wall_seconds = s.wall_seconds;
            row.particle_steps_per_second = s.particle_steps_per_second;
        }
        rows.push(row);
    }
    accuracy(dir, &plan, &mut rows)?;
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in &rows {
        w.serialize(r)?;
    }
    crate::output::write_atomic(&dir.join("study.csv"), &w.into_inner()?)?;
    if plan.reference.is_some() {
        speed_accuracy_charts(dir, &plan, &rows)?;
    }
    if let Some(key) = varied_key(&plan) {
        let curves = angle_curves(&plan, &rows, &key);
        if curves.iter().any(|c| !c.1.is_empty()) {
            crate::report::write_errorbars(
                dir,
                "study_friction_angle",
                &format!("{}: peak friction angle, mean ± sd", plan.name),
                &key,
                "peak φ (degrees)",
                curves,
            )?;
        }
    }
    Ok(rows)
}

/// ε1 up to which the series are compared with the reference.
const COMPARE_TO: f64 = 0.03;

fn read_rows(dir: &Path) -> Option<Vec<crate::measure::Row>> {
    let mut r = csv::Reader::from_path(dir.join("series.csv")).ok()?;
    r.deserialize().collect::<std::result::Result<_, _>>().ok()
}

/// `y` of the series (eps1, y) at `x`, linearly interpolated (NaN outside).
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let k = xs.partition_point(|&v| v < x);
    if k == 0 {
        return if xs.first() == Some(&x) {
            ys[0]
        } else {
            f64::NAN
        };
    }
    if k >= xs.len() {
        return f64::NAN;
    }
    let t = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
    ys[k - 1] + t * (ys[k] - ys[k - 1])
}

/// RMS of (a − b) over the finite pairs, relative to the range of b.
fn rms_rel(a: &[f64], b: &[f64]) -> f64 {
    let pairs: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x, *y))
        .collect();
    let (lo, hi) = pairs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p.1), h.max(p.1))
        });
    if pairs.is_empty() || hi <= lo {
        return f64::NAN;
    }
    (pairs.iter().map(|(x, y)| (x - y).powi(2)).sum::<f64>() / pairs.len() as f64).sqrt()
        / (hi - lo)
}

/// The inertial number, the kinetic energy, and with a reference the errors of every task.
fn accuracy(dir: &Path, plan: &Plan, rows: &mut [StudyRow]) -> Result<()> {
    let series: Vec<Option<Vec<crate::measure::Row>>> = plan
        .tasks
        .iter()
        .zip(rows.iter())
        .map(|(t, r)| {
            (r.status == "ok")
                .then(|| read_rows(&task_dir(dir, t.id)))
                .flatten()
        })
        .collect();
    for (k, t) in plan.tasks.iter().enumerate() {
        let cfg = config_of(&plan.base, &t.overrides)?;
        let d = 0.5 * (cfg.sample.d_min + cfg.sample.d_max);
        let p = cfg.shear.confining_pressure;
        let rate = cfg.shear.strain_per_step / cfg.run.dt;
        rows[k].inertial_number = rate * d * (cfg.material.density / p).sqrt();
        if let Some(s) = &series[k] {
            // p·V of the sample from its first row: V = solid volume (1 + e).
            let solid = cfg.sample.particles as f64 * std::f64::consts::PI / 6.0 * d.powi(3);
            let pv = p * solid * (1.0 + s[0].void_ratio);
            rows[k].kinetic_energy_max = s
                .iter()
                .filter(|r| r.eps1 <= COMPARE_TO)
                .map(|r| r.kinetic_energy)
                .fold(0.0, f64::max)
                / pv;
        }
    }
    let Some(reference) = plan.reference else {
        return Ok(());
    };
    let Some(Some(ref_rows)) = series.get(reference) else {
        return Ok(());
    };
    let within: Vec<&crate::measure::Row> =
        ref_rows.iter().filter(|r| r.eps1 <= COMPARE_TO).collect();
    let x: Vec<f64> = within.iter().map(|r| r.eps1).collect();
    let ref_ratio: Vec<f64> = within.iter().map(|r| r.ratio).collect();
    let ref_epsv: Vec<f64> = within.iter().map(|r| r.epsv).collect();
    let ref_peak = rows[reference].peak_ratio;
    for (k, s) in series.iter().enumerate() {
        let Some(s) = s else { continue };
        let xs: Vec<f64> = s.iter().map(|r| r.eps1).collect();
        let at = |f: fn(&crate::measure::Row) -> f64| -> Vec<f64> {
            let ys: Vec<f64> = s.iter().map(f).collect();
            x.iter().map(|&e| interpolate(&xs, &ys, e)).collect()
        };
        rows[k].ratio_rms_error = rms_rel(&at(|r| r.ratio), &ref_ratio);
        rows[k].epsv_rms_error = rms_rel(&at(|r| r.epsv), &ref_epsv);
        rows[k].peak_error = (rows[k].peak_ratio / ref_peak - 1.0).abs();
    }
    Ok(())
}

/// What a task varies, for chart labels: its first override other than the seed.
fn lever(t: &Task) -> String {
    t.overrides
        .iter()
        .find(|(k, _)| k != "sample.seed")
        .map(|(k, _)| k.rsplit('.').next().unwrap_or(k).to_string())
        .unwrap_or_else(|| "reference".into())
}

/// speed_accuracy.png (peak error against wall time, one line per lever, the points its settings)
/// and error_vs_inertial_number.png.
fn speed_accuracy_charts(dir: &Path, plan: &Plan, rows: &[StudyRow]) -> Result<()> {
    let mut by_lever: BTreeMap<String, Vec<(f64, f64, f64)>> = BTreeMap::new();
    for (t, r) in plan.tasks.iter().zip(rows) {
        // A perfect match (the reference itself) has no place on a log axis.
        if r.peak_error.is_finite() && r.peak_error > 0.0 && r.wall_seconds > 0.0 {
            by_lever.entry(lever(t)).or_default().push((
                r.wall_seconds.log10(),
                r.peak_error.log10(),
                r.inertial_number.log10(),
            ));
        }
    }
    let mut pareto = Vec::new();
    let mut vs_i = Vec::new();
    for (name, mut pts) in by_lever {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        pareto.push((name.clone(), pts.iter().map(|p| (p.0, p.1)).collect()));
        let mut by_i: Vec<(f64, f64)> = pts.iter().map(|p| (p.2, p.1)).collect();
        by_i.sort_by(|a, b| a.0.total_cmp(&b.0));
        vs_i.push((name, by_i));
    }
    crate::report::write_xy(
        dir,
        "speed_accuracy",
        "Peak σ1/σ3 error against wall time, per lever",
        "log10 wall time (s)",
        "log10 |peak/peak_ref − 1|",
        pareto,
    )?;
    crate::report::write_xy(
        dir,
        "error_vs_inertial_number",
        "Peak σ1/σ3 error against the inertial number",
        "log10 I",
        "log10 |peak/peak_ref − 1|",
        vs_i,
    )
}

/// The first key the tasks vary with numeric values, other than the seed.
fn varied_key(plan: &Plan) -> Option<String> {
    let mut values: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    let mut order = Vec::new();
    for t in &plan.tasks {
        for (k, v) in &t.overrides {
            if !values.contains_key(k.as_str()) {
                order.push(k.as_str());
            }
            let e = values.entry(k.as_str()).or_default();
            if !e.contains(&v.as_str()) {
                e.push(v.as_str());
            }
        }
    }
    order
        .into_iter()
        .filter(|k| *k != "sample.seed")
        .find(|k| {
            let v = &values[k];
            v.len() > 1 && v.iter().all(|x| x.parse::<f64>().is_ok())
        })
        .map(String::from)
}

/// Per path: (x, mean, sd) of the peak friction angle over the tasks at each value of `key`.
fn angle_curves(plan: &Plan, rows: &[StudyRow], key: &str) -> Vec<crate::report::ErrorSeries> {
    let mut out = Vec::new();
    for path in [StressPath::Ctc, StressPath::Psc] {
        let mut at: BTreeMap<u64, (f64, Vec<f64>)> = BTreeMap::new();
        for (t, r) in plan.tasks.iter().zip(rows) {
            if t.path != path || !r.phi_peak_deg.is_finite() {
                continue;
            }
            let Some(x) = t
                .overrides
                .iter()
                .find(|(k, _)| k == key)
                .and_then(|(_, v)| v.parse::<f64>().ok())
            else {
                continue;
            };
            at.entry(x.to_bits())
                .or_insert((x, Vec::new()))
                .1
                .push(r.phi_peak_deg);
        }
        let mut pts: Vec<(f64, f64, f64)> = at
            .values()
            .map(|(x, v)| {
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let sd = if v.len() > 1 {
                    (v.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
                } else {
                    0.0
                };
                (*x, m, sd)
            })
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if !pts.is_empty() {
            out.push((path.name().to_uppercase(), pts));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn study(text: &str) -> Plan {
        let file: StudyFile = toml::from_str(text).unwrap();
        expand(&file, "t", "").unwrap()
    }

    #[test]
    fn grid_times_list_with_shared_preparations() {
        let plan = study(
            r#"
            [grid]
            path = ["ctc", "psc"]
            "sample.seed" = [1, 2]
            [[list]]
            "prepare.pressure" = 50e3
            "shear.confining_pressure" = 50e3
            [[list]]
            "prepare.pressure" = 100e3
            "shear.confining_pressure" = 100e3
            "#,
        );
        // 2 paths × 2 seeds × 2 pressures; a preparation per (seed, pressure), shared by paths.
        assert_eq!(plan.tasks.len(), 8);
        assert_eq!(plan.preps.len(), 4);
        for p in 0..4 {
            let users: Vec<&Task> = plan.tasks.iter().filter(|t| t.prep == p).collect();
            assert_eq!(users.len(), 2);
            assert_ne!(users[0].path, users[1].path);
            assert_eq!(users[0].overrides, users[1].overrides);
        }
        // The preparation's overrides leave out the shear's keys.
        assert!(plan
            .preps
            .iter()
            .all(|p| p.overrides.iter().all(|(k, _)| !k.starts_with("shear."))));
        // Ids are positions.
        assert!(plan.tasks.iter().enumerate().all(|(k, t)| t.id == k));
    }

    #[test]
    fn shear_keys_and_friction_share_the_sample() {
        let plan = study(
            r#"
            [grid]
            "shear.strain_per_step" = [2e-7, 4e-7, 1e-6]
            "material.friction" = [0.3, 0.5]
            "#,
        );
        assert_eq!(plan.tasks.len(), 6);
        assert_eq!(plan.preps.len(), 1);
    }

    #[test]
    fn shear_only_keys_share_the_sample() {
        let plan = study(
            "shear_only_keys = [\"run.dt\"]\n[[list]]\n[[list]]\n\"run.dt\" = 5e-7\n[[list]]\n\"run.servo_interval\" = 20\n",
        );
        assert_eq!(plan.tasks.len(), 3);
        // The dt task shares the base sample; the servo interval still makes its own.
        assert_eq!(
            plan.tasks.iter().map(|t| t.prep).collect::<Vec<_>>(),
            [0, 0, 1]
        );
        assert!(plan.preps[0].overrides.is_empty());
    }

    #[test]
    fn bad_keys_and_values_name_the_task() {
        let file: StudyFile = toml::from_str("[grid]\n\"material.kn\" = [1e6, -1.0]\n").unwrap();
        let e = format!("{:#}", expand(&file, "t", "").unwrap_err());
        assert!(e.contains("task 1") && e.contains("material.kn"), "{e}");
        let file: StudyFile = toml::from_str("[grid]\npath = [\"triaxial\"]\n").unwrap();
        assert!(format!("{:#}", expand(&file, "t", "").unwrap_err()).contains("ctc"));
        let file: StudyFile = toml::from_str("[grid]\n\"shear.nope\" = [1]\n").unwrap();
        assert!(format!("{:#}", expand(&file, "t", "").unwrap_err()).contains("shear.nope"));
        assert!(toml::from_str::<StudyFile>("[grids]\n").is_err());
    }

    #[test]
    fn overrides_round_trip_through_the_csv_text() {
        let o = vec![
            ("prepare.method".to_string(), "\"damped\"".to_string()),
            ("prepare.stages".to_string(), "[0.5, 1.0]".to_string()),
            ("shear.max_axial_strain".to_string(), "0.01".to_string()),
        ];
        assert_eq!(parse_overrides(&overrides_text(&o)).unwrap(), o);
        let cfg = config_of("", &o).unwrap();
        assert_eq!(cfg.prepare.stages, vec![0.5, 1.0]);
        assert_eq!(cfg.shear.max_axial_strain, 0.01);
    }

    #[test]
    fn plan_files_round_trip_and_refuse_another_study() {
        let dir = std::env::temp_dir().join(format!("triax-study-unit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let plan = study(
            "[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2, 3]\nbackend = [\"cpu\"]\n",
        );
        write_plan(&dir, "", &plan).unwrap();
        let back = read_plan(&dir).unwrap();
        assert_eq!(back.tasks, plan.tasks);
        assert_eq!(back.preps, plan.preps);
        // The same plan again is fine (a re-run); another one is refused.
        write_plan(&dir, "", &plan).unwrap();
        let other = study("[grid]\n\"sample.seed\" = [7]\n");
        let e = write_plan(&dir, "", &other).unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn pending_skips_finished_tasks_and_prepared_samples() {
        let dir = std::env::temp_dir().join(format!("triax-study-pend-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let plan = study("[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2]\n");
        write_plan(&dir, "", &plan).unwrap();
        let (p, t) = pending(&dir, &plan);
        assert_eq!((p.len(), t.len()), (2, 4));
        std::fs::write(run::sidecar(&sample_path(&dir, 1)), "{}").unwrap();
        for (task, status) in [(0, "ok"), (1, "failed")] {
            std::fs::create_dir_all(task_dir(&dir, task)).unwrap();
            std::fs::write(
                task_dir(&dir, task).join("summary.json"),
                format!("{{\"status\": \"{status}\"}}"),
            )
            .unwrap();
        }
        let (p, t) = pending(&dir, &plan);
        assert_eq!(p, vec![Job::Prep(0)]);
        // A failed task is tried again; a finished one is not.
        assert_eq!(t, vec![Job::Task(1), Job::Task(2), Job::Task(3)]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn task_lists_and_their_preparations() {
        assert_eq!(
            parse_task_list("0-2, 5,7-7", 8).unwrap(),
            vec![0, 1, 2, 5, 7]
        );
        assert!(parse_task_list("3-9", 8).is_err());
        assert!(parse_task_list("x", 8).is_err());
        let dir = std::env::temp_dir().join(format!("triax-study-only-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let plan = study("[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2]\n");
        write_plan(&dir, "", &plan).unwrap();
        // Tasks 0 and 2 are CTC and PSC of seed 1: one preparation.
        let (p, t) = pending_of(&dir, &plan, Some(&[0, 2]));
        assert_eq!(p, vec![Job::Prep(0)]);
        assert_eq!(t, vec![Job::Task(0), Job::Task(2)]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn sbatch_scripts_hold_the_array_and_the_dependency() {
        let plan = study("[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2, 3]\n");
        let slurm = SlurmConfig {
            max_parallel: 4,
            partition: Some("short".into()),
            ..Default::default()
        };
        let (prep, task) =
            sbatch_scripts(Path::new("/opt/triax"), Path::new("out/s"), &plan, &slurm);
        assert!(prep.contains("#SBATCH --array=0-2%4\n"), "{prep}");
        assert!(task.contains("#SBATCH --array=0-5%4\n"), "{task}");
        assert!(task.contains("#SBATCH --partition=short\n"));
        assert!(task.contains("#SBATCH --cpus-per-task=2\n"));
        assert!(
            task.contains("study task out/s \"$SLURM_ARRAY_TASK_ID\""),
            "{task}"
        );
        assert!(!task.contains("--gres"));
        let (_, sub) = sbatch_commands(Path::new("out/s"));
        assert!(sub.iter().any(|a| a == "--dependency=afterok:PREP_JOB_ID"));
        // On GPU nodes an array index runs a group of tasks that share one engine: here the six
        // tasks (two paths, three seeds of one size) are one group.
        let gpu = SlurmConfig {
            gpus_per_task: 1,
            ..slurm
        };
        assert_eq!(task_groups(&plan).unwrap(), vec![vec![0, 1, 2, 3, 4, 5]]);
        let (_, task) = sbatch_scripts(Path::new("/opt/triax"), Path::new("out/s"), &plan, &gpu);
        assert!(task.contains("#SBATCH --array=0-0%4\n"), "{task}");
        assert!(task.contains("#SBATCH --gres=gpu:1\n"), "{task}");
        assert!(
            task.contains("study group out/s \"$SLURM_ARRAY_TASK_ID\"")
                && task.contains("--backend gpu"),
            "{task}"
        );
    }

    #[test]
    fn collect_merges_summaries_and_draws_the_envelope() {
        let dir = std::env::temp_dir().join(format!("triax-study-coll-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let plan = study(
            "[grid]\npath = [\"ctc\", \"psc\"]\n\"shear.confining_pressure\" = [50e3, 100e3]\n\"sample.seed\" = [1, 2]\n",
        );
        write_plan(&dir, "", &plan).unwrap();
        // Synthetic summaries: PSC stronger than CTC, and one task left unfinished.
        for t in &plan.tasks[..plan.tasks.len() - 1] {
            let ratio = match t.path {
                StressPath::Ctc => 3.0,
                StressPath::Psc => 4.0,
            } + 0.01 * t.id as f64;
            let s = serde_json::json!({
                "status": "ok", "path": t.path.name(), "backend": "cpu", "device": "", "threads": 1,
                "particles": 1000, "steps": 10, "wall_seconds": 1.0, "particle_steps_per_second": 1e4,
                "e0": 0.55, "cn0": 6.0, "peak_ratio": ratio, "eps1_at_peak": 0.02, "b_at_peak": null,
                "ratio_at_end": ratio - 0.5, "b_at_end": 0.3, "eps1_end": 0.1, "servo_mean_dev_pa": 50.0,
                "servo_max_dev_pa": 300.0, "max_offdiag_stress_ratio": 0.0, "servo_interval": 10,
                "bytes_per_particle": 100.0
            });
            std::fs::create_dir_all(task_dir(&dir, t.id)).unwrap();
            std::fs::write(task_dir(&dir, t.id).join("summary.json"), s.to_string()).unwrap();
        }
        let rows = collect(&dir).unwrap();
        assert_eq!(rows.len(), plan.tasks.len());
        assert_eq!(rows.last().unwrap().status, "pending");
        let r0 = &rows[0];
        assert!(
            (r0.phi_peak_deg - 30.0).abs() < 1e-9,
            "σ1/σ3 = 3 is φ = 30°"
        );
        assert!(r0.b_at_peak.is_nan());
        let text = std::fs::read_to_string(dir.join("study.csv")).unwrap();
        assert_eq!(text.lines().count(), plan.tasks.len() + 1);
        assert!(dir.join("study_friction_angle.png").exists());
        assert_eq!(
            varied_key(&plan).as_deref(),
            Some("shear.confining_pressure")
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
