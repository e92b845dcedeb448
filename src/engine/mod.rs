//! The engine boundary. An engine integrates spheres in a periodic cell whose length rates it is given;
//! it knows nothing of the test protocol (stages, servo, stop criteria, outputs), which lives in
//! `protocol` and drives every engine the same way.
//!
//! This file only declares the rooms and hands their names on: the traits are in `traits`, and
//! `factory` is the one file that names the implementations (`cpu`, `gpu`), to build them.

pub mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;
#[cfg(not(feature = "gpu"))]
#[path = "gpu_stub.rs"]
pub mod gpu;

mod factory;
mod fire;
mod list;
mod physics;
mod spec;
mod state;
mod sums;
mod timing;
mod traits;

pub use fire::{Fire, FireState, FireStep, FireSums, FIRE_GROUP};
pub use list::{strain_ahead, strain_since, ListRule, ListSchedule};
pub use physics::{BodyConstants, Kick, Physics};
pub use spec::{
    Backend, BackendChoice, EngineRequest, EngineSpec, GpuPrecision, GpuTarget, GPU_PRECISION_ENV,
};
pub use state::{ContactHistory, Network, State};
pub use sums::{Sums, Want};
pub use timing::{Counters, PhaseSplit, PhaseTimes, TeamTimes};
pub use traits::{Batch, Each, Engine, EngineInfo, ForcesAndTorques, MAX_SYSTEMS_PER_ENGINE};
