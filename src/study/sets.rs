//! The command line's `--set` over a study file's own values. A `--set` changes the base of every
//! task; where the study's grid or `[[list]]` sets that key itself, the task's own value would
//! win and the `--set` reach none of them, without a word (a study to 0.58 ran to its 0.5). The
//! command line has the last word, as for every other command: the key leaves the study's own
//! settings, every task takes the base's (the `--set`'s) value, and the console says what was
//! replaced (docs/studies.md says why this rule and not a refusal).

use super::plan::{config_of, Plan, StudyFile};
use anyhow::{bail, Result};

/// The key of a `--set key=value` (None where it is not one: the config's parser names that).
fn key_of(set: &str) -> Option<&str> {
    set.split_once('=').map(|(k, _)| k.trim())
}

/// The `--set`s that count: each key's last (the base takes them in order).
fn last_sets(cli_sets: &[String]) -> Vec<&String> {
    (cli_sets.iter().enumerate())
        .filter(|&(k, set)| {
            let key = key_of(set);
            !cli_sets[k + 1..].iter().any(|later| key_of(later) == key)
        })
        .map(|(_, set)| set)
        .collect()
}

/// Task ids as ranges: `0-7,16-25`.
fn ranges(ids: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut k = 0;
    while k < ids.len() {
        let mut j = k;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        out.push(match j - k {
            0 => ids[k].to_string(),
            _ => format!("{}-{}", ids[k], ids[j]),
        });
        k = j + 1;
    }
    out.join(",")
}

fn tasks_word(ids: &[usize]) -> String {
    let s = if ids.len() == 1 { "" } else { "s" };
    format!("task{s} {}", ranges(ids))
}

/// The number of grid combinations of `file` (each list entry is crossed with every one).
fn combinations(file: &StudyFile) -> usize {
    (file.grid.values())
        .map(|v| v.as_array().map_or(1, Vec::len))
        .product()
}

/// Take out of `file` every key a command-line `--set` of `cli_sets` gives, so that its tasks
/// take the base's value; what was replaced, a line for the console per `--set`. A grid key goes
/// as a whole (its tasks, one per value, become one); a `[[list]]` entry's value is named with
/// the tasks it made (ids as the plan numbers them, after the grid's keys went).
pub fn yield_to_sets(file: &mut StudyFile, cli_sets: &[String]) -> Vec<String> {
    let mut notes = Vec::new();
    let cli_sets = last_sets(cli_sets);
    for set in &cli_sets {
        let Some(key) = key_of(set) else { continue };
        let before = combinations(file) * file.list.len().max(1);
        if let Some(values) = file.grid.remove(key) {
            let shown: Vec<String> = (values.as_array().into_iter().flatten())
                .map(ToString::to_string)
                .collect();
            let after = combinations(file) * file.list.len().max(1);
            let merged = match after < before {
                true => format!(": {before} tasks are {after}"),
                false => String::new(),
            };
            notes.push(format!(
                "--set {set} replaces the study file's grid of {key} ({}){merged}",
                shown.join(", ")
            ));
        }
    }
    let per_entry = combinations(file);
    for set in &cli_sets {
        let Some(key) = key_of(set) else { continue };
        // The entries' values in their order, each with the tasks it made.
        let mut replaced: Vec<(String, Vec<usize>)> = Vec::new();
        for (l, entry) in file.list.iter_mut().enumerate() {
            let Some(value) = entry.remove(key) else {
                continue;
            };
            let ids = (l * per_entry..(l + 1) * per_entry).collect::<Vec<_>>();
            match replaced.iter_mut().find(|(v, _)| *v == value.to_string()) {
                Some((_, all)) => all.extend(ids),
                None => replaced.push((value.to_string(), ids)),
            }
        }
        if !replaced.is_empty() {
            let parts: Vec<String> = (replaced.iter())
                .map(|(v, ids)| format!("{v} in {}", tasks_word(ids)))
                .collect();
            notes.push(format!(
                "--set {set} replaces the study file's own {key}: {}",
                parts.join(", ")
            ));
        }
    }
    notes
}

