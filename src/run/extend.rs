//! `triax shear --extend`: a finished shear goes on to a larger `shear.max_axial_strain` from
//! the state it kept at its end (`records::END_CHECKPOINT_FILE`), its series appended and its
//! summary made again from the whole series.
//!
//! Why that is the run made straight to the larger strain: nothing of a shear before its end
//! depends on `shear.max_axial_strain` but the end itself (its rows, servo intervals and restart
//! boundaries are fixed in steps; the progress bar's fraction is no output), and its end state is
//! the checkpoint the longer run writes at the restart boundary there, which `--resume` goes on
//! from bit for bit. An end that is no restart boundary (`protocol::RESTART_EVERY` steps) is one
//! for the extension only (the engine reopened, the servo's readback pipeline restarted): its
//! rows after the end differ from the straight run's in their last digits, which is said.

use super::log;
use crate::checkpoint::{self, Checkpoint};
use crate::config::Config;
use crate::earlier::{Earlier, Found, Resume};
use crate::engine::State;
use crate::error::{Class, ResultExt};
use crate::records::{self, Extension, Identity, ShearProgress};
use anyhow::{anyhow, Result};
use std::path::Path;

/// The one key an extension changes.
const KEY: &str = "shear.max_axial_strain";

/// A finished run going on: what it becomes and the end state it goes on from.
pub struct Extended {
    /// The run's identity with this run's config and the extension recorded.
    pub identity: Identity,
    end: Checkpoint,
}

/// What `--extend` (`Resume::Extend`) makes of the run in `out` (`found`) for a run of identity
/// `new` with the effective config `cfg`: Some where the run there goes on from its end; None
/// where `earlier::decide` decides (the same run, kept or continued; another run, refused naming
/// its keys). Without `--extend`, a run that differs only in a larger max strain is refused
/// with the remedy `--extend`.
pub fn plan(
    out: &Path,
    found: &Found,
    new: &Identity,
    cfg: &Config,
    earlier: Earlier,
) -> Result<Option<Extended>> {
    let asked = earlier.resume == Resume::Extend;
    let Some(there) = longer_than(found, new, cfg)? else {
        return Ok(None);
    };
    let ends = format!("{} holds this run to {KEY} = {there}", out.display());
    if earlier.overwrite {
        return Ok(None);
    }
    if !asked && earlier.can_extend {
        return Err(bad(format!(
            "{ends}: --extend continues it from its end to {} (every other setting as there); \
             use another --out, or --overwrite to run it again from the start",
            cfg.shear.max_axial_strain
        )));
    }
    if !asked {
        // The caller cannot extend (Python): the remedies it has, and the CLI's.
        return Err(bad(format!(
            "{ends}, this one to {}: use another --out, or --overwrite to run it again from the \
             start (`triax shear --extend` on that directory, or `triax paper --extend` on a \
             paper's, continues it from its end)",
            cfg.shear.max_axial_strain
        )));
    }
    if cfg.program.is_some() {
        return Err(bad(format!(
            "--extend: {ends}, a [program], whose stages say where it ends: a program is not \
             extended (run it again with its new stages into another --out)"
        )));
    }
    let was = found.identity.as_ref().expect("longer_than found one");
    let (was_engine, now) = (was.engine(), new.engine());
    if was_engine != now && !earlier.engine_change {
        let named = |e: Option<&records::Engine>| {
            e.map_or("an unknown engine".into(), |e| {
                format!("{} ({})", e.backend, e.device)
            })
        };
        return Err(bad(format!(
            "--extend: the run in {} ran on {}, this one would go on on {}: extend it on the \
             engine it ran on (--backend, --adapter), or pass --allow-engine-change (its summary \
             then names both)",
            out.display(),
            named(was_engine),
            named(now)
        )));
    }
    let mut from = cfg.clone();
    from.shear.max_axial_strain = there;
    let end = end_state(out, found, &from, &ends)?;
    let from_step = crate::protocol::shear_steps(&from);
    let mut identity = match now {
        Some(e) => was.clone().going_on(e),
        None => was.clone(),
    };
    identity.config = new.config.clone();
    identity.extended.push(Extension {
        from_max_axial_strain: there,
        from_step,
        by: format!("triax {}", env!("CARGO_PKG_VERSION")),
    });
    Ok(Some(Extended { identity, end }))
}

