//! One writer per directory: a run (or a study) holds an OS advisory lock on `DIR/.triax.lock`
//! for its whole life. The kernel releases it when the process dies, however it dies, so a killed
//! run never leaves a stale lock; a second process that asks for the same directory is refused
//! (exit 2) with the holder's PID, before it has changed anything there.

use crate::error::{Class, ResultExt};
use anyhow::{anyhow, Context, Result};
use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// The lock file's name inside a locked directory.
pub const LOCK_FILE: &str = ".triax.lock";

/// A held lock; dropping it (or the process ending) releases it.
#[derive(Debug)]
pub struct DirLock {
    // The open file carries the lock (flock is per open file description).
    _file: File,
    path: PathBuf,
}

impl DirLock {
    /// Lock `dir`, which must exist. `what` names the holder in a refusal ("shear", "study").
    pub fn acquire(dir: &Path, what: &str) -> Result<DirLock> {
        Self::file(&dir.join(LOCK_FILE), what)
    }

    /// Lock through the lock file `path` (created if need be), for an output that is a file (a
    /// preparation's sample) rather than a directory.
    pub fn file(path: &Path, what: &str) -> Result<DirLock> {
        let path = path.to_path_buf();
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open the lock file {}", path.display()))
            .class(Class::BadInput)?;
        // SAFETY: flock on a file descriptor we own; it does not touch memory.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let holder = holder_of(&mut file);
                return Err(anyhow!(
                    "{} is held by another triax run (pid {holder}); one output takes one run at a time",
                    path.display()
                ))
                .class(Class::BadInput);
            }
            return Err(anyhow!("cannot lock {}: {err}", path.display())).class(Class::BadInput);
        }
        write_holder(&mut file, what)
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(DirLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// "PID what" of the process that holds the lock, as it wrote it ("unknown" if unreadable).
fn holder_of(file: &mut File) -> String {
    let mut text = String::new();
    match file.read_to_string(&mut text) {
        Ok(_) if !text.trim().is_empty() => text.trim().to_string(),
        _ => "unknown".to_string(),
    }
}

fn write_holder(file: &mut File, what: &str) -> std::io::Result<()> {
    file.set_len(0)?;
    file.rewind()?;
    writeln!(file, "{} {what}", std::process::id())?;
    file.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("triax-lock-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_second_holder_is_refused_with_the_first_ones_pid_until_it_lets_go() {
        let d = scratch("second");
        let first = DirLock::acquire(&d, "shear").unwrap();
        let e = DirLock::acquire(&d, "shear").unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        let msg = format!("{e:#}");
        assert!(
            msg.contains(&format!("pid {} shear", std::process::id())),
            "{msg}"
        );
        drop(first);
        DirLock::acquire(&d, "shear").expect("free again once dropped");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn two_directories_lock_independently() {
        let (a, b) = (scratch("a"), scratch("b"));
        let _la = DirLock::acquire(&a, "study").unwrap();
        let _lb = DirLock::acquire(&b, "study").unwrap();
        for d in [a, b] {
            std::fs::remove_dir_all(&d).unwrap();
        }
    }
}
