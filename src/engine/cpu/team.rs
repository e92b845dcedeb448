//! A team of threads for the step's passes. A round is one or more phases, each a number of
//! chunks; a phase begins for a thread once every chunk of the phase before has ended. Each thread
//! claims the chunks of its own share of a phase first, in order (so that from step to step the
//! same thread touches the same particles and pairs), then takes what is left of the others'
//! shares. So no thread waits for one that has not started yet: a late thread (on a busy machine,
//! one without a core at the moment) finds its share done by the others, and the round ends
//! without it. Which thread ran a chunk changes no result, as every chunk writes its own outputs.
//!
//! A thread pool that puts its idle threads to sleep pays a wake-up at the start and the end of
//! every pass: on the 2-core development VM, 17 µs and 44 µs of a 200 µs particle pass (rayon,
//! measured). The team's threads spin between rounds instead, then yield, for up to `SPIN` (a step
//! is shorter), and only then park, so an engine that stops stepping costs no CPU. A thread that
//! waits for a phase to end spins for `SPIN_HOT` (longer than the last chunks of a phase take),
//! then sleeps on the team's `Bell` until the last chunk's thread rings it: a chunk's thread that
//! lost its core (a busy machine) gets it back from the waiter rather than waiting behind a thread
//! that spins or yields for nothing.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering::*};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use crate::engine::TeamTimes;

/// How long an idle thread spins before it parks: longer than the gaps between passes (the
/// serial work of a step and of a servo reading), short enough that a paused engine goes quiet.
const SPIN: Duration = Duration::from_millis(2);

/// How long a wait spins before it yields (between rounds) or sleeps (at a phase's end): a few
/// gaps between passes, a few chunks.
const SPIN_HOT: Duration = Duration::from_micros(50);

/// How long a worker waiting for the next round spins before it yields: longer than one
/// thread's lead at a round's end (a fused pass's segments end up to a tenth of a step apart,
/// 250 µs at 64 000 spheres), since a worker that yields there on a busy machine gives its core
/// away for a time slice and joins the next round late, and a fused round cannot share a late
/// thread's segment out.
const SPIN_ROUNDS: Duration = Duration::from_micros(500);

/// How long a sleep on the `Bell` lasts at most before its condition is checked again: only a
/// guard, as every change a sleeper waits for rings the bell (in the tests an hour, so that a
/// ring that is lost hangs them).
const SLEEP: Duration = match cfg!(test) {
    true => Duration::from_secs(3600),
    false => Duration::from_millis(20),
};

/// Phases a round has at most.
pub const PHASES: usize = 2;

/// `Shared::open` between rounds.
const CLOSED: u64 = 0;

/// The job of a round: `f(phase, chunk)`, type-erased (see `Team::phases`).
type Job = *const (dyn Fn(usize, usize) + Sync);

/// A round's job and the chunks of each of its phases.
#[derive(Clone, Copy)]
struct Round {
    job: Job,
    chunks: [usize; PHASES],
    phases: usize,
}

/// One thread's share of each phase: the next chunk to claim (claimed by its owner first, by the
/// others when they have run out), on a cache line of its own.
#[repr(align(64))]
#[derive(Default)]
struct Share {
    next: [AtomicUsize; PHASES],
    clock: Clock,
}

/// Where one thread's time went in the last round it joined (ns), written by that thread alone.
#[derive(Default)]
struct Clock {
    /// The round.
    round: AtomicU64,
    late: AtomicU64,
    work: [AtomicU64; PHASES],
    wait: [AtomicU64; PHASES],
    taken_over: AtomicU64,
    /// Sleeps on the bell at the phases' ends.
    sleeps: AtomicU64,
}

/// Chunks of a phase that have ended, on a cache line of its own.
#[repr(align(64))]
#[derive(Default)]
struct Done(AtomicUsize);

struct Shared {
    /// The round workers may join (numbered from 1), or `CLOSED`.
    open: AtomicU64,
    /// Workers inside the open round (or checking whether they may join it): the caller ends a
    /// round only when there are none, so the job outlives every use.
    inside: AtomicUsize,
    /// Written by the caller while the round is closed and no worker is inside; read by the
    /// workers that joined.
    round: UnsafeCell<Option<Round>>,
    /// When the open round was published (ns since `epoch`).
    published: AtomicU64,
    epoch: Instant,
    shares: Vec<Share>,
    done: [Done; PHASES],
    /// Workers parked or about to park: the caller unparks them only then.
    sleeping: AtomicUsize,
    /// A chunk panicked in the current round.
    panicked: AtomicBool,
    stop: AtomicBool,
    /// Rung when a phase ends and when the last worker leaves a round.
    bell: Bell,
}

