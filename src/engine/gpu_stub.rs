//! Stand-in for the GPU engine when triax is built without the `gpu` feature.

use super::{Batch, Engine, GpuTarget, Physics, State};
use anyhow::{anyhow, Result};

// Test support (see `gpu::list_adapters`): no adapter without the `gpu` feature.
#[doc(hidden)]
pub fn list_adapters() -> Result<Vec<String>> {
    Ok(Vec::new())
}

pub fn open(_state: &State, _phys: Physics, _on: GpuTarget) -> Result<Box<dyn Engine>> {
    open_error()
}

fn open_error<T>() -> Result<T> {
    Err(crate::error::tag(
        anyhow!(
            "this triax was built without the GPU engine (cargo feature `gpu`): use --backend cpu"
        ),
        crate::error::Class::NoDevice,
    ))
}

pub fn check_adapter(_on: GpuTarget) -> Result<()> {
    open_error()
}

pub fn device_name(_on: GpuTarget) -> Result<String> {
    open_error()
}

pub fn describe_devices() -> Result<Vec<String>> {
    Ok(Vec::new())
}

pub fn real_gpu_available() -> bool {
    false
}

pub fn open_batch(
    states: &[&State],
    phys: &[Physics],
    on: GpuTarget,
) -> Result<Option<Box<dyn Batch>>> {
    open(states[0], phys[0], on).map(|_| None)
}
