//! Which engine a command runs on: the choice asked for (`EngineRequest`) and the decision
//! (`EngineSpec`). `factory` decides and builds engines from the decision; this file names no
//! implementation, so the engine's face can hand these names on from below the engines.

use anyhow::Result;

crate::named! {
    /// Which engine a command asks for (`--backend`, a study task's `backend`).
    pub enum BackendChoice("backend") {
        Cpu = "cpu",
        Gpu = "gpu",
        /// A real GPU adapter when one exists, else the CPU engine.
        Auto = "auto",
    }
}

crate::named! {
    /// The engine a run is on: decided, never `auto` (`EngineRequest::resolve` decides that).
    pub enum Backend("backend") {
        Cpu = "cpu",
        Gpu = "gpu",
    }
}

crate::named! {
    /// The GPU engine's arithmetic for the position step and the pair geometry (position
    /// differences, |branch|², the touching and listing gaps): native f64 on an adapter with
    /// SHADER_F64, else double-float (f32 pairs, shaders/geometry_df.wgsl). The contact law, the
    /// velocities and the sums are f32 either way. Default df: the path every GPU bar was
    /// measured on (docs/gpu.md, Precision, says why f64 is not the default yet).
    pub enum GpuPrecision("GPU precision") {
        /// f64 where the adapter has SHADER_F64, else double-float.
        Auto = "auto",
        /// Native f64: an adapter without SHADER_F64 is refused (exit 3).
        F64 = "f64",
        /// Double-float on any adapter.
        Df = "df",
    }
}

/// The environment variable that asks for a GPU precision where `--gpu-precision` is not given.
pub const GPU_PRECISION_ENV: &str = "TRIAX_GPU_PRECISION";

impl GpuPrecision {
    /// `given` (`--gpu-precision`, the Python package's `gpu_precision=`), else
    /// `TRIAX_GPU_PRECISION`, else df; an unknown value in the environment is bad input (exit 2)
    /// naming the variable and the choices.
    pub fn given_or_env(given: Option<GpuPrecision>) -> Result<GpuPrecision> {
        use crate::error::{Class, ResultExt};
        if let Some(p) = given {
            return Ok(p);
        }
        match std::env::var(GPU_PRECISION_ENV) {
            Ok(v) if !v.is_empty() => v
                .parse::<GpuPrecision>()
                .map_err(|e| anyhow::anyhow!("{GPU_PRECISION_ENV}={v}: {e}"))
                .class(Class::BadInput),
            _ => Ok(GpuPrecision::Df),
        }
    }
}

impl From<Backend> for BackendChoice {
    fn from(b: Backend) -> Self {
        match b {
            Backend::Cpu => BackendChoice::Cpu,
            Backend::Gpu => BackendChoice::Gpu,
        }
    }
}

/// The GPU an engine opens on, as the command decided it: the adapter whose name contains
/// `adapter` (case-insensitive; None: the one `TRIAX_ADAPTER` names, else the first hardware GPU)
/// and the precision of its kernels.
#[derive(Clone, Copy, Debug)]
pub struct GpuTarget<'a> {
    pub adapter: Option<&'a str>,
    pub precision: GpuPrecision,
}

/// The adapter filter: `given` (`--adapter`) first, then `TRIAX_ADAPTER`.
pub fn adapter_filter(given: Option<&str>) -> Option<String> {
    given.map(str::to_string).or_else(|| {
        std::env::var("TRIAX_ADAPTER")
            .ok()
            .filter(|s| !s.is_empty())
    })
}

/// The engine a command asks for: backend (`auto` not yet decided), CPU threads (0 = all
/// cores), GPU adapter name filter (`--adapter`; default `TRIAX_ADAPTER`).
#[derive(Clone, Debug)]
pub struct EngineRequest {
    pub backend: BackendChoice,
    pub threads: usize,
    pub adapter: Option<String>,
    /// The GPU engine's precision (ignored by the CPU engine).
    pub gpu_precision: GpuPrecision,
}

/// How to build an engine, decided: backend (cpu or gpu), CPU threads (0 = all cores), GPU
/// adapter name filter (default `TRIAX_ADAPTER`). A command gets one from
/// `EngineRequest::resolve`; a caller that names its backend (a test, a study task that asks for
/// one) writes it out.
#[derive(Clone, Debug)]
pub struct EngineSpec {
    pub backend: Backend,
    pub threads: usize,
    pub adapter: Option<String>,
    /// The GPU engine's precision, decided with the backend (ignored by the CPU engine).
    pub gpu_precision: GpuPrecision,
}

impl EngineSpec {
    pub fn cpu(threads: usize) -> Self {
        EngineSpec {
            backend: Backend::Cpu,
            threads,
            adapter: None,
            gpu_precision: GpuPrecision::Df,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_decided_backend_has_no_auto_and_reads_as_its_choice() {
        assert!("auto".parse::<Backend>().is_err());
        for b in Backend::ALL {
            assert_eq!(BackendChoice::from(*b).name(), b.name());
        }
    }
}
