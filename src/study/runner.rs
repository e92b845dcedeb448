//! `triax study FILE --out DIR`: a study file's plan written into its directory, then run here
//! (`local`) or submitted to Slurm (`slurm`); and `triax study collect DIR`.

use super::collect::{
    collect, collect_as, partial_note, unfinished, unfinished_text, StudyRow, CORRUPT, PREP_FAILED,
};
use super::files::{prep_failure, write_plan, PrepFailure};
use super::jobs::{group_tasks, parse_task_list, pending_of, Job};
use super::local::Local;
use super::plan::{config_of, load, Plan, StudyFile};
use super::slurm::{submit, write_sbatch, SlurmEngine};
use crate::engine::{Backend, EngineRequest};
use crate::error::{tag, Class, ResultExt};
use crate::lock::DirLock;
use crate::run::{self, log};
use anyhow::Result;
use std::path::{Path, PathBuf};

crate::named! {
    /// Where a study's tasks run.
    pub enum StudyRunner("runner") {
        /// Child processes on this machine.
        Local = "local",
        /// Job arrays submitted with sbatch.
        Slurm = "slurm",
    }
}

/// A study file read and expanded (`plan::load`), nothing written yet.
pub struct Loaded {
    pub file: StudyFile,
    pub plan: Plan,
    /// The study file's text, kept in the study directory beside the plan.
    text: String,
}

/// Read the study file `path` with `--set` `sets`.
pub fn load_study(path: &Path, sets: &[String]) -> Result<Loaded> {
    let (file, plan) = load(path, sets)?;
    let text = std::fs::read_to_string(path)?;
    Ok(Loaded { file, plan, text })
}

/// A study's directory made, locked for this runner, its plan written; what is left to do.
pub struct Begun {
    pub file: StudyFile,
    pub plan: Plan,
    pub out: PathBuf,
    pub preps: Vec<Job>,
    pub tasks: Vec<Job>,
    /// One runner per study directory (its tasks lock their own directories).
    _lock: DirLock,
}

impl Loaded {
    /// Make `out`, lock it, write the plan, and find what is left to do (of the tasks `only`,
    /// ids as in tasks.csv, e.g. `0-5,9`, and the preparations they need).
    pub fn begin(self, out: &Path, only: Option<&str>) -> Result<Begun> {
        let Loaded { file, plan, text } = self;
        run::make_out_dir(out)?;
        let lock = DirLock::acquire(out, "study")?;
        write_plan(out, &text, &plan)?;
        let only = only
            .map(|s| parse_task_list(s, plan.tasks.len()))
            .transpose()
            .class(Class::BadInput)?;
        let (preps, tasks) = pending_of(out, &plan, only.as_deref());
        log(&format!(
            "study {}: {} tasks from {} preparations in {}; to do: {} preparations, {} tasks",
            plan.name,
            plan.tasks.len(),
            plan.preps.len(),
            out.display(),
            preps.len(),
            tasks.len()
        ));
        say_warnings(&plan)?;
        Ok(Begun {
            file,
            plan,
            out: out.to_path_buf(),
            preps,
            tasks,
            _lock: lock,
        })
    }
}

/// Say on the runner's console what each preparation and task will warn of in its log (a
/// pressure in Pa that looks meant in kPa, say), so that a study's values are not taken unseen:
/// a task's warnings its preparation says already are not repeated.
fn say_warnings(plan: &Plan) -> Result<()> {
    let mut of_prep = Vec::with_capacity(plan.preps.len());
    for p in &plan.preps {
        let cfg = config_of(&plan.base, &p.overrides)?;
        let said = cfg.warnings();
        for w in &said {
            log(&format!("preparation {}: warning: {w}", p.id));
        }
        of_prep.push((cfg, said));
    }
    for t in &plan.tasks {
        let cfg = config_of(&plan.base, &t.overrides)?;
        let Some((prep, said)) = of_prep.get(t.prep) else {
            continue;
        };
        let mut warnings = cfg.warnings();
        warnings.extend(crate::config::pressure_warning(&cfg, prep.prepare.pressure));
        warnings.extend(crate::config::law_warning(&cfg, prep));
        for w in warnings.iter().filter(|w| !said.contains(w)) {
            log(&format!("task {}: warning: {w}", t.id));
        }
    }
    Ok(())
}