// SAFETY: `round` is written only while no worker can read it (see `Team::phases`), and the job it
// points to is `Sync`.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

impl Shared {
    fn now(&self) -> u64 {
        self.epoch.elapsed().as_nanos() as u64
    }

    /// Chunks `[lo, hi)` of phase `p` (of `chunks`) make thread `t`'s share.
    fn share(&self, t: usize, chunks: usize) -> (usize, usize) {
        let n = self.shares.len();
        (t * chunks / n, (t + 1) * chunks / n)
    }

    /// Thread `t`'s part of round `r`: in each phase its own chunks, then the others' left
    /// over, then a wait for the phase to end (its instant in `ends`, as far as it goes). A
    /// worker (t > 0) leaves after its last phase's chunks without that wait: the caller waits
    /// for the round's end and then for every worker to have left it, so a worker that waited
    /// there (asleep, past the spin) would hold the caller up for its wake-up.
    fn take_part(&self, t: usize, r: &Round, ends: &mut [Instant]) {
        // SAFETY: see `Team::phases`: the job outlives the round.
        let job = unsafe { &*r.job };
        let clock = &self.shares[t].clock;
        let mut at = self.now();
        let (mut taken_over, mut sleeps) = (0, 0);
        for p in 0..r.phases {
            let mut ran = 0;
            let n = self.shares.len();
            for v in (t..n).chain(0..t) {
                let (_, hi) = self.share(v, r.chunks[p]);
                loop {
                    let c = self.shares[v].next[p].fetch_add(1, Relaxed);
                    if c >= hi {
                        break;
                    }
                    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(p, c)));
                    if run.is_err() {
                        self.panicked.store(true, SeqCst);
                    }
                    ran += 1;
                    taken_over += (v != t) as u64;
                }
            }
            let worked = self.now();
            // SeqCst (release: this thread's chunks' writes, for whoever sees the phase end;
            // before the bell is rung, see `Bell`).
            if ran > 0 && self.done[p].0.fetch_add(ran, SeqCst) + ran == r.chunks[p] {
                self.bell.ring();
            }
            if t == 0 || p + 1 < r.phases {
                sleeps += self
                    .bell
                    .wait(|| self.done[p].0.load(SeqCst) == r.chunks[p]);
            }
            let waited = self.now();
            clock.work[p].store(worked - at, Relaxed);
            clock.wait[p].store(waited - worked, Relaxed);
            if let Some(end) = ends.get_mut(p) {
                *end = Instant::now();
            }
            at = waited;
        }
        clock.taken_over.store(taken_over, Relaxed);
        clock.sleeps.store(sleeps, Relaxed);
    }

    /// Round `r`'s `TeamTimes` added to `times`, once it is closed with no worker inside; a
    /// thread that did not join it counts as late for all of it.
    fn add_times(&self, r: u64, phases: usize, closed: u64, times: &mut TeamTimes) {
        let published = self.published.load(Relaxed);
        let secs = |ns: u64| ns as f64 * 1e-9;
        for share in &self.shares {
            let c = &share.clock;
            if c.round.load(Relaxed) != r {
                times.late += secs(closed - published);
                continue;
            }
            times.late += secs(c.late.load(Relaxed));
            for p in 0..phases {
                times.work[p] += secs(c.work[p].load(Relaxed));
                times.wait[p] += secs(c.wait[p].load(Relaxed));
            }
            times.taken_over += c.taken_over.load(Relaxed);
            times.sleeps += c.sleeps.load(Relaxed);
        }
    }
}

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
    /// Rounds published so far.
    rounds: AtomicU64,
}

