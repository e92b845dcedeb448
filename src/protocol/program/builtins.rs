//! The built-in programs (`program.builtin`), each a list of stages made from the `[program]`
//! parameters: what a user would write as `[[program.stage]]` tables (docs/programs.md).

use super::until::{Quantity, UntilSpec};
use crate::config::program::{Builtin, ProgramConfig, StageSpec};
use crate::config::Config;
use crate::stress_path::{Control, PathDefinition, StressPath};
use anyhow::{bail, Result};

/// The stages of built-in `b` with `p`'s parameters.
pub fn stages(b: Builtin, p: &ProgramConfig, cfg: &Config) -> Result<Vec<StageSpec>> {
    let p0 = cfg.shear.confining_pressure;
    Ok(match b {
        Builtin::K0 => {
            let strain = p.strain.unwrap_or(cfg.shear.max_axial_strain);
            use Control::*;
            vec![leg(
                axes(Compress, NoStrain, NoStrain),
                until(Quantity::Eps1, Some(strain), None),
            )]
        }
        Builtin::UnloadReload => {
            let q_ratio = p.q_ratio.unwrap_or(0.8);
            vec![
                preset(StressPath::Ctc, until(Quantity::Qp, Some(q_ratio), None)),
                preset(StressPath::Cte, until(Quantity::Q, None, Some(0.0))),
                preset(
                    StressPath::Ctc,
                    until(Quantity::Eps1, Some(cfg.shear.max_axial_strain), None),
                ),
            ]
        }
        Builtin::Cyclic => cyclic(p, p0)?,
        Builtin::Probes => {
            let (m, e) = super::probes::settings(p);
            if m == 0 || !(e > 0.0 && e < 0.01) {
                bail!(
                    "program.directions = {m} (≥ 1) and program.probe_strain = {e} (in (0, 0.01))"
                );
            }
            vec![preset(
                StressPath::Ctc,
                until(Quantity::Qp, Some(p.q_ratio.unwrap_or(0.5)), None),
            )]
        }
        Builtin::IsotropicLoop => {
            use Control::*;
            let (hi, lo) = (p.p_max.unwrap_or(2.0 * p0), p.p_min.unwrap_or(0.5 * p0));
            if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
                bail!("program.p_min = {lo} Pa is not below program.p_max = {hi} Pa");
            }
            let load = leg(
                axes(Compress, Compress, Compress),
                until(Quantity::P, Some(hi), None),
            );
            let unload = leg(
                axes(Extend, Extend, Extend),
                until(Quantity::P, None, Some(lo)),
            );
            vec![group(p.cycles.unwrap_or(1), vec![load, unload])]
        }
    })
}

/// Cycles of q between ±amplitude·p0: a first loading to +amplitude·p0, then `cycles` times
/// down to −amplitude·p0 and up again; drained along CTC/CTE, else at constant volume.
fn cyclic(p: &ProgramConfig, p0: f64) -> Result<Vec<StageSpec>> {
    use Control::*;
    let a = p.amplitude.unwrap_or(0.3);
    if !(a > 0.0 && a < 1.5) {
        bail!("program.amplitude = {a}: the q bounds ±amplitude·p0 need amplitude in (0, 1.5)");
    }
    let (compress, extend) = match p.drained.unwrap_or(true) {
        true => (
            axes(Compress, Confined, Confined),
            axes(Extend, Confined, Confined),
        ),
        false => (axes(Compress, Volume, Volume), axes(Extend, Volume, Volume)),
    };
    let up = || leg(compress, until(Quantity::Q, Some(a * p0), None));
    let down = leg(extend, until(Quantity::Q, None, Some(-a * p0)));
    Ok(vec![up(), group(p.cycles.unwrap_or(10), vec![down, up()])])
}

fn axes(x1: Control, x2: Control, x3: Control) -> PathDefinition {
    PathDefinition { x1, x2, x3 }
}

fn until(quantity: Quantity, above: Option<f64>, below: Option<f64>) -> UntilSpec {
    UntilSpec {
        quantity,
        above,
        below,
        past_peak: None,
    }
}

fn leg(axes: PathDefinition, until: UntilSpec) -> StageSpec {
    StageSpec {
        axes: Some(axes),
        until: Some(until),
        ..Default::default()
    }
}

fn preset(path: StressPath, until: UntilSpec) -> StageSpec {
    StageSpec {
        path: Some(path),
        until: Some(until),
        ..Default::default()
    }
}

fn group(repeat: u32, stage: Vec<StageSpec>) -> StageSpec {
    StageSpec {
        repeat: Some(repeat),
        stage,
        ..Default::default()
    }
}
