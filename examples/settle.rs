//! Settle a saved sample at a fixed cell and watch its stress and unbalanced-force ratio: the
//! evidence, quoted in the README, that a frictionless 8000-sphere packing at 100 kPa is not at
//! rest (its pressure relaxes at a fixed volume).
//!
//! `cargo run --release --example settle -- SAMPLE [DAMPING] [STEPS]`, e.g.
//! `cargo run --release --example settle -- out/paper/sample.bin 0.05 200000`.

use anyhow::{Context, Result};
use triax::engine::EngineSpec;
use triax::{measure, protocol, sample};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .context("usage: settle SAMPLE [DAMPING] [STEPS]")?;
    let loaded = sample::load(std::path::Path::new(path))?;
    let mut cfg = loaded.config.clone();
    if let Some(d) = args.get(1) {
        cfg.material.damping = d.parse().context("DAMPING")?;
    }
    let steps: u64 = args
        .get(2)
        .map_or(Ok(200_000), |s| s.parse())
        .context("STEPS")?;
    cfg.validate()?;
    // Friction 0, as in the preparation that made the sample.
    let mut e = EngineSpec::cpu(0).create(&loaded.state, protocol::physics(&cfg, 0.0))?;
    let n = loaded.state.len();
    println!("step,s1_kpa,s2_kpa,s3_kpa,unbalanced,kinetic_energy,cn");
    let mut k = 0;
    while k < steps {
        e.advance(10_000, [0.0; 3])?;
        k += 10_000;
        let s = e.sums()?;
        let sig = measure::diag(&measure::stress(&s, &e.cell()));
        println!(
            "{k},{:.3},{:.3},{:.3},{:.3e},{:.3e},{:.3}",
            sig[0] / 1e3,
            sig[1] / 1e3,
            sig[2] / 1e3,
            measure::unbalanced(&s, n),
            s.kinetic_energy,
            measure::coordination(s.n_contacts, n)
        );
    }
    Ok(())
}
