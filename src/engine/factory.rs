//! The engine factory: decides `auto` (`EngineRequest::resolve`) and builds engines from the
//! decision (`EngineSpec`). The one file of the engine boundary that names the implementations
//! (`cpu`, `gpu`); nothing imports it, since its methods belong to the types of `spec`.

use super::physics::Physics;
use super::spec::{adapter_filter, Backend, BackendChoice, EngineRequest, EngineSpec, GpuTarget};
use super::state::State;
use super::traits::{Batch, Each, Engine};
use super::{cpu, gpu};
use anyhow::Result;

impl EngineRequest {
    /// The decision, taken once per process: `auto` is the GPU when an adapter is named
    /// (`--adapter` or `TRIAX_ADAPTER`) or a hardware one exists (probed here, and the choice
    /// said to `say`), else the CPU. Every phase of a command gets the result, so preparation and
    /// shear never end up on different engines.
    pub fn resolve(&self, say: &dyn Fn(&str)) -> EngineSpec {
        let adapter = adapter_filter(self.adapter.as_deref());
        let backend = match self.backend {
            BackendChoice::Cpu => Backend::Cpu,
            BackendChoice::Gpu => Backend::Gpu,
            BackendChoice::Auto if adapter.is_some() => {
                let from = match self.adapter {
                    Some(_) => "--adapter",
                    None => "TRIAX_ADAPTER",
                };
                // A shell that exports TRIAX_ADAPTER=llvmpipe for the tests would otherwise put a
                // user's runs on a software adapter, far slower than the CPU engine, unsaid.
                say(&format!(
                    "backend auto: using the GPU engine on the adapter {from} names ({}); \
                     --backend cpu runs the CPU engine",
                    adapter.as_deref().unwrap_or_default()
                ));
                Backend::Gpu
            }
            BackendChoice::Auto if gpu::real_gpu_available() => {
                say("backend auto: using the GPU engine");
                Backend::Gpu
            }
            BackendChoice::Auto => {
                say("backend auto: no GPU adapter found or named, using the CPU engine");
                Backend::Cpu
            }
        };
        EngineSpec {
            backend,
            threads: self.threads,
            adapter,
            gpu_precision: self.gpu_precision,
        }
    }
}

impl EngineSpec {
    /// The GPU this spec opens engines on.
    fn gpu(&self) -> GpuTarget<'_> {
        GpuTarget {
            adapter: self.adapter.as_deref(),
            precision: self.gpu_precision,
        }
    }

    fn on_gpu(&self) -> bool {
        self.backend == Backend::Gpu
    }

    /// Refuse (exit 3) a GPU run without a usable adapter, before a command changes anything in
    /// its output directory.
    pub fn preflight(&self) -> Result<()> {
        if self.on_gpu() {
            gpu::check_adapter(self.gpu())?;
        }
        Ok(())
    }

    /// The device this spec runs on, as `EngineInfo` names it, the CPU's without its thread count
    /// (which changes no result): what a run's identity records.
    pub fn device(&self) -> Result<String> {
        if self.on_gpu() {
            gpu::device_name(self.gpu())
        } else {
            Ok(cpu::DEVICE.to_string())
        }
    }

    /// One batch of the systems `states`, all with the physics `phys`: on the GPU one engine
    /// holding them all when it can (`gpu::open_batch`), else one engine per system.
    pub fn create_batch(&self, states: &[&State], phys: Physics) -> Result<Box<dyn Batch>> {
        if self.on_gpu() {
            let each = vec![phys; states.len()];
            if let Some(b) = gpu::open_batch(states, &each, self.gpu())? {
                return Ok(b);
            }
        }
        let engines = states
            .iter()
            .map(|s| self.create(s, phys))
            .collect::<Result<_>>()?;
        Ok(Box::new(Each::new(engines)))
    }

    pub fn create(&self, state: &State, phys: Physics) -> Result<Box<dyn Engine>> {
        if self.on_gpu() {
            gpu::open(state, phys, self.gpu())
        } else {
            Ok(Box::new(cpu::CpuEngine::new(state, phys, self.threads)?))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::GpuPrecision;
    use std::cell::RefCell;

    fn resolved(backend: BackendChoice, adapter: Option<&str>) -> (Backend, Vec<String>) {
        let said = RefCell::new(Vec::new());
        let request = EngineRequest {
            backend,
            threads: 3,
            adapter: adapter.map(str::to_string),
            gpu_precision: GpuPrecision::F64,
        };
        let spec = request.resolve(&|s| said.borrow_mut().push(s.to_string()));
        assert_eq!(spec.threads, 3);
        assert_eq!(
            spec.gpu_precision,
            GpuPrecision::F64,
            "the precision asked for is kept"
        );
        (spec.backend, said.into_inner())
    }

    #[test]
    fn a_named_backend_is_taken_as_asked_and_only_auto_is_said() {
        assert_eq!(resolved(BackendChoice::Cpu, None), (Backend::Cpu, vec![]));
        assert_eq!(resolved(BackendChoice::Gpu, None), (Backend::Gpu, vec![]));
        // An adapter named decides `auto` without a probe.
        let (backend, said) = resolved(BackendChoice::Auto, Some("llvmpipe"));
        assert_eq!(backend, Backend::Gpu);
        assert_eq!(
            said,
            [
                "backend auto: using the GPU engine on the adapter --adapter names (llvmpipe); \
              --backend cpu runs the CPU engine"
            ]
        );
    }
}
