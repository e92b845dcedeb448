//! Throughput benchmark of the shear phase on a dense frictional packing: particle-steps per second
//! and memory per particle, for any backend. Larger systems are periodic tilings of a prepared sample,
//! which are themselves valid dense periodic packings (contacts and all).

use crate::cell::Cell;
use crate::engine::{ContactHistory, EngineSpec, PhaseSplit, Physics, State};
use anyhow::{bail, Context, Result};
use std::path::Path;
use std::time::Instant;

/// Replicate a periodic sample `k` times along each axis.
pub fn tile(s: &State, k: usize) -> State {
    if k <= 1 {
        return s.clone();
    }
    let n = s.len();
    let mut out = State {
        cell: Cell {
            length: s.cell.length.map(|l| l * k as f64),
        },
        radius: Vec::with_capacity(n * k * k * k),
        pos: Vec::new(),
        vel: Vec::new(),
        omega: Vec::new(),
        contacts: Vec::new(),
    };
    let kf = k as f64;
    let mut offsets = Vec::new();
    for a in 0..k {
        for b in 0..k {
            for c in 0..k {
                offsets.push([a, b, c]);
            }
        }
    }
    for o in &offsets {
        for i in 0..n {
            out.radius.push(s.radius[i]);
            out.pos
                .push(std::array::from_fn(|d| (s.pos[i][d] + o[d] as f64) / kf));
            out.vel.push(s.vel[i]);
            out.omega.push(s.omega[i]);
        }
    }
    // A contact (i, j) of the base cell joins i in tile t with the image of j nearest to it.
    let tile_of = |o: [usize; 3]| (o[0] * k + o[1]) * k + o[2];
    for (t, o) in offsets.iter().enumerate() {
        for c in &s.contacts {
            let (si, sj) = (s.pos[c.i as usize], s.pos[c.j as usize]);
            let oj: [usize; 3] = std::array::from_fn(|d| {
                let shift = (sj[d] - si[d] - Cell::min_image(sj[d] - si[d])).round() as i64;
                ((o[d] as i64 - shift).rem_euclid(k as i64)) as usize
            });
            let (a, b) = ((t * n) as u32 + c.i, (tile_of(oj) * n) as u32 + c.j);
            let (i, j, ft) = if a < b {
                (a, b, c.ft)
            } else {
                (b, a, c.ft.map(|x| -x))
            };
            out.contacts.push(ContactHistory { i, j, ft });
        }
    }
    out.contacts.sort_by_key(|c| (c.i, c.j));
    out
}

/// Read a LAMMPS `atom_style sphere` data file (SI units: id type diameter density x y z), as in
/// the side-by-side benchmark deck, into a state at rest with no contact history.
pub fn read_lammps_data(path: &Path) -> Result<State> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lo = [0.0; 3];
    let mut len = [0.0; 3];
    let mut atoms: Vec<(u64, f64, [f64; 3])> = Vec::new();
    let mut in_atoms = false;
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.len() == 4 && w[2].ends_with("lo") {
            let k = match w[2] {
                "xlo" => 0,
                "ylo" => 1,
                _ => 2,
            };
            lo[k] = w[0].parse()?;
            len[k] = w[1].parse::<f64>()? - lo[k];
        } else if w.first() == Some(&"Atoms") {
            in_atoms = true;
        } else if in_atoms && w.len() >= 7 {
            let x: Vec<f64> = w[4..7]
                .iter()
                .map(|v| v.parse())
                .collect::<Result<_, _>>()?;
            atoms.push((
                w[0].parse()?,
                0.5 * w[2].parse::<f64>()?,
                [x[0], x[1], x[2]],
            ));
        } else if in_atoms && !w.is_empty() && w[0].parse::<u64>().is_err() {
            in_atoms = false;
        }
    }
    if atoms.is_empty() || len.iter().any(|&l| l <= 0.0) {
        bail!("{} has no box or no atoms", path.display());
    }
    atoms.sort_by_key(|a| a.0);
    let n = atoms.len();
    Ok(State {
        cell: Cell { length: len },
        radius: atoms.iter().map(|a| a.1).collect(),
        pos: atoms
            .iter()
            .map(|a| std::array::from_fn(|k| Cell::wrap((a.2[k] - lo[k]) / len[k])))
            .collect(),
        vel: vec![[0.0; 3]; n],
        omega: vec![[0.0; 3]; n],
        contacts: Vec::new(),
    })
}

