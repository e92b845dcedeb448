//! The study file and its expansion into a plan: the grid's product crossed with the list, each
//! combination a task, and the preparations the tasks share.

use super::readings::{default_readings, Reading};
use super::slurm::SlurmConfig;
use crate::config::Config;
use crate::engine::BackendChoice;
use crate::error::{Class, ResultExt};
use crate::records::identity::shear_only;
use crate::records::StressPath;
use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};

/// A study file (TOML).
#[derive(Clone, Debug, Default, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// Name of the study (job names, figure titles); default: the file's stem.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Base config, relative to the study file; default: the built-in paper config.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// A saved sample, relative to the study file, that every task shears instead of preparing
    /// one: its own config (with `--set`) is then the base, `base` must be absent and every key is
    /// a shear key (e.g. `triax sweep`'s time steps on one sample).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample: Option<String>,
    /// The task every other is measured against (`collect` adds the errors to study.csv and
    /// draws the speed–accuracy charts); none for a study without one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_task: Option<usize>,
    /// Config keys that, in this study, change the shear only: tasks that differ in them share a
    /// sample, prepared with the base value (e.g. `run.dt` to compare time steps from one sample).
    /// `shear.*` and `material.friction` always do.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shear_only_keys: Vec<String>,
    /// Every combination of these values is a task: `"key" = [v1, v2, ...]`. Keys are config keys,
    /// `path` (`"ctc"` / `"psc"`) or `backend` (`"cpu"` / `"gpu"` / `"auto"`).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub grid: toml::Table,
    /// Override sets, each crossed with the grid (e.g. a pressure with its matching preparation
    /// pressure); none means one empty set.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub list: Vec<toml::Table>,
    /// What `collect` reads from the runs besides study.csv (`readings::Reading`); default:
    /// `["envelope"]`, with `"speed_accuracy"` where `reference_task` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub readings: Option<Vec<Reading>>,
    #[serde(default, skip_serializing_if = "SlurmConfig::is_default")]
    pub slurm: SlurmConfig,
}

/// One override, `key=value` with a TOML value.
pub type Override = (String, String);

/// One shear of a study.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    pub id: usize,
    pub prep: usize,
    pub path: StressPath,
    /// `None`: the backend the runner was started with.
    pub backend: Option<BackendChoice>,
    pub overrides: Vec<Override>,
}

/// One preparation of a study: the overrides that make its sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Prep {
    pub id: usize,
    pub overrides: Vec<Override>,
}

/// A study expanded: what to prepare and what to shear.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub name: String,
    /// The study file's `reference_task`.
    pub reference: Option<usize>,
    /// What `collect` reads (the study file's `readings`, or their default).
    pub readings: Vec<Reading>,
    /// The base config (study base + command-line `--set`), as TOML.
    pub base: String,
    pub preps: Vec<Prep>,
    pub tasks: Vec<Task>,
    /// The study file's `sample`: `write_plan` copies it in as preparation 0 (None once written).
    pub source: Option<PathBuf>,
}

fn sets(o: &[Override]) -> Vec<String> {
    o.iter().map(|(k, v)| format!("{k}={v}")).collect()
}

pub fn overrides_text(o: &[Override]) -> String {
    sets(o).join(";")
}

pub fn parse_overrides(s: &str) -> Result<Vec<Override>> {
    s.split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            p.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .ok_or_else(|| anyhow!("override '{p}' is not key=value"))
        })
        .collect()
}

/// The config of a set of overrides on the base.
pub fn config_of(base: &str, o: &[Override]) -> Result<Config> {
    Config::from_toml(base, &sets(o))
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("{s:?}"),
        other => other.to_string(),
    }
}

/// One setting of a task as the study file gives it: a key (a config key, `path` or `backend`)
/// and its TOML value.
type Setting = (String, toml::Value);

/// Every combination of the grid's values, in the grid's key order.
fn grid_combinations(grid: &toml::Table) -> Result<Vec<Vec<Setting>>> {
    let mut combos: Vec<Vec<Setting>> = vec![Vec::new()];
    for (key, values) in grid {
        let toml::Value::Array(values) = values else {
            bail!("study grid: '{key}' must be an array of values");
        };
        if values.is_empty() {
            bail!("study grid: '{key}' has no values");
        }
        combos = combos
            .iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((key.clone(), v.clone()));
                    c
                })
            })
            .collect();
    }
    Ok(combos)
}

