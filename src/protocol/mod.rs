//! The test protocol, engine-agnostic: isotropic compression of the sparse sample in stages
//! (frictionless as in the paper §3 unless `prepare.friction` says), then CTC or PSC shear from the saved sample (paper §4). The protocol chooses
//! the cell's length rates (through the servo), the stop criteria and the outputs; the engine only
//! integrates. Its rooms: `pipeline` (the readback driver every phase uses), `prepare`, `paths`
//! (the stress paths as data) and `shear`.

use crate::config::Config;
use crate::contact::ContactLaw;
use crate::engine::{EngineInfo, Physics, State};
use crate::records::PrepareProgress;
use anyhow::Result;
use std::time::Instant;

/// `bail!` with the error tagged as a physical failure (exit code 4).
macro_rules! physical {
    ($($t:tt)*) => {
        return Err(crate::error::tag(anyhow::anyhow!($($t)*), crate::error::Class::Physical))
    };
}

pub mod paths;
mod pipeline;
mod prepare;
pub mod program;
mod shear;

pub use pipeline::{one, Pipeline, Reading, Readings};
pub use prepare::{prepare, stage_list, Stage, Start, HOLDS_AT_MOST};
pub use shear::total_steps as shear_steps;
pub use shear::{
    batch_key, check_resumed_path, shear, shear_gains, start_step, Session, ShareKey, ShearOutputs,
    ShearResult, ShearRun, ShearStart, SnapshotFn, Snapshots, SERVO_MEASURED_FROM,
};

/// The engine physics of `cfg` at interparticle friction `friction`, with the preparation's skin:
/// the one place the config's material and run settings (the contact law among them) become an
/// engine's.
pub fn physics(cfg: &Config, friction: f64) -> Physics {
    Physics {
        // Rolling resistance acts in the shear only, as `material.friction` does.
        law: ContactLaw {
            rolling: None,
            ..cfg.contact_law(friction)
        },
        density: cfg.material.density,
        damping: cfg.material.damping,
        dt: cfg.run.dt,
        skin: cfg.run.skin * cfg.sample.d_min,
        fire: None,
        check_every: cfg.run.rebuild_check_every,
    }
}

/// The engine physics of a shear: the material's friction and rolling resistance, and the
/// shear's skin.
pub fn shear_physics(cfg: &Config) -> Physics {
    Physics {
        law: cfg.contact_law(cfg.material.friction),
        skin: cfg.run.shear_skin * cfg.sample.d_min,
        ..physics(cfg, cfg.material.friction)
    }
}

/// Steps between two restart boundaries of a phase (the quench, a stage, the shear). At a
/// boundary the protocol takes every readback in flight, downloads the state and reopens the
/// engine from it, whether or not a checkpoint is written there, so a run resumed from one
/// continues bit for bit as if never stopped (FIRE's state restarts there in both).
///
/// Boundaries are fixed in steps, never placed by the clock: a boundary perturbs the trajectory
/// (the servo reads its newest sums there, the engine is reopened), so one placed by wall time
/// would make a run's series depend on the machine's speed. Wall time decides only what happens
/// at the boundaries and between them: a checkpoint at every boundary once segments are slow
/// (`Checkpoints`), and a stop that has waited `crate::stop::GRACE` for the next boundary ends
/// the run where it is (`Pipeline::push`), to resume from its last checkpoint, so that every
/// phase answers a stop within 30 s whatever its size, engine or settings.
pub const RESTART_EVERY: u64 = 20_000;

/// Writes checkpoints at restart boundaries, at most every `run.checkpoint_minutes` of wall time
/// (and always at the end of a phase), and at every boundary once segments take longer than a
/// stop waits for the next one (`crate::stop::GRACE`): a stop that cannot wait then loses one
/// segment at most.
struct Checkpoints<'a> {
    path: Option<&'a std::path::Path>,
    every: f64,
    last: Instant,
    /// When the run passed its previous restart boundary (or started).
    boundary: Instant,
}

impl<'a> Checkpoints<'a> {
    fn new(path: Option<&'a std::path::Path>, every: f64) -> Self {
        Checkpoints {
            path,
            every,
            last: Instant::now(),
            boundary: Instant::now(),
        }
    }

    /// Whether a checkpoint is due at this boundary (called once at each): its interval has
    /// passed, the segment that ends here was slow, or a signal asked the run to stop
    /// (`crate::stop`), which it does right after this boundary.
    fn due(&mut self) -> bool {
        let interval_passed = self.last.elapsed().as_secs_f64() >= 60.0 * self.every;
        let slow = self.boundary.elapsed() >= crate::stop::GRACE;
        self.boundary = Instant::now();
        self.path.is_some() && (interval_passed || slow || crate::stop::requested().is_some())
    }

    /// Whether checkpoints are written at all (a path was given).
    fn writes(&self) -> bool {
        self.path.is_some()
    }

    fn save<T: serde::Serialize>(
        &mut self,
        cfg: &Config,
        kind: &str,
        progress: &T,
        state: &State,
    ) -> Result<()> {
        if let Some(path) = self.path {
            let json = serde_json::to_string(progress)?;
            crate::checkpoint::save(path, kind, &json, state, cfg)?;
            self.last = Instant::now();
        }
        Ok(())
    }

    /// A preparation's boundary: a checkpoint when due, and always at the end of a phase.
    fn boundary(
        &mut self,
        cfg: &Config,
        state: &State,
        progress: &PrepareProgress,
        phase_end: bool,
    ) -> Result<()> {
        let due = self.due();
        if phase_end || due {
            self.save(cfg, "prepare", progress, state)?;
        }
        Ok(())
    }
}

/// Stop here, after a restart boundary (whose checkpoint is written), if a signal asked for it:
/// an `Interrupted` error (exit 5) that `--resume` answers. Between boundaries a run does not
/// stop: resuming from anywhere else would not continue bit for bit (the servo's readback
/// pipeline and the engine's reopening are tied to the boundaries).
fn stop_if_asked(what: &str, step: u64) -> Result<()> {
    use crate::error::{Class, ResultExt};
    match crate::stop::requested() {
        None => Ok(()),
        Some(sig) => Err(anyhow::anyhow!(
            "{what} stopped by {} at step {step}, its checkpoint written: run it again with --resume",
            crate::stop::signal_name(sig)
        ))
        .class(Class::Interrupted),
    }
}

fn log_engine(log: &dyn Fn(&str), what: &str, n: usize, info: &EngineInfo) {
    log(&format!(
        "{what}: {n} spheres on {} ({})",
        info.backend, info.device
    ));
}
