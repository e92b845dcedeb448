//! The sidecar of a sample file (`SAMPLE.json`): what isotropic compression produced.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// What isotropic compression produced (the sample's sidecar JSON).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrepareInfo {
    /// Empty in sidecars written before the field existed.
    #[serde(default)]
    pub method: String,
    /// Interparticle friction of the preparation, `prepare.friction` (–); 0 (frictionless) in
    /// sidecars written before the field existed.
    #[serde(default)]
    pub friction: f64,
    /// Void ratio and coordination number 2Nc/N (all spheres) of the saved sample.
    pub e0: f64,
    pub cn0: f64,
    /// Fraction of spheres that are rattlers: fewer than four contacts (fewer than two with
    /// friction, `measure::rattlers`), removed repeatedly (a removed rattler's contacts no longer
    /// count for its neighbours) until none is left.
    #[serde(default)]
    pub rattler_fraction: f64,
    /// 2Nc/N over the spheres that are not rattlers (isostatic packings: 6 frictionless, 4 with
    /// friction).
    #[serde(default)]
    pub cn_force_carrying: f64,
    pub stress: [f64; 3],
    /// Unbalanced-force ratio when the stop criterion was met, and at the end of the hold.
    pub unbalanced: f64,
    #[serde(default)]
    pub hold_unbalanced: f64,
    /// Time steps (force evaluations) in all stages before the hold, of which in the quench.
    pub steps: u64,
    #[serde(default)]
    pub quench_steps: u64,
    #[serde(default)]
    pub hold_steps: u64,
    /// (p_end − p_start)/p_start of the mean stress over the hold (–).
    #[serde(default)]
    pub hold_pressure_change: f64,
    /// Holds it took to find the packing at rest: 1, or more where a hold found it moving and
    /// the minimiser started again from the held state (at most `protocol::HOLDS_AT_MOST`).
    #[serde(default)]
    pub holds: u32,
    pub wall_seconds: f64,
    pub backend: String,
    pub device: String,
}

/// The sidecar JSON (`PrepareInfo`) of a sample file.
pub fn sidecar(sample: &Path) -> PathBuf {
    let mut s = sample.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

/// The sidecar's seal: FNV-1a 64 (hex) of the sample file it was written beside. A sample
/// replaced without its sidecar (a .bin copied over another) is then told, not reported with the
/// other's e0, cn0 and stresses. A sidecar without it (an older triax's) is read unchecked.
const SAMPLE_DIGEST: &str = "sample_digest";

#[derive(serde::Serialize)]
struct Sealed<'a> {
    #[serde(flatten)]
    info: &'a PrepareInfo,
    #[serde(skip_serializing_if = "Option::is_none")]
    sample_digest: Option<String>,
    /// Of the rest of the sidecar, as a summary's `digest`: an e0 or cn0 edited by hand (to the
    /// paper's 0.57 and 5.94, say) was printed by `triax paper` as the preparation's.
    digest: String,
}

/// Write the sidecar of `sample`, sealed over the sample file as it is now (written first) and
/// over its own content.
pub fn write_prepare_info(sample: &Path, info: &PrepareInfo) -> Result<()> {
    let mut sealed = Sealed {
        info,
        sample_digest: super::seal::file_digest(sample)?,
        digest: String::new(),
    };
    let mut value = serde_json::to_value(&sealed)?;
    if let Some(map) = value.as_object_mut() {
        map.remove(super::seal::DIGEST);
    }
    sealed.digest = super::seal::value_digest(&value);
    crate::output::write_json(&sidecar(sample), &sealed)
}

/// The sidecar of `sample`; bad input where it was sealed over another sample file.
pub fn read_prepare_info(sample: &Path) -> Result<PrepareInfo> {
    use crate::error::{Class, ResultExt};
    let path = sidecar(sample);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let digest = value
        .as_object_mut()
        .and_then(|m| m.remove(super::seal::DIGEST));
    if let Some(digest) = digest {
        if digest.as_str() != Some(super::seal::value_digest(&value).as_str()) {
            return Err(anyhow::anyhow!(
                "{} was changed after its preparation wrote it (its digest {} no longer matches \
                 its content), so its e0, cn0 and stresses are not known to be the sample's; \
                 restore it, or delete it to use the sample without its record",
                path.display(),
                digest.as_str().unwrap_or_default()
            ))
            .class(Class::BadInput);
        }
    }
    if let Some(sealed) = value.get(SAMPLE_DIGEST).and_then(|v| v.as_str()) {
        let now = super::seal::file_digest(sample)?;
        if now.as_deref() != Some(sealed) {
            return Err(anyhow::anyhow!(
                "{} is the record of another sample than {} (written beside a file of digest \
                 {sealed}, the file's is {}): the sample was replaced without its record, whose \
                 e0, cn0 and stresses are not this sample's; copy a sample with its .json (and \
                 its .identity.json), or delete the .json to use the sample without its record",
                path.display(),
                sample.display(),
                now.as_deref().unwrap_or("(no file)")
            ))
            .class(Class::BadInput);
        }
    }
    serde_json::from_value(value).with_context(|| format!("parsing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sidecar_reads_back_equal() {
        let info = PrepareInfo {
            method: "fire".into(),
            friction: 0.1,
            e0: 0.1 + 0.2,
            cn0: 6.07,
            rattler_fraction: 0.03,
            cn_force_carrying: 6.2,
            stress: [1e5, 1.0 / 3.0, 99e3],
            unbalanced: 1e-4,
            hold_unbalanced: 2e-4,
            steps: 19186,
            quench_steps: 900,
            hold_steps: 2000,
            hold_pressure_change: -1e-3,
            holds: 2,
            wall_seconds: 5.5,
            backend: "cpu".into(),
            device: "CPU f64 reference".into(),
        };
        let dir = std::env::temp_dir().join(format!("triax-sidecar-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let sample = dir.join("s.bin");
        write_prepare_info(&sample, &info).unwrap();
        assert_eq!(read_prepare_info(&sample).unwrap(), info);
        // Sealed over the sample written first; another file in its place is told.
        std::fs::write(&sample, b"one sample").unwrap();
        write_prepare_info(&sample, &info).unwrap();
        assert_eq!(read_prepare_info(&sample).unwrap(), info);
        std::fs::write(&sample, b"another sample").unwrap();
        let e = read_prepare_info(&sample).unwrap_err();
        assert_eq!(crate::error::class_of(&e), crate::error::Class::BadInput);
        assert!(format!("{e:#}").contains("another sample than"), "{e:#}");
        // Its own numbers edited by hand (e0 to the paper's): told, named.
        std::fs::write(&sample, b"one sample").unwrap();
        let file = sidecar(&sample);
        let text = std::fs::read_to_string(&file).unwrap();
        std::fs::write(&file, text.replace("6.07", "5.94")).unwrap();
        let e = read_prepare_info(&sample).unwrap_err();
        assert_eq!(crate::error::class_of(&e), crate::error::Class::BadInput);
        assert!(format!("{e:#}").contains("s.bin.json was changed"), "{e:#}");
        // Reformatted, the same numbers: still the preparation's.
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        std::fs::write(&file, v.to_string()).unwrap();
        assert_eq!(read_prepare_info(&sample).unwrap(), info);
        std::fs::remove_dir_all(&dir).ok();
    }
}
