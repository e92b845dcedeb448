//! Stand-in for the GPU engine when triax is built without the `gpu` feature.

use super::{Engine, Physics, State};
use anyhow::{bail, Result};

pub fn list_adapters() -> Result<Vec<String>> {
    Ok(Vec::new())
}

pub fn open(_state: &State, _phys: Physics, _adapter: Option<&str>) -> Result<Box<dyn Engine>> {
    bail!("this triax was built without the GPU engine (cargo feature `gpu`): use --backend cpu")
}

pub fn real_gpu_available() -> bool {
    false
}