#[derive(Debug, serde::Serialize)]
pub struct BenchResult {
    pub backend: String,
    pub device: String,
    pub threads: usize,
    /// Spheres per system.
    pub particles: usize,
    /// Systems stepped together (`engine::Batch`), each a copy of the sample, and how many
    /// shared one engine (all on the GPU, up to its limit; 1 on the CPU).
    pub systems: usize,
    pub systems_in_engine: usize,
    pub steps: u64,
    pub seconds: f64,
    /// Over all systems.
    pub particle_steps_per_second: f64,
    pub steps_per_second: f64,
    pub engine_bytes_per_particle: f64,
    pub peak_rss_bytes: u64,
    pub contacts_per_particle: f64,
    /// Counted by the engine over the timed steps (and the one readback after them): kernel
    /// dispatches, queue submissions and bytes read back, per step. Zero on the CPU engine.
    pub dispatches_per_step: f64,
    pub submits_per_step: f64,
    pub readback_bytes_per_step: f64,
    /// Neighbour-list guards that fired between decisions over the timed steps (`ListRule`).
    pub list_replays: u64,
    /// Steps between rebuild decisions (`run.rebuild_check_every`).
    pub check_every: u32,
    /// Where the timed steps went, from an engine that times its phases (the CPU engine).
    pub phases: Option<PhaseSplit>,
}

/// Peak resident memory of this process (Linux VmHWM), 0 where unknown.
pub fn peak_rss() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<u64>().ok())
            })
        })
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

/// Time `steps` steps of axial compression at `strain_per_step` (the other axes fixed) after
/// `warmup` steps, like the LAMMPS deck's `fix deform`, of `systems` copies of `state` stepped
/// together (`EngineSpec::create_batch`).
pub fn run(
    spec: &EngineSpec,
    state: &State,
    phys: Physics,
    strain_per_step: f64,
    warmup: u32,
    steps: u32,
    systems: usize,
) -> Result<BenchResult> {
    let copies = vec![state; systems.max(1)];
    let mut engine = spec.create_batch(&copies, phys)?;
    let rate = [-strain_per_step * state.cell.length[0] / phys.dt, 0.0, 0.0];
    engine.advance(warmup, &vec![[0.0; 3]; copies.len()])?;
    engine.sums(0)?;
    let before = engine.counters();
    let times_before = engine.phase_times();
    let start = Instant::now();
    engine.advance(steps, &vec![rate; copies.len()])?;
    let sums = engine.sums(0)?;
    let seconds = start.elapsed().as_secs_f64();
    let after = engine.counters();
    let phases = engine
        .phase_times()
        .zip(times_before)
        .map(|(a, b)| PhaseSplit::per_step(a.since(b), steps as u64));
    let per_step = |a: u64, b: u64| (a - b) as f64 / steps as f64;
    let info = engine.info();
    let n = state.len();
    Ok(BenchResult {
        backend: info.backend,
        device: info.device,
        threads: info.threads,
        particles: n,
        systems: copies.len(),
        systems_in_engine: engine.systems_in_engine(),
        steps: steps as u64,
        seconds,
        particle_steps_per_second: (copies.len() * n) as f64 * steps as f64 / seconds,
        steps_per_second: steps as f64 / seconds,
        engine_bytes_per_particle: engine.bytes_per_particle(),
        peak_rss_bytes: peak_rss(),
        contacts_per_particle: sums.n_contacts as f64 / n as f64,
        dispatches_per_step: per_step(after.dispatches, before.dispatches),
        submits_per_step: per_step(after.submits, before.submits),
        readback_bytes_per_step: per_step(after.readback_bytes, before.readback_bytes),
        list_replays: after.replays - before.replays,
        check_every: phys.check_every,
        phases,
    })
}