impl Team {
    /// A team of `threads` (the caller is the first; `threads - 1` are spawned).
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            open: AtomicU64::new(CLOSED),
            inside: AtomicUsize::new(0),
            round: UnsafeCell::new(None),
            published: AtomicU64::new(0),
            epoch: Instant::now(),
            shares: (0..threads.max(1)).map(|_| Share::default()).collect(),
            done: Default::default(),
            sleeping: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            bell: Bell::default(),
        });
        let workers = (1..threads.max(1))
            .map(|t| {
                let shared = shared.clone();
                std::thread::Builder::new()
                    .name(format!("triax-cpu-{t}"))
                    .spawn(move || work(&shared, t))
            })
            .collect::<std::io::Result<_>>()?;
        Ok(Team {
            shared,
            workers,
            rounds: Default::default(),
        })
    }

    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// `f(p, c)` for every chunk c < `chunks[p]` of every phase p, phase after phase (every chunk
    /// of a phase has returned before any of the next begins), spread over the team; returns
    /// when all have returned, with the instant each phase ended on this thread.
    pub fn phases<const N: usize>(
        &self,
        chunks: [usize; N],
        f: &(dyn Fn(usize, usize) + Sync),
    ) -> [Instant; N] {
        self.phases_timed(chunks, f, &mut TeamTimes::default())
    }

    /// `phases`, where the threads spent it added to `times` (phase p's work and wait in
    /// `times.work[p]` and `times.wait[p]`).
    pub fn phases_timed<const N: usize>(
        &self,
        chunks: [usize; N],
        f: &(dyn Fn(usize, usize) + Sync),
        times: &mut TeamTimes,
    ) -> [Instant; N] {
        const { assert!(N <= PHASES) };
        let s = &*self.shared;
        if self.workers.is_empty() {
            let mut at = Instant::now();
            return std::array::from_fn(|p| {
                (0..chunks[p]).for_each(|c| f(p, c));
                let end = Instant::now();
                times.work[p] += (end - at).as_secs_f64();
                at = end;
                end
            });
        }
        let mut all = [0; PHASES];
        all[..N].copy_from_slice(&chunks);
        // SAFETY (lifetime): workers dereference the job only inside the round, and this call
        // does not return before the round is closed with no worker inside it.
        let job: Job = unsafe { std::mem::transmute::<&(dyn Fn(usize, usize) + Sync), Job>(f) };
        // SAFETY: the round is closed and no worker is inside (the last call's end), so no worker
        // reads `round` now.
        unsafe {
            *s.round.get() = Some(Round {
                job,
                chunks: all,
                phases: N,
            })
        };
        for (t, share) in s.shares.iter().enumerate() {
            for (p, &n) in all.iter().enumerate() {
                share.next[p].store(s.share(t, n).0, Relaxed);
            }
        }
        for d in &s.done {
            d.0.store(0, Relaxed);
        }
        let round = self.rounds.fetch_add(1, Relaxed) + 1;
        s.published.store(s.now(), Relaxed);
        // SeqCst: after the round's set-up for whoever sees it open; before `sleeping` is read.
        s.open.store(round, SeqCst);
        if s.sleeping.load(SeqCst) > 0 {
            for w in &self.workers {
                w.thread().unpark();
            }
        }
        let mut ends = [Instant::now(); N];
        s.shares[0].clock.late.store(0, Relaxed);
        s.shares[0].clock.round.store(round, Relaxed);
        // SAFETY: only read while the round is open.
        s.take_part(0, unsafe { &(*s.round.get()).unwrap() }, &mut ends);
        s.open.store(CLOSED, SeqCst);
        s.bell.wait(|| s.inside.load(SeqCst) == 0);
        s.add_times(round, N, s.now(), times);
        if s.panicked.swap(false, SeqCst) {
            panic!("a CPU engine thread panicked");
        }
        ends
    }

    /// `f(part)` for each of `parts` (at most one per thread), each part on one thread.
    pub fn each<T: Send>(&self, parts: &mut [T], f: impl Fn(&mut T) + Sync) {
        assert!(parts.len() <= self.threads(), "more parts than threads");
        let base = SendPtr(parts.as_mut_ptr());
        self.phases([parts.len()], &|_, c| {
            let base = &base;
            // SAFETY: chunk c is run once, and `phases` outlives every use.
            f(unsafe { &mut *base.0.add(c) })
        });
    }
}

struct SendPtr<T>(*mut T);
// SAFETY: each thread dereferences a distinct element (see `Team::each`).
unsafe impl<T: Send> Sync for SendPtr<T> {}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, SeqCst);
        for w in self.workers.drain(..) {
            w.thread().unpark();
            let _ = w.join();
        }
    }
}

