//! The local runner: a study's jobs as child processes of this triax, a few at a time, every
//! preparation before the tasks; a failed job is reported and the others go on.

use super::files::{sample_path, task_dir};
use super::jobs::{group_tasks, Job};
use super::plan::Plan;
use crate::engine::EngineSpec;
use crate::error::{Class, ResultExt};
use crate::lock::DirLock;
use crate::run;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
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
    /// says. The children get what `spec` decided: `--backend cpu|gpu`, the adapter and the GPU
    /// precision.
    pub fn new(jobs: Option<usize>, threads: usize, spec: &EngineSpec, on_gpu: bool) -> Self {
        let cores = crate::engine::cpu::cores();
        let jobs = jobs.unwrap_or(if on_gpu { 1 } else { cores }).max(1);
        let share = (cores / jobs).max(1);
        let threads = match threads {
            0 => share,
            t if t > share && !on_gpu => {
                run::log(&format!(
                    "study: warning: --threads {t} for each of {jobs} jobs is more than the {cores} core(s) available: each runs {share}"
                ));
                share
            }
            t => t,
        };
        // The children run on what was decided here: backend, adapter and GPU precision.
        let mut extra = vec![
            "--backend".to_string(),
            spec.backend.to_string(),
            "--gpu-precision".to_string(),
            spec.gpu_precision.to_string(),
        ];
        if let Some(a) = &spec.adapter {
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
    /// task whose preparation failed is not started. Returns what was left unfinished; a stop
    /// signal is an `Interrupted` error once every running job has stopped.
    pub fn run(
        &self,
        exe: &Path,
        dir: &Path,
        plan: &Plan,
        (preps, tasks): (Vec<Job>, Vec<Job>),
    ) -> Result<Unfinished> {
        let logs = dir.join("logs");
        std::fs::create_dir_all(&logs)?;
        let mut left = Unfinished {
            failed: self.batch(exe, dir, &preps, &logs)?,
            not_started: Vec::new(),
            logs: logs.clone(),
        };
        let bad_preps: Vec<usize> = left
            .failed
            .iter()
            .filter_map(|(j, _)| match j {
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
        left.not_started = blocked;
        let runnable = if self.share_engine {
            group_tasks(plan, &runnable)?
        } else {
            runnable
        };
        left.failed.extend(self.batch(exe, dir, &runnable, &logs)?);
        Ok(left)
    }
}

/// What a local study left undone: the jobs that failed, each with its exit code (5: stopped by a
/// signal of its own, resumable), and the tasks not started because their preparation failed.
#[derive(Debug)]
pub struct Unfinished {
    pub failed: Vec<(Job, i32)>,
    pub not_started: Vec<Job>,
    /// Where the jobs' logs are.
    pub logs: PathBuf,
}

impl Unfinished {
    pub fn is_empty(&self) -> bool {
        self.failed.is_empty() && self.not_started.is_empty()
    }

    /// The study's error: what failed and what was not started, the remedy, and the exit code
    /// every failed job shares (1 where they differ).
    pub fn error(&self) -> anyhow::Error {
        let count =
            |what: &dyn Fn(&Job) -> bool| self.failed.iter().filter(|(j, _)| what(j)).count();
        let preps = count(&|j| matches!(j, Job::Prep(_)));
        let codes: Vec<String> = self
            .failed
            .iter()
            .map(|(j, c)| format!("{} exit {c}", j.label()))
            .collect();
        let mut parts = Vec::new();
        if preps > 0 {
            parts.push(format!("{preps} preparation(s) failed"));
        }
        if self.failed.len() > preps {
            parts.push(format!("{} task job(s) failed", self.failed.len() - preps));
        }
        if !self.not_started.is_empty() {
            parts.push(format!(
                "{} task(s) were not started (their preparation failed)",
                self.not_started.len()
            ));
        }
        let first = self.failed.first().map(|(_, c)| *c);
        let shared = first.filter(|c| self.failed.iter().all(|(_, k)| k == c));
        let class = match shared {
            Some(2) => Class::BadInput,
            Some(3) => Class::NoDevice,
            Some(4) => Class::Physical,
            Some(5) => Class::Interrupted,
            _ => Class::Other,
        };
        // Bad input and a missing GPU fail again the same way until their cause is fixed.
        let remedy = match class {
            Class::BadInput | Class::NoDevice => {
                "fix what the logs name, then run the study again (finished tasks are kept)"
            }
            Class::Interrupted => "run the study again to resume them from their checkpoints",
            _ => "run the study again to retry them (finished tasks are kept)",
        };
        crate::error::tag(
            anyhow::anyhow!(
                "{} ({}; logs in {}); {remedy}",
                parts.join(", "),
                codes.join(", "),
                self.logs.display()
            ),
            class,
        )
    }
}

/// A task outlives a killed runner only to compete with the re-run that resumes it (two writers of
/// one run directory): on Linux the kernel sends each child SIGTERM when the runner dies, however
/// it dies. The child then stops at its next restart boundary with a checkpoint, which the re-run
/// resumes from (the re-run's jobs wait for such a child's lock: `LOCK_WAIT`).
fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: between fork and exec only async-signal-safe calls (sigprocmask, prctl,
        // getppid, _exit).
        unsafe {
            cmd.pre_exec(move || {
                // A stop that comes before the child has its handlers waits for them
                // (`stop::install` unblocks it) instead of killing the child.
                crate::stop::block();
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

/// How long a job waits for its outputs' lock, held by a process of an earlier runner (a task
/// still stopping after its runner was killed: it answers within 30 s, `stop`), before it counts
/// as failed.
const LOCK_WAIT: Duration = Duration::from_secs(90);

/// How often the runner says where each running job stands (its log's last line): a long
/// study's console otherwise says nothing between a task's start and its end, hours apart.
const HEARTBEAT: Duration = Duration::from_secs(300);

impl Local {
    /// `queue`, `jobs` at a time; the jobs that failed, with their exit codes.
    fn batch(&self, exe: &Path, dir: &Path, queue: &[Job], logs: &Path) -> Result<Vec<(Job, i32)>> {
        let mut progress = Progress {
            start: Instant::now(),
            total: queue.len(),
            finished: 0,
            interrupted: 0,
        };
        let mut waiting: Vec<Waiting> = queue
            .iter()
            .map(|j| Waiting {
                job: j.clone(),
                since: None,
            })
            .collect();
        let mut running: Vec<Running> = Vec::new();
        let mut failed = Vec::new();
        let (mut stopping, mut said) = (false, Instant::now());
        while (!waiting.is_empty() && !stopping) || !running.is_empty() {
            if !stopping && said.elapsed() >= HEARTBEAT {
                say_where(&running, logs);
                said = Instant::now();
            }
            if !stopping && crate::stop::requested().is_some() {
                stopping = true;
                self.stop_all(&running);
            }
            if !stopping {
                let free = self.jobs.max(1).saturating_sub(running.len());
                let (started, stuck) = self.start_free(exe, dir, &mut waiting, free, logs)?;
                running.extend(started);
                failed.extend(stuck.into_iter().map(|j| (j, 2)));
            }
            std::thread::sleep(Duration::from_millis(200));
            let mut k = 0;
            while k < running.len() {
                let Some(status) = running[k].child.try_wait()? else {
                    k += 1;
                    continue;
                };
                let r = running.remove(k);
                crate::stop::untrack(r.child.id());
                if let Some(code) = progress.finish(&r, status, logs) {
                    failed.push((r.job, code));
                }
            }
        }
        if let Some(sig) = crate::stop::requested() {
            // Said in full: a stop that found every job finished still leaves the collect undone.
            return Err(anyhow::anyhow!(
                "study stopped by {}: of its {} job(s) here, {} ended, {} stopped with their \
                 checkpoints and {} not started; run the study again to go on (it skips what is \
                 finished, then collects)",
                crate::stop::signal_name(sig),
                progress.total,
                progress.finished - progress.interrupted,
                progress.interrupted,
                waiting.len()
            ))
            .class(Class::Interrupted);
        }
        Ok(failed)
    }

    /// Pass the stop on, once, to every running job: each stops at its next restart boundary
    /// (within 30 s) with its checkpoint and summary `interrupted`.
    fn stop_all(&self, running: &[Running]) {
        run::log("study: stopping: every running task writes its checkpoint, then the study exits (resume it by running it again)");
        for r in running {
            // SAFETY: kill(2) on a child of ours that has not been reaped yet.
            unsafe { libc::kill(r.child.id() as libc::pid_t, libc::SIGTERM) };
        }
    }

    /// Start up to `free` of the `waiting` jobs whose outputs are not locked, in their order; a
    /// job locked for longer than `LOCK_WAIT` leaves the queue as failed. (started, failed).
    fn start_free(
        &self,
        exe: &Path,
        dir: &Path,
        waiting: &mut Vec<Waiting>,
        mut free: usize,
        logs: &Path,
    ) -> Result<(Vec<Running>, Vec<Job>)> {
        let (mut started, mut stuck) = (Vec::new(), Vec::new());
        let mut k = 0;
        while k < waiting.len() && free > 0 {
            let w = &mut waiting[k];
            let Some(why) = locked(dir, &w.job) else {
                let w = waiting.remove(k);
                started.push(self.start(exe, dir, &w.job, logs)?);
                free -= 1;
                continue;
            };
            match w.since {
                None => {
                    run::log(&format!(
                        "study: {} waits (at most {} s) for its output, locked: {why}",
                        w.job.label(),
                        LOCK_WAIT.as_secs()
                    ));
                    w.since = Some(Instant::now());
                }
                Some(t) if t.elapsed() > LOCK_WAIT => {
                    run::log(&format!(
                        "study: {} FAILED: its output stayed locked for {} s ({why}); end that process, then run the study again",
                        w.job.label(),
                        LOCK_WAIT.as_secs()
                    ));
                    stuck.push(waiting.remove(k).job);
                    continue;
                }
                Some(_) => {}
            }
            k += 1;
        }
        Ok((started, stuck))
    }

    /// The arguments a child running `job` of the study in `dir` gets: the job's, the threads
    /// and the engine this runner decided (`extra`).
    pub fn args(&self, dir: &Path, job: &Job) -> Vec<String> {
        let mut a = job.args(dir);
        a.extend(["--threads".to_string(), self.threads.to_string()]);
        a.extend(self.extra.iter().cloned());
        a
    }

    /// Start `job` as a child of `exe` in a process group of its own (a Ctrl-C to the runner's
    /// group reaches the job once, through the runner), its output to its log in `logs`.
    fn start(&self, exe: &Path, dir: &Path, job: &Job, logs: &Path) -> Result<Running> {
        use std::os::unix::process::CommandExt;
        // Appended: a job's log keeps every attempt (a stopped one's last words included).
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(logs.join(job.log_name()))?;
        let log_from = log.metadata()?.len();
        let mut cmd = Command::new(exe);
        cmd.args(self.args(dir, job))
            .env(crate::stop::RUNNER_ENV, std::process::id().to_string())
            .process_group(0)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        die_with_parent(&mut cmd);
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {}", exe.display()))?;
        crate::stop::track(child.id());
        run::log(&format!("study: started {}", job.label()));
        Ok(Running {
            job: job.clone(),
            child,
            started: Instant::now(),
            log_from,
        })
    }
}

/// Why `job` cannot start now: a lock on one of its outputs is held (None: free). The probe takes
/// the lock and lets it go at once.
fn locked(dir: &Path, job: &Job) -> Option<String> {
    let held = |l: Result<DirLock>| l.err().map(|e| e.root_cause().to_string());
    let task = |k: usize| {
        let d = task_dir(dir, k);
        d.is_dir()
            .then(|| held(DirLock::acquire(&d, "study")))
            .flatten()
    };
    match job {
        // Free: its lock file goes with it, as a finished preparation's does.
        Job::Prep(k) => match DirLock::file(&run::lock_path_for(&sample_path(dir, *k)), "study") {
            Ok(lock) => {
                lock.release();
                None
            }
            Err(e) => Some(e.root_cause().to_string()),
        },
        Job::Task(k) => task(*k),
        Job::Tasks(ks) => ks.iter().find_map(|&k| task(k)),
    }
}

/// A job not started yet, and since when its outputs have been found locked.
struct Waiting {
    job: Job,
    since: Option<Instant>,
}

/// A job's child process.
struct Running {
    job: Job,
    child: Child,
    started: Instant,
    /// Where this attempt's lines begin in the job's log.
    log_from: u64,
}

/// How far the runner is through one queue.
struct Progress {
    start: Instant,
    total: usize,
    finished: usize,
    /// Jobs that ended interrupted (exit 5): stopped at a restart boundary, resumable.
    interrupted: usize,
}

impl Progress {
    /// Log how `r` ended (with the time left); its exit code unless it succeeded (128 + the
    /// signal that ended it, as a shell says).
    fn finish(&mut self, r: &Running, status: ExitStatus, logs: &Path) -> Option<i32> {
        use std::os::unix::process::ExitStatusExt;
        self.finished += 1;
        let finished = self.finished;
        let left = self.total - finished;
        // Jobs finish `jobs` at a time, so the elapsed time per finished job is the pace.
        let eta = self.start.elapsed().as_secs_f64() / finished as f64 * left as f64;
        let code = status
            .code()
            .unwrap_or_else(|| 128 + status.signal().unwrap_or(0));
        let log = logs.join(r.job.log_name());
        let line = match code {
            0 => format!(
                "study: {} done in {:.0} s ({finished}/{}, about {:.0} s left)",
                r.job.label(),
                r.started.elapsed().as_secs_f64(),
                self.total,
                eta
            ),
            5 => {
                self.interrupted += 1;
                format!(
                    "study: {} interrupted (exit 5): its checkpoint is kept; running the study again resumes it",
                    r.job.label()
                )
            }
            c => format!(
                "study: {} FAILED (exit {c}{}), see {}",
                r.job.label(),
                last_error(&log, r.log_from).map_or(String::new(), |e| format!(": {e}")),
                log.display()
            ),
        };
        run::log(&line);
        (code != 0).then_some(code)
    }
}

/// The last error line a job wrote to its log from byte `from` on, without triax's prefix.
/// One line for each running job: where its log says it is now.
fn say_where(running: &[Running], logs: &Path) {
    for r in running {
        if let Some(line) = last_word(&logs.join(r.job.log_name()), r.log_from) {
            run::log(&format!("study: {} at {line}", r.job.label()));
        }
    }
}

/// The last `[triax]` line (a warning apart) this attempt wrote to `log` from byte `from`: a
/// running shear's or preparation's progress. Only the log's tail is read.
fn last_word(log: &Path, from: u64) -> Option<String> {
    last_word_of(&tail(log, from)?)
}

/// The last 8 KB of `log` from byte `from` on (this attempt's lines): what its last line, or its
/// error, is read from.
fn tail(log: &Path, from: u64) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    const TAIL: u64 = 8192;
    let mut f = std::fs::File::open(log).ok()?;
    let start = from.max(f.metadata().ok()?.len().saturating_sub(TAIL));
    f.seek(SeekFrom::Start(start)).ok()?;
    let mut bytes = Vec::new();
    f.read_to_end(&mut bytes).ok()?;
    Some(String::from_utf8_lossy(&bytes).into_owned())
}

fn last_word_of(text: &str) -> Option<String> {
    // A bar on a terminal redraws with \r; in a log each update is its own line.
    text.split(['\n', '\r'])
        .rev()
        .filter_map(|l| l.trim_end().strip_prefix("[triax] "))
        .find(|l| !l.is_empty() && !l.starts_with("warning") && !l.contains(": warning:"))
        .map(str::to_string)
}

fn last_error(log: &Path, from: u64) -> Option<String> {
    tail(log, from)?
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("triax: error: "))
        .map(str::to_string)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jobs_last_word_is_its_newest_progress_line() {
        let log = "[triax] prepare: relaxed (100 kPa)\n\
                   [triax] shear ctc: 34 % (ε1 16.97 %, eta 1h 10m)\n\
                   [triax] shear ctc: 35 % (ε1 17.46 %, eta 1h 09m)\n\
                   [triax] warning: a pressure below 1 kPa\n\
                   [triax] shear: warning: something else\n\
                   not ours\n";
        assert_eq!(
            last_word_of(log).as_deref(),
            Some("shear ctc: 35 % (ε1 17.46 %, eta 1h 09m)")
        );
        assert_eq!(last_word_of("nothing of ours\n"), None);
        // A bar redrawn in place (\r) gives its newest state.
        assert_eq!(
            last_word_of("[triax] shear ctc: 1 %\r[triax] shear ctc: 2 %\r").as_deref(),
            Some("shear ctc: 2 %")
        );
    }

    #[test]
    fn only_the_attempts_own_lines_are_read() {
        let dir = crate::output::scratch_dir("study-last-word");
        let log = dir.join("task.log");
        let old = "[triax] shear ctc: 90 % (the attempt before)\n";
        std::fs::write(&log, format!("{old}[triax] shear ctc: 3 %\n")).unwrap();
        assert_eq!(
            last_word(&log, old.len() as u64).as_deref(),
            Some("shear ctc: 3 %")
        );
        let only_old = std::fs::metadata(&log).unwrap().len();
        assert_eq!(last_word(&log, only_old), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