/// How a study runs (`triax study FILE --out DIR`'s flags): its runner; the local runner's jobs
/// at once (None: its default) and threads each (0: the cores shared out); only the tasks `only`
/// (ids as in tasks.csv, e.g. `0-5,9`); or dry (the plan written, what would run said).
#[derive(Clone, Copy, Debug)]
pub struct HowToRun<'a> {
    pub runner: StudyRunner,
    pub jobs: Option<usize>,
    pub threads: usize,
    pub only: Option<&'a str>,
    pub dry_run: bool,
}

impl Loaded {
    /// Run the study into `out` as `how` says, its jobs children of `exe` (a triax CLI: the CLI
    /// passes itself), on the engine `request` asks for: decided here for the local runner, and
    /// for Slurm at submission from the request and `[slurm]` (`SlurmEngine`).
    pub fn run(
        self,
        out: &Path,
        how: &HowToRun,
        exe: &Path,
        request: &EngineRequest,
    ) -> Result<()> {
        match how.runner {
            StudyRunner::Slurm => {
                let slurm = &self.file.slurm;
                let engine = SlurmEngine::decide(
                    slurm,
                    request.backend,
                    request.gpu_precision,
                    request.adapter.clone(),
                )?;
                if how.threads > 0 {
                    log(&format!(
                        "study: warning: --threads {} is not used under --runner slurm: each task \
                         runs slurm.cpus_per_task = {} threads",
                        how.threads, slurm.cpus_per_task
                    ));
                }
                self.begin(out, how.only)?.submit(exe, &engine, how.dry_run)
            }
            StudyRunner::Local => {
                let spec = request.resolve(&log);
                if !how.dry_run {
                    spec.preflight()?;
                }
                let on_gpu = spec.backend == Backend::Gpu;
                let local = Local::new(how.jobs, how.threads, &spec, on_gpu);
                self.begin(out, how.only)?
                    .run_here(exe, &local, how.dry_run)
            }
        }
    }
}

impl Begun {
    /// Write the sbatch files and submit them (`dry_run`: print their commands instead); the jobs
    /// run `exe`, a triax CLI (the CLI passes itself), every array task on `engine`.
    pub fn submit(self, exe: &Path, engine: &SlurmEngine, dry_run: bool) -> Result<()> {
        let dir = std::path::absolute(&self.out)?;
        let slurm = &self.file.slurm;
        let (prep_cmd, task_cmd) = write_sbatch(exe, &self.out, &dir, &self.plan, slurm, engine)?;
        if dry_run {
            println!("{}", prep_cmd.join(" "));
            println!("{}", task_cmd.join(" "));
            return Ok(());
        }
        let (prep_id, task_id) = submit(&prep_cmd, &task_cmd)?;
        println!(
            "study: submitted preparations as job {prep_id} and tasks as job {task_id}; \
             when they are done: triax study collect {}",
            self.out.display()
        );
        Ok(())
    }

    /// Run what is left here, as `local` says, as children of `exe` (a triax CLI: the CLI passes
    /// itself), then collect the study (`dry_run`: print the children's commands instead, as the
    /// runner would start them).
    pub fn run_here(self, exe: &Path, local: &Local, dry_run: bool) -> Result<()> {
        let (plan, out) = (&self.plan, &self.out);
        if dry_run {
            // Tasks that share a GPU engine run as one job.
            let tasks = if local.share_engine {
                group_tasks(plan, &self.tasks)?
            } else {
                self.tasks.clone()
            };
            for j in self.preps.iter().chain(&tasks) {
                println!("triax {}", local.args(out, j).join(" "));
            }
            return Ok(());
        }
        let failed = local.run(exe, out, plan, (self.preps.clone(), self.tasks.clone()))?;
        let rows = collect(out)?;
        println!("study {}: {}", plan.name, finished_line(out, &rows));
        if !failed.is_empty() {
            return Err(failed.error());
        }
        let who = format!("study {}", plan.name);
        stopped_in_collect(
            &who,
            "every task has ended; running the study again only collects again",
        )
    }
}

