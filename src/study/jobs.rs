//! What a runner starts: the jobs of a study (a preparation, a task, or tasks that share one
//! engine), what is left of them to do, and a task list as the command line gives it.

use super::files::{prep_done, Runs};
use super::plan::{config_of, Plan, Task};
use crate::engine::BackendChoice;
use crate::protocol::ShareKey;
use anyhow::{bail, Context, Result};
use std::path::Path;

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

    pub(super) fn label(&self) -> String {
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

    pub(super) fn log_name(&self) -> String {
        match self {
            Job::Prep(k) => format!("prep-{k}.log"),
            Job::Task(k) => format!("task-{k:04}.log"),
            Job::Tasks(ks) => format!("tasks-{:04}-{}.log", ks[0], ks.len()),
        }
    }
}

/// Tasks that can share an engine ask for the same backend and have the same
/// `protocol::ShareKey`.
type GroupKey = (Option<BackendChoice>, ShareKey);

/// The task jobs of `tasks`, those that can share an engine grouped into `Job::Tasks` of at most
/// `engine::MAX_SYSTEMS_PER_ENGINE`: the same backend and `protocol::ShareKey` (the rule
/// `run::shear_runs_to` batches by; planned from the start, a resumed run's step is its to match). Pressures, stress paths and seeds of one study
/// group; points at different time steps (the time-step sweep) do not.
pub fn group_tasks(plan: &Plan, tasks: &[Job]) -> Result<Vec<Job>> {
    let mut groups: Vec<(GroupKey, Vec<usize>)> = Vec::new();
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
        let key = (t.backend, ShareKey::new(&cfg, particles, 0));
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
    let runs = Runs::new(dir, plan);
    let tasks = plan
        .tasks
        .iter()
        .filter(chosen)
        .filter(|t| !runs.done(t))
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

#[cfg(test)]
mod tests {
    use super::super::files::{sample_path, task_dir};
    use super::super::testing::{leave, written};
    use super::*;
    use crate::records::{Outcome, Summary};
    use crate::testing::assert_holds;

    #[test]
    fn pending_skips_finished_tasks_and_prepared_samples() {
        let w = written(
            "study-pend",
            "[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2]\n",
        );
        let (p, t) = pending(&w.dir, &w.plan);
        assert_eq!((p.len(), t.len()), (2, 4));
        std::fs::write(crate::records::sidecar(&sample_path(&w.dir, 1)), "{}").unwrap();
        let runs = Runs::new(&w.dir, &w.plan);
        let record = |task: usize, as_task: usize| {
            let id = runs.identity(&w.plan.tasks[as_task]).unwrap();
            let file = task_dir(&w.dir, task).join(crate::records::IDENTITY_FILE);
            crate::records::write_identity(&file, &id).unwrap();
        };
        let ok = |task: usize| Outcome::Ok(Box::new(Summary::unknown(w.plan.tasks[task].path)));
        leave(&w.dir, 0, ok(0));
        // Finished, but not task 0's run until it records task 0's identity.
        assert_eq!(pending(&w.dir, &w.plan).1.len(), 4);
        record(0, 0);
        leave(&w.dir, 1, Outcome::Failed(Default::default()));
        // A finished run of another task (a relabelled plan) is not this one's.
        leave(&w.dir, 2, ok(2));
        record(2, 0);
        let (p, t) = pending(&w.dir, &w.plan);
        assert_eq!(p, vec![Job::Prep(0)]);
        // A failed task is tried again; a finished one is not.
        assert_eq!(t, vec![Job::Task(1), Job::Task(2), Job::Task(3)]);
        runs.check(&[0]).unwrap();
        let e = runs.check(&[2]).unwrap_err();
        let m = format!("{e:#}");
        assert_holds(&m, &["task 2", "path = ctc there, psc here"]);
        assert_eq!(crate::error::class_of(&e), crate::error::Class::BadInput);
    }

    #[test]
    fn task_lists_and_their_preparations() {
        assert_eq!(
            parse_task_list("0-2, 5,7-7", 8).unwrap(),
            vec![0, 1, 2, 5, 7]
        );
        assert!(parse_task_list("3-9", 8).is_err());
        assert!(parse_task_list("x", 8).is_err());
        let w = written(
            "study-only",
            "[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2]\n",
        );
        // Tasks 0 and 2 are CTC and PSC of seed 1: one preparation.
        let (p, t) = pending_of(&w.dir, &w.plan, Some(&[0, 2]));
        assert_eq!(p, vec![Job::Prep(0)]);
        assert_eq!(t, vec![Job::Task(0), Job::Task(2)]);
    }
}
