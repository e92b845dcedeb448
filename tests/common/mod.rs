//! Helpers shared by the integration tests: hand-built states and engines here, the harness for
//! tests that drive the real binary in [`cli`].
#![allow(dead_code)]

pub mod cli;
#[cfg(feature = "gpu")]
pub mod gpu;

use triax::cell::Cell;
use triax::contact::ContactLaw;
use triax::engine::cpu::CpuEngine;
use triax::engine::{ContactHistory, Engine, Physics, State};
use triax::sample::SplitMix64;

/// What an engine holds after a step: each sphere's force and torque, and the open contacts.
pub struct Step {
    pub force: Vec<[f64; 3]>,
    pub torque: Vec<[f64; 3]>,
    pub contacts: Vec<ContactHistory>,
}

impl Step {
    /// Each contact's tangential spring (N).
    pub fn springs(&self) -> Vec<[f64; 3]> {
        self.contacts.iter().map(|c| c.ft).collect()
    }
}

/// One step of `a` and of `b` (two engines on one state) at the cell rate `rate` (m/s): what
/// each then holds, the contacts asserted to be the same pairs.
pub fn one_step_of_each(a: &mut dyn Engine, b: &mut dyn Engine, rate: [f64; 3]) -> (Step, Step) {
    let step = |e: &mut dyn Engine| {
        e.advance(1, rate).unwrap();
        let (force, torque) = e.forces().unwrap();
        let contacts = e.state().unwrap().contacts;
        Step {
            force,
            torque,
            contacts,
        }
    };
    let (a, b) = (step(a), step(b));
    let pairs = |s: &Step| s.contacts.iter().map(|c| (c.i, c.j)).collect::<Vec<_>>();
    assert_eq!(pairs(&a), pairs(&b), "the engines hold other contacts");
    (a, b)
}

/// Assert that `text` holds every one of `parts`, naming the first it lacks.
#[track_caller]
pub fn assert_holds(text: &str, parts: &[&str]) {
    for part in parts {
        assert!(text.contains(part), "expected {part:?} in:\n{text}");
    }
}

pub fn physics(friction: f64, damping: f64, dt: f64) -> Physics {
    Physics {
        law: ContactLaw::linear(1.0e6, 1.0e6, friction),
        density: 2650.0,
        damping,
        dt,
        skin: 1.0e-4,
        fire: None,
        check_every: 20,
    }
}

/// A state from real positions (m) in a cubic cell of side `l`.
pub fn state(l: f64, x: &[[f64; 3]], v: &[[f64; 3]], r: &[f64]) -> State {
    State {
        cell: Cell { length: [l; 3] },
        radius: r.to_vec(),
        pos: x.iter().map(|p| p.map(|c| Cell::wrap(c / l))).collect(),
        vel: v.to_vec(),
        omega: vec![[0.0; 3]; x.len()],
        contacts: Vec::new(),
    }
}

/// A random polydisperse gas: `n` spheres of radius 1.5–2.25 mm at random places in a cube of side
/// `l` (overlaps allowed, so `l` sets how dense), with random velocities up to `vmax`.
pub fn random_state(n: usize, l: f64, vmax: f64, seed: u64) -> State {
    let mut rng = SplitMix64::new(seed);
    let mut u = || rng.next_f64();
    let mut x = Vec::new();
    let mut v = Vec::new();
    let mut r = Vec::new();
    for _ in 0..n {
        x.push([u() * l, u() * l, u() * l]);
        v.push([
            (2.0 * u() - 1.0) * vmax,
            (2.0 * u() - 1.0) * vmax,
            (2.0 * u() - 1.0) * vmax,
        ]);
        r.push(1.5e-3 + 0.75e-3 * u());
    }
    state(l, &x, &v, &r)
}

/// Random non-overlapping spheres (rejection sampling): a granular gas that only collides later.
pub fn random_gas(n: usize, l: f64, vmax: f64, seed: u64) -> State {
    let mut rng = SplitMix64::new(seed);
    let mut x: Vec<[f64; 3]> = Vec::new();
    let mut v = Vec::new();
    let mut r: Vec<f64> = Vec::new();
    let cell = Cell { length: [l; 3] };
    while x.len() < n {
        let p = [rng.next_f64() * l, rng.next_f64() * l, rng.next_f64() * l];
        let rad = 1.5e-3 + 0.75e-3 * rng.next_f64();
        let s = p.map(|c| c / l);
        let free = x.iter().zip(&r).all(|(q, &rq)| {
            let (_, d) = cell.branch(&q.map(|c| c / l), &s);
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() > rad + rq
        });
        if free {
            x.push(p);
            r.push(rad);
            v.push([0.0; 3].map(|_: f64| (2.0 * rng.next_f64() - 1.0) * vmax));
        }
    }
    state(l, &x, &v, &r)
}