/// The max strain of the run `found` holds where it differs from `new` in a smaller
/// `shear.max_axial_strain` alone; a larger one there is bad input (an extension never cuts a
/// run); None otherwise.
fn longer_than(found: &Found, new: &Identity, cfg: &Config) -> Result<Option<f64>> {
    let Some(was) = &found.identity else {
        return Ok(None);
    };
    let Some(there) = max_strain_only(&was.differences(new)) else {
        return Ok(None);
    };
    if there > cfg.shear.max_axial_strain {
        return Err(bad(format!(
            "{} holds this run to {KEY} = {there}, beyond {} here: a run is never cut short \
             (its series would lose rows); use another --out for the shorter run, or \
             --overwrite to replace this one",
            found.what.display(),
            cfg.shear.max_axial_strain
        )));
    }
    Ok(Some(there))
}

/// The max strain there where `differences` (`Identity::differences`) are in
/// `shear.max_axial_strain` alone: the one rule of what may be an extension (larger here) or a
/// cut (smaller), for a run directory and for a study's task (`study::files`).
pub fn max_strain_only(differences: &[records::Difference]) -> Option<f64> {
    match differences {
        [d] if d.key == KEY => d.there.parse().ok(),
        _ => None,
    }
}

/// The end state the run in `out` kept at its end (config `from`), checked to be that end.
fn end_state(out: &Path, found: &Found, from: &Config, ends: &str) -> Result<Checkpoint> {
    let file = out.join(records::END_CHECKPOINT_FILE);
    let unfinished = || {
        bad(format!(
            "--extend: {ends}, unfinished: run it to its end first (--resume with the config \
             and --set values it began with), then --extend it"
        ))
    };
    if !file.exists() {
        return Err(match found.finished {
            false => unfinished(),
            true => bad(format!(
                "--extend: {ends}, finished without keeping its end state ({} is kept by the \
                 shears of a triax that extends): run this one from the start (--overwrite)",
                records::END_CHECKPOINT_FILE
            )),
        });
    }
    let end = match checkpoint::load(&file, "shear", from) {
        Ok(c) => c,
        Err(_) if !found.finished => return Err(unfinished()),
        Err(e) => return Err(e),
    };
    let progress = progress_of(&end, &file)?;
    let steps = crate::protocol::shear_steps(from);
    if progress.step != steps || progress.mark.done {
        return Err(bad(format!(
            "--extend: {} is at step {}, not at the run's end (step {steps}): delete it and \
             run this one from the start (--overwrite)",
            file.display(),
            progress.step
        )));
    }
    Ok(end)
}

fn progress_of(c: &Checkpoint, file: &Path) -> Result<ShearProgress> {
    serde_json::from_str(&c.progress)
        .map_err(|e| anyhow!("{} has a bad progress block: {e}", file.display()))
        .class(Class::BadInput)
}

/// Set the run in `out` going on from its end as `ext` planned: its end state becomes the
/// checkpoint of this run (config `cfg`), which the run then continues as `--resume` does, and
/// its summary goes. In this order, so that a run stopped in between is extended again, or
/// resumed.
pub fn begin(out: &Path, cfg: &Config, ext: Extended) -> Result<()> {
    // Said here, once a run: `plan` also runs before a paper prepares.
    let steps = ext.identity.extended.last().map_or(0, |e| e.from_step);
    if !steps.is_multiple_of(crate::protocol::RESTART_EVERY) {
        log(&format!(
            "note: {} ended at step {steps}, between restart boundaries (every {} steps): the \
             extension goes on from there as a resumed run would, so its rows from there on \
             differ in their last digits from those of a run made straight to this {KEY}",
            out.display(),
            crate::protocol::RESTART_EVERY
        ));
    }
    let state = &ext.end.state;
    let ckpt = out.join(records::CHECKPOINT_FILE);
    checkpoint::save(&ckpt, "shear", &ext.end.progress, state, cfg)?;
    match std::fs::remove_file(out.join(records::SUMMARY_FILE)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(anyhow!(
            "cannot remove the summary in {}: {e}",
            out.display()
        )),
        _ => Ok(()),
    }
}

