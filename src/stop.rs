//! A graceful stop. SIGTERM (a scheduler's time limit or preemption: Slurm sends it, then SIGKILL
//! after KillWait), SIGINT (Ctrl-C) and SIGUSR1 (`sbatch --signal`, ahead of the limit) only raise
//! a flag; the drivers read it between servo intervals, finish the step they are on, write a
//! checkpoint of every run, a summary with status `interrupted`, and exit with code 5. A second
//! signal ends the process at once.

use std::sync::atomic::{AtomicI32, Ordering};

/// The first stop signal received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

const SIGNALS: [libc::c_int; 3] = [libc::SIGTERM, libc::SIGINT, libc::SIGUSR1];

extern "C" fn on_signal(sig: libc::c_int) {
    // Only async-signal-safe work here: an atomic swap, and _exit on the second signal.
    if SIGNAL.swap(sig, Ordering::SeqCst) != 0 {
        // SAFETY: _exit is async-signal-safe and ends the process without unwinding.
        unsafe { libc::_exit(128 + sig) };
    }
}

/// Route the stop signals to the flag. Called once by a command that can checkpoint.
pub fn install() {
    for sig in SIGNALS {
        // SAFETY: installs a handler that only touches an atomic (and _exit); the sigaction
        // struct is zeroed and filled before use.
        unsafe {
            let mut act: libc::sigaction = std::mem::zeroed();
            act.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            act.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut act.sa_mask);
            libc::sigaction(sig, &act, std::ptr::null_mut());
        }
    }
}

/// The signal that asked this process to stop, if one has.
pub fn requested() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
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

/// Ask for a stop as a signal would (tests; and the local study runner's own children never
/// need it: they get the signal itself).
pub fn request(sig: i32) {
    SIGNAL.store(sig, Ordering::SeqCst);
}

/// Forget a stop request (tests that request one must leave the flag as they found it).
pub fn clear() {
    SIGNAL.store(0, Ordering::SeqCst);
}

#[cfg(test)]
mod tests {
    // The handler itself is tested in tests/signals.rs, in processes of its own: the flag is
    // global, and a test raising it here would stop the protocol tests running beside it.
    #[test]
    fn signals_are_named() {
        assert_eq!(super::signal_name(libc::SIGTERM), "SIGTERM");
        assert_eq!(super::signal_name(libc::SIGUSR1), "SIGUSR1");
    }
}
