//! A graceful stop. SIGTERM (a scheduler's time limit or preemption: Slurm sends it, then SIGKILL
//! after KillWait), SIGINT (Ctrl-C) and SIGUSR1 (`sbatch --signal`, ahead of the limit) only raise
//! a flag; the drivers read it at their restart boundaries, write a checkpoint of every run, a
//! summary with status `interrupted`, and exit with code 5; a run whose next boundary is more
//! than [`GRACE`] away stops where it is, to resume from its last checkpoint. A second signal
//! ends the process at once.
//!
//! A study task (a child of the local runner, which names itself in [`RUNNER_ENV`]) is told to
//! stop by its runner, and may be told again by whoever signalled the runner: a Slurm step or a
//! systemd unit signals every process of its cgroup. The runner's stop therefore never counts as
//! the second signal, and a signal after it never counts as more than the first.

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The first stop signal received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// Stop signals received from anyone but the runner.
static OTHERS: AtomicI32 = AtomicI32::new(0);

/// The pid of the study runner that started this process (0: none).
static RUNNER: AtomicI32 = AtomicI32::new(0);

/// The environment variable in which the local study runner gives its children its pid.
pub const RUNNER_ENV: &str = "TRIAX_STUDY_RUNNER";

/// Pids a runner ends at once (SIGKILL) on its own second signal: its running tasks (0: free).
/// A runner with more jobs than slots leaves the rest to their parent-death signal.
static TASKS: [AtomicI32; 256] = [const { AtomicI32::new(0) }; 256];

const SIGNALS: [libc::c_int; 3] = [libc::SIGTERM, libc::SIGINT, libc::SIGUSR1];

/// Whether the signal described by `info` was sent by this process's runner.
///
/// # Safety
/// `info` is the siginfo the kernel hands an `SA_SIGINFO` handler.
unsafe fn from_runner(info: *const libc::siginfo_t) -> bool {
    let runner = RUNNER.load(Ordering::SeqCst);
    #[cfg(target_os = "linux")]
    {
        runner != 0
            && !info.is_null()
            && (*info).si_code == libc::SI_USER
            && (*info).si_pid() == runner
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (runner, info);
        false
    }
}

extern "C" fn on_signal(sig: libc::c_int, info: *mut libc::siginfo_t, _: *mut libc::c_void) {
    // Only async-signal-safe work here: atomics, kill(2) and _exit.
    // SAFETY: the kernel's siginfo for this delivery.
    let runner = unsafe { from_runner(info) };
    let first = SIGNAL
        .compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst)
        .is_ok();
    if runner {
        return;
    }
    let others = OTHERS.fetch_add(1, Ordering::SeqCst);
    if !first && others > 0 {
        for t in &TASKS {
            let pid = t.load(Ordering::SeqCst);
            if pid > 0 {
                // SAFETY: kill(2) is async-signal-safe; the pid is a running child of ours.
                unsafe { libc::kill(pid, libc::SIGKILL) };
            }
        }
        // SAFETY: _exit is async-signal-safe and ends the process without unwinding.
        unsafe { libc::_exit(128 + sig) };
    }
}

/// Route the stop signals to the flag. Called once by a command that can checkpoint.
pub fn install() {
    let runner = std::env::var(RUNNER_ENV)
        .ok()
        .and_then(|p| p.parse::<i32>().ok())
        .unwrap_or(0);
    RUNNER.store(runner, Ordering::SeqCst);
    for sig in SIGNALS {
        // SAFETY: installs a handler that only touches atomics (and kill, _exit); the sigaction
        // struct is zeroed and filled before use.
        unsafe {
            let mut act: libc::sigaction = std::mem::zeroed();
            act.sa_sigaction = on_signal
                as extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void)
                as usize;
            act.sa_flags = libc::SA_RESTART | libc::SA_SIGINFO;
            libc::sigemptyset(&mut act.sa_mask);
            libc::sigaction(sig, &act, std::ptr::null_mut());
        }
    }
    let set = signal_set();
    // SAFETY: sigprocmask with a filled set: a stop held back by `block` arrives now.
    unsafe { libc::sigprocmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut()) };
}

/// The stop signals as a set.
fn signal_set() -> libc::sigset_t {
    // SAFETY: sigemptyset/sigaddset fill the zeroed set; both are async-signal-safe.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for sig in SIGNALS {
            libc::sigaddset(&mut set, sig);
        }
        set
    }
}

/// Hold the stop signals back until `install` (a runner's child, between fork and exec: only
/// async-signal-safe calls).
pub fn block() {
    let set = signal_set();
    // SAFETY: sigprocmask with a filled set; async-signal-safe.
    unsafe { libc::sigprocmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) };
}

/// The signal that asked this process to stop, if one has.
pub fn requested() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// How long a run carries on to its next restart boundary after a stop was asked for, before it
/// stops where it is (`protocol::RESTART_EVERY` says why boundaries are fixed in steps): within
/// Slurm's default KillWait (30 s) with room for the checkpoint and the summary.
pub const GRACE: Duration = Duration::from_secs(20);

/// When the drivers first saw the stop (None: not yet, or no stop).
static SEEN: Mutex<Option<Instant>> = Mutex::new(None);

/// Whether a stop has waited longer than `GRACE` for a restart boundary (the drivers ask at every
/// servo interval; the first to see the stop starts the clock).
pub fn overdue() -> bool {
    if requested().is_none() {
        return false;
    }
    let mut seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
    seen.get_or_insert_with(Instant::now).elapsed() > GRACE
}

/// The signal's name, for the log and the summary.
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGUSR1 => "SIGUSR1",
        _ => "a signal",
    }
}

/// Ask for a stop as a signal would (tests).
pub fn request(sig: i32) {
    SIGNAL.store(sig, Ordering::SeqCst);
}

/// Forget a stop request (tests that request one must leave the flag as they found it).
pub fn clear() {
    SIGNAL.store(0, Ordering::SeqCst);
    OTHERS.store(0, Ordering::SeqCst);
    *SEEN.lock().unwrap_or_else(|e| e.into_inner()) = None;
}

/// Remember `pid`, a runner's task, to end at once on a second signal; false when every slot
/// is taken.
pub fn track(pid: u32) -> bool {
    TASKS.iter().any(|t| {
        t.compare_exchange(0, pid as i32, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok()
    })
}

/// Forget `pid` (it has ended).
pub fn untrack(pid: u32) {
    for t in &TASKS {
        let _ = t.compare_exchange(pid as i32, 0, Ordering::SeqCst, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    // The handler itself is tested in tests/signals.rs and tests/study.rs, in processes of their
    // own: the flag is global, and a test raising it here would stop the protocol tests running
    // beside it.
    #[test]
    fn signals_are_named() {
        assert_eq!(super::signal_name(libc::SIGTERM), "SIGTERM");
        assert_eq!(super::signal_name(libc::SIGUSR1), "SIGUSR1");
    }

    #[test]
    fn tracked_pids_take_a_slot_each_until_untracked() {
        // Pids no test process has: the table is global, but nothing signals in unit tests.
        let (a, b) = (u32::MAX / 2 - 7, u32::MAX / 2 - 8);
        assert!(super::track(a) && super::track(b));
        let held = |p: u32| {
            super::TASKS
                .iter()
                .filter(|t| t.load(std::sync::atomic::Ordering::SeqCst) == p as i32)
                .count()
        };
        assert_eq!((held(a), held(b)), (1, 1));
        super::untrack(a);
        assert_eq!((held(a), held(b)), (0, 1));
        super::untrack(b);
        assert_eq!(held(b), 0);
    }
}
