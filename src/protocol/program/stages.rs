//! A program's stages: `[program]` expanded (groups repeated, built-ins made) to the list a run
//! goes through, each stage checked before any output (exit 2 with the reason).

use super::until::{Bound, Quantity, Until};
use crate::config::program::{ProgramConfig, StageSpec};
use crate::config::Config;
use crate::protocol::paths::Loading;
use crate::stress_path::{Control, PathDefinition, StressPath};
use anyhow::{bail, Context, Result};

/// The steps a program runs at most where `program.max_steps` does not say.
pub const MAX_STEPS: u64 = 10_000_000;

/// One stage of an expanded program.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// Counted from 1 over the expanded program (the series' `stage` column).
    pub index: u64,
    /// Where it comes from in the config (`program.stage.2.stage.1`).
    pub origin: String,
    pub path: StressPath,
    pub loading: Loading,
    pub until: Until,
    /// The pass of its group (counted from 1), None outside a group.
    pub cycle: Option<u32>,
}

/// The stages of `cfg`'s program (None: it has none), checked.
pub fn stages(cfg: &Config) -> Result<Option<Vec<Stage>>> {
    let Some(p) = &cfg.program else {
        return Ok(None);
    };
    let specs = match (p.builtin, p.stage.is_empty()) {
        (Some(b), false) => {
            bail!("program.builtin = \"{b}\" and [[program.stage]] tables: give one or the other")
        }
        (Some(b), true) => super::builtins::stages(b, p, cfg)?,
        (None, true) => bail!(
            "the program is empty: give [[program.stage]] tables (a path and an until each) or \
             program.builtin (one of: {})",
            names(crate::config::program::Builtin::ALL)
        ),
        (None, false) => p.stage.clone(),
    };
    let mut out = Vec::new();
    flatten(&specs, cfg, None, "program.stage", &mut out)?;
    Ok(Some(out))
}

