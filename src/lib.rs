//! triax: DEM element tests (isotropic compression, CTC, PSC) on periodic sphere packings, after
//! Sazzad & Suzuki's comparison of conventional triaxial and plane-strain compression.

// Axis loops `for k in 0..3` index several 3-vectors at once; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod cell;
pub mod checkpoint;
pub mod config;
pub mod console;
pub mod contact;
pub mod earlier;
pub mod engine;
pub mod error;
pub mod failure;
pub mod lock;
pub mod measure;
pub mod memory;
pub mod names;
pub mod output;
pub mod protocol;
pub mod records;
pub mod report;
pub mod run;
pub mod sample;
pub mod servo;
pub mod stop;
pub mod stress_path;
pub mod study;
#[cfg(test)]
mod testing;
pub mod vec3;
pub mod vtk;