/// The list's override sets; none is one empty set.
fn list_sets(list: &[toml::Table]) -> Vec<Vec<Setting>> {
    if list.is_empty() {
        return vec![Vec::new()];
    }
    list.iter()
        .map(|t| t.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .collect()
}

/// A task's stress path (CTC unless it says), its backend, and its config overrides. `path` and
/// `backend` are read through their names (an unknown one lists the choices).
fn split_settings<'a>(
    settings: impl Iterator<Item = &'a Setting>,
) -> Result<(StressPath, Option<BackendChoice>, Vec<Override>)> {
    let mut path = StressPath::Ctc;
    let mut backend = None;
    let mut overrides = Vec::new();
    for (k, v) in settings {
        match k.as_str() {
            "path" => path = v.clone().try_into().context("study: path")?,
            "backend" => backend = Some(v.clone().try_into().context("study: backend")?),
            _ => overrides.push((k.clone(), value_text(v))),
        }
    }
    Ok((path, backend, overrides))
}

/// The preparations of a plan being expanded: two tasks share one when their configs agree
/// outside the shear's keys.
struct Preps<'a> {
    file: &'a StudyFile,
    base: &'a str,
    preps: Vec<Prep>,
    /// The config each preparation makes, shear keys reset (as TOML).
    keys: Vec<String>,
}

impl Preps<'_> {
    /// The preparation of a task with these config overrides (a new one if none makes its sample).
    fn of(&mut self, overrides: &[Override]) -> Result<usize> {
        let prep_over: Vec<Override> = overrides
            .iter()
            .filter(|(k, _)| {
                self.file.sample.is_none()
                    && !shear_only(k)
                    && !self.file.shear_only_keys.contains(k)
            })
            .cloned()
            .collect();
        let mut key_cfg = config_of(self.base, &prep_over)?;
        key_cfg.shear = Default::default();
        key_cfg.material.friction = 0.0;
        let key = key_cfg.to_toml();
        if let Some(p) = self.keys.iter().position(|k| *k == key) {
            return Ok(p);
        }
        self.keys.push(key);
        self.preps.push(Prep {
            id: self.preps.len(),
            overrides: prep_over,
        });
        Ok(self.preps.len() - 1)
    }
}

/// Expand a study file: the grid's product crossed with the list. Every task's config is built
/// (and so validated) here, before anything runs; a bad key or value names the task's overrides,
/// a declared reading the tasks cannot give is refused (`readings::check`).
pub fn expand(file: &StudyFile, name: &str, base: &str) -> Result<Plan> {
    let combos = grid_combinations(&file.grid)?;
    let mut preps = Preps {
        file,
        base,
        preps: Vec::new(),
        keys: Vec::new(),
    };
    let mut tasks = Vec::new();
    for l in &list_sets(&file.list) {
        for g in &combos {
            let (path, backend, overrides) = split_settings(g.iter().chain(l))?;
            let what = || format!("study task {}: {}", tasks.len(), overrides_text(&overrides));
            let cfg = config_of(base, &overrides).with_context(what)?;
            path.definition(cfg.shear.path, cfg.shear.b)
                .with_context(what)?;
            tasks.push(Task {
                id: tasks.len(),
                prep: preps.of(&overrides)?,
                path,
                backend,
                overrides,
            });
        }
    }
    let readings = (file.readings.clone()).unwrap_or_else(|| default_readings(file.reference_task));
    let plan = Plan {
        name: name.to_string(),
        reference: file.reference_task,
        readings,
        base: base.to_string(),
        preps: preps.preps,
        tasks,
        source: None,
    };
    super::readings::check(&plan)?;
    Ok(plan)
}

