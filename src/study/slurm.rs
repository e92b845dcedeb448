//! The Slurm runner: two job arrays, the preparations and then the tasks (`--dependency=afterany`),
//! each array task a `triax study prep|task|group DIR K` that finds its job in the plan files.

use super::jobs::task_groups;
use super::plan::Plan;
use crate::engine::{Backend, BackendChoice, GpuPrecision};
use crate::error::{tag, Class};
use anyhow::{anyhow, bail, Context, Result};
use std::path::Path;

/// Resources of each Slurm array task: the study file's `[slurm]` section, each key also
/// `--set slurm.KEY=VALUE` on the study's command line.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmConfig {
    /// CPUs per task (default 2); also the task's `--threads`.
    pub cpus_per_task: u32,
    /// GPUs per task (default 0): with 1 or more, `--gres=gpu:N` and the GPU backend.
    pub gpus_per_task: u32,
    /// Time limit per task, Slurm's format (default "04:00:00"): `--time`.
    pub time: String,
    /// Partition (default: the cluster's default): `--partition`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partition: Option<String>,
    /// Account charged (default: the user's default): `--account`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub account: Option<String>,
    /// Quality of service (default: the cluster's): `--qos`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub qos: Option<String>,
    /// Memory per node, Slurm's format, e.g. "8G" (default: the cluster's): `--mem`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mem: Option<String>,
    /// Shell lines each batch script runs before triax, in order (default none), e.g.
    /// `["module load cuda/12", "source ~/venv/bin/activate"]`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub setup: Vec<String>,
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
            account: None,
            qos: None,
            mem: None,
            setup: Vec::new(),
            max_parallel: 16,
        }
    }
}

/// The keys of `[slurm]`, in the order of the struct.
const KEYS: &str =
    "cpus_per_task, gpus_per_task, time, partition, account, qos, mem, setup, max_parallel";

impl SlurmConfig {
    /// Whether it is the default (a study file that names no `[slurm]`, as `triax sweep`'s).
    pub fn is_default(&self) -> bool {
        *self == SlurmConfig::default()
    }

    /// This with `--set slurm.KEY=VALUE` settings applied (`sets` without their `slurm.`
    /// prefix). VALUE is TOML (`4`, `"gpu"`, `["module load cuda"]`); a bare word is taken as
    /// text (`--set slurm.partition=gpu`).
    pub fn with_sets(&self, sets: &[String]) -> Result<SlurmConfig> {
        let toml::Value::Table(mut table) =
            toml::Value::try_from(self).expect("the slurm section serialises")
        else {
            unreachable!("a struct serialises as a table")
        };
        for set in sets {
            let Some((key, value)) = set.split_once('=') else {
                bail!("--set slurm.{set}: not KEY=VALUE");
            };
            let key = key.trim();
            let value = value.trim();
            let typed = toml::from_str::<toml::Table>(&format!("v = {value}"))
                .ok()
                .and_then(|mut t| t.remove("v"));
            let mut with = |v: toml::Value| {
                let mut t = table.clone();
                t.insert(key.to_string(), v);
                toml::Value::Table(t.clone())
                    .try_into::<SlurmConfig>()
                    .map(|_| t)
            };
            table = match typed.map(&mut with) {
                Some(Ok(t)) => t,
                _ => with(toml::Value::String(value.to_string())).map_err(|e| {
                    anyhow::anyhow!(
                        "--set slurm.{key}={value}: {} (the [slurm] keys: {KEYS})",
                        e.message()
                    )
                })?,
            };
        }
        let cfg: SlurmConfig = toml::Value::Table(table)
            .try_into()
            .expect("every set was checked");
        cfg.validate()?;
        Ok(cfg)
    }

    /// Every value goes into a batch script on a line of its own: none may hold a line break.
    pub fn validate(&self) -> Result<()> {
        let texts = [
            ("time", Some(&self.time)),
            ("partition", self.partition.as_ref()),
            ("account", self.account.as_ref()),
            ("qos", self.qos.as_ref()),
            ("mem", self.mem.as_ref()),
        ];
        let setup = self.setup.iter().map(|l| ("setup", Some(l)));
        for (key, text) in texts.into_iter().chain(setup) {
            if let Some(t) = text.filter(|t| t.contains(['\n', '\r'])) {
                bail!("[slurm] {key} = {t:?}: a line break in a batch script's option; give one line (setup: one array entry a line)");
            }
        }
        Ok(())
    }

    /// The `#SBATCH` lines of the options that are set.
    fn options(&self) -> String {
        let mut s = format!("#SBATCH --time={}\n", self.time);
        for (flag, v) in [
            ("partition", &self.partition),
            ("account", &self.account),
            ("qos", &self.qos),
            ("mem", &self.mem),
        ] {
            if let Some(v) = v {
                s += &format!("#SBATCH --{flag}={v}\n");
            }
        }
        s
    }
}

