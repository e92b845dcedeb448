//! The study directory: the plan as plain files, where each sample and run lies, and what is done:
//! a task whose run is the task's (its recorded identity), never one that a removed or edited plan
//! file would relabel (`Runs`).
//!
//! ```text
//! DIR/study.toml      the study file as given
//! DIR/base.toml       the base config with the command line's --set values applied
//! DIR/preps.csv       prep, sample, overrides
//! DIR/tasks.csv       task, prep, path, backend, dir, overrides
//! DIR/samples/pK.bin  the preparations' samples (+ .json sidecars and identities, checkpoints
//!                     while running)
//! DIR/runs/tNNNN/     each task's run directory (identity.json, config.toml, series.csv,
//!                     summary.json)
//! DIR/study.csv       one row per task (`collect`), and the study's figures
//! ```

use super::plan::{
    config_of, overrides_text, parse_overrides, Override, Plan, Prep, StudyFile, Task,
};
use super::readings::default_readings;
use crate::engine::BackendChoice;
use crate::error::{Class, ResultExt};
use crate::records::{self, Outcome, StressPath};
use crate::run;
use anyhow::{anyhow, Context, Result};
use std::path::{Path, PathBuf};

/// Preparation `prep`'s sample, relative to the study directory.
fn sample_name(prep: usize) -> String {
    format!("samples/p{prep}.bin")
}

/// Task `task`'s run directory, relative to the study directory.
fn task_name(task: usize) -> String {
    format!("runs/t{task:04}")
}

pub fn sample_path(dir: &Path, prep: usize) -> PathBuf {
    dir.join(sample_name(prep))
}

pub fn task_dir(dir: &Path, task: usize) -> PathBuf {
    dir.join(task_name(task))
}

/// One row of preps.csv.
#[derive(serde::Serialize, serde::Deserialize)]
struct PrepRecord {
    prep: usize,
    sample: String,
    overrides: String,
}

/// One row of tasks.csv: the path and backend by their names (an empty backend: the runner's).
#[derive(serde::Serialize, serde::Deserialize)]
struct TaskRecord {
    task: usize,
    prep: usize,
    path: StressPath,
    backend: Option<BackendChoice>,
    dir: String,
    overrides: String,
}

fn csv_bytes<T: serde::Serialize>(rows: impl Iterator<Item = T>) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner()?)
}

/// preps.csv and tasks.csv of a plan.
fn plan_tables(plan: &Plan) -> Result<(Vec<u8>, Vec<u8>)> {
    let preps = csv_bytes(plan.preps.iter().map(|p| PrepRecord {
        prep: p.id,
        sample: sample_name(p.id),
        overrides: overrides_text(&p.overrides),
    }))?;
    let tasks = csv_bytes(plan.tasks.iter().map(|t| TaskRecord {
        task: t.id,
        prep: t.prep,
        path: t.path,
        backend: t.backend,
        dir: task_name(t.id),
        overrides: overrides_text(&t.overrides),
    }))?;
    Ok((preps, tasks))
}

/// The study directory's plan files, any one of which marks a directory as a study's.
const PLAN_FILES: [&str; 3] = ["base.toml", "preps.csv", "tasks.csv"];

/// Whether `dir` holds (some of) a study's plan: a run or a paper written there would mix
/// with the study's files, and a study there with the run's.
pub fn holds_study(dir: &Path) -> bool {
    PLAN_FILES.iter().any(|f| dir.join(f).exists())
}

/// Refuse `dir` as the output of `what` (a shear, the paper) where it holds a study (bad input).
pub fn refuse_study_dir(dir: &Path, what: &str) -> Result<()> {
    if holds_study(dir) {
        return Err(anyhow!(
            "{} holds a study (its plan files {}): {what} writes a directory of its own; use \
             another --out (a study's own runs are DIR/runs/tNNNN)",
            dir.display(),
            PLAN_FILES.join(", ")
        ))
        .class(Class::BadInput);
    }
    Ok(())
}

/// `: KEY = A there, B here; …`, the keys in which the base config `old` (a study directory's
/// base.toml) is not `new` (nothing where either does not read as a config).
fn base_differences(old: &[u8], new: &str) -> String {
    let Some((there, here)) = read_bases(old, new) else {
        return String::new();
    };
    match records::identity::differences_of(&there, &here) {
        d if d.is_empty() => String::new(),
        d => format!(": {}", records::identity::describe(&d)),
    }
}