/// Read a study file and expand it with the command line's `--set` values applied to its base;
/// a key the study sets itself is the `--set`'s in every task, said on the console (`sets`).
pub fn load(path: &Path, cli_sets: &[String]) -> Result<(StudyFile, Plan)> {
    (|| -> Result<(StudyFile, Plan)> {
        let text = std::fs::read_to_string(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => {
                anyhow!("it does not exist (the shipped study files are in configs/studies/)")
            }
            _ => anyhow::Error::new(e).context("cannot read it"),
        })?;
        let mut file: StudyFile = toml::from_str(&text).map_err(|e| {
            let sections = ["sample", "prepare", "material", "shear", "run", "program"];
            match toml::from_str::<toml::Table>(&text) {
                // A run's config: what a study varies, not a study.
                Ok(t) if sections.iter().any(|k| t.contains_key(*k)) => anyhow!(
                    "it is a run's config ([sample], [shear], …), not a study file: run it with \
                     `triax paper --config` or `triax shear --config`, or name it as a study's \
                     `base = \"…\"` (configs/studies/ has study files)"
                ),
                _ => anyhow!("{}", e.message()),
            }
        })?;
        // `--set slurm.KEY=VALUE` sets the study file's [slurm]; the others, its configs.
        let (slurm_sets, cli_sets): (Vec<&String>, Vec<&String>) = cli_sets
            .iter()
            .partition(|s| s.trim_start().starts_with("slurm."));
        let slurm_sets: Vec<String> = slurm_sets
            .iter()
            .map(|s| s.trim_start()["slurm.".len()..].to_string())
            .collect();
        file.slurm = file.slurm.with_sets(&slurm_sets)?;
        let cli_sets: Vec<String> = cli_sets.into_iter().cloned().collect();
        let cli_sets = cli_sets.as_slice();
        let replaced = super::sets::yield_to_sets(&mut file, cli_sets);
        let dir = path.parent().unwrap_or(Path::new("."));
        let (base, source) = match &file.sample {
            Some(sample) => {
                if file.base.is_some() {
                    bail!("a study names a base config or a sample, not both");
                }
                let source = dir.join(sample);
                let loaded = crate::sample::load(&source)
                    .with_context(|| format!("its sample {}", source.display()))?;
                let base = Config::from_toml(&loaded.config.to_toml(), cli_sets)?;
                (base, Some(source))
            }
            None => {
                let base_path = file.base.as_ref().map(|b| dir.join(b));
                (Config::load(base_path.as_deref(), cli_sets)?, None)
            }
        };
        let name = file.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into())
        });
        let mut plan = expand(&file, &name, &base.to_toml())?;
        super::sets::check_sets_reach(&plan, cli_sets)?;
        for line in &replaced {
            crate::run::log(&format!("study {name}: {line}"));
        }
        plan.source = source;
        Ok((file, plan))
    })()
    .with_context(|| format!("study {}", path.display()))
    .class(Class::BadInput)
}

#[cfg(test)]
mod tests {
    use super::super::testing::plan as study;
    use super::*;

    #[test]
    fn grid_times_list_with_shared_preparations() {
        let plan = study(
            r#"
            [grid]
            path = ["ctc", "psc"]
            "sample.seed" = [1, 2]
            [[list]]
            "prepare.pressure" = 50e3
            "shear.confining_pressure" = 50e3
            [[list]]
            "prepare.pressure" = 100e3
            "shear.confining_pressure" = 100e3
            "#,
        );
        // 2 paths × 2 seeds × 2 pressures; a preparation per (seed, pressure), shared by paths.
        assert_eq!(plan.tasks.len(), 8);
        assert_eq!(plan.preps.len(), 4);
        for p in 0..4 {
            let users: Vec<&Task> = plan.tasks.iter().filter(|t| t.prep == p).collect();
            assert_eq!(users.len(), 2);
            assert_ne!(users[0].path, users[1].path);
            assert_eq!(users[0].overrides, users[1].overrides);
        }
        // The preparation's overrides leave out the shear's keys.
        assert!(plan
            .preps
            .iter()
            .all(|p| p.overrides.iter().all(|(k, _)| !k.starts_with("shear."))));
        // Ids are positions.
        assert!(plan.tasks.iter().enumerate().all(|(k, t)| t.id == k));
    }

    /// A run's config given as the study file was "unknown field `material`": it says what it is.
    #[test]
    fn a_runs_config_as_a_study_file_says_what_it_is() {
        let dir = crate::output::scratch_dir("study-of-a-config");
        let file = dir.join("paper.toml");
        std::fs::write(&file, "[material]\nfriction = 0.5\n").unwrap();
        let err = format!("{:#}", load(&file, &[]).unwrap_err());
        assert!(
            err.contains("a run's config") && err.contains("base = "),
            "{err}"
        );
        std::fs::write(&file, "bogus = 1\n[grid]\npath = [\"ctc\"]\n").unwrap();
        let err = format!("{:#}", load(&file, &[]).unwrap_err());
        assert!(err.contains("unknown field `bogus`"), "{err}");
    }

