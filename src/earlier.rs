//! What a command does with what its output already holds, decided before anything there
//! changes: keep a finished run of the same identity (`records::Identity`), continue its
//! checkpoint, start afresh, or refuse (exit 2) naming the keys that differ and how to start
//! afresh (`--overwrite`). Nothing is kept, continued or overwritten as if it were another run.

use crate::error::{Class, ResultExt};
use crate::records::{self, identity, Engine, Identity};
use anyhow::{anyhow, Result};
use std::path::{Path, PathBuf};

/// Whether to continue an earlier run of the same identity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resume {
    /// Start afresh (an earlier run of the same identity is replaced).
    No,
    /// Keep a finished run, continue a checkpointed one, else start afresh (`triax paper
    /// --resume`, a study's tasks).
    IfAny,
    /// As `IfAny`, and say so where there is neither (`triax shear --resume`: a requeued job can
    /// always pass it).
    Required,
    /// As `Required`, and a finished shear that differs from this one only in a smaller
    /// `shear.max_axial_strain` goes on from its end state (`triax shear --extend`: decided in
    /// `run::extend`, never by a changed key alone).
    Extend,
}

/// What a command asks of an earlier run in its output.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Earlier {
    pub resume: Resume,
    /// `--overwrite`: replace whatever run the output holds.
    pub overwrite: bool,
    /// `--allow-engine-change`: keep or continue a run of the same identity made on another
    /// engine (its summary then names both).
    pub engine_change: bool,
    /// Whether the caller can ask for `Resume::Extend` (`triax shear`'s `--extend`): a refusal
    /// offers it as the remedy only there (not to the paper, a study's task or Python).
    pub can_extend: bool,
}

impl Earlier {
    pub fn new(resume: Resume) -> Earlier {
        Earlier {
            resume,
            overwrite: false,
            engine_change: false,
            can_extend: false,
        }
    }

    fn resumes(&self) -> bool {
        self.resume != Resume::No
    }
}

/// What becomes of the earlier run.
#[derive(Clone, Debug, PartialEq)]
pub enum Decision {
    /// A finished run of this identity: kept.
    Keep,
    /// Its checkpoint goes on, as the run of this identity (its engines as they will then be).
    Continue(Identity),
    /// A run from the start; `replace`: what the output holds is removed first.
    Fresh { replace: bool },
}

/// What an output holds, as far as the decision goes.
#[derive(Clone, Debug, Default)]
pub struct Found {
    /// Where (for messages).
    pub what: PathBuf,
    /// The identity it records.
    pub identity: Option<Identity>,
    /// Whether it holds any of a run (a run of an older triax records no identity).
    pub holds: bool,
    pub finished: bool,
    pub checkpoint: bool,
}

impl Found {
    /// The shear run directory `dir`.
    pub fn run(dir: &Path) -> Result<Found> {
        Ok(Found {
            what: dir.to_path_buf(),
            identity: records::read_identity(&dir.join(records::IDENTITY_FILE))?,
            holds: records::holds_run(dir),
            finished: matches!(
                records::read_outcome(dir),
                Ok(Some(records::Outcome::Ok(_)))
            ),
            checkpoint: dir.join(records::CHECKPOINT_FILE).exists(),
        })
    }

    /// The sample file `out` of a preparation (its sidecar, checkpoint and identity beside it).
    pub fn sample(out: &Path) -> Result<Found> {
        let id = sample_identity_file(out);
        let finished = records::sidecar(out).exists();
        let checkpoint = crate::checkpoint::path_for(out).exists();
        Ok(Found {
            what: out.to_path_buf(),
            identity: records::read_identity(&id)?,
            holds: finished || checkpoint || out.exists() || id.exists(),
            finished,
            checkpoint,
        })
    }
}

/// The identity file of a preparation into `out`: `OUT.identity.json`.
pub fn sample_identity_file(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".identity.json");
    PathBuf::from(s)
}