/// The engine every array task runs, decided once at submission (the login node has no GPU to
/// ask) from the study's engine flags and `[slurm]`, and written into the batch scripts: a flag
/// that Slurm's resources contradict is refused, never dropped.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmEngine {
    pub backend: Backend,
    /// Passed on to GPU tasks (`--gpu-precision`).
    pub gpu_precision: GpuPrecision,
    /// Passed on to GPU tasks (`--adapter`) where one was named.
    pub adapter: Option<String>,
}

impl SlurmEngine {
    /// `backend` auto follows `slurm.gpus_per_task`; cpu with GPUs asked for, or gpu without,
    /// is bad input (exit 2) naming the key to change.
    pub fn decide(
        slurm: &SlurmConfig,
        backend: BackendChoice,
        gpu_precision: GpuPrecision,
        adapter: Option<String>,
    ) -> Result<SlurmEngine> {
        let gpus = slurm.gpus_per_task;
        let backend = match (backend, gpus > 0) {
            (BackendChoice::Gpu, false) => {
                return Err(tag(
                    anyhow!(
                    "--backend gpu under --runner slurm needs GPU nodes: slurm.gpus_per_task is 0 \
                         (set it in the study's [slurm] or --set slurm.gpus_per_task=1)"
                ),
                    Class::BadInput,
                ))
            }
            (BackendChoice::Cpu, true) => {
                return Err(tag(
                    anyhow!(
                        "--backend cpu under --runner slurm, but slurm.gpus_per_task = {gpus} asks \
                         for GPU nodes: set slurm.gpus_per_task=0 or drop --backend cpu"
                    ),
                    Class::BadInput,
                ))
            }
            (_, true) => Backend::Gpu,
            (_, false) => Backend::Cpu,
        };
        Ok(SlurmEngine {
            backend,
            gpu_precision,
            adapter,
        })
    }

    /// The engine flags of a task's command line.
    fn flags(&self) -> String {
        let mut f = format!("--backend {}", self.backend);
        if self.backend == Backend::Gpu {
            f += &format!(" --gpu-precision {}", self.gpu_precision);
            if let Some(a) = &self.adapter {
                f += &format!(" --adapter '{}'", a.replace('\'', "'\\''"));
            }
        }
        f
    }
}