/// The committed 1000-sphere sample (tests/data/README.md says how it was made).
pub fn sample1000() -> triax::sample::SampleFile {
    triax::sample::load(std::path::Path::new(cli::SAMPLE1000)).expect("tests/data/sample1000.bin")
}

pub fn cpu(state: &State, phys: Physics) -> CpuEngine {
    CpuEngine::new(state, phys, 1).expect("engine")
}

/// `count` readings of `e`, one every 50 steps: (total energy, kinetic energy, contacts, sliding
/// contacts).
pub fn energy_readings(e: &mut CpuEngine, count: usize) -> Vec<(f64, f64, u64, u64)> {
    (0..count)
        .map(|_| {
            e.advance(50, [0.0; 3]).unwrap();
            let s = e.sums().unwrap();
            let total = s.kinetic_energy + s.elastic_energy;
            (total, s.kinetic_energy, s.n_contacts, s.n_sliding)
        })
        .collect()
}

/// The spinning ring of [`ring`] read by [`energy_readings`] stayed closed and stuck, and its
/// total energy within 1 % of its first kinetic energy (translation and spin: what the tangential
/// springs exchange): (largest change of the total, first kinetic energy) (J).
pub fn assert_ring_sticks_and_keeps_energy(r: &[(f64, f64, u64, u64)]) -> (f64, f64) {
    assert!(
        r.iter().all(|&(_, _, c, sl)| c == 4 && sl == 0),
        "the ring must stay closed and stick"
    );
    let (e0, kinetic0) = (r[0].0, r[0].1);
    let drift = r.iter().map(|&(e, ..)| (e - e0).abs()).fold(0.0, f64::max);
    eprintln!("energy {e0:e} J, kinetic {kinetic0:e} J, largest change {drift:e} J");
    assert!(
        drift < 1e-2 * kinetic0,
        "energy drift {:e} of the kinetic energy",
        drift / kinetic0
    );
    (drift, kinetic0)
}

pub fn mass(phys: &Physics, r: f64) -> f64 {
    phys.body(r).mass
}

/// One shear run alone: `protocol::shear` with a batch of one.
pub fn shear_one<'a>(
    cfg: &'a triax::config::Config,
    spec: &triax::engine::EngineSpec,
    start: triax::protocol::ShearStart<'a>,
    path: triax::records::StressPath,
    outputs: triax::protocol::ShearOutputs<'a>,
) -> anyhow::Result<triax::protocol::ShearResult> {
    let run = triax::protocol::ShearRun::new(cfg, start, path, outputs);
    Ok(triax::protocol::shear(spec, vec![run], &|_| {})?.remove(0))
}

/// Outputs that go nowhere.
pub fn no_outputs<'a>() -> triax::protocol::ShearOutputs<'a> {
    triax::protocol::ShearOutputs::rows(Box::leak(Box::new(|_: &triax::records::Row| Ok(()))), None)
}

/// A preparation from the sparse grid, without checkpoints.
pub fn prepare_fresh(
    cfg: &triax::config::Config,
    spec: &triax::engine::EngineSpec,
    grid: &State,
) -> anyhow::Result<(State, triax::records::PrepareInfo)> {
    let start = triax::protocol::Start::Fresh(grid);
    triax::protocol::prepare(cfg, spec, start, None, &|_| {}, &|_| {})
}

/// Four spheres of `radius` on a ring along x (each touches its two neighbours, the last the
/// first through the periodic face) with overlap `delta`; alternate spheres move ±`v` along y
/// and all spin about z at `w` (as gears they would roll; spinning alike they rub), so every
/// contact's tangential spring is loaded by both.
pub fn ring(radius: f64, delta: f64, v: f64, w: f64) -> State {
    let d = 2.0 * radius - delta;
    let l = 4.0 * d;
    let x: Vec<[f64; 3]> = (0..4)
        .map(|i| [(i as f64 + 0.5) * d, 0.5 * l, 0.5 * l])
        .collect();
    let sign = |i: usize| if i.is_multiple_of(2) { 1.0 } else { -1.0 };
    let vel: Vec<[f64; 3]> = (0..4).map(|i| [0.0, sign(i) * v, 0.0]).collect();
    let mut s = state(l, &x, &vel, &[radius; 4]);
    s.omega = vec![[0.0, 0.0, w]; 4];
    s
}
