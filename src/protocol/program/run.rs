//! Running a program: one shear session driven stage by stage, and the summary's stage sections.

use super::stages::{max_steps, stages, Stage};
use super::until::{Quantity, Until};
use crate::config::program::Builtin;
use crate::config::Config;
use crate::engine::EngineSpec;
use crate::error::{Class, ResultExt};
use crate::measure::Invariants;
use crate::protocol::paths::Loading;
use crate::protocol::{Session, ShearResult, ShearRun, ShearStart};
use crate::records::{Row, StageMark, StageSummary, StressPath};
use crate::stress_path::Control;
use anyhow::Result;

/// The path and the loading a run of `cfg` along `path` starts with: a program's first stage
/// (its path is the run's), else `path` with `[shear]`'s settings.
pub fn first_loading(cfg: &Config, path: StressPath) -> Result<(StressPath, Loading)> {
    match stages(cfg).class(Class::BadInput)? {
        Some(st) => Ok((st[0].path, st[0].loading)),
        None => {
            let sh = &cfg.shear;
            Ok((path, Loading::of(sh, path.definition(sh.path, sh.b)?)))
        }
    }
}

/// Whether a run of `cfg` along `path` has an axis the servo holds at a stress (`confined`,
/// `mean`, `b`, `held`) in any of its stages: where none has, there is no servo deviation to
/// measure.
pub fn holds_a_stress(cfg: &Config, path: StressPath) -> bool {
    let stressed = |axes: crate::stress_path::PathDefinition| {
        axes.controls().into_iter().any(|c| {
            matches!(
                c,
                Control::Confined | Control::Mean | Control::B | Control::Held
            )
        })
    };
    match stages(cfg) {
        Ok(Some(st)) => st.iter().any(|s| stressed(s.loading.axes)),
        _ => {
            let sh = &cfg.shear;
            path.definition(sh.path, sh.b).is_ok_and(stressed)
        }
    }
}

/// What a run of `cfg` along `path` is called wherever it is named for a user (its progress,
/// notes, finished line): a built-in program by its name (`program k0`), a program of stages by
/// their number (groups repeated), else its path (`custom` for a `[shear.path]` table). A program
/// named by its first stage's path would hide what ran.
pub fn run_name(cfg: &Config, path: StressPath) -> String {
    let Some(p) = &cfg.program else {
        return path.name().to_string();
    };
    if let Some(b) = p.builtin {
        return format!("program {b}");
    }
    let n = stages(cfg)
        .ok()
        .flatten()
        .map_or(p.stage.len(), |s| s.len());
    match n {
        1 => "program (1 stage)".to_string(),
        n => format!("program ({n} stages)"),
    }
}

/// Run the program of `cfg` (the config of the one run of `runs`) stage by stage: from its
/// first stage, or from the stage its checkpoint was written in. Its result's summary has a
/// section per stage. A `probes` program checkpoints its stages' end (the shared state) and runs
/// its probes as branches in the run's directory, that of its checkpoint (`probes::probes`);
/// resumed from that state, it runs no stage again.
pub fn run_program(
    spec: &EngineSpec,
    runs: Vec<ShearRun<'_>>,
    log: &dyn Fn(&str),
) -> Result<Vec<ShearResult>> {
    let cfg = runs[0].cfg;
    let list = stages(cfg).class(Class::BadInput)?.unwrap_or_default();
    if runs.len() != 1 || list.is_empty() {
        return Err(anyhow::anyhow!(
            "a program runs alone, one run of its stages (got {} runs)",
            runs.len()
        ))
        .class(Class::BadInput);
    }
    let limit = max_steps(cfg.program.as_ref().expect("a program"));
    let probing = cfg.program.as_ref().and_then(|p| p.builtin) == Some(Builtin::Probes);
    // A run with a checkpoint runs its probes as branches in its directory.
    let run_dir = runs[0].outputs.checkpoint.and_then(std::path::Path::parent);
    // Resumed from its shared state: its stages are done, its probes branch from it.
    let shared = match &runs[0].start {
        ShearStart::Resume(r) if r.1.mark.done => Some(r.0.clone()),
        _ => None,
    };
    let mut session = Session::open(spec, runs, log)?;
    session.set_end(limit);
    session.set_strain_limit(cfg.shear.max_axial_strain);
    if shared.is_none() {
        let from = session.stage(0).stage.max(1) as usize;
        for st in list.iter().skip(from - 1) {
            session.set_path(st.loading, st.index);
            session.advance(&st.until)?;
            if session.ended() || session.at_strain_limit() {
                break;
            }
        }
    }
    let probed = match &cfg.program {
        Some(p) if probing && !session.at_strain_limit() => {
            let state = match shared {
                Some(s) => s,
                None => {
                    let s = session.state(0)?;
                    session.checkpoint_done(0, &s)?;
                    s
                }
            };
            let settings = super::probes::settings(p);
            super::probes::probes(spec, cfg, &state, settings, run_dir, log)?
        }
        _ => Vec::new(),
    };
    let mut results = session.finish(log)?;
    let r = &mut results[0];
    r.summary.probes = probed;
    r.summary.stages = summaries(&list, &r.rows, (limit, cfg.shear.max_axial_strain));
    Ok(results)
}

