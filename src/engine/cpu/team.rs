//! A team of threads for the step's two passes: each pass hands every thread one part of the work
//! and waits for all of them, twice a step.
//!
//! A thread pool that puts its idle threads to sleep pays a wake-up at the start and the end of
//! every pass: on the 2-core development VM, 17 µs and 44 µs of a 200 µs particle pass (rayon,
//! measured). The team's threads spin between passes instead, then yield, for up to `SPIN` (a step
//! is shorter), and only then park, so an engine that stops stepping costs no CPU.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle thread spins before it parks: longer than the gaps between passes (the
/// serial work of a step and of a servo reading), short enough that a paused engine goes quiet.
const SPIN: Duration = Duration::from_millis(2);

/// The job of the current round: a type-erased `&(dyn Fn(usize) + Sync)`.
type Job = *const (dyn Fn(usize) + Sync);

struct Shared {
    /// Rounds started; a worker runs the job once for each.
    round: AtomicU64,
    job: Mutex<Option<JobPtr>>,
    /// Workers that have not finished the current round.
    running: AtomicUsize,
    /// A worker's job panicked in the current round.
    panicked: AtomicBool,
    stop: AtomicBool,
}

#[derive(Clone, Copy)]
struct JobPtr(Job);
// SAFETY: the pointee is `Sync`, and `Team::run` keeps it alive until every worker is done with it.
unsafe impl Send for JobPtr {}

/// The cores this process may run on (1 where unknown).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The threads to run for a request of `threads` (0: every core) where `cores` are available:
/// at most the cores, since threads beyond them spin against each other between the passes
/// (4 threads on 2 cores made a 0.1 % shear 7× slower; 1000 did not finish in 120 s). With the
/// warning to give when the request was cut.
pub fn capped(threads: usize, cores: usize) -> (usize, Option<String>) {
    let cores = cores.max(1);
    if threads <= cores {
        return (threads, None);
    }
    let warning = format!(
        "--threads {threads} is more than the {cores} core(s) available: running {cores} \
         (threads beyond the cores only wait on each other)"
    );
    (cores, Some(warning))
}

pub struct Team {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl Team {
    /// A team of `threads` (the caller is the first; `threads - 1` are spawned).
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            round: AtomicU64::new(0),
            job: Mutex::new(None),
            running: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let workers = (1..threads.max(1))
            .map(|t| {
                let shared = shared.clone();
                std::thread::Builder::new()
                    .name(format!("triax-cpu-{t}"))
                    .spawn(move || work(&shared, t))
            })
            .collect::<std::io::Result<_>>()?;
        Ok(Team { shared, workers })
    }

    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// `f(t)` for every thread t (0 on the caller), returning when all have returned.
    pub fn run(&self, f: &(dyn Fn(usize) + Sync)) {
        if self.workers.is_empty() {
            return f(0);
        }
        let s = &*self.shared;
        // SAFETY (lifetime): the pointer is only dereferenced by workers in this round, and this
        // call does not return before `running` is back to 0, after their last use of it.
        let job: Job = unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), Job>(f) };
        *s.job.lock().unwrap() = Some(JobPtr(job));
        s.running.store(self.workers.len(), Ordering::SeqCst);
        s.round.fetch_add(1, Ordering::SeqCst);
        for w in &self.workers {
            w.thread().unpark();
        }
        let mine = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(0)));
        wait(|| s.running.load(Ordering::Acquire) == 0);
        *s.job.lock().unwrap() = None;
        if let Err(e) = mine {
            std::panic::resume_unwind(e);
        }
        if s.panicked.swap(false, Ordering::SeqCst) {
            panic!("a CPU engine thread panicked");
        }
    }

    /// `f(part)` for each of `parts` (at most one per thread), each on its own thread.
    pub fn each<T: Send>(&self, parts: &mut [T], f: impl Fn(&mut T) + Sync) {
        assert!(parts.len() <= self.threads(), "more parts than threads");
        let base = SendPtr(parts.as_mut_ptr());
        let len = parts.len();
        self.run(&|t| {
            if t < len {
                let base = &base;
                // SAFETY: thread t alone takes part t, and `run` outlives every use.
                f(unsafe { &mut *base.0.add(t) })
            }
        });
    }
}