/// The decision for a run of identity `new` into an output that holds `found`. `counts(key)`:
/// whether a difference in `key` makes it another run (for a preparation the shear's keys do not:
/// `identity::shear_only`). A digest not known yet (a paper's shears, checked before their sample
/// is prepared) is not compared.
pub fn decide(
    found: &Found,
    new: &Identity,
    earlier: Earlier,
    counts: &dyn Fn(&str) -> bool,
) -> Result<Decision> {
    if earlier.overwrite {
        return Ok(Decision::Fresh {
            replace: found.holds,
        });
    }
    let Some(r) = &found.identity else {
        if earlier.resumes() && found.checkpoint && !found.finished {
            // A checkpoint of an older triax: what it records of its run (its config, its path)
            // is checked as it is loaded.
            return Ok(Decision::Continue(new.clone()));
        }
        if found.holds {
            return Err(refusal(
                found,
                "holds a run that records no identity (made by an older triax, or its identity \
                 file was deleted), which cannot be told from another one",
                earlier,
            ));
        }
        return Ok(Decision::Fresh { replace: false });
    };
    let mut d = r.differences(new);
    d.retain(|d| counts(&d.key));
    if !d.is_empty() {
        let why = format!("holds another run: {}", identity::describe(&d));
        return Err(refusal(found, &why, earlier));
    }
    let resumable = earlier.resumes() && (found.finished || found.checkpoint);
    if let (Some(was), Some(now)) = (r.engine(), new.engine()) {
        if was != now && resumable && !earlier.engine_change {
            return Err(engine_refusal(found, was, now));
        }
        if was != now && !resumable && found.finished {
            let why = format!(
                "holds this run finished on {}; this one would run it again on {} (--resume \
                 --allow-engine-change keeps it)",
                named(was),
                named(now)
            );
            return Err(refusal(found, &why, earlier));
        }
    }
    Ok(match (resumable, found.finished) {
        (true, true) => Decision::Keep,
        (true, false) => Decision::Continue(match new.engine() {
            Some(now) => r.clone().going_on(now),
            None => r.clone(),
        }),
        (false, _) => Decision::Fresh {
            replace: found.holds,
        },
    })
}

fn named(e: &Engine) -> String {
    format!("{} ({})", e.backend, e.device)
}

fn refusal(found: &Found, why: &str, earlier: Earlier) -> anyhow::Error {
    let only = if earlier.resumes() {
        " (--resume continues only the run there)"
    } else {
        ""
    };
    Err::<(), _>(anyhow!(
        "{} {why}{only}; use another --out, or --overwrite to replace it (its files are removed \
         first)",
        found.what.display()
    ))
    .class(Class::BadInput)
    .unwrap_err()
}

