//! The engine boundary. An engine integrates spheres in a periodic cell whose length rates it is given;
//! it knows nothing of the test protocol (stages, servo, stop criteria, outputs), which lives in
//! `protocol` and drives every engine the same way.

pub mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;
#[cfg(not(feature = "gpu"))]
#[path = "gpu_stub.rs"]
pub mod gpu;

use crate::cell::Cell;
use crate::contact::ContactLaw;
use anyhow::Result;

/// Material and integration parameters an engine needs (Table 1 of the paper).
#[derive(Clone, Copy, Debug)]
pub struct Physics {
    /// Contact law (kn, kt, μ).
    pub law: ContactLaw,
    /// Particle density ρ (kg/m³). Paper: 2650.
    pub density: f64,
    /// Viscous body damping as a fraction α of critical (–), on translation (c = α·2√(m kn)) and rotation
    /// (c_r = α·2r√(I kt)), acting on velocities relative to the affine field. Paper: 0.05.
    pub damping: f64,
    /// Time step (s). Paper: 1e-6.
    pub dt: f64,
    /// Verlet skin added to r_i + r_j when listing neighbour pairs (m).
    pub skin: f64,
}

/// Per-sphere constants derived from the radius, defined once for both engines.
#[derive(Clone, Copy, Debug)]
pub struct BodyConstants {
    pub mass: f64,
    pub inertia: f64,
    /// Translational damping coefficient c (kg/s).
    pub c_trans: f64,
    /// Rotational damping coefficient c_r (kg·m²/s).
    pub c_rot: f64,
}

impl Physics {
    pub fn body(&self, radius: f64) -> BodyConstants {
        let mass = self.density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        let inertia = 0.4 * mass * radius * radius;
        BodyConstants {
            mass,
            inertia,
            c_trans: self.damping * 2.0 * (mass * self.law.kn).sqrt(),
            c_rot: self.damping * 2.0 * radius * (inertia * self.law.kt).sqrt(),
        }
    }
}

/// Coefficients of one velocity-Verlet (leapfrog) kick with viscous damping, shared by both engines:
/// the damping term is centred in time, v⁺ = (v⁻(1 − h) + dt·F/m)/(1 + h) with h = c·dt/(2m), which
/// is second-order accurate and stable for any damping. The kick is v⁺ = a·v⁻ + b·F.
#[derive(Clone, Copy, Debug, Default)]
pub struct Kick {
    pub a: f64,
    pub b: f64,
}

impl Kick {
    /// For a body of inertia `m` (mass or moment of inertia) and damping coefficient `c`.
    pub fn new(m: f64, c: f64, dt: f64) -> Self {
        let h = c * dt / (2.0 * m);
        Kick {
            a: (1.0 - h) / (1.0 + h),
            b: dt / (m * (1.0 + h)),
        }
    }
    #[inline(always)]
    pub fn apply(&self, v: f64, force: f64) -> f64 {
        self.a * v + self.b * force
    }
}

/// Tangential spring history of one contact, carried through sample files and engine handovers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactHistory {
    pub i: u32,
    pub j: u32,
    /// Tangential force on `i` (N).
    pub ft: [f64; 3],
}

/// Full dynamical state, engine-agnostic (f64). Positions are reduced coordinates in [0,1)³.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub cell: Cell,
    pub radius: Vec<f64>,
    pub pos: Vec<[f64; 3]>,
    /// Velocity relative to the affine field (m/s).
    pub vel: Vec<[f64; 3]>,
    /// Angular velocity (rad/s).
    pub omega: Vec<[f64; 3]>,
    /// Open contacts with their tangential springs, sorted by (i, j), i < j.
    pub contacts: Vec<ContactHistory>,
}

impl State {
    pub fn len(&self) -> usize {
        self.radius.len()
    }
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }
    pub fn solid_volume(&self) -> f64 {
        self.radius
            .iter()
            .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
            .sum()
    }
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().cloned().fold(0.0, f64::max)
    }
}

