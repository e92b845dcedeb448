//! A study's readings are declared by its study file (`readings = [...]`), read by their names
//! and checked against its plan before anything runs.

use std::path::{Path, PathBuf};

mod common;

use common::cli::{run, Run, TempDir, QUICK};

/// A fresh directory holding the study file `text`: (directory, study file, output directory).
fn study_file(name: &str, text: &str) -> (TempDir, PathBuf, PathBuf) {
    let d = TempDir::new(&format!("readings-{name}"));
    let file = d.join("s.toml");
    std::fs::write(&file, text).unwrap();
    let out = d.join("out");
    (d, file, out)
}

/// `triax study FILE --out OUT --dry-run --backend cpu`.
fn dry_run(file: &Path, out: &Path) -> Run {
    let (file, out) = (file.to_str().unwrap(), out.to_str().unwrap());
    run(["study", file, "--out", out, "--dry-run", "--backend", "cpu"])
}

/// The study file `text` refused on its dry run: exit 2, stderr saying each of `says`, and
/// nothing written for the study.
fn refused(name: &str, text: &str, says: &[&str]) {
    let (_d, file, out) = study_file(name, text);
    let r = dry_run(&file, &out);
    r.expect_code(2);
    for s in says {
        r.says(s);
    }
    assert!(!out.exists(), "nothing is written for a study refused");
}

#[test]
fn an_unknown_reading_is_bad_input_that_lists_the_choices() {
    refused(
        "unknown",
        "name = \"s\"\nreadings = [\"mohr\"]\n",
        &[
            "unknown study reading \"mohr\"",
            "choices: envelope, speed_accuracy, pi_plane, critical_state",
        ],
    );
}

#[test]
fn a_reading_the_plan_cannot_give_is_refused_before_anything_runs() {
    refused(
        "cannot",
        "name = \"s\"\nreadings = [\"critical_state\"]\n",
        &["critical_state needs three ctc tasks"],
    );
}

#[test]
fn every_shipped_study_declares_readings_its_plan_can_give() {
    let studies = Path::new(common::cli::ROOT).join("configs/studies");
    let d = TempDir::new("readings-shipped");
    for entry in std::fs::read_dir(&studies).unwrap() {
        let file = entry.unwrap().path();
        let text = std::fs::read_to_string(&file).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap();
        assert!(
            table.get("readings").is_some_and(|r| r.is_array()),
            "{} declares no readings",
            file.display()
        );
        dry_run(&file, &d.join(file.file_stem().unwrap())).expect_ok();
    }
}

#[test]
fn a_task_says_the_config_warnings_the_command_line_says_once_in_its_log() {
    // Not a reading, but the study's own test binary: a task sheared far above the pressure its
    // sample was prepared at warns as `triax shear` would, in the task's log.
    let (_d, file, out) = study_file(
        "warnings",
        "name = \"w\"\n[[list]]\n\"shear.confining_pressure\" = 2000e3\n",
    );
    let (file_s, out_s) = (file.to_str().unwrap(), out.to_str().unwrap());
    let head = [
        "study",
        file_s,
        "--out",
        out_s,
        "--backend",
        "cpu",
        "--threads",
        "1",
    ];
    run([&head[..], &QUICK].concat()).expect_ok();
    let log = std::fs::read_to_string(out.join("logs/task-0000.log")).unwrap();
    let said: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("task 0: warning: shear.confining_pressure = 2000 kPa"))
        .collect();
    assert_eq!(said.len(), 1, "{log}");
}