fn engine_refusal(found: &Found, was: &Engine, now: &Engine) -> anyhow::Error {
    Err::<(), _>(anyhow!(
        "{}: the run there ran on {}, this one would go on on {}: run it on the engine it began \
         on (--backend, --adapter), or pass --allow-engine-change to go on anyway (its summary \
         then names both engines)",
        found.what.display(),
        named(was),
        named(now)
    ))
    .class(Class::BadInput)
    .unwrap_err()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::records::StressPath;
    use crate::testing::assert_holds;

    fn engine(backend: &str) -> Engine {
        Engine {
            backend: backend.into(),
            device: format!("the {backend}"),
        }
    }

    fn id(sets: &[&str], path: StressPath, backend: &str) -> Identity {
        let mut all = vec!["sample.particles=32".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        let cfg = Config::from_toml("", &all).unwrap();
        Identity::shear(
            &cfg,
            path,
            Some(&crate::sample::generate(&cfg)),
            engine(backend),
        )
    }

    fn found(identity: Option<Identity>, finished: bool, checkpoint: bool) -> Found {
        Found {
            what: "D".into(),
            holds: identity.is_some() || finished || checkpoint,
            identity,
            finished,
            checkpoint,
        }
    }

    const ALL: &dyn Fn(&str) -> bool = &|_| true;

    fn msg(r: Result<Decision>) -> String {
        let e = r.unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        format!("{e:#}")
    }

    #[test]
    fn the_same_run_is_kept_continued_or_redone_as_asked() {
        let a = id(&[], StressPath::Ctc, "cpu");
        let resume = Earlier::new(Resume::IfAny);
        let f = found(Some(a.clone()), true, false);
        assert_eq!(decide(&f, &a, resume, ALL).unwrap(), Decision::Keep);
        let f = found(Some(a.clone()), false, true);
        assert_eq!(
            decide(&f, &a, resume, ALL).unwrap(),
            Decision::Continue(a.clone())
        );
        let again = decide(&f, &a, Earlier::new(Resume::No), ALL).unwrap();
        assert_eq!(again, Decision::Fresh { replace: true });
        let empty = found(None, false, false);
        let fresh = decide(&empty, &a, resume, ALL).unwrap();
        assert_eq!(fresh, Decision::Fresh { replace: false });
    }

    #[test]
    fn another_run_is_refused_naming_the_keys_unless_overwritten() {
        let a = id(&[], StressPath::Ctc, "cpu");
        let b = id(&["shear.confining_pressure=2e5"], StressPath::Psc, "cpu");
        let f = found(Some(a), true, false);
        for resume in [Resume::No, Resume::IfAny, Resume::Required] {
            let m = msg(decide(&f, &b, Earlier::new(resume), ALL));
            assert!(m.contains("path = ctc there, psc here"), "{m}");
            assert!(m.contains("shear.confining_pressure"), "{m}");
            assert!(m.contains("--overwrite"), "{m}");
        }
        let overwrite = Earlier {
            overwrite: true,
            ..Earlier::new(Resume::No)
        };
        let d = decide(&f, &b, overwrite, ALL).unwrap();
        assert_eq!(d, Decision::Fresh { replace: true });
        // A preparation is not another one for a shear key.
        let prep = |k: &str| !identity::shear_only(k) && k != "path";
        let c = id(&["shear.confining_pressure=2e5"], StressPath::Ctc, "cpu");
        let keep = decide(&f, &c, Earlier::new(Resume::IfAny), &prep).unwrap();
        assert_eq!(keep, Decision::Keep);
        // A run that records no identity is not taken for this one.
        let old = Found {
            holds: true,
            ..found(None, true, false)
        };
        let m = msg(decide(&old, &c, Earlier::new(Resume::IfAny), ALL));
        assert!(m.contains("records no identity"), "{m}");
        // Its checkpoint, though, goes on where the checkpoint's own config is this run's.
        let old_ckpt = Found {
            holds: true,
            ..found(None, false, true)
        };
        let d = decide(&old_ckpt, &c, Earlier::new(Resume::IfAny), ALL).unwrap();
        assert_eq!(d, Decision::Continue(c.clone()));
        let m = msg(decide(&old_ckpt, &c, Earlier::new(Resume::No), ALL));
        assert!(m.contains("records no identity"), "{m}");
    }

    #[test]
    fn another_engine_goes_on_only_when_allowed_and_then_is_listed() {
        let gpu = id(&[], StressPath::Ctc, "gpu");
        let cpu = id(&[], StressPath::Ctc, "cpu");
        let resume = Earlier::new(Resume::Required);
        let ckpt = found(Some(gpu.clone()), false, true);
        let m = msg(decide(&ckpt, &cpu, resume, ALL));
        assert!(m.contains("--allow-engine-change"), "{m}");
        assert_holds(&m, &["gpu (the gpu)", "cpu (the cpu)"]);
        let allowed = Earlier {
            engine_change: true,
            ..resume
        };
        let Decision::Continue(going) = decide(&ckpt, &cpu, allowed, ALL).unwrap() else {
            panic!("an allowed engine change continues the checkpoint");
        };
        assert_eq!(going.engines, [engine("gpu"), engine("cpu")]);
        // A finished run of another engine is no run to redo silently either.
        let done = found(Some(gpu), true, false);
        let m = msg(decide(&done, &cpu, Earlier::new(Resume::No), ALL));
        assert!(m.contains("finished on gpu"), "{m}");
        assert_eq!(decide(&done, &cpu, allowed, ALL).unwrap(), Decision::Keep);
    }
}