/// Refuse (bad input) a `--set` that a task still overrides after `yield_to_sets`: a key the
/// study sets in part (`program.stages` against `--set program.stage.2.until.above`), which
/// neither the task's value nor the `--set`'s can be taken whole for. Names the key and tasks.
pub fn check_sets_reach(plan: &Plan, cli_sets: &[String]) -> Result<()> {
    for set in last_sets(cli_sets) {
        let mut missed = Vec::new();
        for t in &plan.tasks {
            let own = config_of(&plan.base, &t.overrides)?.to_toml();
            let again = crate::config::Config::from_toml(&own, std::slice::from_ref(set))?;
            if again.to_toml() != own {
                missed.push(t.id);
            }
        }
        if !missed.is_empty() {
            bail!(
                "--set {set} does not reach {} of {} tasks ({}): the study file sets a part of \
                 {} there itself; set it in the study file, or the whole key with --set",
                missed.len(),
                plan.tasks.len(),
                tasks_word(&missed),
                key_of(set).unwrap_or(set)
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_run_together() {
        assert_eq!(ranges(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        assert_eq!(tasks_word(&[3]), "task 3");
    }

    #[test]
    fn every_task_takes_the_command_lines_value() {
        let mut file: StudyFile = toml::from_str(
            "[grid]\n\"sample.seed\" = [1, 2]\n\
             [[list]]\n\"shear.max_axial_strain\" = 0.5\n\
             [[list]]\npath = \"cv\"\n\"shear.max_axial_strain\" = 0.3\n",
        )
        .unwrap();
        let sets = ["shear.max_axial_strain=58%".to_string()];
        let notes = yield_to_sets(&mut file, &sets);
        assert_eq!(
            notes,
            [
                "--set shear.max_axial_strain=58% replaces the study file's own \
              shear.max_axial_strain: 0.5 in tasks 0-1, 0.3 in tasks 2-3"
            ]
        );
        let base = crate::config::Config::from_toml("", &sets)
            .unwrap()
            .to_toml();
        let plan = super::super::expand(&file, "t", &base).unwrap();
        for t in &plan.tasks {
            let cfg = config_of(&plan.base, &t.overrides).unwrap();
            assert_eq!(cfg.shear.max_axial_strain, 0.58);
        }
        check_sets_reach(&plan, &sets).unwrap();
    }

    #[test]
    fn a_grid_key_set_says_how_many_tasks_it_merged_where_it_merged_any() {
        let mut file: StudyFile =
            toml::from_str("[grid]\n\"sample.particles\" = [1000]\npath = [\"ctc\", \"psc\"]\n")
                .unwrap();
        let notes = yield_to_sets(&mut file, &["sample.particles=8000".to_string()]);
        assert_eq!(
            notes,
            ["--set sample.particles=8000 replaces the study file's grid of sample.particles (1000)"]
        );
        let mut file: StudyFile =
            toml::from_str("[grid]\n\"sample.seed\" = [1, 2]\npath = [\"ctc\", \"psc\"]\n")
                .unwrap();
        let notes = yield_to_sets(&mut file, &["sample.seed=3".to_string()]);
        assert!(notes[0].ends_with("(1, 2): 4 tasks are 2"), "{notes:?}");
    }

    #[test]
    fn a_set_the_study_overrides_in_part_is_refused_naming_the_tasks() {
        // An entry that sets the key inside a table of its own: not the key `yield_to_sets`
        // takes out, so its value would still win.
        let mut file: StudyFile = toml::from_str(
            "[[list]]\nshear = { confining_pressure = 50e3 }\n[[list]]\n\"sample.seed\" = 2\n",
        )
        .unwrap();
        let sets = ["shear.confining_pressure=70kPa".to_string()];
        assert!(yield_to_sets(&mut file, &sets).is_empty());
        let base = crate::config::Config::from_toml("", &sets)
            .unwrap()
            .to_toml();
        let plan = super::super::expand(&file, "t", &base).unwrap();
        let e = format!("{:#}", check_sets_reach(&plan, &sets).unwrap_err());
        assert!(e.contains("does not reach 1 of 2 tasks (task 0)"), "{e}");
    }
}
