//! `triax shear --extend`: a finished shear continued from the end state it kept to a larger
//! `shear.max_axial_strain` is the run made straight to it, byte for byte (but its timings); a
//! killed extension resumes to the same bytes; what is no extension is refused, naming why.

mod common;

use common::cli::{self, ctc_of_sample1000, finish_logged, Log, TempDir, SAMPLE1000};
use std::path::Path;

/// 0.2 % of CTC is 20 000 steps at this strain per step: the end is a restart boundary, where
/// the straight run passes one too (at the default 2e-7 it is 0.4 %).
const STEP: &str = "shear.strain_per_step=1e-7";
const TO_02: &str = "shear.max_axial_strain=0.002";
const TO_04: &str = "shear.max_axial_strain=0.004";

/// The tests' CTC of the committed sample into `out` with `extra` (flags, then `--set`s).
fn ctc(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = vec!["--set", STEP];
    a.extend(extra);
    ctc_of_sample1000(out, &a)
}

/// summary.json of `dir` without the fields that time the run or measure the engine's buffers
/// (`bytes_per_particle`: a reopened engine's differs, as after any `--resume`).
fn summary_less_timings(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    // `digest` seals the summary's own content, timings included; `identity_digest` the
    // identity, which records an extension; `series_digest` (the series') stays compared.
    for key in [
        "wall_seconds",
        "particle_steps_per_second",
        "bytes_per_particle",
        "digest",
        "identity_digest",
    ] {
        assert!(v.get(key).is_some(), "summary.json lacks {key}");
        v.as_object_mut().unwrap().remove(key);
    }
    v
}

fn read(p: impl AsRef<Path>) -> Vec<u8> {
    std::fs::read(p.as_ref()).unwrap_or_else(|e| panic!("{}: {e}", p.as_ref().display()))
}

/// Every file of a run directory but its lock, by name.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut f: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_type().unwrap().is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != ".triax.lock")
        .map(|n| (n.clone(), read(dir.join(&n))))
        .collect();
    f.sort();
    f
}

fn copy_run(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for (name, bytes) in files(from) {
        std::fs::write(to.join(name), bytes).unwrap();
    }
}

fn assert_same_run(extended: &Path, straight: &Path) {
    assert!(
        read(extended.join("series.csv")) == read(straight.join("series.csv")),
        "{}: series.csv differs from the straight run's",
        extended.display()
    );
    assert_eq!(
        summary_less_timings(extended),
        summary_less_timings(straight),
        "{}: summary.json differs from the straight run's",
        extended.display()
    );
}

#[test]
fn an_extended_shear_is_the_straight_run_and_a_killed_extension_resumes_to_it() {
    let d = TempDir::new("extend");
    let (short, straight, killed) = (d.join("short"), d.join("straight"), d.join("killed"));
    // The straight run to 0.4 % alongside.
    let mut straight_run = cli::spawn(ctc(&straight, &["--set", TO_04]));
    let straight_log = Log::of(&mut straight_run);
    cli::run(ctc(&short, &["--set", TO_02])).expect_ok();
    assert!(
        short.join("end.checkpoint").exists() && !short.join("shear.checkpoint").exists(),
        "a finished shear keeps its end state, and no checkpoint"
    );
    copy_run(&short, &killed);

    cli::run(ctc(&short, &["--extend", "--set", TO_04]))
        .expect_ok()
        .says("extending")
        .says("resuming at step 20000 of 40000");
    let id: serde_json::Value = serde_json::from_slice(&read(short.join("identity.json"))).unwrap();
    let ext = &id["extended"][0];
    assert_eq!(ext["from_max_axial_strain"], 0.002, "{id}");
    assert_eq!(ext["from_step"], 20000, "{id}");
    assert!(ext["by"].as_str().unwrap().starts_with("triax "), "{id}");
    assert_eq!(id["config"]["shear.max_axial_strain"], "0.004", "{id}");

    // An extension killed (-9) once it has gone on past its end state, then resumed.
    let mut child = cli::spawn(ctc(&killed, &["--extend", "--set", TO_04]));
    let mut log = Log::of(&mut child);
    log.wait_for_line("resuming at step 20000");
    // Its first row past the end (a resumed run's first progress line).
    log.wait_for_line("σ1/σ3");
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !killed.join("summary.json").exists(),
        "killed, it is no finished run"
    );
    // Unfinished, it goes on with --resume, not with another extension.
    cli::run(ctc(
        &killed,
        &["--extend", "--set", "shear.max_axial_strain=0.006"],
    ))
    .expect_code(2)
    .says("unfinished")
    .says("--resume");
    cli::run(ctc(&killed, &["--resume", "--set", TO_04]))
        .expect_ok()
        .says("resuming at step 20000");

    finish_logged(straight_run, straight_log).expect_ok();
    assert!(
        straight.join("end.checkpoint").exists(),
        "the straight run keeps its end state too"
    );
    assert_same_run(&short, &straight);
    assert_same_run(&killed, &straight);
}

