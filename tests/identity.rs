//! A run's identity, through the real binary: a run directory holds one run (its effective config,
//! its path, its sample and its engine), and nothing is kept, continued, counted done or
//! overwritten as if it were another; a second writer is kept out even when the lock file is
//! deleted under the first.

use std::path::{Path, PathBuf};
use std::process::Child;

mod common;

use common::assert_holds;
use common::cli::{self, strings, Log, TempDir, ROOT};

fn tmp(name: &str) -> TempDir {
    TempDir::new(&format!("identity-{name}"))
}

fn sample1000() -> String {
    cli::SAMPLE1000.into()
}

/// Run triax with `args` on the CPU: (exit code, stdout, stderr).
fn triax(args: &[String]) -> (i32, String, String) {
    let r = cli::run(args);
    (r.code, r.stdout, r.stderr)
}

/// `triax shear` of the committed sample along `path` into `out`, to 0.1 % unless `extra` says.
fn shear(path: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let base = ["--backend", "cpu", "--threads", "1"];
    let short = ["--set", "shear.max_axial_strain=0.001"];
    cli::shear_of(
        cli::SAMPLE1000,
        path,
        out,
        &[&base[..], &short, extra].concat(),
    )
}

/// A finished CTC (`shear`) into D of a fresh directory: (the directory, D).
fn finished_ctc(name: &str) -> (TempDir, PathBuf) {
    let d = tmp(name);
    let out = d.join("D");
    let (code, _, err) = triax(&shear("ctc", &out, &[]));
    assert_eq!(code, 0, "{err}");
    (d, out)
}

/// `triax paper` into `out` with `extra`: from the committed sample when `extra` names none.
fn paper(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = strings(&[
        "paper",
        "--backend",
        "cpu",
        "--threads",
        "1",
        "--set",
        "shear.max_axial_strain=0.001",
        "--out",
        &out.to_string_lossy(),
    ]);
    a.extend(strings(extra));
    a
}

/// A quick 125-sphere preparation's settings.
const QUICK_PREP: &[&str] = cli::QUICK.split_at(6).0;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&read(&dir.join("summary.json"))).unwrap()
}

/// A CTC of the committed sample killed (SIGKILL) once its first checkpoint is on disk.
fn checkpointed(out: &Path) -> Vec<String> {
    let args = shear(
        "ctc",
        out,
        &[
            "--set",
            "shear.max_axial_strain=0.008",
            "--set",
            "run.checkpoint_minutes=0",
        ],
    );
    cli::killed_after_first_checkpoint(&args, &out.join("shear.checkpoint"));
    assert!(!out.join("summary.json").exists());
    args
}

#[test]
fn resume_keeps_only_the_same_run_and_names_what_differs() {
    let (_d, out) = finished_ctc("resume");
    let before = read(&out.join("summary.json"));
    // The same run again with --resume is kept.
    let (code, _, err) = triax(&shear("ctc", &out, &["--resume"]));
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("finished already"), "{err}");
    // Another path is not the run there: refused, naming the key, both values and the remedy.
    let (code, _, err) = triax(&shear("psc", &out, &["--resume"]));
    assert_eq!(code, 2, "a PSC --resume over a finished CTC: {err}");
    assert_holds(&err, &["path", "ctc", "psc"]);
    assert!(err.contains("--overwrite"), "{err}");
    assert!(!err.contains("finished already"), "{err}");
    // So is another value of a key.
    let other = ["--resume", "--set", "shear.confining_pressure=200e3"];
    let (code, _, err) = triax(&shear("ctc", &out, &other));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("shear.confining_pressure"), "{err}");
    assert!(err.contains("100000") && err.contains("200000"), "{err}");
    assert_eq!(
        read(&out.join("summary.json")),
        before,
        "the run is untouched"
    );
}

