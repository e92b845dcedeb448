//! `Engine` and `Batch` for the GPU engine: the engine as one system is system 0 of its batch.

use super::buffers::download;
use super::layout::{PartOut, PART_OUT_BYTES};
use super::replay::Op;
use super::{decode_sane, GpuEngine};
use crate::cell::Cell;
use crate::engine::{Batch, Engine, EngineInfo, Network, State, Sums, Want};
use anyhow::Result;
use std::sync::atomic::Ordering::Relaxed;

/// The engine as one system: system 0 of its batch.
impl Engine for GpuEngine {
    fn info(&self) -> EngineInfo {
        Batch::info(self)
    }

    fn cell(&self) -> Cell {
        self.sys[0].cell
    }

    fn advance(&mut self, steps: u32, length_rate: [f64; 3]) -> Result<()> {
        let mut rates = self.zero_rates();
        rates[0] = length_rate;
        Batch::advance(self, steps, &rates)
    }

    fn sums(&mut self) -> Result<Sums> {
        Batch::sums(self, 0)
    }

    /// The stress reading is computed as the servo's (the contract lets it hold more).
    fn request_sums(&mut self, want: Want) -> Result<()> {
        Batch::request_sums(self, want)
    }

    fn take_sums(&mut self) -> Result<(Sums, Cell)> {
        let r = self.take_readback()?;
        Self::decode(&r, 0)?.ok_or_else(|| anyhow::anyhow!("system 0 is stopped"))
    }

    fn state(&mut self) -> Result<State> {
        Batch::state(self, 0)
    }

    fn network(&mut self) -> Result<Network> {
        Batch::network(self, 0)
    }

    fn forces(&mut self) -> Result<crate::engine::ForcesAndTorques> {
        Batch::forces(self, 0)
    }

    fn bytes_per_particle(&self) -> f64 {
        Batch::bytes_per_particle(self)
    }

    fn counters(&self) -> crate::engine::Counters {
        Batch::counters(self)
    }

    fn phase_times(&self) -> Option<crate::engine::PhaseTimes> {
        Batch::phase_times(self)
    }
}

impl Batch for GpuEngine {
    fn systems_in_engine(&self) -> usize {
        self.nsys()
    }

    fn info(&self) -> EngineInfo {
        EngineInfo {
            backend: "gpu".into(),
            device: self.ctx.describe(),
            threads: 1,
        }
    }

    fn cell(&self, s: usize) -> Cell {
        self.sys[s].cell
    }

    fn set_active(&mut self, s: usize, active: bool) {
        self.sys[s].active = active;
    }

    fn active(&self, s: usize) -> bool {
        self.sys[s].active
    }

    fn advance(&mut self, steps: u32, rates: &[[f64; 3]]) -> Result<()> {
        self.submit_steps(steps, rates)?;
        self.log.push(Op::Steps(
            steps,
            rates.to_vec(),
            self.sys.iter().map(|s| s.active).collect(),
        ));
        Ok(())
    }

    fn request_sums(&mut self, want: Want) -> Result<()> {
        // The GPU's reduction is one pass for the servo's kinds; rows add the fabric split.
        self.request(want == Want::Full);
        Ok(())
    }

    fn take_sums(&mut self) -> Result<Vec<Option<(Sums, Cell)>>> {
        let r = self.take_readback()?;
        (0..self.nsys()).map(|s| Self::decode(&r, s)).collect()
    }

    fn sums(&mut self, s: usize) -> Result<Sums> {
        decode_sane(&self.sync()?.1[s])
    }

    fn state(&mut self, s: usize) -> Result<State> {
        let st = self.status_now()?;
        self.download_state(s, &st[s], self.sys[s].cell)
    }

    /// Only what the readings read (`download_network`), behind the status of the row's own
    /// readback where nothing ran after it.
    fn network(&mut self, s: usize) -> Result<Network> {
        let st = self.status_now()?;
        self.download_network(s, &st[s], self.sys[s].cell)
    }

    fn forces(&mut self, s: usize) -> Result<crate::engine::ForcesAndTorques> {
        self.sync()?;
        let n = self.b.lay.n as usize;
        let out: Vec<PartOut> = bytemuck::pod_collect_to_vec(&download(
            &self.ctx,
            &self.b.pout,
            (s * n) as u64 * PART_OUT_BYTES,
            n as u64 * PART_OUT_BYTES,
        )?);
        let v3 = |a: [f32; 4]| -> [f64; 3] { std::array::from_fn(|k| a[k] as f64) };
        Ok((
            out.iter().map(|o| v3(o.f)).collect(),
            out.iter().map(|o| v3(o.t)).collect(),
        ))
    }

    fn bytes_per_particle(&self) -> f64 {
        self.b.total_bytes as f64 / (self.b.lay.n as f64 * self.nsys() as f64)
    }

    fn counters(&self) -> crate::engine::Counters {
        crate::engine::Counters {
            dispatches: self.dispatches.load(Relaxed),
            replays: self.replays,
            submits: self.submits.load(Relaxed),
            readback_bytes: self.readback_bytes.load(Relaxed),
        }
    }

    /// The kernels' GPU time by phase, when the engine times them (`timing`); None otherwise,
    /// and where the stamps could not be read.
    fn phase_times(&self) -> Option<crate::engine::PhaseTimes> {
        self.timing.as_ref()?.times(&self.ctx).ok()
    }
}