/// Wait on `done`: spin (see `Spin`), then yield between checks.
pub(super) fn wait(done: impl Fn() -> bool) {
    let mut spin = Spin::new(SPIN_HOT);
    while !done() {
        if !spin.more() {
            std::thread::yield_now();
        }
    }
}

/// What a thread waiting for a change sleeps on (a futex word on Linux), rung by the thread that
/// made the change: a ring bumps `rung` and wakes the sleepers, if there are any; a sleeper
/// counts itself in `sleepers`, checks its condition once more, and sleeps only while `rung` is
/// what it read before. All SeqCst, with the change itself too: either the sleeper sees the
/// change at its last check, or the ringer sees it counted, and its bump makes the sleep return.
#[derive(Default)]
struct Bell {
    rung: AtomicU32,
    sleepers: AtomicU32,
}

impl Bell {
    /// After a change a sleeper may wait for.
    fn ring(&self) {
        self.rung.fetch_add(1, SeqCst);
        if self.sleepers.load(SeqCst) > 0 {
            futex::wake_all(&self.rung);
        }
    }

    /// Until `done`: a spin of `SPIN_HOT`, then sleeps until a ring (or `SLEEP`); how many.
    fn wait(&self, done: impl Fn() -> bool) -> u64 {
        let start = Instant::now();
        let (mut turns, mut sleeps) = (0u32, 0);
        while !done() {
            turns = turns.wrapping_add(1);
            if !turns.is_multiple_of(64) || start.elapsed() < SPIN_HOT {
                std::hint::spin_loop();
                continue;
            }
            let rung = self.rung.load(SeqCst);
            self.sleepers.fetch_add(1, SeqCst);
            if !done() {
                futex::wait(&self.rung, rung, SLEEP);
                sleeps += 1;
            }
            self.sleepers.fetch_sub(1, SeqCst);
        }
        sleeps
    }
}

/// Sleeping on a 32-bit word: the futex system call on Linux, a short sleep elsewhere.
mod futex {
    use std::sync::atomic::AtomicU32;
    use std::time::Duration;

    /// Sleep while `word` holds `value`, for up to `most` (or until woken; spurious returns are
    /// the caller's to check).
    #[cfg(target_os = "linux")]
    pub fn wait(word: &AtomicU32, value: u32, most: Duration) {
        let t = libc::timespec {
            tv_sec: most.as_secs() as libc::time_t,
            tv_nsec: most.subsec_nanos() as libc::c_long,
        };
        // SAFETY: a futex wait on a live, aligned u32 with a valid timeout.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                word.as_ptr(),
                libc::FUTEX_WAIT | libc::FUTEX_PRIVATE_FLAG,
                value,
                &t as *const libc::timespec,
            );
        }
    }

    /// Wake every thread asleep on `word`.
    #[cfg(target_os = "linux")]
    pub fn wake_all(word: &AtomicU32) {
        // SAFETY: a futex wake on a live, aligned u32.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                word.as_ptr(),
                libc::FUTEX_WAKE | libc::FUTEX_PRIVATE_FLAG,
                i32::MAX,
            );
        }
    }

    #[cfg(not(target_os = "linux"))]
    pub fn wait(word: &AtomicU32, value: u32, _most: Duration) {
        if word.load(std::sync::atomic::Ordering::SeqCst) == value {
            std::thread::sleep(Duration::from_micros(50));
        }
    }

    #[cfg(not(target_os = "linux"))]
    pub fn wake_all(_word: &AtomicU32) {}
}

/// A wait of up to `SPIN`: pure spinning for `hot_for`, the clock read every 64 turns (a read
/// costs as much as 20 turns), then a yield a turn, so that a thread of an oversubscribed machine
/// hands its core to one with work.
struct Spin {
    start: Instant,
    turns: u32,
    hot: bool,
    hot_for: Duration,
}

impl Spin {
    fn new(hot_for: Duration) -> Self {
        Spin {
            start: Instant::now(),
            turns: 0,
            hot: true,
            hot_for,
        }
    }

