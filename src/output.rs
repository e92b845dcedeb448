//! Atomic result files (series.csv is written as the run goes: `records::SeriesWriter`). Everything is written to a temporary name
//! and renamed, so a failed run never leaves a half-written file that looks like a result.

use anyhow::{Context, Result};
use std::path::Path;

/// Write `bytes` to `path` through a temporary name; on failure (a full disk) the temporary file
/// is removed and the error names `path` and the OS's reason.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!(
        "{}.partial",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    let written = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        std::fs::remove_file(&tmp).ok();
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    Ok(())
}

pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}