    #[test]
    fn shear_keys_and_friction_share_the_sample() {
        let plan = study(
            r#"
            [grid]
            "shear.strain_per_step" = [2e-7, 4e-7, 1e-6]
            "material.friction" = [0.3, 0.5]
            "#,
        );
        assert_eq!(plan.tasks.len(), 6);
        assert_eq!(plan.preps.len(), 1);
    }

    #[test]
    fn preparation_friction_makes_its_own_sample() {
        let plan = study("[grid]\n\"prepare.friction\" = [0.0, 0.02]\npath = [\"ctc\", \"psc\"]\n");
        assert_eq!(plan.tasks.len(), 4);
        assert_eq!(plan.preps.len(), 2);
    }

    #[test]
    fn shear_only_keys_share_the_sample() {
        let plan = study(
            "shear_only_keys = [\"run.dt\"]\n[[list]]\n[[list]]\n\"run.dt\" = 5e-7\n[[list]]\n\"run.servo_interval\" = 20\n",
        );
        assert_eq!(plan.tasks.len(), 3);
        // The dt task shares the base sample; the servo interval still makes its own.
        assert_eq!(
            plan.tasks.iter().map(|t| t.prep).collect::<Vec<_>>(),
            [0, 0, 1]
        );
        assert!(plan.preps[0].overrides.is_empty());
    }

    #[test]
    fn bad_keys_and_values_name_the_task() {
        let file: StudyFile = toml::from_str("[grid]\n\"material.kn\" = [1e6, -1.0]\n").unwrap();
        let e = format!("{:#}", expand(&file, "t", "").unwrap_err());
        assert!(e.contains("task 1") && e.contains("material.kn"), "{e}");
        let file: StudyFile = toml::from_str("[grid]\n\"shear.nope\" = [1]\n").unwrap();
        assert!(format!("{:#}", expand(&file, "t", "").unwrap_err()).contains("shear.nope"));
        assert!(toml::from_str::<StudyFile>("[grids]\n").is_err());
    }

    #[test]
    fn an_unknown_path_or_backend_lists_the_choices() {
        for (text, choices) in [
            ("[grid]\npath = [\"foo\"]\n", "choices: ctc, psc"),
            ("[[list]]\nbackend = \"tpu\"\n", "choices: cpu, gpu, auto"),
        ] {
            let file: StudyFile = toml::from_str(text).unwrap();
            let e = format!("{:#}", expand(&file, "t", "").unwrap_err());
            assert!(e.contains(choices), "{e}");
        }
    }

    #[test]
    fn paths_and_backends_are_read_by_name() {
        let plan = study("[grid]\npath = [\"psc\"]\nbackend = [\"gpu\", \"auto\"]\n");
        let got: Vec<_> = plan.tasks.iter().map(|t| (t.path, t.backend)).collect();
        assert_eq!(
            got,
            [
                (StressPath::Psc, Some(BackendChoice::Gpu)),
                (StressPath::Psc, Some(BackendChoice::Auto))
            ]
        );
        assert!(plan.tasks.iter().all(|t| t.overrides.is_empty()));
    }

    #[test]
    fn a_study_file_value_round_trips_through_its_text() {
        let text = "name = \"s\"\nreference_task = 0\n[grid]\nbackend = [\"cpu\"]\n[[list]]\n\"run.dt\" = 5e-7\n";
        let file: StudyFile = toml::from_str(text).unwrap();
        let back: StudyFile = toml::from_str(&toml::to_string(&file).unwrap()).unwrap();
        assert_eq!(
            expand(&back, "s", "").unwrap(),
            expand(&file, "s", "").unwrap()
        );
        assert!(!toml::to_string(&file).unwrap().contains("slurm"));
    }

    #[test]
    fn overrides_round_trip_through_the_csv_text() {
        let o = vec![
            ("prepare.method".to_string(), "\"damped\"".to_string()),
            ("prepare.stages".to_string(), "[0.5, 1.0]".to_string()),
            ("shear.max_axial_strain".to_string(), "0.01".to_string()),
        ];
        assert_eq!(parse_overrides(&overrides_text(&o)).unwrap(), o);
        let cfg = config_of("", &o).unwrap();
        assert_eq!(cfg.prepare.stages, vec![0.5, 1.0]);
        assert_eq!(cfg.shear.max_axial_strain, 0.01);
    }
}
