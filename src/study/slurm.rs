//! The Slurm runner: two job arrays, the preparations and then the tasks (`--dependency=afterok`),
//! each array task a `triax study prep|task|group DIR K` that finds its job in the plan files.

use super::jobs::task_groups;
use super::plan::Plan;
use crate::engine::Backend;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// Resources of each Slurm array task.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmConfig {
    /// CPUs per task (default 2); also the task's `--threads`.
    pub cpus_per_task: u32,
    /// GPUs per task (default 0): with 1 or more, `--gres=gpu:N` and the GPU backend.
    pub gpus_per_task: u32,
    /// Time limit per task, Slurm's format (default "04:00:00").
    pub time: String,
    /// Partition (default: the cluster's default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partition: Option<String>,
    /// Most array tasks running at once (default 16): `--array=0-K%M`.
    pub max_parallel: u32,
}

impl Default for SlurmConfig {
    fn default() -> Self {
        SlurmConfig {
            cpus_per_task: 2,
            gpus_per_task: 0,
            time: "04:00:00".into(),
            partition: None,
            max_parallel: 16,
        }
    }
}

impl SlurmConfig {
    /// Whether it is the default (a study file that names no `[slurm]`, as `triax sweep`'s).
    pub fn is_default(&self) -> bool {
        *self == SlurmConfig::default()
    }
}

/// The Slurm runner's two batch scripts: an array over the pending preparations, and an array
/// over the tasks that runs after it (`--dependency=afterok`, added at submission). Each array
/// task runs `triax study prep|task DIR $SLURM_ARRAY_TASK_ID`, which finds its parameters in
/// DIR/preps.csv or DIR/tasks.csv (finished ones return at once).
pub fn sbatch_scripts(
    exe: &Path,
    dir: &Path,
    plan: &Plan,
    slurm: &SlurmConfig,
) -> (String, String) {
    // With GPUs, one array index per group of tasks that share an engine (`task_groups`).
    let groups = (slurm.gpus_per_task > 0)
        .then(|| task_groups(plan).ok())
        .flatten();
    let script = |what: &str, count: usize| {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!("#SBATCH --job-name=triax-{}-{what}\n", plan.name);
        s += &format!(
            "#SBATCH --array=0-{}%{}\n",
            count.saturating_sub(1),
            slurm.max_parallel.max(1)
        );
        s += &format!("#SBATCH --cpus-per-task={}\n", slurm.cpus_per_task.max(1));
        if slurm.gpus_per_task > 0 {
            s += &format!("#SBATCH --gres=gpu:{}\n", slurm.gpus_per_task);
        }
        s += &format!("#SBATCH --time={}\n", slurm.time);
        if let Some(p) = &slurm.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        s += &format!("#SBATCH --output={}/logs/{what}-%a.log\n", dir.display());
        // Ahead of the time limit (and on preemption, SIGTERM) the task writes its checkpoint
        // and exits 5; the script requeues it, and the requeued task resumes (`--resume` is
        // implied: finished runs are kept, checkpointed ones go on).
        s += "#SBATCH --signal=B:USR1@120\n#SBATCH --requeue\n";
        let backend = if slurm.gpus_per_task > 0 {
            Backend::Gpu
        } else {
            Backend::Cpu
        };
        s += &format!(
            "{} study {what} {} \"$SLURM_ARRAY_TASK_ID\" --threads {} --backend {backend} &\n",
            exe.display(),
            dir.display(),
            slurm.cpus_per_task.max(1)
        );
        s += REQUEUE_ON_STOP;
        s
    };
    let tasks = match &groups {
        Some(g) => script("group", g.len()),
        None => script("task", plan.tasks.len()),
    };
    (script("prep", plan.preps.len()), tasks)
}

/// The batch script's tail: pass USR1/TERM on to the task (bash runs traps only between commands,
/// so the task runs in the background and is waited for), and requeue the array task when it
/// stopped at a checkpoint (exit 5).
const REQUEUE_ON_STOP: &str = r#"pid=$!
trap 'kill -USR1 "$pid" 2>/dev/null' USR1
trap 'kill -TERM "$pid" 2>/dev/null' TERM
wait "$pid"; rc=$?
while kill -0 "$pid" 2>/dev/null; do wait "$pid"; rc=$?; done
if [ "$rc" -eq 5 ]; then
    scontrol requeue "${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"
fi
exit "$rc"
"#;

