//! Experiment: quench the grid to a void ratio, then FIRE at a fixed cell; print pressure,
//! unbalanced force and coordination as the packing relaxes.
//!
//! `cargo run --release --example jam -- E_QUENCH STEPS [--set key=value ...]`

use anyhow::{Context, Result};
use triax::config::Config;
use triax::engine::{EngineSpec, Fire, Physics};
use triax::{measure, protocol, sample};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let eq: f64 = args.first().context("E_QUENCH")?.parse()?;
    let steps: u64 = args.get(1).context("STEPS")?.parse()?;
    let sets: Vec<String> = args[2..].to_vec();
    let cfg = Config::load(None, &sets)?;
    let p = &cfg.prepare;
    let state = sample::generate(&cfg);
    let n = state.len();
    let solid = state.solid_volume();
    let damped = Physics {
        damping: p.damping,
        ..protocol::physics(&cfg, 0.0)
    };
    let spec = EngineSpec::cpu(0);
    let mut e = spec.create(&state, damped)?;
    let mut k = 0u64;
    loop {
        let c = e.cell();
        if measure::void_ratio(&c, solid) <= eq {
            break;
        }
        let r = c.length.map(|l| -p.compression_rate * l / cfg.run.dt);
        e.advance(10, r)?;
        k += 10;
    }
    let s = e.sums()?;
    let sig = measure::diag(&measure::stress(&s, &e.cell()));
    println!(
        "quench {k} steps: e {:.4} p {:.2} kPa cn {:.3}",
        measure::void_ratio(&e.cell(), solid),
        measure::mean(sig) / 1e3,
        measure::coordination(s.n_contacts, n)
    );
    let st = e.state()?;
    let relax = Physics {
        damping: 0.0,
        fire: Some(Fire::default()),
        ..damped
    };
    let mut f = spec.create(&st, relax)?;
    let mut j = 0;
    while j < steps {
        f.advance(2000, [0.0; 3])?;
        j += 2000;
        let s = f.sums()?;
        let sig = measure::diag(&measure::stress(&s, &f.cell()));
        let u = measure::unbalanced(&s, n);
        println!(
            "{j}: p {:.3} kPa unb {:.2e} cn {:.3} ke {:.2e}",
            measure::mean(sig) / 1e3,
            u,
            measure::coordination(s.n_contacts, n),
            s.kinetic_energy
        );
        if u < 1e-4 {
            break;
        }
    }
    Ok(())
}