#[test]
fn a_different_finished_run_is_replaced_only_when_asked() {
    let (_d, out) = finished_ctc("overwrite");
    let series = read(&out.join("series.csv"));
    let other = ["--set", "shear.confining_pressure=200e3"];
    let (code, _, err) = triax(&shear("ctc", &out, &other));
    assert_eq!(code, 2, "another run over a finished one: {err}");
    assert!(err.contains("shear.confining_pressure"), "{err}");
    assert!(err.contains("--overwrite"), "{err}");
    assert_eq!(read(&out.join("series.csv")), series, "nothing overwritten");
    // The same run again (no --resume) is that run redone, not another one, and says so.
    let (code, _, err) = triax(&shear("ctc", &out, &[]));
    assert_eq!(code, 0, "{err}");
    assert_eq!(read(&out.join("series.csv")), series);
    assert!(
        err.contains("holds this same run, finished (--resume keeps it): running it again"),
        "{err}"
    );
    // Asked to, the new run replaces the old one.
    let (code, _, err) = triax(&shear("ctc", &out, &[other[0], other[1], "--overwrite"]));
    assert_eq!(code, 0, "{err}");
    assert!(read(&out.join("config.toml")).contains("confining_pressure = 200000"));
    assert_ne!(read(&out.join("series.csv")), series);
}

#[test]
fn paper_resume_with_another_seed_or_pressure_is_refused() {
    let d = tmp("paper-resume");
    let out = d.join("P");
    let (code, _, err) = triax(&paper(&out, QUICK_PREP));
    assert_eq!(code, 0, "{err}");
    let ctc = read(&out.join("ctc/summary.json"));
    let mut seed = QUICK_PREP.to_vec();
    seed.extend(["--resume", "--set", "sample.seed=5"]);
    let (code, stdout, err) = triax(&paper(&out, &seed));
    assert_eq!(code, 2, "another seed reused the run: {stdout}{err}");
    assert!(err.contains("sample.seed"), "{err}");
    let mut pressure = QUICK_PREP.to_vec();
    pressure.extend(["--resume", "--set", "shear.confining_pressure=200e3"]);
    let (code, stdout, err) = triax(&paper(&out, &pressure));
    assert_eq!(code, 2, "another pressure reused the run: {stdout}{err}");
    assert!(err.contains("shear.confining_pressure"), "{err}");
    assert_eq!(read(&out.join("ctc/summary.json")), ctc);
    // The same paper again with --resume keeps both shears.
    let mut same = QUICK_PREP.to_vec();
    same.push("--resume");
    let (code, _, err) = triax(&paper(&out, &same));
    assert_eq!(code, 0, "{err}");
    for path in ["ctc", "psc"] {
        assert!(err.contains(&format!("{path}: finished already")), "{err}");
    }
}

#[test]
fn paper_from_a_1000_sphere_sample_records_its_1000_spheres() {
    let d = tmp("paper-n");
    let out = d.join("P");
    let s = sample1000();
    let (code, stdout, err) = triax(&paper(&out, &["--sample", &s]));
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("1000 spheres"), "{stdout}");
    for path in ["ctc", "psc"] {
        let cfg = read(&out.join(path).join("config.toml"));
        assert!(cfg.contains("particles = 1000"), "{path}: {cfg}");
        let id: serde_json::Value =
            serde_json::from_str(&read(&out.join(path).join("identity.json"))).unwrap();
        assert_eq!(id["config"]["sample.particles"], "1000", "{id}");
        assert_eq!(id["path"], path);
    }
}

#[test]
fn a_checkpoint_resumes_only_from_its_own_sample() {
    let d = tmp("other-sample");
    let other = d.join("other.bin");
    let mut prep = strings(&[
        "prepare",
        &format!("{ROOT}/configs/paper.toml"),
        "--backend",
        "cpu",
        "--out",
        &other.to_string_lossy(),
    ]);
    prep.extend(strings(QUICK_PREP));
    let (code, _, err) = triax(&prep);
    assert_eq!(code, 0, "{err}");
    // Its lock lives as long as the preparation, its lock file no longer.
    assert!(
        !d.join("other.bin.lock").exists(),
        "a finished preparation left its lock file"
    );
    let out = d.join("D");
    let mut args = checkpointed(&out);
    let at = args.iter().position(|a| a == "--sample").unwrap();
    args[at + 1] = other.to_string_lossy().into_owned();
    args.push("--resume".into());
    let (code, _, err) = triax(&args);
    assert_eq!(
        code, 2,
        "a checkpoint of another sample was continued: {err}"
    );
    assert!(err.contains("sample.digest"), "{err}");
    assert!(
        out.join("shear.checkpoint").exists(),
        "the checkpoint is kept"
    );
}