/// Sums over contacts and particles, reduced by the engine in a fixed order. Everything the protocol
/// and the measurements need comes from here; nothing else is read back during a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sums {
    /// Σ_c f_i l_j over contacts (N·m): f the force on j, l the branch from i to j. Divide by V for
    /// the Love–Weber stress (compression positive).
    pub force_branch: [[f64; 3]; 3],
    /// Σ_c kn (l_k n_k)² per axis (N·m): the affine stiffness of the packing along each axis times V,
    /// used by the servo to turn a stress error into a strain rate.
    pub stiffness: [f64; 3],
    pub n_contacts: u64,
    pub n_sliding: u64,
    /// Σ_c fn (N).
    pub sum_normal_force: f64,
    /// Σ_c n_i n_j over all, strong (fn > mean fn) and weak (fn ≤ mean fn) contacts (unnormalised).
    /// Strong and weak are summed separately, so that their sum equalling `fabric` is a check.
    pub fabric: [[f64; 3]; 3],
    pub fabric_strong: [[f64; 3]; 3],
    pub fabric_weak: [[f64; 3]; 3],
    /// Σ_p |Σ_c f| over particles (N): the out-of-balance contact force.
    pub sum_net_force: f64,
    /// Peculiar kinetic energy, translation + rotation (J), at the half step.
    pub kinetic_energy: f64,
    /// Elastic energy stored in the springs, ½kn δ² + ½|ft|²/kt (J).
    pub elastic_energy: f64,
    /// Largest overlap relative to the smaller radius of its pair (–): a blow-up detector.
    pub max_overlap_ratio: f64,
}

impl Sums {
    /// The one blow-up check on the sums, for both engines: a non-finite energy or force.
    pub fn check_finite(self) -> Result<Self> {
        if !self.kinetic_energy.is_finite() || !self.sum_normal_force.is_finite() {
            anyhow::bail!(
                "the run blew up: non-finite energy or force (time step too large or overlap runaway)"
            );
        }
        Ok(self)
    }
}

/// Which engine runs, on what.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EngineInfo {
    pub backend: String,
    pub device: String,
    pub threads: usize,
}

/// An engine advances the dynamics; the protocol owns everything else.
pub trait Engine {
    fn info(&self) -> EngineInfo;
    /// Current cell.
    fn cell(&self) -> Cell;
    /// Change the friction coefficient of every contact (the paper switches 0 → 0.5 before shear).
    fn set_friction(&mut self, friction: f64);
    /// Advance `steps` time steps with the cell lengths changing at `length_rate` (m/s) throughout.
    fn advance(&mut self, steps: u32, length_rate: [f64; 3]) -> Result<()>;
    /// Reduce the sums at the current state (after every step advanced so far). Requests made with
    /// `request_sums` and not yet taken stay queued for `take_sums`.
    fn sums(&mut self) -> Result<Sums>;
    /// Ask for the sums at the current state without waiting for them: the GPU engine records the
    /// reduction and its copy to the host behind the queued steps and returns at once, so the host
    /// can queue the next interval while the device is still busy (the protocol keeps one interval
    /// in flight). The CPU engine computes them on the spot.
    fn request_sums(&mut self) -> Result<()>;
    /// The oldest requested sums not yet taken, with the cell they were taken in (waits for them).
    fn take_sums(&mut self) -> Result<(Sums, Cell)>;
    /// Download the full state.
    fn state(&mut self) -> Result<State>;
    /// Per-particle contact force and torque of the last step (for parity tests).
    fn forces(&mut self) -> Result<(Vec<[f64; 3]>, Vec<[f64; 3]>)>;
    /// Bytes of engine memory per particle (host RAM for the CPU engine, GPU buffers for the GPU one).
    fn bytes_per_particle(&self) -> f64;
}

/// Which engine a command asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum Backend {
    Cpu,
    Gpu,
    /// A real GPU adapter when one exists, else the CPU engine.
    Auto,
}

/// How to build an engine: backend, CPU threads (0 = all cores), GPU adapter name filter.
#[derive(Clone, Debug)]
pub struct EngineSpec {
    pub backend: Backend,
    pub threads: usize,
    pub adapter: Option<String>,
}

impl EngineSpec {
    pub fn cpu(threads: usize) -> Self {
        EngineSpec {
            backend: Backend::Cpu,
            threads,
            adapter: None,
        }
    }

    /// The adapter filter: `--adapter` first, then `TRIAX_ADAPTER`.
    fn adapter(&self) -> Option<String> {
        self.adapter.clone().or_else(|| {
            std::env::var("TRIAX_ADAPTER")
                .ok()
                .filter(|s| !s.is_empty())
        })
    }

    pub fn create(&self, state: &State, phys: Physics) -> Result<Box<dyn Engine>> {
        match self.backend {
            Backend::Cpu => Ok(Box::new(cpu::CpuEngine::new(state, phys, self.threads)?)),
            Backend::Gpu => gpu::open(state, phys, self.adapter().as_deref()),
            Backend::Auto => {
                if self.adapter().is_some() || gpu::real_gpu_available() {
                    gpu::open(state, phys, self.adapter().as_deref())
                } else {
                    Ok(Box::new(cpu::CpuEngine::new(state, phys, self.threads)?))
                }
            }
        }
    }
}