    /// One more turn: false once `SPIN` has passed.
    fn more(&mut self) -> bool {
        if self.hot {
            self.turns = self.turns.wrapping_add(1);
            if self.turns.is_multiple_of(64) {
                self.hot = self.start.elapsed() < self.hot_for;
            }
            std::hint::spin_loop();
            return true;
        }
        std::thread::yield_now();
        self.start.elapsed() < SPIN
    }
}

/// A worker: joins each round once, if it is still open when the worker gets to it; between
/// rounds it spins, then parks.
fn work(s: &Shared, t: usize) {
    let mut seen = CLOSED;
    loop {
        let mut spin = Spin::new(SPIN_ROUNDS);
        loop {
            if s.stop.load(Relaxed) {
                return;
            }
            let open = s.open.load(Relaxed);
            if open != CLOSED && open != seen {
                break;
            }
            if !spin.more() {
                s.sleeping.fetch_add(1, SeqCst);
                let open = s.open.load(SeqCst);
                if !s.stop.load(SeqCst) && (open == CLOSED || open == seen) {
                    std::thread::park_timeout(Duration::from_millis(50));
                }
                s.sleeping.fetch_sub(1, SeqCst);
                spin = Spin::new(SPIN_ROUNDS);
            }
        }
        // SeqCst with the caller's close (`open` stored, then `inside` read): either the caller
        // sees this thread inside and waits for it, or this thread sees the round closed.
        s.inside.fetch_add(1, SeqCst);
        let open = s.open.load(SeqCst);
        if open != CLOSED && open != seen {
            seen = open;
            let joined = s.now();
            let clock = &s.shares[t].clock;
            clock
                .late
                .store(joined.saturating_sub(s.published.load(Relaxed)), Relaxed);
            clock.round.store(open, Relaxed);
            // SAFETY: the round is open and this thread inside it: the caller wrote `round`
            // before opening it and leaves it be until no worker is inside.
            let round = unsafe { (*s.round.get()).expect("an open round has a job") };
            s.take_part(t, &round, &mut []);
        }
        if s.inside.fetch_sub(1, SeqCst) == 1 {
            s.bell.ring();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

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
    fn every_chunk_runs_once_and_phases_follow_each_other() {
        for threads in [1, 2, 3, 5] {
            let team = Team::new(threads).unwrap();
            let first: Vec<AtomicUsize> = (0..37).map(|_| AtomicUsize::new(0)).collect();
            let second: Vec<AtomicUsize> = (0..11).map(|_| AtomicUsize::new(0)).collect();
            for round in 1..=300 {
                team.phases([37, 11], &|p, c| match p {
                    0 => {
                        first[c].fetch_add(1, Relaxed);
                    }
                    _ => {
                        // Every chunk of the first phase has ended for this round.
                        assert!(first.iter().all(|x| x.load(Relaxed) == round));
                        second[c].fetch_add(1, Relaxed);
                    }
                });
                assert!(second.iter().all(|x| x.load(Relaxed) == round));
            }
        }
    }

    /// Two threads hand a count back and forth through the bell, the one whose turn it is not
    /// asleep on it at times (the other pauses past `SPIN_HOT` every few turns): a ring lost
    /// between a sleeper's last check and its sleep would leave it asleep for `SLEEP`, an hour
    /// in the tests.
    #[test]
    fn a_sleeper_on_the_bell_wakes_at_the_ring() {
        let (bell, count) = (Bell::default(), AtomicUsize::new(0));
        let turns = 400;
        std::thread::scope(|s| {
            for me in 0..2 {
                let (bell, count) = (&bell, &count);
                s.spawn(move || {
                    for k in (me..turns).step_by(2) {
                        bell.wait(|| count.load(SeqCst) == k);
                        if k % 16 == me {
                            std::thread::sleep(2 * SPIN_HOT);
                        }
                        count.store(k + 1, SeqCst);
                        bell.ring();
                    }
                });
            }
        });
        assert_eq!(count.load(SeqCst), turns);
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
    fn a_panicking_chunk_panics_the_caller_and_the_team_goes_on() {
        let team = Team::new(2).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.phases([8], &|_, c| assert!(c != 5, "chunk 5 fails"))
        }));
        assert!(r.is_err());
        let n = AtomicUsize::new(0);
        team.phases([8], &|_, _| {
            n.fetch_add(1, Relaxed);
        });
        assert_eq!(n.load(Relaxed), 8);
    }
}
