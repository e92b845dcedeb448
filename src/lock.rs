//! One writer per output: a run (or a study) holds an OS advisory lock (flock) for its whole
//! life. The kernel releases it when the process dies, however it dies, so a killed run never
//! leaves a stale lock; a second process that asks for the same output is refused (exit 2) with
//! the holder's PID, before it has changed anything there.
//!
//! A directory is locked on the directory itself, so that deleting anything in it (its
//! `.triax.lock`, which only names the holder) lets no second writer in. A file output (a
//! preparation's sample) is locked through its lock file `OUT.lock`; a run checks at its
//! boundaries that what it locked is still what the path names (`check_held`), and stops without
//! writing more where it is not. Where a file system refuses a lock on a directory (NFS emulates
//! flock with byte-range locks, which a directory cannot take), the directory's lock file is
//! locked instead, under the same check.

use crate::error::{Class, ResultExt};
use anyhow::{anyhow, bail, Context, Result};
use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The file inside a locked directory that names its holder ("PID what").
pub const LOCK_FILE: &str = ".triax.lock";

/// A held lock; dropping it (or the process ending) releases it.
#[derive(Debug)]
pub struct DirLock {
    // The open file carries the lock (flock is per open file description).
    _file: File,
    /// What the lock is taken on: the directory, or the lock file.
    path: PathBuf,
    /// Its entry in `HELD`.
    token: u64,
    /// The device and inode locked.
    id: (u64, u64),
}

/// A lock this process holds: what it is taken on, the device and inode locked (which the path
/// must still name) and the thread that took it, whose run checks it (`check_held`).
struct Held {
    token: u64,
    path: PathBuf,
    id: (u64, u64),
    thread: std::thread::ThreadId,
}

static HELD: Mutex<Vec<Held>> = Mutex::new(Vec::new());

fn held() -> std::sync::MutexGuard<'static, Vec<Held>> {
    HELD.lock().unwrap_or_else(|e| e.into_inner())
}

impl DirLock {
    /// Lock `dir`, which must exist. `what` names the holder in a refusal ("shear", "study").
    pub fn acquire(dir: &Path, what: &str) -> Result<DirLock> {
        let file = File::open(dir)
            .with_context(|| format!("cannot open the directory {}", dir.display()))
            .class(Class::BadInput)?;
        let names = dir.join(LOCK_FILE);
        match flock(&file) {
            Ok(()) => {}
            Err(e) if e.raw_os_error() == Some(libc::EWOULDBLOCK) => {
                let holder = holder_in(&names).or_else(|| holder_by_lock(&file));
                return Err(refusal(dir, holder));
            }
            // This file system locks no directories: lock the lock file instead.
            Err(_) => return Self::file(&names, what),
        }
        let mut names_file = open_lock_file(&names)?;
        write_holder(&mut names_file, what)
            .with_context(|| format!("cannot write {}", names.display()))?;
        Self::holding(file, dir)
    }

    /// Lock through the lock file `path` (created if need be), for an output that is a file (a
    /// preparation's sample) rather than a directory. A lock taken on a file that `path` no
    /// longer names (its holder removed it on `release` between our open and our flock) locks
    /// nothing anyone else sees: it is let go and the path opened again.
    pub fn file(path: &Path, what: &str) -> Result<DirLock> {
        const TRIES: usize = 100;
        let mut file = open_lock_file(path)?;
        for _ in 0..TRIES {
            match flock(&file) {
                Ok(()) if names(path, &file) => break,
                Ok(()) => file = open_lock_file(path)?,
                Err(e) if e.raw_os_error() == Some(libc::EWOULDBLOCK) => {
                    let holder = read_holder(&mut file).or_else(|| holder_by_lock(&file));
                    return Err(refusal(path, holder));
                }
                Err(e) => {
                    return Err(anyhow!("cannot lock {}: {e}", path.display()))
                        .class(Class::BadInput)
                }
            }
        }
        if !names(path, &file) {
            bail!(
                "cannot lock {}: it was removed and made again {TRIES} times while this run \
                 took it",
                path.display()
            );
        }
        write_holder(&mut file, what)
            .with_context(|| format!("cannot write {}", path.display()))?;
        Self::holding(file, path)
    }

