//! GPU engine against the f64 CPU reference on the same `State`. The adapter is TRIAX_ADAPTER
//! (default "llvmpipe"); without it the tests skip with a printed reason, except under CI (env CI set),
//! which installs lavapipe, where a missing adapter fails.
#![allow(clippy::needless_range_loop)]
#![cfg(feature = "gpu")]

mod batch;
mod canary;
mod dispatch;
mod lists;
mod parity;
mod precision;

#[path = "../common/mod.rs"]
mod common;

use common::gpu::{adapter_name, brute_pairs, lattice, test_adapter};
use common::one_step_of_each;
use triax::cell::Cell;
use triax::contact::ContactLaw;
use triax::engine::cpu::CpuEngine;
use triax::engine::gpu::GpuEngine;
use triax::engine::{ContactHistory, Engine, Physics, State, Sums, Want};
use triax::sample::SplitMix64;

/// The precision the GPU tests run in: TRIAX_GPU_PRECISION (the device script runs them in each),
/// else double-float.
fn precision() -> triax::engine::GpuPrecision {
    triax::engine::GpuPrecision::given_or_env(None).expect("TRIAX_GPU_PRECISION")
}

/// The GPU engine on the test adapter, or None (with the reason printed) when there is none.
fn gpu(state: &State, phys: Physics) -> Option<GpuEngine> {
    let name = test_adapter()?;
    Some(
        GpuEngine::with_precision(state, phys, Some(&name), precision())
            .expect("opening the GPU engine"),
    )
}

/// The tests' physics: the paper's law with friction `friction`, 5 % body damping, dt 1 µs.
fn physics(friction: f64) -> Physics {
    let mut p = common::physics(friction, 0.05, 1.0e-6);
    p.skin = 1.5e-4;
    p
}

fn randomise_motion(s: &mut State, v: f64, w: f64, seed: u64) {
    let mut rng = SplitMix64::new(seed);
    let mut r = |a: f64| a * (2.0 * rng.next_f64() - 1.0);
    for p in 0..s.len() {
        s.vel[p] = [r(v), r(v), r(v)];
        s.omega[p] = [r(w), r(w), r(w)];
    }
}

/// A random gas: 512 spheres at arbitrary positions, many pairs near the cutoff in every direction
/// and across the periodic boundary.
fn scattered_gas() -> State {
    let mut gas = lattice(8, 5.0e-3, (1.5e-3, 2.25e-3), 0.0, 3);
    let mut rng = SplitMix64::new(4);
    for p in gas.pos.iter_mut() {
        *p = [rng.next_f64(), rng.next_f64(), rng.next_f64()];
    }
    gas
}

/// Open contacts for every overlapping pair, with tangential springs of random direction and up to
/// `frac` of μ·kn·δ in magnitude (above 1 some start past the Coulomb cap).
fn with_history(s: &mut State, kn: f64, mu: f64, frac: f64, seed: u64) {
    let mut rng = SplitMix64::new(seed);
    s.contacts = brute_pairs(s, 0.0)
        .into_iter()
        .map(|[i, j]| {
            let (_, dx) = s.cell.branch(&s.pos[i as usize], &s.pos[j as usize]);
            let d = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt();
            let n = dx.map(|x| x / d);
            let fn_mag = kn * (s.radius[i as usize] + s.radius[j as usize] - d);
            let mut t = [
                rng.next_f64() - 0.5,
                rng.next_f64() - 0.5,
                rng.next_f64() - 0.5,
            ];
            let tn = t[0] * n[0] + t[1] * n[1] + t[2] * n[2];
            t = [t[0] - tn * n[0], t[1] - tn * n[1], t[2] - tn * n[2]];
            let tm = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
            let mag = frac * rng.next_f64() * mu * fn_mag;
            ContactHistory {
                i,
                j,
                ft: t.map(|x| x / tm * mag),
                fr: [0.0; 3],
            }
        })
        .collect();
}

/// The dense packing the list and force tests load: 1000 spheres (lattice seed `seed`), moving
/// at up to `v` (m/s) and spinning at up to `w` (rad/s) (seed + 1), with a spring in every contact
/// of up to 1.3 μ·fn, some past the Coulomb cap (seed + 2).
fn loaded_lattice(phys: &Physics, v: f64, w: f64, seed: u64) -> State {
    let mut s = lattice(10, 4.0e-3, (1.7e-3, 2.2e-3), 0.2, seed);
    randomise_motion(&mut s, v, w, seed + 1);
    let kn = phys.law.reference_stiffness(1.0).0;
    with_history(&mut s, kn, phys.law.friction, 1.3, seed + 2);
    s
}

/// Eight free spheres with dyadic velocities, undamped, under the paper's strain increment
/// (2e-7 a step, on three axes): the state, the physics, the rates and 1e5 steps, whose positions
/// must follow the f64 map to the position resolution although each step's increments are far
/// below an f32 position's resolution.
fn free_spheres_under_the_paper_strain() -> (State, Physics, [f64; 3], u32) {
    let mut phys = physics(0.0);
    phys.damping = 0.0;
    let mut s = lattice(2, 0.035, (1.0e-3, 1.0e-3), 0.5, 31);
    let mut rng = SplitMix64::new(32);
    for v in s.vel.iter_mut() {
        // Dyadic speeds are exact in f32 and f64 alike, so both engines move by the same amounts.
        *v = [0; 3].map(|_| ((rng.below(64) as f64) - 32.0) / 32768.0);
    }
    let l = s.cell.length[0];
    let rate = [
        -2.0e-7 * l / phys.dt,
        1.0e-7 * l / phys.dt,
        0.5e-7 * l / phys.dt,
    ];
    (s, phys, rate, 100_000)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn run_sums(e: &mut dyn Engine, intervals: u32, rate: [f64; 3]) -> Vec<Sums> {
    (0..intervals)
        .map(|_| {
            e.advance(10, rate).unwrap();
            e.sums().unwrap()
        })
        .collect()
}

fn stress_trace(s: &Sums) -> f64 {
    s.force_branch[0][0] + s.force_branch[1][1] + s.force_branch[2][2]
}

/// Sums, bit for bit (Debug prints every f64 so that it reads back exactly).
fn bits(s: &Sums) -> String {
    format!("{s:?}")
}
