//! Studies: grids of element tests. A study file names a base config and the overrides to vary;
//! `plan` expands it into tasks (one shear each) and preparations (one per distinct sample, shared
//! by every shear that starts from it); a study directory holds the plan as plain files (`files`),
//! so that the local runner (`local`), a Slurm array task (`slurm`) and `collect` all read the
//! same thing; a runner's child runs its job in process (`tasks`).
//!
//! Overrides are `key=value;key=value` with TOML values, exactly as `--set` takes them.

mod collect;
mod critical_state;
mod files;
mod jobs;
mod local;
mod pi_plane;
mod plan;
mod readings;
mod runner;
mod sets;
mod slurm;
pub mod sweep;
mod table;
mod tasks;
mod units;

pub use collect::{
    collect, collect_as, partial_note, unfinished, unfinished_text, Collected, StudyRow, CORRUPT,
    PREP_FAILED,
};
pub use files::{
    holds_study, prep_done, read_plan, refuse_study_dir, sample_path, task_dir, task_done,
    task_outcome, write_plan, Runs,
};
pub use jobs::{group_tasks, parse_task_list, pending, pending_of, task_groups, Job};
pub use local::{Local, Unfinished};
pub use plan::{
    config_of, expand, load, overrides_text, parse_overrides, Override, Plan, Prep, StudyFile, Task,
};
pub use readings::Reading;
pub use runner::{collect_here, load_study, Begun, HowToRun, Loaded, StudyRunner};
pub use slurm::{sbatch_commands, sbatch_scripts, submit, write_sbatch, SlurmConfig, SlurmEngine};
pub use table::{read_study, StudyColumn, StudyField, StudyTable};
pub use tasks::{run_prep, run_task, run_task_group, run_tasks};
pub use units::{unit_of, Unit};

/// What the rooms' unit tests share: a plan from a study file's text, and a scratch directory.
#[cfg(test)]
mod testing {
    use super::*;

    pub fn plan(text: &str) -> Plan {
        let file: StudyFile = toml::from_str(text).unwrap();
        expand(&file, "t", "").unwrap()
    }

    /// Leave `outcome` as task `task`'s summary.json in the study directory `dir`.
    pub fn leave(dir: &std::path::Path, task: usize, outcome: crate::records::Outcome) {
        let run = task_dir(dir, task);
        std::fs::create_dir_all(&run).unwrap();
        crate::records::write_outcome(&run, &outcome).unwrap();
    }

    /// A study's plan, written into a fresh directory under the system's temporary one
    /// (removed when dropped).
    pub struct Written {
        pub dir: std::path::PathBuf,
        pub plan: Plan,
    }

    pub fn written(name: &str, text: &str) -> Written {
        let dir = std::env::temp_dir().join(format!("triax-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let plan = plan(text);
        write_plan(&dir, "", &plan).unwrap();
        Written { dir, plan }
    }

    impl Drop for Written {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}
