//! The test protocol end to end on small samples: isotropic compression, the servo, CTC and PSC
//! invariants, measurements, sample files and determinism. `tests/data/sample1000.bin` is a
//! 1000-sphere sample made by `triax prepare` with the paper's config (sample.particles = 1000).

use std::sync::OnceLock;
use triax::config::Config;
use triax::engine::{EngineSpec, State, Want};
use triax::protocol;
use triax::records::{self, PrepareInfo, Row, StressPath};
use triax::sample;

#[path = "../common/mod.rs"]
mod common;

mod batch;
mod prepare;
mod progress;
mod shear;

use common::cli::TempDir;
use common::sample1000;

fn quiet(_: &str) {}

fn small_config(particles: usize) -> Config {
    Config::from_toml("", &[format!("sample.particles={particles}")]).unwrap()
}

/// A 300-sphere sample prepared once per test binary.
fn prepared() -> &'static (State, PrepareInfo) {
    static P: OnceLock<(State, PrepareInfo)> = OnceLock::new();
    P.get_or_init(|| {
        let cfg = small_config(300);
        common::prepare_fresh(&cfg, &EngineSpec::cpu(2), &sample::generate(&cfg)).unwrap()
    })
}

/// The 300-sphere sample as a sample file made with `cfg` (so that a run of it with `cfg` runs
/// with `cfg` itself: `run::effective_config`).
fn prepared_file(cfg: &Config) -> sample::SampleFile {
    sample::SampleFile {
        state: prepared().0.clone(),
        config: cfg.clone(),
    }
}

fn shear(state: &State, path: StressPath, strain: f64, threads: usize) -> protocol::ShearResult {
    let cfg = Config::from_toml("", &[format!("shear.max_axial_strain={strain}")]).unwrap();
    let start = protocol::ShearStart::Fresh(state);
    common::shear_one(
        &cfg,
        &EngineSpec::cpu(threads),
        start,
        path,
        common::no_outputs(),
    )
    .unwrap()
}