    fn holding(file: File, path: &Path) -> Result<DirLock> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static TOKENS: AtomicU64 = AtomicU64::new(0);
        let m = file.metadata()?;
        let token = TOKENS.fetch_add(1, Ordering::Relaxed);
        let id = (m.dev(), m.ino());
        held().push(Held {
            token,
            path: path.to_path_buf(),
            id,
            thread: std::thread::current().id(),
        });
        Ok(DirLock {
            _file: file,
            path: path.to_path_buf(),
            token,
            id,
        })
    }

    /// Let go of a lock taken by `file`, removing its lock file where the path still names the
    /// file locked (one made again by another run stays its own). Safe while held: a run that
    /// opened the old file before it goes locks nothing the path names, and `file` opens again.
    pub fn release(self) {
        let still = std::fs::metadata(&self.path).is_ok_and(|m| (m.dev(), m.ino()) == self.id);
        if still {
            // A lock file that cannot be removed is only left behind, as after a kill.
            let _ = std::fs::remove_file(&self.path);
        }
    }

    /// What the lock is taken on (the directory, or the lock file).
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        held().retain(|h| h.token != self.token);
    }
}

/// Every lock this thread took (its runs' outputs) still locks what its path names: an error
/// (exit 1) where one was deleted or replaced (another process may have locked the new one and be
/// writing there), so that the run stops without writing more.
pub fn check_held() -> Result<()> {
    let me = std::thread::current().id();
    for Held { path, id, .. } in held().iter().filter(|h| h.thread == me) {
        let now = std::fs::metadata(path).map(|m| (m.dev(), m.ino())).ok();
        if now != Some(*id) {
            bail!(
                "{} was deleted or replaced while this run held it: another run may be writing \
                 there now, so this one stops without writing more (one output takes one run at \
                 a time: leave the lock alone)",
                path.display()
            );
        }
    }
    Ok(())
}

/// Who holds the output `dir` now ("PID what"), without taking its lock (so no run starting at
/// the same moment is refused): read from /proc/locks (Linux). `None` where nobody does, or where
/// it cannot be told (another OS).
pub fn holder_of(dir: &Path) -> Option<String> {
    let names = dir.join(LOCK_FILE);
    let pid = File::open(dir)
        .ok()
        .and_then(|f| holder_by_lock(&f))
        .or_else(|| holder_by_lock(&File::open(&names).ok()?))?;
    Some(holder_in(&names).unwrap_or(pid))
}

/// Whether `path` names the open `file` (the same device and inode).
fn names(path: &Path, file: &File) -> bool {
    let id = |m: std::fs::Metadata| (m.dev(), m.ino());
    match (std::fs::metadata(path), file.metadata()) {
        (Ok(p), Ok(f)) => id(p) == id(f),
        _ => false,
    }
}