/// Whether the config `here` goes on from `there`: the same results (they differ at most in a
/// key that changes none, as a requeue's checkpoint interval), or a larger
/// `shear.max_axial_strain` alone, whose finished runs are extended (`run::extend`), not redone.
fn goes_on(there: &crate::config::Config, here: &crate::config::Config) -> bool {
    let d = records::identity::differences_of(there, here);
    d.is_empty() || run::max_strain_only(&d).is_some_and(|was| was < here.shear.max_axial_strain)
}

/// Whether the base config `new` goes on from `old` (`goes_on`): the same study gone on.
fn base_goes_on(old: &[u8], new: &str) -> bool {
    read_bases(old, new).is_some_and(|(there, here)| goes_on(&there, &here))
}

/// The base configs `old` (a study directory's base.toml) and `new`; None where either does not
/// read as a config.
fn read_bases(old: &[u8], new: &str) -> Option<(crate::config::Config, crate::config::Config)> {
    let read = |text: &str| crate::config::Config::from_toml(text, &[]).ok();
    Some((read(&String::from_utf8_lossy(old))?, read(new)?))
}

/// Whether the plan `old` in the directory holds `plan`'s tasks, each the same or going on from
/// it (`goes_on`: a `--set` of a larger max strain that replaced the study file's own values,
/// `sets`), followed by new ones: the same study gone on.
fn tasks_go_on(old: &Plan, plan: &Plan) -> bool {
    let config = |p: &Plan, t: &Task| config_of(&p.base, &t.overrides).ok();
    old.tasks.len() <= plan.tasks.len()
        && old.tasks.iter().zip(&plan.tasks).all(|(was, t)| {
            let same =
                (was.id, was.prep, was.path, was.backend) == (t.id, t.prep, t.path, t.backend);
            match (config(old, was), config(plan, t)) {
                (Some(there), Some(here)) => same && goes_on(&there, &here),
                _ => false,
            }
        })
}

