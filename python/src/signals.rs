//! Ctrl-C in a Python process running the engine. While the engine runs the GIL is released and
//! the process's stop signals go to triax's own handler (`triax::stop::install`, the CLI's), so a
//! SIGINT raises the same flag the CLI's does: the run checkpoints at its next restart boundary
//! and ends with an `Interrupted` error (Python: `triax.Interrupted`, a KeyboardInterrupt).
//! Python's handlers are put back afterwards, and the flag cleared for the next run.

use pyo3::prelude::*;

const SIGNALS: [libc::c_int; 3] = [libc::SIGTERM, libc::SIGINT, libc::SIGUSR1];

/// Run `f` with the GIL released and triax's stop handler installed.
pub fn stoppable<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> anyhow::Result<T> + Send,
) -> anyhow::Result<T> {
    stoppable_noting(py, f).0
}

/// `stoppable`, and whether a stop signal came that `f` did not answer (it returned before a
/// restart boundary could): an `Experiment` call then raises KeyboardInterrupt, the run still
/// open, instead of forgetting the Ctrl-C.
pub fn stoppable_noting<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> anyhow::Result<T> + Send,
) -> (anyhow::Result<T>, bool) {
    let saved = SIGNALS.map(|sig| {
        // SAFETY: reads the current action into a zeroed struct; installs nothing.
        unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            libc::sigaction(sig, std::ptr::null(), &mut old);
            old
        }
    });
    triax::stop::clear();
    triax::stop::install();
    let result = py.detach(f);
    for (sig, old) in SIGNALS.iter().zip(&saved) {
        // SAFETY: puts back the action read above (Python's own handler, or the default).
        unsafe { libc::sigaction(*sig, old, std::ptr::null_mut()) };
    }
    let unanswered = result.is_ok() && triax::stop::requested().is_some();
    triax::stop::clear();
    (result, unanswered)
}
