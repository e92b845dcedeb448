//! `triax study`: a study file's element tests, run here or on Slurm; and the runners' children.

use super::common::Common;
use anyhow::Result;
use clap::{Args, Subcommand};
use std::path::PathBuf;
use triax::error::{Class, ResultExt};
use triax::study::{self, StudyRunner};

const EXAMPLES: &str = "Examples:
  triax study configs/studies/envelope.toml --out out/envelope --dry-run
  triax study configs/studies/envelope.toml --out out/envelope --jobs 2
  triax study configs/studies/envelope.toml --out out/envelope --runner slurm
  triax study collect out/envelope";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct StudyArgs {
    #[command(subcommand)]
    pub action: Option<StudyAction>,
    /// Study file (TOML).
    file: Option<PathBuf>,
    /// Study directory (plan, samples, runs, study.csv).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where the tasks run: local (child processes here, --jobs at once) or slurm (job arrays
    /// written and submitted with sbatch).
    #[arg(long, value_enum, default_value = "local")]
    runner: StudyRunner,
    /// Jobs at once (local runner; default: one per core on the CPU, one on a GPU).
    #[arg(long)]
    jobs: Option<usize>,
    /// Write the plan (and the sbatch files) and say what would run, without running it.
    #[arg(long)]
    dry_run: bool,
    /// Run only these tasks (ids as in tasks.csv, e.g. 0-5,9) and the preparations they need
    /// (local runner).
    #[arg(long)]
    tasks: Option<String>,
    #[command(flatten)]
    common: Common,
}

#[derive(Subcommand)]
pub enum StudyAction {
    /// Merge every task's summary.json into DIR/study.csv and, once every task has ended, write the
    /// study's readings (their tables and figures).
    #[command(after_help = "Example:\n  triax study collect out/envelope")]
    Collect {
        /// The study directory (the study's --out).
        dir: PathBuf,
        /// Write the readings over the tasks finished so far (each says it is partial) instead
        /// of waiting for every task (exit 5).
        #[arg(long)]
        partial: bool,
    },
    /// Run one preparation of a study directory (what the runners start).
    #[command(hide = true)]
    Prep {
        dir: PathBuf,
        index: usize,
        #[command(flatten)]
        common: Common,
    },
    /// Run one task of a study directory (what the runners start).
    #[command(hide = true)]
    Task {
        dir: PathBuf,
        index: usize,
        #[command(flatten)]
        common: Common,
    },
    /// Run group K of the tasks that share one engine (what a Slurm array index on a GPU node
    /// starts).
    #[command(hide = true)]
    Group {
        dir: PathBuf,
        index: usize,
        #[command(flatten)]
        common: Common,
    },
    /// Run several tasks of a study directory in one engine (what the local runner starts on a
    /// GPU), e.g. 0,3,4.
    #[command(hide = true)]
    Tasks {
        dir: PathBuf,
        list: String,
        #[command(flatten)]
        common: Common,
    },
}

fn usage(msg: &str) -> anyhow::Error {
    Err::<(), _>(anyhow::anyhow!("{msg}"))
        .class(Class::BadInput)
        .unwrap_err()
}

impl StudyArgs {
    pub fn run(self) -> Result<()> {
        if let Some(action) = self.action {
            return action.run();
        }
        let file = (self.file)
            .ok_or_else(|| usage("triax study needs a study file (or `collect DIR`)"))?;
        // The file first: a study file that is not there is the first thing to put right.
        let loaded = study::load_study(&file, &self.common.sets)?;
        let out = (self.out).ok_or_else(|| usage("triax study needs --out DIR"))?;
        let how = study::HowToRun {
            runner: self.runner,
            jobs: self.jobs,
            threads: self.common.threads.count,
            only: self.tasks.as_deref(),
            dry_run: self.dry_run,
        };
        // The runners' children are this triax.
        let exe = std::env::current_exe()?;
        loaded.run(&out, &how, &exe, &self.common.engine_request()?)
    }
}

impl StudyAction {
    /// `triax study collect|prep|task|group|tasks`.
    fn run(self) -> Result<()> {
        match self {
            StudyAction::Collect { dir, partial } => study::collect_here(&dir, partial),
            StudyAction::Prep { dir, index, common } => {
                study::run_prep(&dir, index, &common.spec()?)
            }
            StudyAction::Task { dir, index, common } => {
                study::run_task(&dir, index, &common.spec()?).map(|_| ())
            }
            StudyAction::Group { dir, index, common } => {
                study::run_task_group(&dir, index, &common.spec()?).map(|_| ())
            }
            StudyAction::Tasks { dir, list, common } => {
                let plan = study::read_plan(&dir)?;
                let tasks = study::parse_task_list(&list, plan.tasks.len())?;
                study::run_tasks(&dir, &tasks, &common.spec()?).map(|_| ())
            }
        }
    }
}
