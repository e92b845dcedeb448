//! The local runner: a study's jobs as child processes of this triax, a few at a time, every
//! preparation before the tasks; a failed job is reported and the others go on.

use super::jobs::{group_tasks, Job};
use super::plan::Plan;
use crate::engine::Backend;
use crate::error::ResultExt;
use crate::run;
use anyhow::{Context, Result};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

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
fn die_with_parent(cmd: &mut Command) {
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
        let mut progress = Progress {
            start: Instant::now(),
            total: queue.len(),
            finished: 0,
        };
        let mut next = 0;
        let mut running: Vec<Running> = Vec::new();
        let mut failed = Vec::new();
        let mut stopping = false;
        while (next < queue.len() && !stopping) || !running.is_empty() {
            if !stopping && crate::stop::requested().is_some() {
                // Each child stops at its next restart boundary with a checkpoint; wait for them.
                stopping = true;
                run::log("study: stopping: every running task writes its checkpoint, then the study exits (resume it by running it again)");
                for r in &running {
                    // SAFETY: kill(2) on a child of ours that has not been reaped yet.
                    unsafe { libc::kill(r.child.id() as libc::pid_t, libc::SIGTERM) };
                }
            }
            while running.len() < self.jobs.max(1) && next < queue.len() && !stopping {
                running.push(self.start(exe, dir, &queue[next], logs)?);
                next += 1;
            }
            std::thread::sleep(Duration::from_millis(200));
            let mut k = 0;
            while k < running.len() {
                let Some(status) = running[k].child.try_wait()? else {
                    k += 1;
                    continue;
                };
                let r = running.remove(k);
                if !progress.finish(&r, status, logs) {
                    failed.push(r.job);
                }
            }
        }
        if let Some(sig) = crate::stop::requested() {
            return Err(anyhow::anyhow!(
                "study stopped by {}: its running tasks wrote their checkpoints; run the study again to go on",
                crate::stop::signal_name(sig)
            ))
            .class(crate::error::Class::Interrupted);
        }
        Ok(failed)
    }

    /// Start `job` as a child of `exe`, its output to its log in `logs`.
    fn start(&self, exe: &Path, dir: &Path, job: &Job, logs: &Path) -> Result<Running> {
        let log = std::fs::File::create(logs.join(job.log_name()))?;
        let mut cmd = Command::new(exe);
        cmd.args(job.args(dir))
            .args(["--threads", &self.threads.to_string()])
            .args(&self.extra)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        die_with_parent(&mut cmd);
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {}", exe.display()))?;
        run::log(&format!("study: started {}", job.label()));
        Ok(Running {
            job: job.clone(),
            child,
            started: Instant::now(),
        })
    }
}

/// A job's child process.
struct Running {
    job: Job,
    child: Child,
    started: Instant,
}

/// How far the runner is through one queue.
struct Progress {
    start: Instant,
    total: usize,
    finished: usize,
}

impl Progress {
    /// Log how `r` ended (with the time left); whether it succeeded.
    fn finish(&mut self, r: &Running, status: ExitStatus, logs: &Path) -> bool {
        self.finished += 1;
        let finished = self.finished;
        let left = self.total - finished;
        // Jobs finish `jobs` at a time, so the elapsed time per finished job is the pace.
        let eta = self.start.elapsed().as_secs_f64() / finished as f64 * left as f64;
        if status.success() {
            run::log(&format!(
                "study: {} done in {:.0} s ({finished}/{}, about {:.0} s left)",
                r.job.label(),
                r.started.elapsed().as_secs_f64(),
                self.total,
                eta
            ));
        } else {
            run::log(&format!(
                "study: {} FAILED (exit code {}), see its log in {}",
                r.job.label(),
                status.code().unwrap_or(-1),
                logs.display()
            ));
        }
        status.success()
    }
}