#[test]
fn what_is_no_extension_is_refused_naming_why_and_changes_nothing() {
    let d = TempDir::new("extend-refused");
    let run = d.join("run");
    cli::run(ctc(&run, &["--set", TO_02])).expect_ok();
    let before = files(&run);
    let refused = |extra: &[&str], why: &[&str]| {
        let r = cli::run(ctc(&run, extra));
        r.expect_code(2);
        for w in why {
            r.says(w);
        }
        assert!(files(&run) == before, "{extra:?}: the run was changed");
    };
    // A smaller strain never cuts the run.
    refused(
        &["--extend", "--set", "shear.max_axial_strain=0.001"],
        &["never cut short", "0.002"],
    );
    // A larger one without --extend (a typo must not extend) is refused with the remedy.
    refused(&["--set", TO_04], &["--extend"]);
    refused(&["--resume", "--set", TO_04], &["--extend"]);
    // Another key changed as well: named.
    refused(
        &[
            "--extend",
            "--set",
            TO_04,
            "--set",
            "shear.confining_pressure=2e5",
        ],
        &["shear.confining_pressure"],
    );
    // --extend to the strain it has: nothing to do, the run kept.
    cli::run(ctc(&run, &["--extend", "--set", TO_02]))
        .expect_ok()
        .says("finished already");
    assert!(files(&run) == before, "a kept run is not changed");
    // Nothing to extend, and --extend with --overwrite.
    let empty = d.join("empty");
    cli::run(ctc(&empty, &["--extend", "--set", TO_04]))
        .expect_code(2)
        .says("holds no run to extend");
    cli::run(ctc(&run, &["--extend", "--overwrite", "--set", TO_04])).expect_code(2);
}

#[test]
fn a_program_is_not_extended() {
    let d = TempDir::new("extend-program");
    let run = d.join("k0");
    let k0 = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/programs/k0.toml");
    let args = |extra: &[&str]| {
        let mut a = cli::strings(&[
            "shear",
            "--config",
            k0,
            "--sample",
            SAMPLE1000,
            "--backend",
            "cpu",
            "--set",
            "program.strain=0.0005",
            "--set",
        ]);
        a.extend(cli::strings(extra));
        a.extend(["--out".into(), run.to_string_lossy().into_owned()]);
        a
    };
    cli::run(args(&["shear.max_axial_strain=0.001"])).expect_ok();
    assert!(
        !run.join("end.checkpoint").exists(),
        "a program keeps no end state"
    );
    cli::run(args(&["shear.max_axial_strain=0.002", "--extend"]))
        .expect_code(2)
        .says("a program is not extended");
}

/// `triax HEAD… --out OUT --backend cpu --set STEP EXTRA…`.
fn on_cpu_at_step(head: &[&str], out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = head.to_vec();
    a.extend([
        "--out",
        out.to_str().unwrap(),
        "--backend",
        "cpu",
        "--set",
        STEP,
    ]);
    a.extend(extra);
    cli::strings(&a)
}

/// `triax study FILE --out OUT` on the CPU at `STEP`, with the further `sets`.
fn study_at_step(file: &Path, out: &Path, sets: &[&str]) -> cli::Run {
    let sets: Vec<&str> = sets.iter().flat_map(|s| ["--set", s]).collect();
    cli::run(on_cpu_at_step(
        &["study", file.to_str().unwrap()],
        out,
        &sets,
    ))
}

