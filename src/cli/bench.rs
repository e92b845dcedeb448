//! `triax bench`: throughput of the shear phase on a dense frictional packing.

use super::common::{load_config, Common, ThreadCounts};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use triax::config::Config;
use triax::engine::EngineSpec;
use triax::run::log;
use triax::{bench, output, protocol, sample};

const EXAMPLES: &str = "Examples:
  triax bench --backend cpu --particles 8000 --steps 2000
  triax bench --backend gpu --sample out/paper/sample.bin --json out/bench.json";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct BenchArgs {
    /// Spheres; a multiple k³ of the base sample is used (tiling), the nearest at or above N.
    #[arg(long, default_value_t = 8000)]
    particles: usize,
    /// Steps timed, after 200 steps of warm-up.
    #[arg(long, default_value_t = 2000)]
    steps: u32,
    /// Dense sample file to start from (default: prepare one, quickly).
    #[arg(long)]
    sample: Option<PathBuf>,
    /// Start from a LAMMPS sphere data file instead (as in the side-by-side deck).
    #[arg(long)]
    lammps_data: Option<PathBuf>,
    /// Also write the result as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Copies of the sample stepped together: on the GPU in one engine (up to 8), in the
    /// same dispatches.
    #[arg(long, default_value_t = 1)]
    systems: usize,
    #[command(flatten)]
    common: Common<ThreadCounts>,
}

impl BenchArgs {
    /// The bench at each of the thread counts (and, for several, the scaling table).
    pub fn run(self) -> Result<()> {
        let common = &self.common;
        let cfg = load_config(None, &common.sets)?;
        let systems = self.systems;
        triax::memory::check_here(self.particles as u64 * systems.max(1) as u64)?;
        let counts = &common.threads.counts;
        let state = self.state(&cfg, counts[0])?;
        let phys = protocol::shear_physics(&cfg);
        let strain = cfg.shear.strain_per_step;
        let mut results = Vec::new();
        for spec in common.specs()? {
            let r = bench::run(&spec, &state, phys, strain, 200, self.steps, systems)?;
            print_result(&r);
            results.push(r);
        }
        if results.len() > 1 {
            for line in bench::scaling_table(&results) {
                println!("bench: {line}");
            }
        }
        match (&self.json, &results[..]) {
            (Some(j), [one]) => output::write_json(j, one)?,
            (Some(j), all) => output::write_json(j, &all)?,
            (None, _) => {}
        }
        Ok(())
    }

    /// The sample, tiled to at least `particles` spheres.
    fn state(&self, cfg: &Config, threads: usize) -> Result<triax::engine::State> {
        let base = if let Some(p) = &self.lammps_data {
            bench::read_lammps_data(p)?
        } else if let Some(p) = &self.sample {
            sample::load(p)?.state
        } else {
            self.prepared(cfg, threads)?
        };
        let k = ((self.particles as f64 / base.len() as f64).cbrt().ceil() as usize).max(1);
        let state = bench::tile(&base, k);
        if state.len() != self.particles {
            log(&format!(
                "bench: {} spheres ({}³ tiles of {})",
                state.len(),
                k,
                base.len()
            ));
        }
        Ok(state)
    }

    /// A dense sample prepared quickly (loose tolerances), at most 8000 spheres.
    fn prepared(&self, cfg: &Config, threads: usize) -> Result<triax::engine::State> {
        let mut cfg = cfg.clone();
        cfg.sample.particles = self.particles.min(8000);
        cfg.prepare.stages = vec![1.0];
        cfg.prepare.stress_tolerance = 0.05;
        cfg.prepare.unbalanced_tolerance = 0.02;
        log(&format!(
            "bench: preparing a dense {}-sphere sample (loose tolerances)",
            cfg.sample.particles
        ));
        let grid = sample::generate(&cfg);
        let start = protocol::Start::Fresh(&grid);
        Ok(protocol::prepare(&cfg, &EngineSpec::cpu(threads), start, None, &log, &|_| {})?.0)
    }
}

fn print_result(r: &bench::BenchResult) {
    println!(
        "bench: {} ({}), {} threads, {} systems ({} in one engine) of {} spheres, {} steps in {:.3} s: {:.3e} particle-steps/s, {:.1} steps/s, {:.0} engine bytes/particle, peak RSS {:.0} bytes/particle, {:.2} contacts/particle, {:.2} dispatches/step, {:.3} submits/step, {:.1} readback bytes/step, list checked every {} steps, {} replays",
        r.backend, r.device, r.threads, r.systems, r.systems_in_engine, r.particles, r.steps, r.seconds, r.particle_steps_per_second, r.steps_per_second,
        r.engine_bytes_per_particle, r.peak_rss_bytes as f64 / r.particles as f64, r.contacts_per_particle,
        r.dispatches_per_step, r.submits_per_step, r.readback_bytes_per_step, r.check_every, r.list_replays
    );
    if let Some(p) = &r.phases {
        println!("bench: {}", p.line());
        if r.threads > 1 {
            println!("bench: {}", p.team_line());
        }
    }
}