#[test]
fn a_checkpoint_of_another_engine_resumes_only_when_allowed_and_the_summary_says_both() {
    let d = tmp("engine");
    let out = d.join("D");
    let mut args = checkpointed(&out);
    // The run as if started on a GPU: its record says so (a real GPU checkpoint is the GPU
    // suite's to make).
    let file = out.join("identity.json");
    let mut id: serde_json::Value = serde_json::from_str(&read(&file)).unwrap();
    id["engines"] = serde_json::json!([{"backend": "gpu", "device": "a GPU"}]);
    std::fs::write(&file, serde_json::to_string_pretty(&id).unwrap()).unwrap();
    args.push("--resume".into());
    let (code, _, err) = triax(&args);
    assert_eq!(code, 2, "resumed on another engine unasked: {err}");
    assert_holds(&err, &["gpu", "cpu", "--allow-engine-change"]);
    args.push("--allow-engine-change".into());
    let (code, _, err) = triax(&args);
    assert_eq!(code, 0, "{err}");
    let s = summary(&out);
    assert_eq!(s["backend"], "gpu→cpu", "{s}");
    assert!(s["device"].as_str().unwrap().starts_with("a GPU→"), "{s}");
}

#[test]
fn deleting_the_lock_file_does_not_let_a_second_writer_in() {
    let d = tmp("lock");
    let out = d.join("D");
    let args = shear("ctc", &out, &["--set", "shear.max_axial_strain=0.05"]);
    let mut first: Child = cli::spawn(&args);
    // Once it is shearing (its lock taken), delete the lock file.
    let mut log = Log::of(&mut first);
    log.wait_for_line("spheres on cpu");
    std::fs::remove_file(out.join(".triax.lock")).unwrap();
    let (code, _, err) = triax(&args);
    first.kill().ok();
    first.wait().unwrap();
    assert_eq!(code, 2, "a second writer got in: {err}");
    assert!(
        err.contains(&format!("pid {}", first.id())),
        "the holder is named: {err}"
    );
}

/// A study of the committed sample (no preparation) at the pressures given, into DIR/s.
fn pressure_study(d: &Path, pressures: &[&str]) -> Vec<String> {
    let mut text = format!("name = \"p\"\nsample = \"{}\"\n", sample1000());
    for p in pressures {
        text += &format!("[[list]]\n\"shear.confining_pressure\" = {p}\n");
    }
    let file = d.join("study.toml");
    std::fs::write(&file, text).unwrap();
    strings(&[
        "study",
        &file.to_string_lossy(),
        "--out",
        &d.join("s").to_string_lossy(),
        "--backend",
        "cpu",
        "--jobs",
        "1",
        "--threads",
        "1",
        "--set",
        "shear.max_axial_strain=0.001",
    ])
}

#[test]
fn a_study_whose_plan_files_were_replaced_does_not_relabel_its_runs() {
    let d = tmp("study-relabel");
    let (code, stdout, err) = triax(&pressure_study(&d, &["100e3", "200e3"]));
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("2 of 2 tasks finished"), "{stdout}");
    let s = d.join("s");
    for f in ["tasks.csv", "preps.csv", "base.toml"] {
        std::fs::remove_file(s.join(f)).unwrap();
    }
    let (code, _, err) = triax(&pressure_study(&d, &["300e3", "400e3"]));
    assert_eq!(code, 2, "the old runs were taken for the new tasks: {err}");
    assert_holds(&err, &["shear.confining_pressure", "task 0"]);
    let study_csv = read(&s.join("study.csv"));
    assert!(!study_csv.contains("300000"), "{study_csv}");
}

#[test]
fn collect_and_task_refuse_a_hand_edited_task_list() {
    let d = tmp("study-edit");
    let (code, _, err) = triax(&pressure_study(&d, &["100e3", "200e3"]));
    assert_eq!(code, 0, "{err}");
    let s = d.join("s");
    let tasks = s.join("tasks.csv");
    let text = read(&tasks);
    let edited = text.replacen(
        "shear.confining_pressure=100000.0",
        "shear.confining_pressure=300000.0",
        1,
    );
    assert_ne!(edited, text, "{text}");
    std::fs::write(&tasks, edited).unwrap();
    let dir = s.to_string_lossy().into_owned();
    let (code, _, err) = triax(&strings(&["study", "collect", &dir]));
    assert_eq!(code, 2, "collect took the edited task: {err}");
    assert_holds(&err, &["task 0", "shear.confining_pressure"]);
    let (code, _, err) = triax(&strings(&["study", "task", &dir, "0", "--backend", "cpu"]));
    assert_eq!(code, 2, "the edited task was counted done: {err}");
    assert_holds(&err, &["task 0", "shear.confining_pressure"]);
}

