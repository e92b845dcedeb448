//! A runner's child at work: one preparation, one task, or tasks sheared together as the systems
//! of one engine, run in this process from the plan files (`triax study prep|task|tasks|group`).

use super::files::{
    clear_prep_failure, prep_done, prep_failure, read_plan, record_prep_failure, sample_path,
    task_dir, Runs,
};
use super::jobs::task_groups;
use super::plan::config_of;
use crate::engine::{Backend, BackendChoice, EngineSpec};
use crate::error::{class_of, Class, ResultExt};
use crate::records::Summary;
use crate::run::{self, Earlier, Resume};
use anyhow::{anyhow, Result};
use std::path::Path;

/// Run preparation `prep` of the study in `dir` (resuming its checkpoint if there is one).
pub fn run_prep(dir: &Path, prep: usize, spec: &EngineSpec) -> Result<()> {
    let plan = read_plan(dir)?;
    let p = plan
        .preps
        .get(prep)
        .ok_or_else(|| anyhow!("the study in {} has no preparation {prep}", dir.display()))
        .class(Class::BadInput)?;
    if prep_done(dir, prep) {
        // As this preparation: a sample left by another plan (an edited preps.csv) is refused.
        Runs::new(dir, &plan).check_prep(p)?;
        run::log(&format!("study: preparation {prep} is done"));
        return Ok(());
    }
    clear_prep_failure(dir, prep)?;
    let made = (|| {
        let cfg = config_of(&plan.base, &p.overrides)?;
        // What the command line would say of this config, once, in the preparation's log.
        run::log_warnings(&format!("preparation {prep}: "), &cfg);
        run::prepare_to(
            &cfg,
            spec,
            &sample_path(dir, prep),
            Earlier::new(Resume::IfAny),
        )
    })();
    if let Err(e) = &made {
        if class_of(e) != Class::Interrupted {
            record_prep_failure(dir, prep, e)?;
        }
    }
    made.map(|_| ())
}

/// Run task `task` of the study in `dir`: its shear from its preparation's sample (keeping a
/// finished run, resuming a checkpointed one).
pub fn run_task(dir: &Path, task: usize, spec: &EngineSpec) -> Result<Summary> {
    let mut s = run_tasks(dir, &[task], spec)?;
    Ok(s.remove(0))
}

/// Run the tasks `tasks` of the study in `dir` together (`run::shear_runs_to`: one engine for
/// those that can share one), keeping finished runs and resuming checkpointed ones.
pub fn run_tasks(dir: &Path, tasks: &[usize], spec: &EngineSpec) -> Result<Vec<Summary>> {
    let plan = read_plan(dir)?;
    if let Some(&bad) = tasks.iter().find(|&&k| k >= plan.tasks.len()) {
        return Err(anyhow!("the study in {} has no task {bad}", dir.display()))
            .class(Class::BadInput);
    }
    // A run left there by another plan (an edited tasks.csv) is not this task's to keep.
    Runs::new(dir, &plan).check(tasks)?;
    let mut cfgs = Vec::with_capacity(tasks.len());
    let mut samples: Vec<(usize, crate::sample::SampleFile)> = Vec::new();
    let mut backend = None;
    for &task in tasks {
        let t = plan
            .tasks
            .get(task)
            .ok_or_else(|| anyhow!("the study in {} has no task {task}", dir.display()))
            .class(Class::BadInput)?;
        if backend.is_some() && backend != Some(t.backend) {
            return Err(anyhow!("tasks {tasks:?} ask for different backends"))
                .class(Class::BadInput);
        }
        backend = Some(t.backend);
        cfgs.push(config_of(&plan.base, &t.overrides)?);
        if !samples.iter().any(|(p, _)| *p == t.prep) {
            if let Some(failed) = prep_failure(dir, t.prep) {
                return Err(anyhow!(
                    "task {task}: its preparation {} failed (exit {}): {}; run the study again \
                     once that is mended",
                    t.prep,
                    failed.exit_code,
                    failed.error
                ))
                .class(Class::of_exit_code(failed.exit_code));
            }
            if !prep_done(dir, t.prep) {
                return Err(anyhow!(
                    "task {task}: its sample {} is not prepared yet (run preparation {} first)",
                    sample_path(dir, t.prep).display(),
                    t.prep
                ))
                .class(Class::BadInput);
            }
            samples.push((t.prep, crate::sample::load(&sample_path(dir, t.prep))?));
        }
    }
    let spec = task_engine(spec, backend.flatten());
    let sample_of = |task: usize| {
        &samples
            .iter()
            .find(|(p, _)| *p == plan.tasks[task].prep)
            .unwrap()
            .1
    };
    // What the command line would say of each task's config, once, in its log.
    for (&task, cfg) in tasks.iter().zip(&cfgs) {
        let who = format!("task {task}: ");
        run::log_warnings(&who, cfg);
        run::log_sample_warnings(&who, cfg, &sample_of(task).config);
    }
    let targets: Vec<run::RunTarget> = tasks
        .iter()
        .zip(&cfgs)
        .map(|(&task, cfg)| {
            let t = &plan.tasks[task];
            run::RunTarget {
                cfg,
                sample: sample_of(task),
                path: t.path,
                out: task_dir(dir, task),
            }
        })
        .collect();
    // A task finished at a smaller shear.max_axial_strain than the plan's goes on from its end.
    run::shear_runs_to(&spec, &targets, None, Earlier::new(Resume::Extend))
}