/// The Slurm runner's two batch scripts: an array over the pending preparations, and an array
/// over the tasks that runs after it (`--dependency=afterany`, added at submission: `afterok` held
/// every task, pending for ever, once one preparation failed, where now only that preparation's
/// tasks fail, naming it (`files::prep_failure`); a preparation that requeues itself still holds
/// the tasks until it ends, as measured on the one-node cluster). Each array
/// task runs `triax study prep|task DIR $SLURM_ARRAY_TASK_ID`, which finds its parameters in
/// DIR/preps.csv or DIR/tasks.csv (finished ones return at once).
pub fn sbatch_scripts(
    exe: &Path,
    dir: &Path,
    plan: &Plan,
    slurm: &SlurmConfig,
    engine: &SlurmEngine,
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
        s += &slurm.options();
        s += &format!("#SBATCH --output={}/logs/{what}-%a.log\n", dir.display());
        // Ahead of the time limit (and on preemption, SIGTERM) the task writes its checkpoint
        // and exits 5; the script requeues it, and the requeued task resumes (`--resume` is
        // implied: finished runs are kept, checkpointed ones go on).
        s += "#SBATCH --signal=B:USR1@120\n#SBATCH --requeue\n";
        for line in &slurm.setup {
            s += line;
            s.push('\n');
        }
        s += &format!(
            "{} study {what} {} \"$SLURM_ARRAY_TASK_ID\" --threads {} {} &\n",
            exe.display(),
            dir.display(),
            slurm.cpus_per_task.max(1),
            engine.flags()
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
        "--dependency=afterany:PREP_JOB_ID".into(),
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
    engine: &SlurmEngine,
) -> Result<(Vec<String>, Vec<String>)> {
    let (prep_sh, task_sh) = sbatch_scripts(exe, dir, plan, slurm, engine);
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
    use crate::testing::assert_holds;

    #[test]
    fn sbatch_scripts_hold_the_array_and_the_dependency() {
        let plan = study("[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2, 3]\n");
        let slurm = SlurmConfig {
            max_parallel: 4,
            partition: Some("short".into()),
            ..Default::default()
        };
        let cpu = auto(&slurm);
        let (prep, task) = scripts(&plan, &slurm, &cpu);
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
        assert!(!task.contains("--account") && !task.contains("--qos") && !task.contains("--mem"));
        let (_, sub) = sbatch_commands(Path::new("out/s"));
        assert!(sub.iter().any(|a| a == "--dependency=afterany:PREP_JOB_ID"));
        // On GPU nodes an array index runs a group of tasks that share one engine: here the six
        // tasks (two paths, three seeds of one size) are one group.
        let gpu = SlurmConfig {
            gpus_per_task: 1,
            ..slurm
        };
        assert_eq!(task_groups(&plan).unwrap(), vec![vec![0, 1, 2, 3, 4, 5]]);
        let engine = auto(&gpu);
        let (_, task) = scripts(&plan, &gpu, &engine);
        assert!(task.contains("#SBATCH --array=0-0%4\n"), "{task}");
        assert!(task.contains("#SBATCH --gres=gpu:1\n"), "{task}");
        assert_holds(
            &task,
            &[
                "study group out/s \"$SLURM_ARRAY_TASK_ID\"",
                "--backend gpu",
            ],
        );
    }

    #[test]
    fn account_qos_memory_time_and_setup_reach_every_batch_script() {
        let plan = study("[grid]\npath = [\"ctc\", \"psc\"]\n");
        let file: crate::study::plan::StudyFile = toml::from_str(
            "[slurm]\naccount = \"geo\"\nqos = \"long\"\nmem = \"16G\"\ntime = \"12:00:00\"\n\
             setup = [\"module load cuda/12\", \"source env/bin/activate\"]\n",
        )
        .unwrap();
        for script in <[String; 2]>::from(scripts(&plan, &file.slurm, &auto(&file.slurm))) {
            let options = [
                "#SBATCH --account=geo\n",
                "#SBATCH --qos=long\n",
                "#SBATCH --mem=16G\n",
                "#SBATCH --time=12:00:00\n",
            ];
            assert_holds(&script, &options);
            // The setup, in order, after the options and before triax.
            let at = |t: &str| script.find(t).unwrap_or_else(|| panic!("{t} in\n{script}"));
            assert!(at("#SBATCH --requeue") < at("module load cuda/12\n"));
            assert!(at("module load cuda/12\n") < at("source env/bin/activate\n"));
            assert!(at("source env/bin/activate\n") < at("/opt/triax study "));
        }
    }

    #[test]
    fn slurm_keys_are_set_from_the_command_line_as_toml_or_bare_text() {
        let sets = |s: &[&str]| s.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let c = SlurmConfig::default()
            .with_sets(&sets(&[
                "partition=gpu",
                "account=\"geo-7\"",
                "cpus_per_task=8",
                "time=1-00:00:00",
                "setup=[\"module load cuda\"]",
            ]))
            .unwrap();
        assert_eq!(c.partition.as_deref(), Some("gpu"));
        assert_eq!(c.account.as_deref(), Some("geo-7"));
        assert_eq!((c.cpus_per_task, c.time.as_str()), (8, "1-00:00:00"));
        assert_eq!(c.setup, ["module load cuda"]);
        // A number where text is wanted is the text.
        assert_eq!(
            SlurmConfig::default()
                .with_sets(&sets(&["account=1234"]))
                .unwrap()
                .account
                .as_deref(),
            Some("1234")
        );
        for (set, says) in [
            ("acount=geo", "the [slurm] keys: cpus_per_task"),
            ("cpus_per_task=many", "slurm.cpus_per_task=many"),
            ("qos=\"a\\nb\"", "line break"),
        ] {
            let e = SlurmConfig::default().with_sets(&sets(&[set])).unwrap_err();
            assert!(format!("{e:#}").contains(says), "{set}: {e:#}");
        }
    }

    /// The two batch scripts of `plan` for the study in out/s, triax at /opt/triax.
    fn scripts(plan: &Plan, slurm: &SlurmConfig, engine: &SlurmEngine) -> (String, String) {
        sbatch_scripts(
            Path::new("/opt/triax"),
            Path::new("out/s"),
            plan,
            slurm,
            engine,
        )
    }

    /// The engine the flags' defaults give under `slurm`.
    fn auto(slurm: &SlurmConfig) -> SlurmEngine {
        SlurmEngine::decide(slurm, BackendChoice::Auto, GpuPrecision::Df, None).unwrap()
    }

    #[test]
    fn the_gpu_precision_and_adapter_reach_gpu_tasks_and_a_contradicted_backend_is_refused() {
        let plan = study("[grid]\npath = [\"ctc\", \"psc\"]\n");
        let gpu = SlurmConfig {
            gpus_per_task: 1,
            ..Default::default()
        };
        let engine = SlurmEngine::decide(
            &gpu,
            BackendChoice::Auto,
            GpuPrecision::F64,
            Some("H100".into()),
        )
        .unwrap();
        let (prep, task) = scripts(&plan, &gpu, &engine);
        for script in [&prep, &task] {
            assert!(
                script.contains("--backend gpu --gpu-precision f64 --adapter 'H100' &"),
                "{script}"
            );
        }
        // The CPU nodes' tasks get no GPU flags.
        let cpu = SlurmConfig::default();
        let engine = SlurmEngine::decide(&cpu, BackendChoice::Cpu, GpuPrecision::F64, None);
        let (_, task) = scripts(&plan, &cpu, &engine.unwrap());
        assert!(task.contains("--backend cpu &"), "{task}");
        // A flag that the resources contradict is refused, not dropped.
        for (slurm, backend, key) in [
            (&cpu, BackendChoice::Gpu, "slurm.gpus_per_task is 0"),
            (&gpu, BackendChoice::Cpu, "slurm.gpus_per_task = 1"),
        ] {
            let e = SlurmEngine::decide(slurm, backend, GpuPrecision::Df, None).unwrap_err();
            assert_eq!(crate::error::class_of(&e), Class::BadInput);
            assert!(format!("{e:#}").contains(key), "{e}");
        }
    }
}