struct SendPtr<T>(*mut T);
// SAFETY: each thread dereferences a distinct element (see `Team::each`).
unsafe impl<T: Send> Sync for SendPtr<T> {}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for w in self.workers.drain(..) {
            w.thread().unpark();
            let _ = w.join();
        }
    }
}

/// Wait on `done`: spin (see `Spin`), then yield between checks.
fn wait(done: impl Fn() -> bool) {
    let mut spin = Spin::new();
    while !done() {
        if !spin.more() {
            std::thread::yield_now();
        }
    }
}

/// A wait of up to `SPIN`: pure spinning for `SPIN_HOT`, the clock read every 64 turns (a read
/// costs as much as 20 turns), then a yield a turn, so that a thread of an oversubscribed machine
/// hands its core to one with work.
struct Spin {
    start: Instant,
    turns: u32,
    hot: bool,
}

/// How long a wait spins before it yields: a few gaps between passes.
const SPIN_HOT: Duration = Duration::from_micros(50);

impl Spin {
    fn new() -> Self {
        Spin {
            start: Instant::now(),
            turns: 0,
            hot: true,
        }
    }

    /// One more turn: false once `SPIN` has passed.
    fn more(&mut self) -> bool {
        if self.hot {
            self.turns = self.turns.wrapping_add(1);
            if self.turns.is_multiple_of(64) {
                self.hot = self.start.elapsed() < SPIN_HOT;
            }
            std::hint::spin_loop();
            return true;
        }
        std::thread::yield_now();
        self.start.elapsed() < SPIN
    }
}

/// A worker: each round, its part of the job; between rounds it spins, then parks.
fn work(s: &Shared, t: usize) {
    let mut seen = 0;
    loop {
        let mut spin = Spin::new();
        loop {
            if s.stop.load(Ordering::SeqCst) {
                return;
            }
            if s.round.load(Ordering::Acquire) != seen {
                break;
            }
            if !spin.more() {
                // `run` unparks every worker after starting a round, so no round is missed.
                std::thread::park_timeout(Duration::from_millis(50));
            }
        }
        seen = s.round.load(Ordering::Acquire);
        let job = s.job.lock().unwrap().expect("a round has a job");
        // SAFETY: see `Team::run`.
        let f = unsafe { &*job.0 };
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(t))).is_err() {
            s.panicked.store(true, Ordering::SeqCst);
        }
        s.running.fetch_sub(1, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_are_capped_at_the_cores_with_a_warning() {
        assert_eq!(capped(0, 2), (0, None), "0 is every core");
        assert_eq!(capped(2, 2), (2, None));
        let (n, w) = capped(1000, 2);
        assert_eq!(n, 2);
        let w = w.unwrap();
        assert!(w.contains("--threads 1000") && w.contains("2 core"), "{w}");
        assert_eq!(capped(3, 0).0, 1, "no cores known: one");
    }

    #[test]
    fn every_thread_runs_each_round_once() {
        let team = Team::new(3).unwrap();
        let counts: Vec<AtomicUsize> = (0..3).map(|_| AtomicUsize::new(0)).collect();
        for _ in 0..1000 {
            team.run(&|t| {
                counts[t].fetch_add(1, Ordering::Relaxed);
            });
        }
        for c in &counts {
            assert_eq!(c.load(Ordering::Relaxed), 1000);
        }
    }

    #[test]
    fn each_part_goes_to_one_thread() {
        let team = Team::new(4).unwrap();
        let mut parts = vec![0u64; 4];
        for round in 1..=100 {
            team.each(&mut parts, |p| *p += round);
        }
        assert_eq!(parts, vec![5050; 4]);
    }

    #[test]
    fn a_panicking_part_panics_the_caller_and_the_team_goes_on() {
        let team = Team::new(2).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.run(&|t| assert!(t != 1, "part 1 fails"))
        }));
        assert!(r.is_err());
        let n = AtomicUsize::new(0);
        team.run(&|_| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 2);
    }
}