/// A stop that came while `who` (a study, or `triax study collect`) collected, once the collect has
/// finished (its every file is written whole, and stopping between them would leave study.csv
/// beside another set's readings): said, with what comes `then`, and exit 5, so that a Ctrl-C is
/// never answered by a success.
fn stopped_in_collect(who: &str, then: &str) -> Result<()> {
    match crate::stop::requested() {
        None => Ok(()),
        Some(sig) => Err(anyhow::anyhow!(
            "{who}: stopped by {} during its collect, which was finished first: study.csv and \
             the readings are complete and of the same summaries; {then}",
            crate::stop::signal_name(sig)
        ))
        .class(Class::Interrupted),
    }
}

/// `triax study collect DIR [--partial]`: study.csv and the study's figure from what its tasks
/// left; an error naming the tasks whose summary cannot be read; with `partial`, the readings over
/// the tasks that ended, each named on stdout as partial.
pub fn collect_here(dir: &Path, partial: bool) -> Result<()> {
    let collected = collect_as(dir, partial)?;
    let rows = collected.rows;
    println!("study: {}", finished_line(dir, &rows));
    if let Some(note) = partial_note(&rows) {
        for reading in &collected.written {
            println!("study collect: {reading}: {note}");
        }
    }
    let corrupt: Vec<String> = rows
        .iter()
        .filter(|r| r.status == CORRUPT)
        .map(|r| r.task.to_string())
        .collect();
    if !corrupt.is_empty() {
        anyhow::bail!(
            "study collect: the summary.json of task(s) {} cannot be read (marked corrupt in study.csv); running the study again redoes them",
            corrupt.join(", ")
        );
    }
    if let Some(e) = failed_preps(dir, &rows) {
        return Err(e);
    }
    let unfinished = unfinished(&rows);
    if !unfinished.is_empty() && !partial {
        return Err(anyhow::anyhow!(
            "study collect: in {}, task(s) {} are not finished: study.csv marks them, and the \
             study's readings wait for every task; run the study again (`triax study FILE --out \
             {}`) to finish them, or pass --partial to read them over the finished tasks",
            dir.display(),
            unfinished_text(&unfinished),
            dir.display()
        ))
        .class(Class::Interrupted);
    }
    let who = format!("study collect {}", dir.display());
    stopped_in_collect(&who, "collecting again writes the same files")
}

/// The preparations whose failure left tasks of `rows` unrun: an error naming each with its
/// cause (what the Slurm runner's jobs recorded; the local runner says it as it runs), of the
/// first one's exit class.
fn failed_preps(dir: &Path, rows: &[StudyRow]) -> Option<anyhow::Error> {
    let mut preps: Vec<usize> = rows
        .iter()
        .filter(|r| r.status == PREP_FAILED)
        .map(|r| r.prep)
        .collect();
    preps.sort_unstable();
    preps.dedup();
    let failed: Vec<(usize, PrepFailure)> = preps
        .into_iter()
        .filter_map(|p| prep_failure(dir, p).map(|f| (p, f)))
        .collect();
    let class = Class::of_exit_code(failed.first()?.1.exit_code);
    let causes: Vec<String> = failed
        .iter()
        .map(|(p, f)| format!("preparation {p} (exit {}): {}", f.exit_code, f.error))
        .collect();
    let tasks = rows.iter().filter(|r| r.status == PREP_FAILED).count();
    Some(tag(
        anyhow::anyhow!(
            "study collect: in {}, {tasks} task(s) did not run because their preparation failed \
             (study.csv marks them {PREP_FAILED}): {}; mend it and run the study again",
            dir.display(),
            causes.join("; ")
        ),
        class,
    ))
}

/// `N of M tasks finished -> DIR/study.csv`, naming the tasks not finished.
fn finished_line(dir: &Path, rows: &[StudyRow]) -> String {
    let unfinished = unfinished(rows);
    let missing = if unfinished.is_empty() {
        String::new()
    } else {
        format!(" (not finished: {})", unfinished_text(&unfinished))
    };
    format!(
        "{}{missing} -> {}",
        super::collect::ended_count(rows),
        dir.join("study.csv").display()
    )
}