fn flock(file: &File) -> std::io::Result<()> {
    // SAFETY: flock on a file descriptor we own; it does not touch memory.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

fn open_lock_file(path: &Path) -> Result<File> {
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .with_context(|| format!("cannot open the lock file {}", path.display()))
        .class(Class::BadInput)
}

fn refusal(what: &Path, holder: Option<String>) -> anyhow::Error {
    let holder = holder.unwrap_or_else(|| "unknown".into());
    Err::<(), _>(anyhow!(
        "{} is held by another triax run (pid {holder}); one output takes one run at a time",
        what.display()
    ))
    .class(Class::BadInput)
    .unwrap_err()
}

/// "PID what" as the holder wrote it into its lock file.
fn read_holder(file: &mut File) -> Option<String> {
    let mut text = String::new();
    file.read_to_string(&mut text).ok()?;
    Some(text.trim().to_string()).filter(|t| !t.is_empty())
}

fn holder_in(path: &Path) -> Option<String> {
    read_holder(&mut File::open(path).ok()?)
}

/// The PID that holds the flock on `file`, from /proc/locks (Linux), where the file naming the
/// holder is gone: "1: FLOCK  ADVISORY  WRITE 4242 08:01:1234 0 EOF".
fn holder_by_lock(file: &File) -> Option<String> {
    let m = file.metadata().ok()?;
    let (major, minor) = (libc::major(m.dev()), libc::minor(m.dev()));
    let want = format!("{major:02x}:{minor:02x}:{}", m.ino());
    let locks = std::fs::read_to_string("/proc/locks").ok()?;
    locks.lines().find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        (f.get(1) == Some(&"FLOCK") && f.get(5) == Some(&want.as_str())).then(|| f[4].to_string())
    })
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
        crate::output::scratch_dir(&format!("lock-{name}"))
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
    fn the_holder_of_an_output_is_told_without_taking_its_lock() {
        let d = scratch("holder");
        assert_eq!(holder_of(&d), None, "nobody holds a fresh directory");
        let first = DirLock::acquire(&d, "shear").unwrap();
        let me = format!("{} shear", std::process::id());
        assert_eq!(holder_of(&d), Some(me.clone()));
        // Asking took nothing: the holder still holds it, and a second run is still refused.
        assert!(DirLock::acquire(&d, "shear").is_err());
        assert_eq!(holder_of(&d), Some(me));
        drop(first);
        assert_eq!(holder_of(&d), None, "let go when dropped");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn deleting_the_lock_file_lets_no_second_holder_in_and_still_names_the_first() {
        let d = scratch("deleted");
        let _first = DirLock::acquire(&d, "shear").unwrap();
        std::fs::remove_file(d.join(LOCK_FILE)).unwrap();
        let e = DirLock::acquire(&d, "shear").unwrap_err();
        assert!(
            format!("{e:#}").contains(&format!("pid {}", std::process::id())),
            "{e:#}"
        );
        check_held().expect("the directory itself is still the one locked");
        drop(_first);
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// A scratch directory `name`, the path of its sample's lock file, and a preparation's lock
    /// on it.
    fn sample_locked(name: &str) -> (PathBuf, PathBuf, DirLock) {
        let d = scratch(name);
        let path = d.join("sample.bin.lock");
        let first = DirLock::file(&path, "prepare").unwrap();
        (d, path, first)
    }

    #[test]
    fn a_lock_file_deleted_under_its_holder_is_found_at_the_next_check() {
        let (d, path, first) = sample_locked("file");
        check_held().unwrap();
        std::fs::remove_file(&path).unwrap();
        // A second preparer gets the new file; the first one learns it has lost its output.
        let second = DirLock::file(&path, "prepare").unwrap();
        let e = check_held().unwrap_err();
        assert!(format!("{e:#}").contains("deleted or replaced"), "{e:#}");
        drop(first);
        check_held().expect("the second holds what the path names");
        drop(second);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_released_lock_file_is_removed_and_a_late_taker_of_it_opens_the_new_one() {
        let (d, path, first) = sample_locked("release");
        // A second run that opened the lock file before the first let go of it.
        let late = File::open(&path).unwrap();
        first.release();
        assert!(!path.exists(), "the lock file outlives its holder");
        // The file it opened is gone: locking it would lock nothing the path names.
        flock(&late).unwrap();
        assert!(!names(&path, &late));
        let second = DirLock::file(&path, "prepare").unwrap();
        assert!(names(&path, &second._file));
        // A holder whose lock file was replaced under it leaves the new one alone.
        let third = File::open(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let fourth = DirLock::file(&path, "prepare").unwrap();
        second.release();
        assert!(path.exists(), "another run's lock file removed");
        drop((late, third));
        fourth.release();
        assert!(!path.exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn two_directories_lock_independently() {
        let (a, b) = (scratch("a"), scratch("b"));
        let la = DirLock::acquire(&a, "study").unwrap();
        let lb = DirLock::acquire(&b, "study").unwrap();
        drop((la, lb));
        for d in [a, b] {
            std::fs::remove_dir_all(&d).unwrap();
        }
    }
}