/// The stage sections of a program's summary, from its rows (each labelled with its stage):
/// a stage's first row is the one it began at, the previous stage's last. `limits`: the
/// program's steps and |ε1| at most.
pub fn summaries(list: &[Stage], rows: &[Row], limits: (u64, f64)) -> Vec<StageSummary> {
    let mut out = Vec::new();
    let mut start = 0usize;
    for st in list {
        let own: Vec<usize> = (0..rows.len())
            .filter(|&k| rows[k].stage == st.index)
            .collect();
        let Some(&last) = own.last() else {
            break;
        };
        let first = if st.index == 1 { 0 } else { start };
        let span = &rows[first..=last];
        let stopped = if met(&st.until, span, st.index) {
            "until met"
        } else if rows[last].step >= limits.0 {
            "program.max_steps reached"
        } else if rows[last].eps1.abs() >= limits.1 {
            "shear.max_axial_strain reached"
        } else {
            "not reached"
        };
        let c = st.loading.axes.controls();
        let (a, z) = (&rows[first], &rows[last]);
        let mark = StageMark::begin(st.index, a.step);
        let q = |r: &Row| Quantity::Q.at(r, &mark);
        let eq = |r: &Row| Quantity::Epsq.at(r, &mark);
        let k0 = c[1..].iter().all(|&x| x == Control::NoStrain);
        out.push(StageSummary {
            stage: st.index,
            origin: st.origin.clone(),
            cycle: st.cycle,
            path: st.path,
            axes: format!("x1 {}, x2 {}, x3 {}", c[0], c[1], c[2]),
            until: st.until.to_string(),
            stopped: stopped.to_string(),
            rows: span.len(),
            start_step: rows[first].step,
            end_step: rows[last].step,
            end: Invariants::of_row(z),
            secant_modulus: (q(z) - q(a)) / (z.eps1 - a.eps1),
            shear_modulus: (q(z) - q(a)) / (3.0 * (eq(z) - eq(a))),
            k0: k0.then(|| 0.5 * (z.s2 + z.s3) / z.s1),
        });
        start = last;
    }
    out
}

/// Whether `until` is met at the last of `span`, the rows of stage `stage` after its first (the
/// one it began at), as the run tested them.
fn met(until: &Until, span: &[Row], stage: u64) -> bool {
    let mut mark = StageMark::begin(stage, span[0].step);
    let tested = if stage == 1 { span } else { &span[1..] };
    let mut hit = false;
    for r in tested {
        hit = until.met(r, &mut mark);
    }
    hit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_is_named_by_its_program_else_its_path() {
        let cfg = |toml: &str| Config::from_toml(toml, &[]).unwrap();
        for (toml, path, name) in [
            ("[program]\nbuiltin = \"k0\"\n", StressPath::Custom, "program k0"),
            (
                "[program]\nbuiltin = \"unload-reload\"\n",
                StressPath::Ctc,
                "program unload-reload",
            ),
            // Stages counted as they run: a group of two, twice.
            (
                "[[program.stage]]\nrepeat = 2\n[[program.stage.stage]]\npath = \"ctc\"\n\
                 until = { quantity = \"q/p\", above = 0.5 }\n[[program.stage.stage]]\n\
                 path = \"cte\"\nuntil = { quantity = \"q\", below = 0.0 }\n",
                StressPath::Ctc,
                "program (4 stages)",
            ),
            (
                "[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"eps1\", above = 0.01 }\n",
                StressPath::Ctc,
                "program (1 stage)",
            ),
            (
                "[shear.path]\nx1 = \"compress\"\nx2 = \"zero-strain\"\nx3 = \"zero-strain\"\n",
                StressPath::Custom,
                "custom",
            ),
            ("", StressPath::Psc, "psc"),
        ] {
            assert_eq!(run_name(&cfg(toml), path), name, "{toml}");
        }
    }
}