#[cfg(feature = "gpu")]
#[test]
fn auto_that_lands_on_another_engine_after_a_requeue_is_an_engine_change() {
    let Some(adapter) = common::gpu::test_adapter() else {
        return;
    };
    let d = tmp("auto");
    let out = d.join("D");
    // 1000 steps: quick even on a software GPU.
    let tiny = ["--set", "shear.max_axial_strain=0.0002"];
    let mut args = shear("ctc", &out, &tiny);
    let at = args.iter().position(|a| a == "--backend").unwrap();
    args[at + 1] = "auto".into();
    let mut on_gpu = cli::triax(&args);
    on_gpu.env("TRIAX_ADAPTER", &adapter);
    cli::output(on_gpu).expect_ok();
    assert_eq!(summary(&out)["backend"], "gpu");
    // Requeued where auto finds another engine (the CPU, or a real GPU rather than the test one).
    args.push("--resume".into());
    let (code, _, err) = triax(&args);
    assert_eq!(code, 2, "kept as if made on this engine: {err}");
    assert!(err.contains("--allow-engine-change"), "{err}");
    args.push("--allow-engine-change".into());
    let (code, _, err) = triax(&args);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("finished already"), "{err}");
}

#[test]
fn a_study_of_a_saved_sample_refuses_another_sample_under_the_same_config() {
    // The study copies its sample in; a sample file replaced by another of the same config (one
    // sphere moved 1 nm: as another engine's would differ) must not go on as the same study.
    let d = tmp("study-swap");
    let sample = d.join("s.bin");
    std::fs::copy(cli::SAMPLE1000, &sample).unwrap();
    std::fs::write(
        d.join("study.toml"),
        "name = \"swap\"\nsample = \"s.bin\"\n[grid]\npath = [\"ctc\", \"psc\"]\n",
    )
    .unwrap();
    let args = strings(&[
        "study",
        d.join("study.toml").to_str().unwrap(),
        "--out",
        d.join("out").to_str().unwrap(),
        "--backend",
        "cpu",
        "--dry-run",
    ]);
    let (code, _, err) = triax(&args);
    assert_eq!(code, 0, "{err}");
    let mut other = triax::sample::load(&sample).unwrap();
    other.state.pos[0][0] += 1e-9;
    triax::sample::save(&sample, &other.state, &other.config).unwrap();
    let (code, _, err) = triax(&args);
    assert_eq!(
        code, 2,
        "the copy of the old sample went on as the new one's: {err}"
    );
    assert!(err.contains("is not the one this study copied in"), "{err}");
}

/// The checkpoints' wall-time interval changes no result: a requeued job may resume with another
/// one (another cluster's setting), and goes on to the run's own bytes; its report reads it.
#[test]
fn a_resume_with_another_checkpoint_interval_is_the_same_run() {
    let d = tmp("interval");
    let straight = d.join("straight");
    let (code, _, err) = triax(&shear(
        "ctc",
        &straight,
        &["--set", "shear.max_axial_strain=0.008"],
    ));
    assert_eq!(code, 0, "{err}");
    let out = d.join("D");
    let args = checkpointed(&out);
    let mut again: Vec<String> = args
        .iter()
        .map(|a| a.replace("run.checkpoint_minutes=0", "run.checkpoint_minutes=30"))
        .collect();
    again.push("--resume".into());
    let (code, _, err) = triax(&again);
    assert_eq!(code, 0, "{err}");
    assert!(
        read(&out.join("series.csv")) == read(&straight.join("series.csv")),
        "the resumed run is the straight one"
    );
    let report = d.join("report");
    let (code, _, err) = triax(&strings(&[
        "report",
        &out.to_string_lossy(),
        "--out",
        &report.to_string_lossy(),
    ]));
    assert_eq!(code, 0, "{err}");
}