/// Write the plan into `dir` (study.toml, base.toml, preps.csv, tasks.csv). A directory that
/// holds another study's plan is refused, so a re-run never mixes two studies' tasks; a plan that
/// extends the one there (the same base, its preparations and tasks followed by new ones: entries
/// added at the end of the study file) is taken, and a re-run keeps the finished tasks. Samples
/// and runs there that are not this plan's are refused (`Runs::check`), so a plan file that was
/// removed or edited relabels nothing.
pub fn write_plan(dir: &Path, study_text: &str, plan: &Plan) -> Result<()> {
    if crate::records::holds_run(dir) {
        return Err(anyhow!(
            "{} holds a run (its {} or {}): a study writes a directory of its own; use another \
             --out",
            dir.display(),
            crate::records::IDENTITY_FILE,
            crate::records::SERIES_FILE
        ))
        .class(Class::BadInput);
    }
    run::make_out_dir(dir)?;
    // The samples and runs there must be this plan's, whatever plan files are left.
    Runs::new(dir, plan).check_all()?;
    let (preps, tasks) = plan_tables(plan)?;
    let old_plan = PLAN_FILES
        .iter()
        .all(|f| dir.join(f).exists())
        .then(|| read_plan(dir).ok())
        .flatten();
    let files = [
        ("base.toml", plan.base.clone().into_bytes()),
        ("preps.csv", preps),
        ("tasks.csv", tasks),
    ];
    // Each task the same or going on (whatever the base's own max strain, which a study whose
    // entries set theirs never used) is the same study gone on.
    let tasks_go_on = old_plan.as_ref().is_some_and(|o| tasks_go_on(o, plan));
    for (name, bytes) in &files {
        if let Ok(old) = std::fs::read(dir.join(name)) {
            let extends = *name != "base.toml" && old.ends_with(b"\n") && bytes.starts_with(&old);
            let goes_on = match *name {
                "base.toml" => tasks_go_on || base_goes_on(&old, &plan.base),
                "tasks.csv" => tasks_go_on,
                _ => false,
            };
            if old != *bytes && !extends && !goes_on {
                let keys = match *name {
                    "base.toml" => base_differences(&old, &plan.base),
                    _ => String::new(),
                };
                return Err(anyhow!(
                    "{} holds another study (its {name} differs{keys}); use another --out or remove it",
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
        copy_source(dir, src)?;
    }
    Ok(())
}

/// The study's own sample, copied in as preparation 0.
fn copy_source(dir: &Path, src: &Path) -> Result<()> {
    let to = sample_path(dir, 0);
    let bytes = std::fs::read(src).with_context(|| format!("cannot read {}", src.display()))?;
    if prep_done(dir, 0) {
        // The finished tasks sheared the copy: a sample replaced under the same config (another
        // engine's, a hand-made one) is another study, not this one going on.
        if std::fs::read(&to).is_ok_and(|copied| copied != bytes) {
            return Err(anyhow!(
                "the study's sample {} is not the one this study copied in as {} (their bytes \
                 differ): its tasks were sheared from the copy; use another --out for the new \
                 sample, or remove {} to redo the study with it",
                src.display(),
                to.display(),
                dir.display()
            ))
            .class(Class::BadInput);
        }
        return Ok(());
    }
    crate::output::write_atomic(&to, &bytes)?;
    // The sidecar last: it is what marks the preparation done. A sample saved without one (a
    // copied .bin) gets an empty one: nothing here reads it.
    let info = std::fs::read(records::sidecar(src)).unwrap_or_else(|_| b"{}".to_vec());
    crate::output::write_atomic(&records::sidecar(&to), &info)?;
    Ok(())
}

/// Each row of the CSV file `path`, read as an `R` and made a `T` by `each`.
fn read_rows<R: serde::de::DeserializeOwned, T>(
    path: &Path,
    each: impl FnMut(R) -> Result<T>,
) -> Result<Vec<T>> {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let mut r = csv::Reader::from_path(path).with_context(|| format!("no {name}"))?;
    let rows: Vec<R> = r
        .deserialize()
        .collect::<std::result::Result<_, _>>()
        .with_context(|| name.into_owned())?;
    rows.into_iter().map(each).collect()
}

/// A row's overrides, parsed and tried on `base`: a hand-edited value is refused here, naming its
/// file and row (`row`).
fn checked_overrides(
    base: &str,
    text: &str,
    row: impl FnOnce() -> String,
) -> Result<Vec<Override>> {
    let overrides = parse_overrides(text)?;
    config_of(base, &overrides).with_context(row)?;
    Ok(overrides)
}

/// Read the plan back from a study directory (what a Slurm array task or `collect` sees).
pub fn read_plan(dir: &Path) -> Result<Plan> {
    (|| -> Result<Plan> {
        let base = std::fs::read_to_string(dir.join("base.toml")).context("no base.toml")?;
        let preps = read_rows(&dir.join("preps.csv"), |p: PrepRecord| {
            let row = || format!("preps.csv: preparation {}", p.prep);
            Ok(Prep {
                id: p.prep,
                overrides: checked_overrides(&base, &p.overrides, row)?,
            })
        })?;
        let tasks = read_rows(&dir.join("tasks.csv"), |t: TaskRecord| {
            let row = || format!("tasks.csv: task {}", t.task);
            Ok(Task {
                id: t.task,
                prep: t.prep,
                path: t.path,
                backend: t.backend,
                overrides: checked_overrides(&base, &t.overrides, row)?,
            })
        })?;
        // The study file's name (else the directory's) and reference task.
        let file = std::fs::read_to_string(dir.join("study.toml"))
            .ok()
            .and_then(|t| toml::from_str::<StudyFile>(&t).ok())
            .unwrap_or_default();
        let name = file
            .name
            .or_else(|| dir.file_name().map(|s| s.to_string_lossy().into_owned()))
            .unwrap_or_default();
        let readings = (file.readings).unwrap_or_else(|| default_readings(file.reference_task));
        Ok(Plan {
            name,
            reference: file.reference_task,
            readings,
            base,
            preps,
            tasks,
            source: None,
        })
    })()
    .with_context(|| format!("{} is not a study directory", dir.display()))
    .class(Class::BadInput)
}

/// What task `task`'s summary.json says; None without one, or with one that cannot be read (a
/// run cut off while writing it): the task is then run again.
pub fn task_outcome(dir: &Path, task: usize) -> Option<Outcome> {
    records::read_outcome(&task_dir(dir, task)).ok().flatten()
}

/// Whether a task's run has finished, as that task: its summary says ok and its recorded
/// identity is the task's (`Runs::differences`). A run left by another plan is not done.
pub fn task_done(dir: &Path, plan: &Plan, task: usize) -> bool {
    Runs::new(dir, plan).done(&plan.tasks[task])
}

/// Whether a preparation's sample exists (its sidecar is written last).
pub fn prep_done(dir: &Path, prep: usize) -> bool {
    records::sidecar(&sample_path(dir, prep)).exists()
}

/// Why preparation `prep` failed, as its study child recorded it: the task array of a Slurm study
/// starts after every preparation has ended, failed or not (so one failed preparation holds up no
/// other's tasks), and a task of a failed one, and `collect`, say why from this record; no runner
/// ever sees a Slurm job's exit code.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrepFailure {
    /// The preparation's exit code (`error::Class`).
    pub exit_code: i32,
    /// Its error, as `triax: error:` printed it.
    pub error: String,
}

fn prep_failure_path(dir: &Path, prep: usize) -> PathBuf {
    dir.join(format!("samples/p{prep}.failed.json"))
}

/// Record that preparation `prep` failed with `e` (an interrupted one has not failed: it resumes).
pub fn record_prep_failure(dir: &Path, prep: usize, e: &anyhow::Error) -> Result<()> {
    let failure = PrepFailure {
        exit_code: crate::error::class_of(e).exit_code(),
        error: format!("{e:#}"),
    };
    let text = serde_json::to_string_pretty(&failure)?;
    crate::output::write_atomic(&prep_failure_path(dir, prep), text.as_bytes())
}

/// Preparation `prep`'s failure, if its last attempt failed and it has no sample: a sample made
/// since (by another attempt) wins over the record.
pub fn prep_failure(dir: &Path, prep: usize) -> Option<PrepFailure> {
    if prep_done(dir, prep) {
        return None;
    }
    let text = std::fs::read_to_string(prep_failure_path(dir, prep)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Forget preparation `prep`'s failure: it is being run again.
pub fn clear_prep_failure(dir: &Path, prep: usize) -> Result<()> {
    match std::fs::remove_file(prep_failure_path(dir, prep)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e.into()),
        _ => Ok(()),
    }
}

/// A study directory's sample or run `what` that is not the plan's (exit 2).
fn another(what: String, d: &[records::Difference]) -> anyhow::Error {
    let msg = format!(
        "{what} holds another run than the plan's: {} (the study file, its base or a --set \
         changed since the run was made, or the study directory's plan files were removed or \
         edited); use another --out, or remove it to run it again",
        records::identity::describe(d)
    );
    crate::error::tag(anyhow!(msg), Class::BadInput)
}

/// The samples and runs of a study directory held to a plan: a sample must be its preparation's
/// and a run its task's, so that no removed or edited plan file relabels them.
pub struct Runs<'a> {
    dir: &'a Path,
    plan: &'a Plan,
    /// Whether preparation 0 is the study file's own sample (a copy, not prepared here).
    given_sample: bool,
    /// The prepared samples read so far.
    samples: std::cell::RefCell<Vec<(usize, std::rc::Rc<crate::sample::SampleFile>)>>,
}

impl<'a> Runs<'a> {
    pub fn new(dir: &'a Path, plan: &'a Plan) -> Runs<'a> {
        let given_sample = plan.source.is_some()
            || std::fs::read_to_string(dir.join("study.toml"))
                .ok()
                .and_then(|t| toml::from_str::<StudyFile>(&t).ok())
                .is_some_and(|f| f.sample.is_some());
        Runs {
            dir,
            plan,
            given_sample,
            samples: Default::default(),
        }
    }

    /// Preparation `prep`'s sample, where it is prepared.
    fn sample(&self, prep: usize) -> Result<Option<std::rc::Rc<crate::sample::SampleFile>>> {
        if let Some((_, s)) = self.samples.borrow().iter().find(|(p, _)| *p == prep) {
            return Ok(Some(s.clone()));
        }
        if !prep_done(self.dir, prep) {
            return Ok(None);
        }
        let s = std::rc::Rc::new(crate::sample::load(&sample_path(self.dir, prep))?);
        self.samples.borrow_mut().push((prep, s.clone()));
        Ok(Some(s))
    }

    /// What the run of task `t` must be: its config with its sample's own sections, its path,
    /// its sample's digest (where it is prepared). The engine is left to `differences`.
    pub fn identity(&self, t: &Task) -> Result<records::Identity> {
        let cfg = super::plan::config_of(&self.plan.base, &t.overrides)?;
        let engine = records::Engine {
            backend: String::new(),
            device: String::new(),
        };
        Ok(match self.sample(t.prep)? {
            Some(s) => {
                let cfg = run::effective_config(&cfg, &s)?;
                records::Identity::shear(&cfg, t.path, Some(&s.state), engine)
            }
            None => records::Identity::shear(&cfg, t.path, None, engine),
        })
    }

    /// How the run in task `t`'s directory differs from the task (None: it records no identity):
    /// in the identity's keys, and in its backend where the task names one.
    pub fn differences(&self, t: &Task) -> Result<Option<Vec<records::Difference>>> {
        let file = task_dir(self.dir, t.id).join(records::IDENTITY_FILE);
        let Some(recorded) = records::read_identity(&file)? else {
            return Ok(None);
        };
        let mut d = recorded.differences(&self.identity(t)?);
        let ran = recorded
            .engine()
            .map(|e| e.backend.clone())
            .unwrap_or_default();
        if let Some(b) = t.backend.filter(|b| *b != BackendChoice::Auto) {
            if ran != b.to_string() {
                d.push(records::Difference {
                    key: "backend".into(),
                    there: ran,
                    here: b.to_string(),
                });
            }
        }
        Ok(Some(d))
    }

    /// `task_done`.
    pub fn done(&self, t: &Task) -> bool {
        matches!(task_outcome(self.dir, t.id), Some(Outcome::Ok(_)))
            && self
                .differences(t)
                .is_ok_and(|d| d.is_some_and(|d| d.is_empty()))
    }

    /// Refuse (exit 2) a directory whose runs of `tasks` or the samples they shear are not the
    /// plan's, naming the preparation or task and the keys: they were made by another plan (a
    /// plan file removed or edited), and counting or collecting them as this one's would
    /// relabel them.
    pub fn check(&self, tasks: &[usize]) -> Result<()> {
        let used = |p: usize| tasks.iter().any(|&k| self.plan.tasks[k].prep == p);
        for p in self.plan.preps.iter().filter(|p| used(p.id)) {
            self.check_prep(p)?;
        }
        for &k in tasks {
            let t = &self.plan.tasks[k];
            if let Some(d) = self.differences(t)?.filter(|d| !d.is_empty()) {
                if !self.to_extend(t, &d)? {
                    return Err(another(format!("task {} ({})", t.id, task_name(t.id)), &d));
                }
            }
        }
        Ok(())
    }

    /// Whether task `t`'s run, which differs from it by `d`, is the task finished at a smaller
    /// `shear.max_axial_strain`: the task goes on from its end (`run::extend`; not done).
    fn to_extend(&self, t: &Task, d: &[records::Difference]) -> Result<bool> {
        let cfg = super::plan::config_of(&self.plan.base, &t.overrides)?;
        let finished = matches!(task_outcome(self.dir, t.id), Some(Outcome::Ok(_)));
        Ok(finished && run::max_strain_only(d).is_some_and(|was| was < cfg.shear.max_axial_strain))
    }

    /// Refuse (exit 2) the sample of `p` where it is not that preparation's (`check`).
    pub fn check_prep(&self, p: &Prep) -> Result<()> {
        if self.given_sample && p.id == 0 {
            return Ok(());
        }
        let Some(s) = self.sample(p.id)? else {
            return Ok(());
        };
        let want = super::plan::config_of(&self.plan.base, &p.overrides)?;
        let mut d = records::identity::differences_of(&s.config, &want);
        d.retain(|d| !records::identity::shear_only(&d.key));
        if d.is_empty() {
            return Ok(());
        }
        let what = format!("preparation {} ({})", p.id, sample_name(p.id));
        Err(another(what, &d))
    }

    /// `check` of every task.
    pub fn check_all(&self) -> Result<()> {
        self.check(&(0..self.plan.tasks.len()).collect::<Vec<_>>())
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{plan as study, written};
    use super::*;
    use crate::testing::assert_holds;

    #[test]
    fn plan_files_round_trip_and_refuse_another_study() {
        let w = written(
            "study-unit",
            "[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2, 3]\nbackend = [\"cpu\"]\n",
        );
        let back = read_plan(&w.dir).unwrap();
        assert_eq!(back.tasks, w.plan.tasks);
        assert_eq!(back.preps, w.plan.preps);
        // The same plan again is fine (a re-run); another one is refused.
        write_plan(&w.dir, "", &w.plan).unwrap();
        let other = study("[grid]\n\"sample.seed\" = [7]\n");
        let e = write_plan(&w.dir, "", &other).unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        // Another base config (another --set) is named by its keys.
        let strained = base_with(&w.plan, "shear.max_axial_strain=0.05");
        let e = format!("{:#}", write_plan(&w.dir, "", &strained).unwrap_err());
        assert!(
            e.contains("its base.toml differs: shear.max_axial_strain = 0.1 there, 0.05 here"),
            "{e}"
        );
        // A key that changes no result (a requeue's checkpoint interval) is the same study.
        let requeued = base_with(&w.plan, "run.checkpoint_minutes=30");
        write_plan(&w.dir, "", &requeued).unwrap();
        assert_eq!(read_plan(&w.dir).unwrap().base, requeued.base);
    }

    /// `plan` with its base config changed by one `--set`.
    fn base_with(plan: &Plan, set: &str) -> Plan {
        let mut p = plan.clone();
        p.base = crate::config::Config::from_toml(&plan.base, &[set.into()])
            .unwrap()
            .to_toml();
        p
    }

    #[test]
    fn a_plan_with_entries_added_at_the_end_extends_the_study() {
        let one = "[[list]]\n\"sample.seed\" = 1\n";
        let w = written("study-extend", one);
        let two = study(&format!("{one}[[list]]\n\"sample.seed\" = 2\n"));
        write_plan(&w.dir, "", &two).unwrap();
        assert_eq!(read_plan(&w.dir).unwrap().tasks, two.tasks);
        assert_eq!(two.tasks[..1], w.plan.tasks[..]);
        // The old plan is not an extension of the new one, nor one with an entry put first.
        let e = write_plan(&w.dir, "", &w.plan).unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        let first = study(&format!(
            "[[list]]\n\"sample.seed\" = 3\n{one}[[list]]\n\"sample.seed\" = 2\n"
        ));
        assert!(write_plan(&w.dir, "", &first).is_err());
    }

    #[test]
    fn a_task_list_naming_an_unknown_path_or_backend_is_refused_with_the_choices() {
        let w = written("study-names", "[grid]\n\"sample.seed\" = [1]\n");
        let tasks = w.dir.join("tasks.csv");
        let good = std::fs::read_to_string(&tasks).unwrap();
        assert!(
            good.ends_with("0,0,ctc,,runs/t0000,sample.seed=1\n"),
            "{good}"
        );
        for (bad, choices) in [
            ("0,0,foo,,runs/t0000,sample.seed=1", "choices: ctc, psc"),
            (
                "0,0,ctc,tpu,runs/t0000,sample.seed=1",
                "choices: cpu, gpu, auto",
            ),
        ] {
            let header = good.lines().next().unwrap();
            std::fs::write(&tasks, format!("{header}\n{bad}\n")).unwrap();
            let e = read_plan(&w.dir).unwrap_err();
            assert!(format!("{e:#}").contains(choices), "{e:#}");
            assert_eq!(crate::error::class_of(&e), Class::BadInput);
        }
    }

    #[test]
    fn a_task_list_with_a_value_no_config_takes_names_the_file_and_the_task() {
        let w = written("study-value", "[grid]\n\"sample.seed\" = [1]\n");
        let tasks = w.dir.join("tasks.csv");
        let good = std::fs::read_to_string(&tasks).unwrap();
        std::fs::write(&tasks, good.replace("sample.seed=1", "sample.seed=abc")).unwrap();
        let e = read_plan(&w.dir).unwrap_err();
        let msg = format!("{e:#}");
        assert_holds(&msg, &["tasks.csv: task 0", "sample.seed"]);
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
    }
}
