//! What the GPU tests share: the test adapter, the engine spec on it, the states they build and
//! the measure of a GPU run's response against the CPU's.

use triax::cell::Cell;
use triax::engine::{Backend, EngineSpec, GpuPrecision, State};
use triax::records::Row;
use triax::sample::SplitMix64;

/// The adapter the GPU tests ask for: TRIAX_ADAPTER, default "llvmpipe".
pub fn adapter_name() -> String {
    std::env::var("TRIAX_ADAPTER")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "llvmpipe".into())
}

/// The test adapter's name, or None (with the reason printed) when there is none; under CI (env
/// CI set), which installs lavapipe, a missing adapter fails.
pub fn test_adapter() -> Option<String> {
    let name = adapter_name();
    let seen = triax::engine::gpu::list_adapters().unwrap_or_default();
    if !seen
        .iter()
        .any(|a| a.to_lowercase().contains(&name.to_lowercase()))
    {
        let why = format!("no GPU adapter named like {name:?} (adapters seen: {seen:?})");
        if std::env::var_os("CI").is_some() {
            panic!("{why}; CI must provide one (install mesa-vulkan-drivers for lavapipe)");
        }
        eprintln!("skipping GPU test: {why}");
        return None;
    }
    Some(name)
}

/// The GPU engine on `adapter` in `gpu_precision`, all cores for anything on the CPU.
pub fn gpu_spec(adapter: &str, gpu_precision: GpuPrecision) -> EngineSpec {
    EngineSpec {
        backend: Backend::Gpu,
        threads: 0,
        adapter: Some(adapter.to_string()),
        gpu_precision,
    }
}

/// A jittered simple-cubic packing with polydisperse radii: `side`³ spheres `spacing` apart.
pub fn lattice(side: usize, spacing: f64, radii: (f64, f64), jitter: f64, seed: u64) -> State {
    let mut rng = SplitMix64::new(seed);
    let n = side * side * side;
    let length = side as f64 * spacing;
    let mut pos = Vec::with_capacity(n);
    for p in 0..n {
        let g = [p / (side * side), (p / side) % side, p % side];
        pos.push(
            g.map(|g| Cell::wrap((g as f64 + 0.5 + jitter * (rng.next_f64() - 0.5)) / side as f64)),
        );
    }
    State {
        cell: Cell {
            length: [length; 3],
        },
        radius: (0..n)
            .map(|_| radii.0 + (radii.1 - radii.0) * rng.next_f64())
            .collect(),
        pos,
        vel: vec![[0.0; 3]; n],
        omega: vec![[0.0; 3]; n],
        contacts: Vec::new(),
    }
}

/// Every pair i < j closer than r_i + r_j + `extra`, by brute force in f64 with the CPU engine's
/// expression (what its cell list finds).
pub fn brute_pairs(s: &State, extra: f64) -> Vec<[u32; 2]> {
    let mut out = Vec::new();
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            let (_, dx) = s.cell.branch(&s.pos[i], &s.pos[j]);
            let rc = s.radius[i] + s.radius[j] + extra;
            if dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2] < rc * rc {
                out.push([i as u32, j as u32]);
            }
        }
    }
    out
}

/// Root mean square of `a`.
pub fn rms(a: &[f64]) -> f64 {
    (a.iter().map(|x| x * x).sum::<f64>() / a.len() as f64).sqrt()
}

/// How far the GPU run's response `g` is from the CPU run's `c` (the same rows): the RMS of the
/// relative σ1/σ3 differences (past the first row) and the RMS of the εv differences as a
/// fraction of the CPU's εv range.
pub fn response_differences(g: &[Row], c: &[Row]) -> (f64, f64) {
    assert_eq!(g.len(), c.len(), "the runs have the same rows");
    let ratio: Vec<f64> = g
        .iter()
        .zip(c)
        .skip(1)
        .map(|(g, c)| g.ratio / c.ratio - 1.0)
        .collect();
    let ev: Vec<f64> = g.iter().zip(c).map(|(g, c)| g.epsv - c.epsv).collect();
    let range = c.iter().map(|r| r.epsv).fold(f64::MIN, f64::max)
        - c.iter().map(|r| r.epsv).fold(f64::MAX, f64::min);
    (rms(&ratio), rms(&ev) / range)
}
