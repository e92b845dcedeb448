//! The engine boundary's traits: what an engine does (`Engine`), what a batch of systems does
//! (`Batch`), and the plain batch of one engine per system (`Each`). No implementation is named
//! here: the engines implement these, and `spec` alone builds them.

use super::state::{Network, State};
use super::sums::{Sums, Want};
use super::timing::{Counters, PhaseTimes};
use crate::cell::Cell;
use anyhow::Result;

/// Which engine runs, on what.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EngineInfo {
    pub backend: String,
    pub device: String,
    pub threads: usize,
}

/// Per-particle contact force and torque (N, N·m).
pub type ForcesAndTorques = (Vec<[f64; 3]>, Vec<[f64; 3]>);

/// An engine advances the dynamics; the protocol owns everything else.
pub trait Engine {
    fn info(&self) -> EngineInfo;
    /// Current cell.
    fn cell(&self) -> Cell;
    /// Advance `steps` time steps with the cell lengths changing at `length_rate` (m/s) throughout.
    fn advance(&mut self, steps: u32, length_rate: [f64; 3]) -> Result<()>;
    /// Reduce the sums at the current state (after every step advanced so far). Requests made with
    /// `request_sums` and not yet taken stay queued for `take_sums`.
    fn sums(&mut self) -> Result<Sums>;
    /// Ask for the reading `want` at the current state without waiting for it: the GPU engine
    /// records the reduction and its copy to the host behind the queued steps and returns at once,
    /// so the host can queue the next interval while the device is still busy (the protocol keeps
    /// one interval in flight). The CPU engine computes it on the spot.
    fn request_sums(&mut self, want: Want) -> Result<()>;
    /// The oldest requested sums not yet taken, with the cell they were taken in (waits for them).
    fn take_sums(&mut self) -> Result<(Sums, Cell)>;
    /// Download the full state.
    fn state(&mut self) -> Result<State>;
    /// `Batch::network` of the engine as one system.
    fn network(&mut self) -> Result<Network> {
        self.state().map(Network::from)
    }
    /// Per-particle contact force and torque of the last step (for parity tests).
    fn forces(&mut self) -> Result<ForcesAndTorques>;
    /// Bytes of engine memory per particle (host RAM for the CPU engine, GPU buffers for the GPU one).
    fn bytes_per_particle(&self) -> f64;
    /// Work issued so far (see `Counters`).
    fn counters(&self) -> Counters {
        Counters::default()
    }
    /// Where the work went, for an engine that times its phases (see `PhaseTimes`).
    fn phase_times(&self) -> Option<PhaseTimes> {
        None
    }
}

/// Most systems one GPU engine holds (`gpu::open_batch`; the kernels' `MAX_SYSTEMS`; more are
/// split into engines of this many by the study runner).
pub const MAX_SYSTEMS_PER_ENGINE: usize = 8;

/// Several independent systems advanced together: each its own cell, rates, friction, contacts
/// and readings; pairs never cross systems, and what one system does never depends on what else
/// is in the batch (its results are bit for bit those of the system alone on the same engine).
/// The GPU engine holds them in one set of buffers and advances all of them in the same
/// dispatches (`gpu::open_batch`); [`Each`] is the plain batch of one engine per system (the
/// CPU engine, and any batch the GPU engine cannot hold).
///
/// A stopped system (`set_active(s, false)`) costs no work: it is not advanced, its cell stays,
/// and readings requested while it is stopped are `None`.
pub trait Batch {
    fn info(&self) -> EngineInfo;
    /// Current cell of system `s`.
    fn cell(&self, s: usize) -> Cell;
    /// Stop (false) or restart (true) stepping system `s`.
    fn set_active(&mut self, s: usize, active: bool);
    fn active(&self, s: usize) -> bool;
    /// Advance every active system `steps` steps, system `s` with its cell lengths changing at
    /// `rates[s]` (m/s; the entries of stopped systems are ignored).
    fn advance(&mut self, steps: u32, rates: &[[f64; 3]]) -> Result<()>;
    /// The reading `want` (`Engine::request_sums`) for every active system.
    fn request_sums(&mut self, want: Want) -> Result<()>;
    /// The oldest requested readings, one per system (None for a system stopped at the request).
    fn take_sums(&mut self) -> Result<Vec<Option<(Sums, Cell)>>>;
    /// The sums of system `s` at its current state (waits; requests stay queued).
    fn sums(&mut self, s: usize) -> Result<Sums>;
    fn state(&mut self, s: usize) -> Result<State>;
    /// What the micromechanical readings of system `s` read of its current state (`Network`):
    /// its state without the velocities, spins and rolling springs, which an engine may leave
    /// undownloaded.
    fn network(&mut self, s: usize) -> Result<Network> {
        self.state(s).map(Network::from)
    }
    fn forces(&mut self, s: usize) -> Result<ForcesAndTorques>;
    fn bytes_per_particle(&self) -> f64;
    /// Work issued so far for the whole batch.
    fn counters(&self) -> Counters;
    /// How many systems share one engine: all of them when one engine holds the batch, 1 when
    /// each system has its own ([`Each`]).
    fn systems_in_engine(&self) -> usize;
    /// `Engine::phase_times` over the batch.
    fn phase_times(&self) -> Option<PhaseTimes> {
        None
    }
}

