//! Atomic result files, the one writer of every output but series.csv (written as the run goes:
//! `records::SeriesWriter`): each is written under a temporary name of its own and renamed, so a
//! failed write (a full disk) never leaves a half-written file that looks like a result, and two
//! processes writing the same file (two `study collect`s, a collect beside a running study) never
//! write into each other's: the last rename wins, whole.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A temporary name for `path` in its directory, unique to this process and call:
/// `.NAME.PID-K.partial.EXT` (hidden, and ending in `path`'s extension, which writers such as the
/// figure renderers pick their format by).
fn temporary(path: &Path) -> PathBuf {
    static CALLS: AtomicU64 = AtomicU64::new(0);
    let k = CALLS.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    let ext = path
        .extension()
        .map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
    path.with_file_name(format!(".{name}.{}-{k}.partial{ext}", std::process::id()))
}

/// Write `path` through `write`, which is handed a temporary name to write it to; renamed to
/// `path` when `write` succeeds. On any failure the temporary file is removed and the error names
/// `path` (and the OS's reason).
pub fn write_via(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temporary(path);
    let written = write(&tmp).and_then(|_| {
        std::fs::rename(&tmp, path).with_context(|| format!("cannot rename {}", tmp.display()))
    });
    if let Err(e) = written {
        std::fs::remove_file(&tmp).ok();
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    Ok(())
}

/// Write `bytes` to `path` atomically (`write_via`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_via(path, |tmp| Ok(std::fs::write(tmp, bytes)?))
}

pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// A fresh, empty directory `triax-NAME-PID` under the system's temporary one, for the unit
/// tests that write files (NAME unique to the test: they run in parallel in one process).
#[cfg(test)]
pub(crate) fn scratch_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("triax-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        scratch_dir(&format!("output-{name}"))
    }

    fn listing(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn temporary_names_are_unique_hidden_and_keep_the_extension() {
        let p = Path::new("out/fig03_strains.png");
        let (a, b) = (temporary(p), temporary(p));
        assert_ne!(a, b);
        let name = a.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(".fig03_strains.png.") && name.ends_with(".partial.png"));
        assert_eq!(a.parent(), p.parent());
    }

    #[test]
    fn a_failed_write_leaves_neither_the_file_nor_its_temporary() {
        let d = scratch("fail");
        let path = d.join("fig.png");
        let e = write_via(&path, |tmp| {
            std::fs::write(tmp, b"half a figure")?;
            anyhow::bail!("No space left on device")
        })
        .unwrap_err();
        assert!(format!("{e:#}").contains("cannot write") && format!("{e:#}").contains("fig.png"));
        assert!(listing(&d).is_empty(), "{:?}", listing(&d));
        write_atomic(&path, b"whole").unwrap();
        assert_eq!(listing(&d), vec!["fig.png".to_string()]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn concurrent_writers_of_one_file_never_tear_it() {
        let d = scratch("race");
        let path = d.join("study.csv");
        let texts: Vec<Vec<u8>> = (0..4u8).map(|k| vec![b'a' + k; 100_000]).collect();
        std::thread::scope(|s| {
            for t in &texts {
                let path = &path;
                s.spawn(move || {
                    for _ in 0..50 {
                        write_atomic(path, t).unwrap();
                    }
                });
            }
        });
        let got = std::fs::read(&path).unwrap();
        assert!(texts.contains(&got), "a torn file");
        assert_eq!(listing(&d), vec!["study.csv".to_string()]);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