/// The engine of tasks that ask for `asked`: the backend they name, else (`auto`, or none named)
/// the one this process was given, which its runner decided (`--backend cpu|gpu`).
fn task_engine(spec: &EngineSpec, asked: Option<BackendChoice>) -> EngineSpec {
    let backend = match asked {
        Some(BackendChoice::Cpu) => Backend::Cpu,
        Some(BackendChoice::Gpu) => Backend::Gpu,
        Some(BackendChoice::Auto) | None => spec.backend,
    };
    EngineSpec {
        backend,
        ..spec.clone()
    }
}

/// Run group `group` of `task_groups` of the study in `dir` (`run_tasks`).
pub fn run_task_group(dir: &Path, group: usize, spec: &EngineSpec) -> Result<Vec<Summary>> {
    let plan = read_plan(dir)?;
    let groups = task_groups(&plan)?;
    let tasks = groups
        .get(group)
        .ok_or_else(|| anyhow!("the study in {} has no task group {group}", dir.display()))
        .class(Class::BadInput)?;
    run_tasks(dir, tasks, spec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_task_runs_on_the_backend_it_names_else_on_the_one_its_runner_decided() {
        let given = EngineSpec {
            backend: Backend::Gpu,
            threads: 2,
            adapter: Some("card".into()),
            gpu_precision: crate::engine::GpuPrecision::F64,
        };
        let on = |asked| task_engine(&given, asked);
        // `auto` is not decided again in the child: it is what the runner decided.
        assert_eq!(on(Some(BackendChoice::Auto)).backend, Backend::Gpu);
        assert_eq!(on(None).backend, Backend::Gpu);
        let cpu = on(Some(BackendChoice::Cpu));
        assert_eq!((cpu.backend, cpu.threads), (Backend::Cpu, 2));
        assert_eq!(cpu.gpu_precision, crate::engine::GpuPrecision::F64);
    }

    /// A preparation that fails leaves a record its tasks and `collect` name it by: under Slurm
    /// the task array runs after every preparation has ended, and no runner sees the exit code.
    #[test]
    fn a_failed_preparation_is_recorded_and_its_tasks_say_so() {
        let w = super::super::testing::written(
            "prep-failed",
            "[grid]\npath = [\"ctc\"]\n\"sample.particles\" = [125]\n\"prepare.max_steps\" = [100]\n",
        );
        let spec = EngineSpec {
            backend: Backend::Cpu,
            threads: 1,
            adapter: None,
            gpu_precision: crate::engine::GpuPrecision::Df,
        };
        let e = run_prep(&w.dir, 0, &spec).unwrap_err();
        assert_eq!(class_of(&e), Class::Physical, "{e:#}");
        let failed = prep_failure(&w.dir, 0).expect("a failure record");
        assert_eq!(failed.exit_code, 4);
        assert!(
            failed.error.contains("prepare.max_steps = 100"),
            "{failed:?}"
        );
        let e = run_task(&w.dir, 0, &spec).unwrap_err();
        let text = format!("{e:#}");
        assert!(text.contains("its preparation 0 failed (exit 4)"), "{text}");
        assert!(text.contains("prepare.max_steps = 100"), "{text}");
        assert_eq!(class_of(&e), Class::Physical);
        let rows = super::super::collect(&w.dir).unwrap();
        assert_eq!(rows[0].status, super::super::PREP_FAILED);
        // A sample made since by another attempt wins over the record.
        let sidecar = crate::records::sidecar(&sample_path(&w.dir, 0));
        std::fs::write(&sidecar, "{}").unwrap();
        assert!(prep_failure(&w.dir, 0).is_none());
        let e = format!("{:#}", run_task(&w.dir, 0, &spec).unwrap_err());
        assert!(!e.contains("failed (exit"), "{e}");
        std::fs::remove_file(&sidecar).unwrap();
        // Run again, the preparation starts without the old record.
        clear_prep_failure(&w.dir, 0).unwrap();
        assert!(prep_failure(&w.dir, 0).is_none());
        assert_eq!(super::super::collect(&w.dir).unwrap()[0].status, "pending");
    }
}
