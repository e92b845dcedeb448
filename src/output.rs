//! Result files: series.csv, summary.json, config.toml. Everything is written to a temporary name
//! and renamed, so a failed run never leaves a half-written file that looks like a result.

use crate::measure::Row;
use anyhow::{Context, Result};
use std::path::Path;

pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!(
        "{}.partial",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot rename to {}", path.display()))?;
    Ok(())
}

pub fn series_csv(rows: &[Row]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner()?)
}

/// series.csv written as the run goes: the header at open, then every row with one `write` and a
/// flush, so a killed run leaves complete rows only (a single small write to a regular file is
/// never cut short by a signal).
pub struct SeriesWriter {
    file: std::fs::File,
    header_done: bool,
    pub rows: usize,
}

impl SeriesWriter {
    pub fn create(path: &Path) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        Ok(SeriesWriter {
            file,
            header_done: false,
            rows: 0,
        })
    }

    pub fn row(&mut self, row: &Row) -> Result<()> {
        use std::io::Write;
        let mut w = csv::WriterBuilder::new()
            .has_headers(!self.header_done)
            .from_writer(Vec::new());
        w.serialize(row)?;
        let bytes = w.into_inner()?;
        self.file.write_all(&bytes)?;
        self.file.flush()?;
        self.header_done = true;
        self.rows += 1;
        Ok(())
    }
}

pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}