/// A batch of one engine per system, stepped one after the other.
pub struct Each {
    engines: Vec<Box<dyn Engine>>,
    active: Vec<bool>,
    /// Which systems were active at each request not yet taken, oldest first.
    requested: std::collections::VecDeque<Vec<bool>>,
}

impl Each {
    pub fn new(engines: Vec<Box<dyn Engine>>) -> Self {
        let active = vec![true; engines.len()];
        Each {
            engines,
            active,
            requested: Default::default(),
        }
    }
}

impl Batch for Each {
    fn info(&self) -> EngineInfo {
        self.engines[0].info()
    }

    fn cell(&self, s: usize) -> Cell {
        self.engines[s].cell()
    }

    fn set_active(&mut self, s: usize, active: bool) {
        self.active[s] = active;
    }

    fn active(&self, s: usize) -> bool {
        self.active[s]
    }

    fn advance(&mut self, steps: u32, rates: &[[f64; 3]]) -> Result<()> {
        for (s, e) in self.engines.iter_mut().enumerate() {
            if self.active[s] {
                e.advance(steps, rates[s])?;
            }
        }
        Ok(())
    }

    fn request_sums(&mut self, want: Want) -> Result<()> {
        for (s, e) in self.engines.iter_mut().enumerate() {
            if self.active[s] {
                e.request_sums(want)?;
            }
        }
        self.requested.push_back(self.active.clone());
        Ok(())
    }

    fn take_sums(&mut self) -> Result<Vec<Option<(Sums, Cell)>>> {
        let mask = self
            .requested
            .pop_front()
            .ok_or_else(|| anyhow::anyhow!("take_sums without a pending request_sums"))?;
        self.engines
            .iter_mut()
            .zip(mask)
            .map(|(e, on)| {
                if on {
                    e.take_sums().map(Some)
                } else {
                    Ok(None)
                }
            })
            .collect()
    }

    fn sums(&mut self, s: usize) -> Result<Sums> {
        self.engines[s].sums()
    }

    fn state(&mut self, s: usize) -> Result<State> {
        self.engines[s].state()
    }

    fn network(&mut self, s: usize) -> Result<Network> {
        self.engines[s].network()
    }

    fn forces(&mut self, s: usize) -> Result<ForcesAndTorques> {
        self.engines[s].forces()
    }

    fn bytes_per_particle(&self) -> f64 {
        self.engines[0].bytes_per_particle()
    }

    fn counters(&self) -> Counters {
        self.engines.iter().fold(Counters::default(), |a, e| {
            let c = e.counters();
            Counters {
                dispatches: a.dispatches + c.dispatches,
                submits: a.submits + c.submits,
                readback_bytes: a.readback_bytes + c.readback_bytes,
                replays: a.replays + c.replays,
            }
        })
    }

    fn systems_in_engine(&self) -> usize {
        1
    }

    fn phase_times(&self) -> Option<PhaseTimes> {
        self.engines
            .iter()
            .map(|e| e.phase_times())
            .try_fold(PhaseTimes::default(), |a, t| Some(a.plus(t?)))
    }
}