/// Keep a finished run's end state (`ShearResult::end`) in `out`, for `--extend`.
pub fn keep_end(out: &Path, cfg: &Config, end: &(State, ShearProgress)) -> Result<()> {
    let json = serde_json::to_string(&end.1)?;
    checkpoint::save(
        &out.join(records::END_CHECKPOINT_FILE),
        "shear",
        &json,
        &end.0,
        cfg,
    )
}

fn bad(msg: String) -> anyhow::Error {
    crate::error::tag(anyhow!("{msg}"), Class::BadInput)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::{Engine, StressPath};

    fn cfg(sets: &[&str]) -> Config {
        let mut all = vec!["sample.particles=64".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        Config::from_toml("", &all).unwrap()
    }

    fn id(c: &Config) -> Identity {
        let engine = Engine {
            backend: "cpu".into(),
            device: "the cpu".into(),
        };
        Identity::shear(c, StressPath::Ctc, None, engine)
    }

    fn found(c: &Config) -> Found {
        Found {
            what: "D".into(),
            identity: Some(id(c)),
            holds: true,
            finished: true,
            checkpoint: false,
        }
    }

    #[test]
    fn only_a_larger_max_strain_alone_is_an_extension_and_a_smaller_one_is_refused() {
        let (short, long) = (cfg(&[]), cfg(&["shear.max_axial_strain=0.2"]));
        let there = longer_than(&found(&short), &id(&long), &long).unwrap();
        assert_eq!(there, Some(short.shear.max_axial_strain));
        // The same run, or another key changed as well: for `earlier::decide`.
        assert_eq!(longer_than(&found(&long), &id(&long), &long).unwrap(), None);
        let other = cfg(&["shear.max_axial_strain=0.2", "shear.confining_pressure=2e5"]);
        assert_eq!(
            longer_than(&found(&short), &id(&other), &other).unwrap(),
            None
        );
        // Shorter: never a truncation.
        let e = longer_than(&found(&long), &id(&short), &short).unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        assert!(format!("{e:#}").contains("never cut short"), "{e:#}");
    }

    #[test]
    fn a_longer_run_without_extend_is_refused_naming_extend_and_with_overwrite_is_not_planned() {
        let (short, long) = (cfg(&[]), cfg(&["shear.max_axial_strain=0.2"]));
        let out = Path::new("D");
        let no = Earlier {
            can_extend: true,
            ..Earlier::new(Resume::Required)
        };
        let e = plan(out, &found(&short), &id(&long), &long, no)
            .err()
            .unwrap();
        assert!(format!("{e:#}").contains("--extend continues it"), "{e:#}");
        // A caller without --extend (the paper, Python's Experiment) is not offered it as its
        // remedy: the CLI's `triax shear --extend` is named as what would.
        let no = Earlier::new(Resume::Required);
        let e = format!(
            "{:#}",
            plan(out, &found(&short), &id(&long), &long, no)
                .err()
                .unwrap()
        );
        assert!(
            !e.contains(": --extend") && e.contains("--overwrite"),
            "{e}"
        );
        assert!(
            e.contains("`triax shear --extend` on that directory"),
            "{e}"
        );
        let overwrite = Earlier {
            overwrite: true,
            ..Earlier::new(Resume::No)
        };
        let p = plan(out, &found(&short), &id(&long), &long, overwrite).unwrap();
        assert!(p.is_none());
        // Nothing there: a run afresh (a study's new task), for `earlier::decide`.
        let empty = Found {
            what: "D".into(),
            ..Found::default()
        };
        let p = plan(out, &empty, &id(&long), &long, Earlier::new(Resume::Extend)).unwrap();
        assert!(p.is_none());
    }
}
