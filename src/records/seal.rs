//! The seals of a run directory's summary.json: the digest of the series.csv it was written over,
//! of the identity.json beside it and of its own content, written with it and checked by its
//! readers (`summary`'s reads and `read_series`), so that a record edited, cut, relabelled or
//! copied over another run is told, not reported.

use crate::error::{Class, ResultExt};
use anyhow::{Context, Result};

/// summary.json's seals: `series_digest`, FNV-1a 64 (hex) of the series.csv beside it as it was
/// when the summary was written, and `digest`, of the rest of the file (its JSON with sorted keys,
/// compact). A series replaced or edited since, or a summary edited or copied over another run,
/// is then told rather than reported as the run's. A summary without them (an older triax, one
/// written by hand) is read unchecked.
pub(super) const SERIES_DIGEST: &str = "series_digest";
pub(super) const DIGEST: &str = "digest";
/// `identity_digest`: FNV-1a 64 (hex) of the identity.json beside the summary when it was written.
/// identity.json and config.toml are checked against each other (`report`), so without this seal
/// both edited alike relabel a finished run: a report, `--resume` and a study would take a run
/// made at one friction for a run at another.
pub(super) const IDENTITY_DIGEST: &str = "identity_digest";
const SEALS_REMEDY: &str =
    "run its command again with --overwrite to make the run afresh, or restore the run's own files";

fn hex_digest(bytes: &[u8]) -> String {
    format!("{:016x}", crate::sample::fnv1a(bytes))
}

/// The digest of the file `path` (None where there is none): the seal of a summary over its
/// series.csv, and of a sample's sidecar over its sample file.
pub(super) fn file_digest(path: &std::path::Path) -> Result<Option<String>> {
    match std::fs::read(path) {
        Ok(bytes) => Ok(Some(hex_digest(&bytes))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// The digest of a summary's (or a sample's sidecar's) JSON `value`, without its own `digest`.
pub(super) fn value_digest(value: &serde_json::Value) -> String {
    hex_digest(value.to_string().as_bytes())
}

/// A summary's file: its tag and body, then its seals.
#[derive(serde::Serialize)]
struct Sealed<'a, T> {
    #[serde(flatten)]
    tagged: &'a T,
    #[serde(skip_serializing_if = "Option::is_none")]
    series_digest: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    identity_digest: Option<String>,
    digest: String,
}

/// Write `tagged` (a summary's tag and body) as the summary.json of `dir`, sealed.
pub(super) fn write_sealed<T: serde::Serialize>(dir: &std::path::Path, tagged: &T) -> Result<()> {
    let mut sealed = Sealed {
        tagged,
        series_digest: file_digest(&dir.join(super::SERIES_FILE))?,
        identity_digest: file_digest(&dir.join(super::IDENTITY_FILE))?,
        digest: String::new(),
    };
    let mut value = serde_json::to_value(&sealed)?;
    if let Some(map) = value.as_object_mut() {
        map.remove(DIGEST);
    }
    sealed.digest = value_digest(&value);
    crate::output::write_json(&dir.join(super::SUMMARY_FILE), &sealed)
}

/// Check the seals of the summary `text` of the run in `dir` (bad input where one is broken).
pub(super) fn check_seals(dir: &std::path::Path, text: &str) -> Result<()> {
    let file = dir.join(super::SUMMARY_FILE);
    let mut value: serde_json::Value =
        serde_json::from_str(text).with_context(|| format!("parsing {}", file.display()))?;
    let Some(map) = value.as_object_mut() else {
        return Ok(());
    };
    let Some(digest) = map.remove(DIGEST) else {
        return Ok(());
    };
    if digest.as_str() != Some(value_digest(&value).as_str()) {
        return Err(anyhow::anyhow!(
            "{} was changed after its run wrote it (its digest {} no longer matches its \
             content), so its numbers are not known to be the run's; {SEALS_REMEDY}",
            file.display(),
            digest.as_str().unwrap_or_default()
        ))
        .class(Class::BadInput);
    }
    check_identity(dir, &value)
}

/// Check that the identity.json of the run in `dir` is the one its summary `value` was written
/// beside (nothing to check where the summary records none).
fn check_identity(dir: &std::path::Path, value: &serde_json::Value) -> Result<()> {
    let Some(sealed) = value.get(IDENTITY_DIGEST).and_then(|v| v.as_str()) else {
        return Ok(());
    };
    let file = dir.join(super::IDENTITY_FILE);
    let now = file_digest(&file)?;
    if now.as_deref() == Some(sealed) {
        return Ok(());
    }
    let what = match now {
        Some(now) => format!("was changed after its run (digest {now} now, {sealed} then)"),
        None => "is gone".to_string(),
    };
    Err(anyhow::anyhow!(
        "{} {what}: it no longer says what the run in {} was made with, so the run cannot be \
         told from another; {SEALS_REMEDY}",
        file.display(),
        dir.display()
    ))
    .class(Class::BadInput)
}

/// Check that `bytes`, the series.csv of the run in `dir` as its reader read it, are those its
/// summary was written over (bad input where they are not; nothing to check without a sealed
/// summary). Its readers check it, not `read_outcome`, so that the series is read once.
pub fn check_series(dir: &std::path::Path, bytes: &[u8]) -> Result<()> {
    let Some(text) = super::summary::summary_text(dir)? else {
        return Ok(());
    };
    let file = dir.join(super::SUMMARY_FILE);
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", file.display()))?;
    let Some(sealed) = value.get(SERIES_DIGEST).and_then(|v| v.as_str()) else {
        return Ok(());
    };
    let now = hex_digest(bytes);
    if now == sealed {
        return Ok(());
    }
    Err(anyhow::anyhow!(
        "{} is not the series {} was written over (digest {now} now, {sealed} then): it was \
         replaced, cut or edited after the run, so the summary and the series would disagree; \
         {SEALS_REMEDY}",
        dir.join(super::SERIES_FILE).display(),
        file.display(),
    ))
    .class(Class::BadInput)
}
