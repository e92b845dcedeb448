//! Strain probes (`program.builtin = "probes"`): from one state, `program.directions` strain
//! increments of magnitude `program.probe_strain` in the Rendulic plane (ε1 along cos θ, √2·ε3
//! along sin θ, ε2 = ε3), each a session of its own from that same state; their stress
//! increments are the response envelope.

use crate::config::Config;
use crate::engine::{EngineSpec, State};
use crate::protocol::paths::Loading;
use crate::protocol::program::{Bound, Quantity, Until};
use crate::protocol::{Session, ShearOutputs, ShearRun, ShearStart};
use crate::records::{ProbeSummary, Row, StressPath};
use crate::stress_path::{Control, PathDefinition};
use anyhow::Result;

/// A `probes` program's directions and strain per probe: `program.directions` (default 8) and
/// `program.probe_strain` (default 1e-4).
pub fn settings(p: &crate::config::program::ProgramConfig) -> (u32, f64) {
    (p.directions.unwrap_or(8), p.probe_strain.unwrap_or(1e-4))
}

/// The response of `state` to `directions` strain probes of `strain` (–) each, at
/// `shear.strain_per_step` along the probe.
pub fn probes(
    spec: &EngineSpec,
    cfg: &Config,
    state: &State,
    (directions, strain): (u32, f64),
    log: &dyn Fn(&str),
) -> Result<Vec<ProbeSummary>> {
    let rate = cfg.shear.strain_per_step;
    let steps = (strain / rate).round();
    let mut out = Vec::new();
    for k in 0..directions {
        let theta = 2.0 * std::f64::consts::PI * k as f64 / directions as f64;
        let d = [
            theta.cos(),
            theta.sin() / 2f64.sqrt(),
            theta.sin() / 2f64.sqrt(),
        ];
        let ctl = d.map(|x| {
            if x < 0.0 {
                Control::Extend
            } else {
                Control::Compress
            }
        });
        let loading = Loading {
            axes: PathDefinition {
                x1: ctl[0],
                x2: ctl[1],
                x3: ctl[2],
            },
            rate: d.map(|x| x.abs() * rate),
            confining: cfg.shear.confining_pressure,
            b: None,
            held: cfg.shear.confining_pressure,
        };
        let rows = probe(spec, cfg, state, loading, steps)?;
        let (a, z) = (&rows[0], &rows[rows.len() - 1]);
        out.push(ProbeSummary {
            direction_deg: theta.to_degrees(),
            deps1: z.eps1 - a.eps1,
            deps3: 0.5 * (z.eps2 + z.eps3 - a.eps2 - a.eps3),
            dsig1: z.s1 - a.s1,
            dsig3: 0.5 * (z.s2 + z.s3 - a.s2 - a.s3),
        });
    }
    log(&format!(
        "probes: {directions} directions of {strain:e} from one state"
    ));
    Ok(out)
}

/// The rows of one probe along `loading` from `state`, `steps` steps long.
fn probe(
    spec: &EngineSpec,
    cfg: &Config,
    state: &State,
    loading: Loading,
    steps: f64,
) -> Result<Vec<Row>> {
    let mut sink = |_: &Row| Ok(());
    let run = ShearRun {
        cfg,
        start: ShearStart::Fresh(state),
        path: StressPath::Custom,
        progress: &|_| {},
        outputs: ShearOutputs {
            sink: &mut sink,
            snapshots: None,
            checkpoint: None,
        },
    };
    let mut s = Session::open(spec, vec![run], &|_| {})?;
    s.set_end(u64::MAX);
    s.set_path(loading, 1);
    s.advance(&Until::Reach {
        quantity: Quantity::Steps,
        bound: Bound::Above,
        value: steps,
    })?;
    Ok(s.finish(&|_| {})?.remove(0).rows)
}