/// The commands that submit a study to Slurm: the preparation array, then the task array after it.
pub fn sbatch_commands(dir: &Path) -> (Vec<String>, Vec<String>) {
    let prep = vec![
        "sbatch".into(),
        "--parsable".into(),
        dir.join("prep.sbatch").to_string_lossy().into_owned(),
    ];
    let task = vec![
        "sbatch".into(),
        "--parsable".into(),
        "--dependency=afterok:PREP_JOB_ID".into(),
        dir.join("study.sbatch").to_string_lossy().into_owned(),
    ];
    (prep, task)
}

/// Write DIR/prep.sbatch and DIR/study.sbatch (and DIR/logs) for the study in `out` (`dir`, its
/// absolute path, is what the scripts name); returns the two submit commands.
pub fn write_sbatch(
    exe: &Path,
    out: &Path,
    dir: &Path,
    plan: &Plan,
    slurm: &SlurmConfig,
) -> Result<(Vec<String>, Vec<String>)> {
    let (prep_sh, task_sh) = sbatch_scripts(exe, dir, plan, slurm);
    crate::output::write_atomic(&out.join("prep.sbatch"), prep_sh.as_bytes())?;
    crate::output::write_atomic(&out.join("study.sbatch"), task_sh.as_bytes())?;
    std::fs::create_dir_all(out.join("logs"))?;
    Ok(sbatch_commands(dir))
}

/// Submit the preparation array, then the task array depending on it; their job ids.
pub fn submit(prep_cmd: &[String], task_cmd: &[String]) -> Result<(String, String)> {
    let sbatch = |args: &[String]| -> Result<String> {
        let o = std::process::Command::new(&args[0])
            .args(&args[1..])
            .output()
            .with_context(|| format!("cannot run {} (is Slurm installed?)", args[0]))?;
        if !o.status.success() {
            bail!(
                "{} failed: {}",
                args.join(" "),
                String::from_utf8_lossy(&o.stderr).trim()
            );
        }
        // --parsable prints "jobid" or "jobid;cluster".
        Ok(String::from_utf8_lossy(&o.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or("")
            .to_string())
    };
    let prep_id = sbatch(prep_cmd)?;
    let task_cmd: Vec<String> = task_cmd
        .iter()
        .map(|a| a.replace("PREP_JOB_ID", &prep_id))
        .collect();
    let task_id = sbatch(&task_cmd)?;
    Ok((prep_id, task_id))
}

#[cfg(test)]
mod tests {
    use super::super::testing::plan as study;
    use super::*;

    #[test]
    fn sbatch_scripts_hold_the_array_and_the_dependency() {
        let plan = study("[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2, 3]\n");
        let slurm = SlurmConfig {
            max_parallel: 4,
            partition: Some("short".into()),
            ..Default::default()
        };
        let (prep, task) =
            sbatch_scripts(Path::new("/opt/triax"), Path::new("out/s"), &plan, &slurm);
        assert!(prep.contains("#SBATCH --array=0-2%4\n"), "{prep}");
        assert!(task.contains("#SBATCH --array=0-5%4\n"), "{task}");
        assert!(task.contains("#SBATCH --partition=short\n"));
        assert!(task.contains("#SBATCH --cpus-per-task=2\n"));
        assert!(
            task.contains("study task out/s \"$SLURM_ARRAY_TASK_ID\""),
            "{task}"
        );
        assert!(!task.contains("--gres"));
        // Stopped ahead of the limit, the task checkpoints (exit 5) and is requeued.
        assert!(
            task.contains("#SBATCH --signal=B:USR1@120\n#SBATCH --requeue\n"),
            "{task}"
        );
        assert!(
            task.contains("if [ \"$rc\" -eq 5 ]; then\n    scontrol requeue"),
            "{task}"
        );
        let (_, sub) = sbatch_commands(Path::new("out/s"));
        assert!(sub.iter().any(|a| a == "--dependency=afterok:PREP_JOB_ID"));
        // On GPU nodes an array index runs a group of tasks that share one engine: here the six
        // tasks (two paths, three seeds of one size) are one group.
        let gpu = SlurmConfig {
            gpus_per_task: 1,
            ..slurm
        };
        assert_eq!(task_groups(&plan).unwrap(), vec![vec![0, 1, 2, 3, 4, 5]]);
        let (_, task) = sbatch_scripts(Path::new("/opt/triax"), Path::new("out/s"), &plan, &gpu);
        assert!(task.contains("#SBATCH --array=0-0%4\n"), "{task}");
        assert!(task.contains("#SBATCH --gres=gpu:1\n"), "{task}");
        assert!(
            task.contains("study group out/s \"$SLURM_ARRAY_TASK_ID\"")
                && task.contains("--backend gpu"),
            "{task}"
        );
    }
}
