//! Checkpoint files: what a killed run needs to continue exactly where it was. The same framing
//! as sample files (little-endian, versioned, FNV-1a 64 checksum at the end):
//!
//! magic `TRIAXCKP`, version u32, then three length-prefixed (u64) blocks: the kind of run
//! ("prepare"), the protocol's progress as JSON, and the engine state as a complete sample file
//! (which carries the config the run was started with); then the checksum of everything before it.
//!
//! A damaged, truncated, other-version or foreign (other config, other kind) checkpoint is refused
//! with a message that says which (exit code 2). Which run a checkpoint continues (its sample, its
//! engine) is the identity written beside it before it (`records::identity`).

use crate::config::Config;
use crate::engine::State;
use crate::error::{Class, ResultExt};
use crate::sample::{self, fnv1a};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"TRIAXCKP";
const VERSION: u32 = 1;

/// Where the checkpoint of a run writing `output` lives.
pub fn path_for(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_owned();
    s.push(".checkpoint");
    PathBuf::from(s)
}

pub fn encode(kind: &str, progress: &str, state: &State, cfg: &Config) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&VERSION.to_le_bytes());
    for block in [
        kind.as_bytes(),
        progress.as_bytes(),
        &sample::encode(state, cfg),
    ] {
        b.extend_from_slice(&(block.len() as u64).to_le_bytes());
        b.extend_from_slice(block);
    }
    let sum = fnv1a(&b);
    b.extend_from_slice(&sum.to_le_bytes());
    b
}

/// A decoded checkpoint.
pub struct Checkpoint {
    pub kind: String,
    pub progress: String,
    pub state: State,
    pub config: Config,
}

pub fn decode(bytes: &[u8]) -> Result<Checkpoint> {
    if bytes.len() < MAGIC.len() + 4 + 8 || &bytes[..MAGIC.len()] != MAGIC {
        bail!("not a triax checkpoint (bad magic or too short)");
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != VERSION {
        bail!("checkpoint version {version}, this triax reads version {VERSION}");
    }
    let (body, sum) = bytes.split_at(bytes.len() - 8);
    if fnv1a(body) != u64::from_le_bytes(sum.try_into().unwrap()) {
        bail!("checkpoint checksum mismatch: the file is damaged or truncated");
    }
    let mut at = 12;
    let mut blocks = Vec::new();
    for _ in 0..3 {
        let len = body
            .get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()) as usize)
            .context("checkpoint is truncated")?;
        at += 8;
        let block = body
            .get(at..at.checked_add(len).context("checkpoint block too long")?)
            .context("checkpoint is truncated")?;
        blocks.push(block);
        at += len;
    }
    if at != body.len() {
        bail!(
            "checkpoint has {} unexpected trailing bytes",
            body.len() - at
        );
    }
    let text = |b: &[u8]| String::from_utf8(b.to_vec()).context("checkpoint text is not UTF-8");
    let (state, config) = sample::decode(blocks[2]).context("checkpoint state")?;
    Ok(Checkpoint {
        kind: text(blocks[0])?,
        progress: text(blocks[1])?,
        state,
        config,
    })
}

/// Write atomically (temporary name, then rename), while this run still holds its output's lock
/// (`lock::check_held`): a run whose lock was deleted under it writes nothing more.
pub fn save(path: &Path, kind: &str, progress: &str, state: &State, cfg: &Config) -> Result<()> {
    crate::lock::check_held()?;
    crate::output::write_atomic(path, &encode(kind, progress, state, cfg))
}

/// Load a checkpoint of `kind` made with `cfg`; anything else is bad input.
pub fn load(path: &Path, kind: &str, cfg: &Config) -> Result<Checkpoint> {
    (|| {
        // A requeued `--resume` meets the same file every time: the message says what ends that.
        const DELETE: &str = "delete it to start the run afresh (its progress is lost)";
        let bytes = std::fs::read(path).with_context(|| format!("cannot read it; {DELETE}"))?;
        let c = decode(&bytes).with_context(|| format!("it cannot be decoded; {DELETE}"))?;
        if c.kind != kind {
            bail!("it is a checkpoint of a {} run, not of a {kind} run; {DELETE}", c.kind);
        }
        // What counts as another config is the run's identity's rule (`records::identity`).
        if let Some(d) = crate::records::identity::differences_of(&c.config, cfg).first() {
            bail!("it was made with another config: {} = {} there, {} now (resume with the config and --set values the run started with, or {DELETE})", d.key, d.there, d.here);
        }
        Ok(c)
    })()
    // Each reason above says its own remedy: said here too, it was said twice.
    .with_context(|| format!("cannot resume from checkpoint {}", path.display()))
    .class(Class::BadInput)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> (State, Config) {
        let cfg = Config::from_toml("", &["sample.particles=64".into()]).unwrap();
        (sample::generate(&cfg), cfg)
    }

    #[test]
    fn round_trips_and_refuses_damage() {
        let (state, cfg) = tiny();
        let bytes = encode("prepare", "{\"stage\":1}", &state, &cfg);
        let c = decode(&bytes).unwrap();
        assert_eq!(
            (c.kind.as_str(), c.progress.as_str()),
            ("prepare", "{\"stage\":1}")
        );
        assert_eq!(c.state, state);
        assert_eq!(c.config, cfg);
        for cut in [0, 5, 20, bytes.len() / 2, bytes.len() - 1] {
            assert!(decode(&bytes[..cut]).is_err(), "truncated at {cut}");
        }
        for flip in [3, 9, 30, bytes.len() / 2, bytes.len() - 3] {
            let mut b = bytes.clone();
            b[flip] ^= 0x10;
            assert!(decode(&b).is_err(), "bit flip at {flip}");
        }
        let mut other = bytes.clone();
        other[8] = 2;
        assert!(format!("{:#}", decode(&other).err().unwrap()).contains("version 2"));
    }

    #[test]
    fn a_foreign_checkpoint_is_refused_as_bad_input() {
        let (state, cfg) = tiny();
        let dir = crate::output::scratch_dir("ckpt");
        let p = dir.join("c.checkpoint");
        save(&p, "prepare", "{}", &state, &cfg).unwrap();
        let mut other = cfg.clone();
        other.sample.seed = 9;
        let e = load(&p, "prepare", &other).err().unwrap();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        assert!(
            format!("{e:#}").contains("another config: sample.seed = 1 there, 9 now"),
            "{e:#}"
        );
        // The wall-time interval of checkpoints changes no result: a requeue may change it.
        let mut later = cfg.clone();
        later.run.checkpoint_minutes = 30.0;
        assert!(load(&p, "prepare", &later).is_ok());
        let e = load(&p, "shear", &cfg).err().unwrap();
        assert!(format!("{e:#}").contains("not of a shear run"));
        assert!(load(&p, "prepare", &cfg).is_ok());
        let (seed, kind) = (
            load(&p, "prepare", &other).err().unwrap(),
            load(&p, "shear", &cfg).err().unwrap(),
        );
        // Each refusal says its remedy once.
        std::fs::write(&p, b"TRIAXCKP cut short").unwrap();
        for e in [
            load(&p, "prepare", &cfg).err().unwrap(),
            load(&dir.join("none"), "prepare", &cfg).err().unwrap(),
            seed,
            kind,
        ] {
            let m = format!("{e:#}");
            assert_eq!(m.matches("delete it").count(), 1, "{m}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