#[test]
fn a_study_to_a_larger_strain_extends_its_finished_tasks_to_the_straight_study() {
    let d = TempDir::new("extend-study");
    let text = format!(
        "name = \"extend\"\nsample = \"{SAMPLE1000}\"\n[grid]\npath = [\"ctc\", \"psc\"]\n"
    );
    let file = d.join("study.toml");
    std::fs::write(&file, text).unwrap();
    let study = |out: &Path, to: &str| study_at_step(&file, out, &[to]);
    let (grown, straight) = (d.join("grown"), d.join("straight"));
    study(&grown, TO_02).expect_ok();
    study(&straight, TO_04).expect_ok();
    let r = study(&grown, TO_04);
    r.expect_ok();
    assert!(r.stdout.contains("2 of 2 tasks finished"), "{}", r.stdout);
    for k in 0..2 {
        let (g, s) = (
            grown.join(format!("runs/t{k:04}")),
            straight.join(format!("runs/t{k:04}")),
        );
        let id: serde_json::Value = serde_json::from_slice(&read(g.join("identity.json"))).unwrap();
        assert_eq!(id["extended"][0]["from_step"], 20000, "t{k}: {id}");
        assert_same_run(&g, &s);
    }
    // A smaller strain is still another study's: refused, naming the key.
    study(&grown, TO_02)
        .expect_code(2)
        .says("shear.max_axial_strain = 0.004 there, 0.002 here");
}

#[test]
fn a_study_whose_entries_set_the_strain_is_extended_by_a_set_of_a_larger_one() {
    // Its [[list]] entry sets shear.max_axial_strain: a --set of a larger one reached no task
    // (the entry's value won), and once it did, the rewritten tasks.csv was "another study".
    let d = TempDir::new("extend-study-entry");
    let text = format!(
        "name = \"entry\"\nsample = \"{SAMPLE1000}\"\n[[list]]\n\"{}\" = {}\n",
        "shear.max_axial_strain", "0.002"
    );
    let file = d.join("study.toml");
    std::fs::write(&file, text).unwrap();
    let out = d.join("s");
    let study = |sets: &[&str]| study_at_step(&file, &out, sets);
    study(&[]).expect_ok();
    let r = study(&[TO_04]);
    r.expect_ok();
    assert!(
        r.stderr
            .contains("replaces the study file's own shear.max_axial_strain: 0.002 in task 0"),
        "{}",
        r.stderr
    );
    let run = out.join("runs/t0000");
    let id: serde_json::Value = serde_json::from_slice(&read(run.join("identity.json"))).unwrap();
    assert_eq!(id["extended"][0]["from_step"], 20000, "{id}");
    let summary: serde_json::Value =
        serde_json::from_slice(&read(run.join("summary.json"))).unwrap();
    assert!(
        (summary["end"]["eps1"].as_f64().unwrap() - 0.004).abs() < 1e-6,
        "{summary}"
    );
}

/// `triax paper --sample SAMPLE1000 --out OUT` on the CPU at `STEP`, with `extra`.
fn paper_of_sample1000(out: &Path, extra: &[&str]) -> Vec<String> {
    on_cpu_at_step(&["paper", "--sample", SAMPLE1000], out, extra)
}

#[test]
fn a_paper_to_a_larger_strain_is_refused_naming_extend_and_extends_to_the_straight_paper() {
    // A finished paper re-run to a larger strain got the generic "holds another run", with
    // --overwrite its only remedy: minutes of both shears redone, no word of --extend.
    let d = TempDir::new("extend-paper");
    let (short, straight) = (d.join("short"), d.join("straight"));
    cli::run(paper_of_sample1000(&short, &["--set", TO_02])).expect_ok();
    let before = files(&short.join("ctc"));
    for extra in [&["--set", TO_04][..], &["--resume", "--set", TO_04]] {
        cli::run(paper_of_sample1000(&short, extra))
            .expect_code(2)
            .says("--extend continues it");
        assert!(files(&short.join("ctc")) == before, "{extra:?}: changed");
    }
    cli::run(paper_of_sample1000(&short, &["--extend", "--set", TO_04]))
        .expect_ok()
        .says("extending");
    cli::run(paper_of_sample1000(&straight, &["--set", TO_04])).expect_ok();
    for path in ["ctc", "psc"] {
        assert_same_run(&short.join(path), &straight.join(path));
    }
    let report = String::from_utf8(read(short.join("report.md"))).unwrap();
    assert!(report.contains("to ε1 = 0.4 %"), "the report is not redone");
    let empty = d.join("empty");
    cli::run(paper_of_sample1000(&empty, &["--extend", "--set", TO_04]))
        .expect_code(2)
        .says("holds no paper's shears to extend");
}
