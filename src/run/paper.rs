//! `triax paper`'s runs: its sample (given, kept or prepared) and both shears from it.

use super::shear::{shear_runs_to, RunTarget, VtkArgs};
use super::{effective_config, engine_of, log, make_out_dir, prepare_to};
use crate::config::Config;
use crate::earlier::{self, Earlier, Found, Resume};
use crate::engine::{Backend, EngineSpec};
use crate::records::{self, Identity, PrepareInfo, Summary};
use crate::report::ReportSummary;
use crate::sample;
use anyhow::Result;
use std::path::Path;

/// What `triax paper` made: its sample and the preparation's record (where known), both shears'
/// summaries (CTC, PSC) and the report of the pair.
pub struct Paper {
    pub sample: sample::SampleFile,
    pub info: Option<PrepareInfo>,
    pub summaries: Vec<Summary>,
    pub report: ReportSummary,
}

/// `triax paper` into `out`: its sample (`given`, or prepared: `paper_sample`), both shears from
/// it (`shear_both`), the report of the pair (`report::write_report`). The CLI and the Python
/// package both run the paper through here.
pub fn paper(
    cfg: &Config,
    spec: &EngineSpec,
    out: &Path,
    given: Option<&Path>,
    earlier: Earlier,
    vtk: Option<VtkArgs>,
) -> Result<Paper> {
    // No GPU is exit 3 before anything is created (the directory, the sample's lock).
    spec.preflight()?;
    if given.is_none() {
        super::log_pressure_warning("", cfg, cfg.prepare.pressure);
    }
    let PaperSample { sample, info, cfg } = paper_sample(cfg, spec, out, given, earlier)?;
    if given.is_some() {
        super::log_sample_warnings("", &cfg, &sample.config);
    }
    let summaries = shear_both(&cfg, spec, &sample, out, vtk, earlier)?;
    let runs = PAPER_PATHS.map(|p| out.join(p.name()));
    let report = crate::report::write_report(&runs, out)?;
    Ok(Paper {
        sample,
        info,
        summaries,
        report,
    })
}

/// CTC and PSC from the same sample into OUT/ctc and OUT/psc. On the GPU the two run as one
/// batch of the engine (`shear_runs_to`). On the CPU they run side by side, each on half the
/// threads: two independent runs scale better than one run on twice the threads. Results do not
/// depend on either, so this changes only the wall time.
pub fn shear_both(
    cfg: &Config,
    spec: &EngineSpec,
    sample: &sample::SampleFile,
    out: &Path,
    vtk: Option<VtkArgs>,
    earlier: Earlier,
) -> Result<Vec<Summary>> {
    let target = |path: records::StressPath| RunTarget {
        cfg,
        sample,
        path,
        out: out.join(path.name()),
    };
    if spec.backend != Backend::Cpu {
        let targets: Vec<_> = PAPER_PATHS.iter().map(|&p| target(p)).collect();
        return shear_runs_to(spec, &targets, vtk, earlier);
    }
    let total = if spec.threads == 0 {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    } else {
        spec.threads
    };
    let half = EngineSpec::cpu((total / 2).max(1));
    std::thread::scope(|s| {
        let runs: Vec<_> = PAPER_PATHS
            .iter()
            .map(|&p| {
                let half = &half;
                let t = target(p);
                s.spawn(move || shear_runs_to(half, std::slice::from_ref(&t), vtk, earlier))
            })
            .collect();
        let mut summaries = Vec::new();
        for h in runs {
            summaries.extend(h.join().expect("shear thread panicked")?);
        }
        Ok(summaries)
    })
}

/// The paper's shears, into OUT/ctc and OUT/psc.
pub const PAPER_PATHS: [records::StressPath; 2] =
    [records::StressPath::Ctc, records::StressPath::Psc];

/// The sample of `triax paper`, its preparation's record (where known) and the config its shears
/// run with (`effective_config`).
pub struct PaperSample {
    pub sample: sample::SampleFile,
    pub info: Option<PrepareInfo>,
    pub cfg: Config,
}

/// The sample of `triax paper` into `out`: `given` (`--sample`), else OUT/sample.bin, prepared
/// (or, with `earlier.resume`, kept or continued: `prepare_to`). Before anything is prepared, the
/// shears in OUT/ctc and OUT/psc are held to `earlier` as far as they can be without their
/// sample (`earlier::decide`, the digest aside), so that a paper that would be refused there is
/// refused before it prepares.
pub fn paper_sample(
    cfg: &Config,
    spec: &EngineSpec,
    out: &Path,
    given: Option<&Path>,
    earlier: Earlier,
) -> Result<PaperSample> {
    let engine = engine_of(spec)?;
    crate::study::refuse_study_dir(out, "the paper")?;
    // A sample that cannot be read is refused before the output directory is made.
    let given_path = given;
    let given = given
        .map(|p| Ok::<_, anyhow::Error>((sample::load(p)?, prepare_info_if_any(p)?)))
        .transpose()?;
    make_out_dir(out)?;
    let shear_cfg = match &given {
        Some((s, _)) => effective_config(cfg, s)?,
        None => cfg.clone(),
    };
    for path in PAPER_PATHS {
        let dir = out.join(path.name());
        if dir.is_dir() {
            let new = Identity::shear(&shear_cfg, path, None, engine.clone());
            let found = Found::run(&dir)?;
            // A larger max strain alone is an extension (`--extend`) or refused naming it, as
            // the shear itself decides it.
            if super::extend::plan(&dir, &found, &new, &shear_cfg, earlier)?.is_none() {
                earlier::decide(&found, &new, earlier, &|_| true)?;
            }
        }
    }
    if let Some((sample, info)) = given {
        log(&format!(
            "paper: reusing the sample {}",
            given_path.unwrap().display()
        ));
        let cfg = shear_cfg;
        return Ok(PaperSample { sample, info, cfg });
    }
    let prep = Earlier {
        // A preparation resumed says so where there is nothing to resume.
        resume: match earlier.resume {
            Resume::No => Resume::No,
            _ => Resume::Required,
        },
        ..earlier
    };
    let (sample, info) = prepare_to(cfg, spec, &out.join(PAPER_SAMPLE), prep)?;
    let cfg = effective_config(cfg, &sample)?;
    let info = Some(info);
    Ok(PaperSample { sample, info, cfg })
}

/// The preparation's record beside a sample, where there is one: a sample is whole without it.
fn prepare_info_if_any(sample: &Path) -> Result<Option<PrepareInfo>> {
    let sidecar = records::sidecar(sample);
    if !sidecar.exists() {
        log(&format!(
            "paper: no {} beside the sample: its preparation's record is not reported",
            sidecar.display()
        ));
        return Ok(None);
    }
    records::read_prepare_info(sample).map(Some)
}

/// A paper's own sample, in its output directory.
pub const PAPER_SAMPLE: &str = "sample.bin";
