//! The GPU time of each phase of a step (`Engine::phase_times`), from timestamp queries: with
//! TRIAX_GPU_TIMESTAMPS=1 on an adapter that has TIMESTAMP_QUERY_INSIDE_PASSES, every pass writes
//! a timestamp at its start and one after each dispatch, and each interval is the dispatch that
//! ends it (a timestamp is written once the work before it is done), charged to the phase of its
//! kernel. The stamps are resolved and copied to the host with the pass and read only when the
//! times are asked for, so the steps are not held up by them (the copies are: time a run with
//! and without them). Off by default: a bench times its steps without them.

use super::device::Context;
use super::{bin, forces, integrate, neighbours, reduce};
use crate::engine::PhaseTimes;
use anyhow::Result;
use std::sync::Mutex;

/// Timestamps a pass holds at most (wgpu's limit on a query set): the rest of a longer pass would
/// go untimed (a pass of `MAX_STEPS` steps records at most ~2 900 dispatches).
const QUERIES: u32 = wgpu::QUERY_SET_MAX_QUERIES;

/// Passes whose stamps wait on the host before they are read (a bound on the memory they hold).
const PENDING: usize = 64;

/// Where a kernel's time goes (`PhaseTimes`' fields).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Phase {
    Force,
    Particle,
    Sums,
    Rebuild,
}

/// The phase of the kernel `name` (the list decision and guard are the rebuild's).
pub(super) fn phase_of(name: &str) -> Phase {
    if forces::ENTRIES.contains(&name) {
        Phase::Force
    } else if integrate::ENTRIES.contains(&name) {
        Phase::Particle
    } else if reduce::ENTRIES.contains(&name) {
        Phase::Sums
    } else {
        debug_assert!(bin::ENTRIES.contains(&name) || neighbours::ENTRIES.contains(&name));
        Phase::Rebuild
    }
}

pub(super) struct Timing {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    /// Nanoseconds a timestamp tick.
    period_ns: f64,
    /// Passes recorded: each one's host buffer of stamps and the phases of its intervals.
    pending: Mutex<Vec<(wgpu::Buffer, Vec<Phase>)>>,
    totals: Mutex<PhaseTimes>,
}

/// The stamps of the pass being recorded.
pub(super) struct Stamps<'t> {
    pub timing: &'t Timing,
    pub phases: Vec<Phase>,
}

impl Timing {
    /// Whether TRIAX_GPU_TIMESTAMPS=1 asks an engine to time its kernels.
    pub fn asked() -> bool {
        std::env::var("TRIAX_GPU_TIMESTAMPS").is_ok_and(|v| v == "1")
    }

    /// Timing for an engine on `ctx`, where the adapter can.
    pub fn open(ctx: &Context) -> Option<Self> {
        if !ctx.timestamps {
            return None;
        }
        let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("kernel timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: QUERIES,
        });
        let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamp resolve"),
            size: QUERIES as u64 * 8,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Some(Timing {
            set,
            resolve,
            period_ns: ctx.queue.get_timestamp_period() as f64,
            pending: Mutex::new(Vec::new()),
            totals: Mutex::new(PhaseTimes::default()),
        })
    }

    /// The stamps of a pass that starts now in `pass`.
    pub fn begin<'t>(&'t self, pass: &mut wgpu::ComputePass) -> Stamps<'t> {
        pass.write_timestamp(&self.set, 0);
        Stamps {
            timing: self,
            phases: Vec::new(),
        }
    }

    /// After the pass of `stamps` ended in `enc`: resolve its stamps and copy them for the host.
    pub fn end(&self, ctx: &Context, enc: &mut wgpu::CommandEncoder, stamps: Stamps) {
        let n = stamps.phases.len() as u32 + 1;
        if n < 2 {
            return;
        }
        // Queue order keeps this resolve before the next pass writes the set again.
        enc.resolve_query_set(&self.set, 0..n, &self.resolve, 0);
        let host = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps"),
            size: n as u64 * 8,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        enc.copy_buffer_to_buffer(&self.resolve, 0, &host, 0, n as u64 * 8);
        self.pending.lock().unwrap().push((host, stamps.phases));
    }

    /// Before a pass is recorded (every earlier one submitted): read the stamps waiting if there
    /// are many.
    pub fn before_pass(&self, ctx: &Context) -> Result<()> {
        if self.pending.lock().unwrap().len() >= PENDING {
            self.collect(ctx)?;
        }
        Ok(())
    }

    /// `steps` more steps were submitted (`PhaseTimes::steps`: replayed ones included, as their
    /// time is).
    pub fn count_steps(&self, steps: u64) {
        self.totals.lock().unwrap().steps += steps;
    }

    /// Every phase's GPU time so far (every pass recorded is submitted).
    pub fn times(&self, ctx: &Context) -> Result<PhaseTimes> {
        self.collect(ctx)?;
        Ok(*self.totals.lock().unwrap())
    }

    fn collect(&self, ctx: &Context) -> Result<()> {
        let pending = std::mem::take(&mut *self.pending.lock().unwrap());
        let mut t = self.totals.lock().unwrap();
        for (buf, phases) in pending {
            let bytes = super::buffers::map_read(ctx, &buf, buf.size())?;
            let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&bytes);
            for (w, phase) in ticks.windows(2).zip(phases) {
                let s = w[1].saturating_sub(w[0]) as f64 * self.period_ns * 1e-9;
                match phase {
                    Phase::Force => t.force += s,
                    Phase::Particle => t.particle += s,
                    Phase::Sums => t.sums += s,
                    Phase::Rebuild => t.rebuild += s,
                }
            }
        }
        Ok(())
    }
}

impl Stamps<'_> {
    /// After a dispatch of the kernel `name` in `pass`.
    pub fn stamp(&mut self, pass: &mut wgpu::ComputePass, name: &str) {
        let k = self.phases.len() as u32 + 1;
        if k < QUERIES {
            pass.write_timestamp(&self.timing.set, k);
            self.phases.push(phase_of(name));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kernel_has_its_phase() {
        assert_eq!(phase_of("forces"), Phase::Force);
        assert_eq!(phase_of("integrate"), Phase::Particle);
        assert_eq!(phase_of("fire_decide"), Phase::Particle);
        assert_eq!(phase_of("nb_decide"), Phase::Rebuild);
        for name in reduce::ENTRIES.iter() {
            assert_eq!(phase_of(name), Phase::Sums, "{name}");
        }
        for name in bin::ENTRIES.iter().chain(neighbours::ENTRIES.iter()) {
            assert_eq!(phase_of(name), Phase::Rebuild, "{name}");
        }
    }
}