fn names<T: std::fmt::Display>(all: &[T]) -> String {
    all.iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The steps the program runs at most.
pub fn max_steps(p: &ProgramConfig) -> u64 {
    p.max_steps.unwrap_or(MAX_STEPS)
}

/// Append the stages of `specs` (at config place `at`) to `out`, groups repeated.
fn flatten(
    specs: &[StageSpec],
    cfg: &Config,
    cycle: Option<u32>,
    at: &str,
    out: &mut Vec<Stage>,
) -> Result<()> {
    for (k, s) in specs.iter().enumerate() {
        let name = format!("{at}.{}", k + 1);
        match s.repeat {
            Some(n) => {
                check_group(s, n, &name)?;
                for c in 1..=n {
                    flatten(&s.stage, cfg, Some(c), &format!("{name}.stage"), out)?;
                }
            }
            None if !s.stage.is_empty() => {
                bail!("{name} has stages of its own but no repeat: say how many times (repeat = N)")
            }
            None => {
                let stage = leg(s, cfg, out.len() as u64 + 1, cycle, &name)
                    .with_context(|| name.clone())?;
                out.push(stage);
            }
        }
    }
    Ok(())
}

/// A group repeats stages and sets nothing of its own.
fn check_group(s: &StageSpec, n: u32, name: &str) -> Result<()> {
    if s.stage.is_empty() {
        bail!("{name}: repeat = {n} of nothing: give its stages as [[{name}.stage]] tables");
    }
    if n == 0 {
        bail!("{name}: repeat = 0 runs its stages no time: repeat is at least 1");
    }
    let own = StageSpec {
        repeat: None,
        stage: Vec::new(),
        ..s.clone()
    };
    if own != StageSpec::default() {
        bail!(
            "{name}: a group (repeat) takes its stages only; give path, until, … to each of them"
        );
    }
    Ok(())
}

/// The stage `s` (the `index`-th), its settings defaulting to `[shear]`'s.
fn leg(s: &StageSpec, cfg: &Config, index: u64, cycle: Option<u32>, name: &str) -> Result<Stage> {
    let sh = &cfg.shear;
    let path = match (s.path, s.axes) {
        (Some(p), _) => p,
        (None, Some(_)) => StressPath::Custom,
        (None, None) => bail!(
            "the stage names no path: give path (one of: {}) or axes",
            names(StressPath::ALL)
        ),
    };
    let b = s.b.or(sh.b);
    let axes = path.definition(s.axes, b)?;
    let confining = s.confining.unwrap_or(sh.confining_pressure);
    let loading = Loading {
        axes,
        rate: [s.rate.unwrap_or(sh.strain_per_step); 3],
        confining,
        b,
        held: s.stress.unwrap_or(confining),
    };
    if !(loading.rate[0] > 0.0 && loading.rate[0] <= 1e-4) {
        bail!(
            "rate = {} is outside (0, 1e-4] strain per step",
            loading.rate[0]
        );
    }
    for (key, v) in [("confining", confining), ("stress", loading.held)] {
        if !(v > 0.0 && v.is_finite()) {
            bail!("{key} = {v} Pa: a stress is a positive number");
        }
    }
    let Some(spec) = &s.until else {
        bail!("the stage has no until: say where it stops, e.g. until = {{ quantity = \"eps1\", above = 0.01 }}");
    };
    let until = spec.until()?;
    reachable(&axes, &until)?;
    Ok(Stage {
        index,
        origin: name.to_string(),
        path,
        loading,
        until,
        cycle,
    })
}

/// Refuse a stop the stage's path cannot reach: a quantity the path holds, a bound on the far
/// side of where a driven x1 takes it, or beyond what any state has.
fn reachable(axes: &PathDefinition, until: &Until) -> Result<()> {
    use Control::*;
    use Quantity::*;
    let (quantity, bound, value) = match *until {
        Until::End => return Ok(()),
        Until::PastPeak { quantity, by } => {
            if quantity == Steps || by.is_nan() || by <= 0.0 {
                bail!(
                    "until past_peak = {by} of {quantity}: a peak of a measured quantity, Δε1 > 0"
                );
            }
            return Ok(());
        }
        Until::Reach {
            quantity,
            bound,
            value,
        } => (quantity, bound, value),
    };
    let ctl = axes.controls();
    let holds = match quantity {
        P => axes.holds_mean(),
        Epsv => axes.holds_volume() || ctl.iter().all(|&c| c == NoStrain),
        S1 | S2 | S3 => matches!(ctl[quantity as usize - S1 as usize], Confined | Held),
        _ => false,
    };
    if holds {
        bail!(
            "until {quantity}: the path (x1 {}, x2 {}, x3 {}) holds {quantity}, so it never moves to {value}",
            ctl[0], ctl[1], ctl[2]
        );
    }
    let lateral_free = ctl[1..].iter().all(|c| !matches!(c, Compress | Extend));
    let rises = match ctl[0] {
        Compress if lateral_free => Some(true),
        Extend if lateral_free => Some(false),
        Compress => (quantity == Eps1).then_some(true),
        Extend => (quantity == Eps1).then_some(false),
        _ => None,
    };
    let monotone = matches!(quantity, Eps1 | Q | Qp | Ratio | S1);
    let away = match (rises, bound) {
        (Some(true), Bound::Below) | (Some(false), Bound::Above) => monotone,
        _ => false,
    };
    if away {
        let drive = if rises == Some(true) {
            "compresses"
        } else {
            "extends"
        };
        bail!(
            "until {quantity} {} {value}: the stage {drive} x1, which takes {quantity} the other \
             way; a stage that unloads extends x1 (path cte, or x1 = \"extend\")",
            if bound == Bound::Below {
                "below"
            } else {
                "above"
            }
        );
    }
    beyond(quantity, bound, value)
}

/// Refuse a bound no state of a granular packing reaches.
fn beyond(quantity: Quantity, bound: Bound, value: f64) -> Result<()> {
    use Quantity::*;
    let beyond = match (quantity, bound) {
        (Qp, Bound::Above) => value >= 3.0,
        (Qp, Bound::Below) => value <= -1.5,
        (Quantity::B, Bound::Above) => value > 1.0,
        (Quantity::B, Bound::Below) => value < 0.0,
        (Ratio | P | Epsq, Bound::Below) => value < 0.0,
        (Steps, Bound::Below) => true,
        _ => false,
    };
    if beyond {
        bail!(
            "until {quantity} {} {value}: no state of a granular packing gets there (q/p in \
             (−1.5, 3), b in [0, 1], p, σ1/σ3 and εq ≥ 0; steps count up)",
            if bound == Bound::Below {
                "below"
            } else {
                "above"
            }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expand(text: &str) -> Result<Vec<Stage>> {
        let cfg: Config = toml::from_str(text)?;
        Ok(stages(&cfg)?.expect("a program"))
    }

    #[test]
    fn groups_repeat_their_stages_and_number_them_through() {
        let st = expand(
            "[program]\nbuiltin = \"cyclic\"\ncycles = 3\ndrained = false\namplitude = 0.2\n",
        )
        .unwrap();
        assert_eq!(st.len(), 1 + 2 * 3);
        assert!(st.iter().enumerate().all(|(k, s)| s.index == k as u64 + 1));
        assert_eq!(st[0].cycle, None);
        assert_eq!(st[1].origin, "program.stage.2.stage.1");
        assert_eq!((st[5].cycle, st[6].cycle), (Some(3), Some(3)));
        let q = |s: &Stage| match s.until {
            Until::Reach { value, .. } => value,
            _ => panic!(),
        };
        assert_eq!((q(&st[1]), q(&st[2])), (-20e3, 20e3));
        assert!(st[1].loading.axes.holds_volume());
        // A stage's own settings over `[shear]`'s.
        let st = expand(
            "[[program.stage]]\npath = \"ctc\"\nrate = 1e-7\nconfining = 5e4\n\
             until = { quantity = \"steps\", above = 100 }\n",
        )
        .unwrap();
        assert_eq!(
            (st[0].loading.rate, st[0].loading.confining),
            ([1e-7; 3], 5e4)
        );
        assert_eq!(st[0].loading.held, 5e4);
    }

    #[test]
    fn stops_a_stage_cannot_reach_are_refused_with_the_reason() {
        let refused = |stage: &str, says: &str| {
            let text = format!("[[program.stage]]\n{stage}\n");
            let e = format!("{:#}", expand(&text).unwrap_err());
            assert!(e.contains(says), "{stage}: {e}");
        };
        let u = |path: &str, q: &str, bound: &str, v: f64| {
            format!("path = \"{path}\"\nuntil = {{ quantity = \"{q}\", {bound} = {v} }}")
        };
        refused(
            &u("ctc", "eps1", "below", -0.01),
            "takes eps1 the other way",
        );
        refused(&u("cte", "q/p", "above", 0.5), "takes q/p the other way");
        refused(&u("cv", "epsv", "above", 0.01), "holds epsv");
        refused(&u("ctc", "s3", "above", 2e5), "holds s3");
        refused(&u("ctc", "b", "above", 1.5), "no state");
        refused(&u("ctc", "steps", "below", 5.0), "no state");
        refused(&u("ctc", "q", "past_peak", 0.0), "Δε1 > 0");
        refused(
            "path = \"ctc\"\nrate = 1.0\nuntil = { quantity = \"eps1\", above = 0.01 }",
            "rate",
        );
        refused(
            "until = { quantity = \"eps1\", above = 0.01 }",
            "names no path",
        );
        refused(
            "repeat = 2\npath = \"ctc\"\n[[program.stage.stage]]\npath = \"ctc\"\nuntil = { quantity = \"eps1\", above = 0.01 }",
            "takes its stages only",
        );
        // Reachable: εv either way on CTC (contraction, then dilation), q falling on CTE.
        assert!(expand(&format!(
            "[[program.stage]]\n{}",
            u("ctc", "epsv", "below", -0.01)
        ))
        .is_ok());
        assert!(expand(&format!(
            "[[program.stage]]\n{}",
            u("cte", "q", "below", 0.0)
        ))
        .is_ok());
    }
}
