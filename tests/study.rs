//! `triax study` end to end on a tiny study: the local runner, skip on re-run, collect, and the
//! Slurm runner's dry run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod common;

use common::assert_holds;
use common::cli::{self, status_of, Log, TempDir, QUICK};

/// `triax ARGS` on the CPU: (success, stdout, stderr).
fn triax(args: &[&str]) -> (bool, String, String) {
    let r = cli::run(args);
    (r.ok(), r.stdout, r.stderr)
}

/// A fresh directory holding the study file `text`: (directory, study file, output directory).
fn study_dir(name: &str, text: &str) -> (TempDir, String, PathBuf) {
    let d = TempDir::new(&format!("study-{name}"));
    let file = d.join("study.toml");
    std::fs::write(&file, text).unwrap();
    let out = d.join("s");
    (d, file.to_string_lossy().into_owned(), out)
}

/// `triax study FILE --out OUT EXTRA… QUICK…`.
fn study_args<'a>(file: &'a str, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["study", file, "--out", out.to_str().expect("a UTF-8 path")];
    a.extend(extra);
    a.extend(QUICK);
    a
}

/// `triax study FILE --out OUT EXTRA… QUICK…`, asserted to succeed: (its arguments, stdout,
/// stderr).
fn run_study<'a>(
    file: &'a str,
    out: &'a Path,
    extra: &[&'a str],
) -> (Vec<&'a str>, String, String) {
    let args = study_args(file, out, extra);
    let (ok, stdout, err) = triax(&args);
    assert!(ok, "{err}");
    (args, stdout, err)
}

/// `triax study collect OUT`, asserted to succeed: its stdout.
fn collect(out: &std::path::Path) -> String {
    let (ok, stdout, err) = triax(&["study", "collect", out.to_str().unwrap()]);
    assert!(ok, "{stdout}{err}");
    stdout
}

#[test]
fn a_local_study_runs_skips_what_is_done_and_collects() {
    let (d, file, out) = study_dir(
        "study",
        "name = \"tiny\"\n[grid]\npath = [\"ctc\", \"psc\"]\n\"shear.strain_per_step\" = [2e-7, 4e-7]\n",
    );
    let (args, stdout, err) = run_study(&file, &out, &["--backend", "cpu"]);
    assert!(stdout.contains("4 of 4 tasks finished"), "{stdout}");
    // One preparation shared by the four shears (the strain rate is a shear key).
    assert!(err.contains("4 tasks from 1 preparations"), "{err}");
    let csv_text = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let mut r = csv::Reader::from_reader(csv_text.as_bytes());
    let h = r.headers().unwrap().clone();
    let status = h.iter().position(|c| c == "status").unwrap();
    let phi = h.iter().position(|c| c == "phi_peak_deg").unwrap();
    let peak = h.iter().position(|c| c == "peak_ratio").unwrap();
    let path = h.iter().position(|c| c == "path").unwrap();
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert_eq!(rows.len(), 4);
    for row in &rows {
        assert_eq!(&row[status], "ok");
        // The mobilised friction angle of the row's own principal peak, sin φ = (R − 1)/(R + 1)
        // with R = σI/σIII: at least that of the σ1/σ3 peak (σI ≥ σ1, σIII ≤ σ3 in every row)
        // and within what the lateral servo error (≤ 1 kPa of 100, so R within 1 %: 0.25°) allows.
        let (p, ratio): (f64, f64) = (row[phi].parse().unwrap(), row[peak].parse().unwrap());
        // Measured peaks σ1/σ3 2.440 and 2.454 (CTC at the two rates), 2.738 and 2.712 (PSC).
        // Chaotic: over seeds 1–6 at this size they scatter by 3.9 % (CTC) and 3.4 % (PSC) s.d.,
        // so the band is ±12 %, 3 s.d.
        let want = if &row[path] == "ctc" { 2.447 } else { 2.725 };
        assert!(
            (ratio / want - 1.0).abs() < 0.12,
            "{}: peak σ1/σ3 {ratio}, measured {want}",
            &row[path]
        );
        let expect = ((ratio - 1.0) / (ratio + 1.0)).asin().to_degrees();
        assert!(
            p >= expect - 1e-9 && p < expect + 0.5,
            "φ {p} for σ1/σ3 {ratio}"
        );
    }
    assert!(out.join("study_friction_angle.png").exists());

    // Re-running skips everything finished; a task whose run is gone is run again alone.
    let series = out.join("runs/t0000/series.csv");
    let before = std::fs::metadata(&series).unwrap().modified().unwrap();
    std::fs::remove_dir_all(out.join("runs/t0003")).unwrap();
    // Collected now, the study lacks a task: named, and exit 5 (running it again finishes it),
    // its envelope not written over three tasks of four.
    let envelope = out.join("study_friction_angle.svg");
    std::fs::remove_file(&envelope).unwrap();
    cli::run(["study", "collect", out.to_str().unwrap()])
        .expect_code(5)
        .says("task(s) 3 pending are not finished");
    assert!(!envelope.exists(), "an envelope over 3 of 4 tasks");
    // With --partial, it is written over the finished tasks, and it and stdout say so.
    let partial = "partial: 3 of 4 tasks finished; unfinished: 3 pending";
    let r = cli::run(["study", "collect", out.to_str().unwrap(), "--partial"]);
    r.expect_ok();
    assert!(
        r.stdout.contains(&format!("envelope: {partial}")),
        "{}",
        r.stdout
    );
    let svg = std::fs::read_to_string(&envelope).unwrap();
    // The title's lines, one text each (a long title is wrapped), read as one.
    let texts: Vec<&str> = svg
        .split("</text>")
        .filter_map(|t| t.rsplit_once('>').map(|(_, text)| text.trim()))
        .collect();
    assert!(
        texts.join(" ").contains(partial),
        "the envelope's title: {svg:.2000}"
    );
    let (ok, stdout, err) = triax(&args);
    assert!(ok, "{err}");
    assert!(err.contains("to do: 0 preparations, 1 tasks"), "{err}");
    assert!(
        err.contains("started task t0003") && !err.contains("started task t0000"),
        "{err}"
    );
    assert!(stdout.contains("4 of 4 tasks finished"), "{stdout}");
    assert_eq!(
        std::fs::metadata(&series).unwrap().modified().unwrap(),
        before
    );

    // Another plan in the same directory is refused (exit 2); collect works on its own.
    let mut other = args.clone();
    other.extend(["--set", "sample.seed=9"]);
    cli::run(&other).expect_code(2);
    let stdout = collect(&out);
    assert!(stdout.contains("4 of 4"), "{stdout}");

    // A summary cut in half is named, marked corrupt, and collect exits 1; the study redoes it.
    let summary = out.join("runs/t0002/summary.json");
    let text = std::fs::read_to_string(&summary).unwrap();
    std::fs::write(&summary, &text[..text.len() / 2]).unwrap();
    cli::run(["study", "collect", out.to_str().unwrap()])
        .expect_code(1)
        .says("task 2")
        .says("corrupt");
    let csv_text = std::fs::read_to_string(out.join("study.csv")).unwrap();
    assert!(csv_text.contains(",corrupt,"), "{csv_text}");
    let (ok, _, err) = triax(&args);
    assert!(ok && err.contains("started task t0002"), "{err}");

    // The Slurm runner's dry run writes the scripts and prints the two submissions.
    let slurm = d.join("slurm");
    let (_, stdout, _) = run_study(&file, &slurm, &["--runner", "slurm", "--dry-run"]);
    assert!(stdout.contains("sbatch --parsable") && stdout.contains("--dependency=afterany:"));
    let script = std::fs::read_to_string(slurm.join("study.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-3%16"), "{script}");
    assert!(slurm.join("prep.sbatch").exists() && slurm.join("tasks.csv").exists());
    assert!(
        !slurm.join("runs/t0000/summary.json").exists(),
        "a dry run runs nothing"
    );
}

/// `triax ARGS`: its exit code and stderr.
fn triax_code(args: &[&str]) -> (i32, String) {
    let r = cli::run(args);
    (r.code, r.stderr)
}

#[test]
fn a_dry_run_prints_each_job_as_the_runner_starts_it() {
    // Copied from the dry run, a job runs on the runner's engine and threads, not its own.
    let (_d, file, out) = study_dir("dry", "name = \"dry\"\n[grid]\npath = [\"ctc\"]\n");
    let flags = ["--backend", "cpu", "--threads", "1", "--dry-run"];
    let (_, stdout, _) = run_study(&file, &out, &flags);
    let task = format!(
        "triax study task {} 0 --threads 1 --backend cpu --gpu-precision ",
        out.display()
    );
    assert!(stdout.lines().any(|l| l.starts_with(&task)), "{stdout}");
}

#[test]
fn an_unknown_path_or_backend_is_refused_with_the_choices() {
    let choices = [
        ("path", "choices: ctc, psc"),
        ("backend", "choices: cpu, gpu, auto"),
    ];
    // In a study file.
    for ((key, listed), bad) in choices.iter().zip(["foo", "tpu"]) {
        let (_d, file, out) = study_dir(
            &format!("names-{key}"),
            &format!("[grid]\n{key} = [\"{bad}\"]\n"),
        );
        let (code, err) = triax_code(&study_args(&file, &out, &["--dry-run"]));
        assert_eq!(code, 2, "{err}");
        assert!(err.contains(listed) && err.contains(bad), "{err}");
    }
    // In tasks.csv, as a runner's child reads it.
    let (_d, file, out) = study_dir("names-csv", "[grid]\n\"sample.seed\" = [1]\n");
    let (code, err) = triax_code(&study_args(&file, &out, &["--dry-run"]));
    assert_eq!(code, 0, "{err}");
    let tasks = out.join("tasks.csv");
    let good = std::fs::read_to_string(&tasks).unwrap();
    for ((from, to), (_, listed)) in [(",ctc,,", ",foo,,"), (",ctc,,", ",ctc,tpu,")]
        .iter()
        .zip(choices)
    {
        std::fs::write(&tasks, good.replace(from, to)).unwrap();
        let (code, err) = triax_code(&["study", "task", out.to_str().unwrap(), "0"]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains(listed), "{err}");
    }
}

/// Whether a Slurm cluster answers here (CI starts one with scripts/slurm-single-node.sh).
fn slurm_up() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .is_ok_and(|o| {
            o.status.success()
                && String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .any(|l| ["idle", "mixed", "allocated"].contains(&l.trim()))
        })
}

/// Whether a Slurm cluster answers; without one a test is skipped, said on stderr, except in CI
/// (which starts one), where it fails.
fn slurm_or_skip() -> bool {
    if slurm_up() {
        return true;
    }
    if std::env::var_os("CI").is_some() {
        panic!("no Slurm: CI must start one (scripts/slurm-single-node.sh)");
    }
    eprintln!("skipping the Slurm study: no cluster answers sinfo");
    false
}

/// The study file `text` submitted with `--runner slurm` and its job arrays waited for: its
/// directory and output; None where the test is skipped (`slurm_or_skip`).
fn slurm_study(name: &str, text: &str) -> Option<(TempDir, PathBuf)> {
    if !slurm_or_skip() {
        return None;
    }
    let (d, file, out) = study_dir(name, text);
    let (_, stdout, _) = run_study(&file, &out, &["--runner", "slurm"]);
    drain_submitted(&stdout);
    Some((d, out))
}

/// Wait until the two job arrays a Slurm study's submission line names ("… as job 9 and tasks as
/// job 10; …") have left the queue; fail at once if a job waits on a dependency that can never be
/// met (it would wait for ever).
fn drain_submitted(stdout: &str) {
    let words: Vec<&str> = stdout.split_whitespace().collect();
    let jobs: Vec<String> = words
        .windows(2)
        .filter(|w| w[0] == "job")
        .map(|w| w[1].trim_end_matches(';').to_string())
        .collect();
    assert_eq!(jobs.len(), 2, "{stdout}");
    cli::wait_for("both job arrays to leave the queue", || {
        let q = Command::new("squeue")
            .args(["-h", "-o", "%i %r", "-j", &jobs.join(",")])
            .output()
            .unwrap();
        let queue = String::from_utf8_lossy(&q.stdout).into_owned();
        if queue.contains("DependencyNeverSatisfied") {
            // Cancelled, so that no later test finds them queued.
            let _ = Command::new("scancel").args(&jobs).status();
            panic!("a job waits on a dependency that can never be met: {queue}");
        }
        queue.trim().is_empty()
    });
}

#[test]
fn a_slurm_study_runs_as_two_dependent_job_arrays() {
    let Some((_d, out)) = slurm_study(
        "slurm",
        "name = \"ci\"\n[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2]\n[slurm]\ncpus_per_task = 1\n",
    ) else {
        return;
    };
    let stdout = collect(&out);
    assert!(stdout.contains("4 of 4 tasks finished"), "{stdout}");
    assert_eq!(
        std::fs::read_to_string(out.join("study.csv"))
            .unwrap()
            .lines()
            .filter(|l| l.contains(",ok,"))
            .count(),
        4
    );
}

/// A preparation that fails under Slurm fails its own tasks, naming it, and holds up no other's:
/// the task array runs after every preparation has ended (with `afterok` one failed preparation
/// left every task pending for ever).
#[test]
fn a_failed_slurm_preparation_fails_its_tasks_only() {
    let Some((_d, out)) = slurm_study(
        "slurm-prep-failed",
        "name = \"pf\"\n[grid]\npath = [\"ctc\"]\n\"prepare.max_steps\" = [100, 5000000]\n[slurm]\ncpus_per_task = 1\n",
    ) else {
        return;
    };
    cli::run(["study", "collect", out.to_str().unwrap()])
        .expect_code(4)
        .says("preparation 0 (exit 4)")
        .says("prepare.max_steps = 100");
    let csv_text = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let status: Vec<&str> = csv_text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(5).unwrap())
        .collect();
    assert_eq!(status, ["prep-failed", "ok"], "{csv_text}");
    let log = std::fs::read_to_string(out.join("logs/task-0.log")).unwrap();
    assert!(log.contains("its preparation 0 failed (exit 4)"), "{log}");
}

/// A live (not zombie) process's parent pid, from /proc; None once it is gone.
#[cfg(target_os = "linux")]
fn live_parent(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // pid (comm) state ppid …: comm may hold spaces, so split after the last ')'.
    let f: Vec<&str> = stat[stat.rfind(')')? + 2..].split(' ').collect();
    (f[0] != "Z").then(|| f[1].parse().ok()).flatten()
}

/// Pids of the live children of `parent`.
#[cfg(target_os = "linux")]
fn children_of(parent: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
        .filter(|&pid| live_parent(pid) == Some(parent))
        .collect()
}

/// Whether task `k`'s run in the study directory `out` is under way: a checkpoint and no summary.
fn under_way(out: &std::path::Path, k: usize) -> bool {
    let run = out.join(format!("runs/t{k:04}"));
    run.join("shear.checkpoint").exists() && !run.join("summary.json").exists()
}

#[cfg(target_os = "linux")]
#[test]
fn a_killed_local_study_takes_its_tasks_with_it_and_the_rerun_finishes_the_rest() {
    let (_d, file, out) = study_dir(
        "kill",
        "name = \"kill\"\n[[list]]\n\"shear.max_axial_strain\" = 0.002\n[[list]]\n\"shear.max_axial_strain\" = 0.2\n",
    );
    // The first task is short, the second 1e6 steps with a checkpoint at every restart boundary
    // (20 000 steps), so that it is under way, checkpointed, when the runner is killed.
    let mut args = study_args(&file, &out, &["--backend", "cpu", "--jobs", "1"]);
    // The tasks' own strains are the point: QUICK's `--set` of it would win over both.
    let at = args
        .iter()
        .position(|a| a.starts_with("shear.max_axial_strain="))
        .unwrap();
    args.drain(at - 1..=at);
    args.extend(["--set", "run.checkpoint_minutes=0"]);
    let mut runner = cli::triax(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut task = None;
    cli::wait_for("the study to get going", || {
        task = children_of(runner.id()).first().copied();
        under_way(&out, 1) && task.is_some()
    });
    let child = task.unwrap();
    runner.kill().unwrap();
    runner.wait().unwrap();
    // Re-run at once: the killed runner's task, told to stop by the kernel, still holds its run
    // until its next restart boundary; the re-run waits for it instead of failing.
    let (ok, stdout, err) = triax(&args);
    assert!(ok, "{err}");
    assert!(!err.contains("started task t0000"), "{err}");
    assert!(stdout.contains("2 of 2 tasks finished"), "{stdout}");
    assert!(
        live_parent(child).is_none(),
        "task process {child} outlived its killed runner"
    );
    // It stopped as a signalled run does: at a boundary, with its checkpoint (the re-run
    // resumed it), its last words in its log above the re-run's.
    let log = std::fs::read_to_string(out.join("logs/task-0001.log")).unwrap();
    assert_holds(&log, &["shear stopped by SIGTERM", "resuming at step"]);
}

#[cfg(target_os = "linux")]
#[test]
fn a_task_whose_run_is_locked_waits_for_it_instead_of_failing() {
    let (_d, file, out) = study_dir("locked", "name = \"locked\"\n[grid]\npath = [\"ctc\"]\n");
    let args = study_args(&file, &out, &["--backend", "cpu"]);
    let (ok, _, err) = triax(&[&args[..], &["--dry-run"]].concat());
    assert!(ok, "{err}");
    // Another process's hold on the task's run (as a killed runner's stopping task has it).
    let run = out.join("runs/t0000");
    std::fs::create_dir_all(&run).unwrap();
    let held = triax::lock::DirLock::acquire(&run, "shear").unwrap();
    let mut runner = cli::triax(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut log = Log::of(&mut runner);
    log.wait_for_line("task t0000 waits");
    drop(held);
    let stdout = cli::finish_logged(runner, log).expect_ok().stdout.clone();
    assert!(stdout.contains("1 of 1 tasks finished"), "{stdout}");
}

fn refs(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

/// Ctrl-C in a terminal: SIGINT to the runner's whole process group.
#[cfg(target_os = "linux")]
#[test]
fn ctrl_c_stops_every_running_task_at_a_checkpoint_and_the_rerun_matches_an_uninterrupted_study() {
    use std::os::unix::process::CommandExt;
    let root = cli::ROOT;
    let text = format!(
        "name = \"ctrl-c\"\nsample = \"{root}/tests/data/sample1000.bin\"\n[grid]\npath = [\"ctc\", \"psc\"]\n"
    );
    let (d, file, cut) = study_dir("ctrl-c", &text);
    let cut_s = cut.to_string_lossy().into_owned();
    let whole_s = d.join("whole").to_string_lossy().into_owned();
    // 1e5 steps of 1000 spheres each, a checkpoint at every restart boundary (20 000 steps).
    let args = |out: &str| -> Vec<String> {
        [
            "study",
            &file,
            "--out",
            out,
            "--backend",
            "cpu",
            "--jobs",
            "2",
            "--threads",
            "1",
            "--set",
            "shear.max_axial_strain=0.02",
            "--set",
            "run.checkpoint_minutes=0",
        ]
        .map(String::from)
        .to_vec()
    };
    let (ok, _, err) = triax(&refs(&args(&whole_s)));
    assert!(ok, "{err}");
    let mut runner = cli::triax(args(&cut_s))
        .process_group(0)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = Log::of(&mut runner);
    // Signalled once both are under way (each at or past its first boundary, four before its end).
    cli::wait_for("both tasks under way", || {
        under_way(&cut, 0) && under_way(&cut, 1)
    });
    // SAFETY: kill(2) on the process group the runner leads.
    assert_eq!(
        unsafe { libc::kill(-(runner.id() as i32), libc::SIGINT) },
        0
    );
    let r = cli::finish_logged(runner, log);
    r.expect_code(5);
    let err = &r.stderr;
    assert_eq!(err.matches("interrupted (exit 5)").count(), 2, "{err}");
    assert!(!err.contains("FAILED"), "{err}");
    for k in 0..2 {
        let run = cut.join(format!("runs/t{k:04}"));
        assert_eq!(status_of(&run), "interrupted", "t{k}: {err}");
        assert!(run.join("shear.checkpoint").exists(), "t{k}: {err}");
    }
    let (ok, stdout, err) = triax(&refs(&args(&cut_s)));
    assert!(ok, "{err}");
    assert!(stdout.contains("2 of 2 tasks finished"), "{stdout}");
    for k in 0..2 {
        let series = |dir: &str| std::fs::read(format!("{dir}/runs/t{k:04}/series.csv")).unwrap();
        assert!(
            series(&cut_s) == series(&whole_s),
            "t{k}: the series differ"
        );
    }
}

#[test]
fn preparations_refused_for_memory_are_counted_apart_from_the_tasks_they_block() {
    // Two samples too large for any machine: each preparation is refused (exit 2: bad input, not
    // worth a retry) and its task is never started.
    let (_d, file, out) = study_dir(
        "memory",
        "name = \"memory\"\n[grid]\n\"sample.seed\" = [1, 2]\n",
    );
    let mut args = study_args(&file, &out, &["--backend", "cpu", "--jobs", "1"]);
    args.extend(["--set", "sample.particles=2000000000"]);
    let (code, err) = triax_code(&args);
    assert_eq!(code, 2, "{err}");
    let last = err.lines().last().unwrap();
    assert!(
        last.contains("2 preparation(s) failed")
            && last.contains("2 task(s) were not started")
            && last.contains("fix what the logs name")
            && !last.contains("retry"),
        "{last}"
    );
    assert!(
        err.contains("FAILED (exit 2: bad input: sample.particles"),
        "{err}"
    );
}

/// `[slurm]`'s account, qos, memory, time and setup lines reach the batch scripts, and
/// `--set slurm.KEY=VALUE` sets them from the command line (an unknown key lists the keys).
#[test]
fn slurm_options_come_from_the_study_file_and_the_command_line() {
    let (_d, file, out) = study_dir(
        "study-slurm-keys",
        "[grid]\npath = [\"ctc\"]\n[slurm]\nmem = \"4G\"\nsetup = [\"module load cuda/12\"]\n",
    );
    // `triax study FILE --out OUT --runner slurm --dry-run --set SET…`.
    let dry_run = |sets: &[&str]| {
        let mut a = vec![
            "study",
            &file,
            "--out",
            out.to_str().unwrap(),
            "--runner",
            "slurm",
            "--dry-run",
        ];
        for set in sets {
            a.extend(["--set", set]);
        }
        triax(&a)
    };
    let (ok, stdout, err) = dry_run(&[
        "slurm.account=geo",
        "slurm.qos=long",
        "slurm.time=08:00:00",
        "sample.particles=125",
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("sbatch"), "{stdout}");
    for script in ["prep.sbatch", "study.sbatch"] {
        let text = std::fs::read_to_string(out.join(script)).unwrap();
        for line in [
            "#SBATCH --account=geo\n",
            "#SBATCH --qos=long\n",
            "#SBATCH --mem=4G\n",
            "#SBATCH --time=08:00:00\n",
            "module load cuda/12\n",
        ] {
            assert!(text.contains(line), "{script}: {line} in\n{text}");
        }
    }
    let (ok, _, err) = dry_run(&["slurm.acount=geo"]);
    assert!(!ok);
    assert_holds(
        &err,
        &["slurm.acount=geo", "the [slurm] keys: cpus_per_task"],
    );
}

#[test]
fn a_study_varies_a_program_stage_by_its_number_and_shares_one_sample() {
    let d = TempDir::new("study-program-stage");
    let program =
        "[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"q/p\", above = 0.3 }\n\
        [[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"q/p\", above = 0.8 }\n";
    std::fs::write(d.join("program.toml"), program).unwrap();
    let study = |name: &str, values: &str| {
        let file = d.join(format!("{name}.toml"));
        let text = format!(
            "base = \"program.toml\"\n[grid]\n\"program.stage.2.until.above\" = {values}\n"
        );
        std::fs::write(&file, text).unwrap();
        let out = d.join(name);
        (file.to_string_lossy().into_owned(), out)
    };
    let (file, out) = study("two", "[0.6, 0.9]");
    let (code, err) = triax_code(&study_args(&file, &out, &["--dry-run"]));
    assert_eq!(code, 0, "{err}");
    let plan = triax::study::read_plan(&out).unwrap();
    let above = |t: &triax::study::Task| {
        let cfg = triax::study::config_of(&plan.base, &t.overrides).unwrap();
        let stages = cfg.program.unwrap().stage;
        assert_eq!(stages.len(), 2, "the set replaces no stage");
        let first = stages[0].until.as_ref().unwrap().above;
        (first, stages[1].until.as_ref().unwrap().above)
    };
    let got: Vec<_> = plan.tasks.iter().map(above).collect();
    assert_eq!(got, [(Some(0.3), Some(0.6)), (Some(0.3), Some(0.9))]);
    // A program's stages change the shear, not the sample: one preparation for both.
    assert_eq!(plan.preps.len(), 1, "{:?}", plan.preps);
    assert!(plan.tasks.iter().all(|t| t.prep == 0));
    // A stage the program does not have: exit 2 naming the count, before any plan is written.
    let (file, out) = study("three", "[0.6]\n\"program.stage.3.rate\" = [1e-6]");
    let (code, err) = triax_code(&study_args(&file, &out, &["--dry-run"]));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("program.stage has 2 stages"), "{err}");
    assert!(!out.join("tasks.csv").exists());
}

#[test]
fn a_study_says_on_its_own_console_what_each_task_would_warn_of() {
    // A bare 100 meant as kPa is 100 Pa: one `triax shear` warns on its stderr, but a study's
    // tasks warned only into logs/, under "2 of 2 tasks finished", exit 0.
    let text = "name = \"w\"\n[[list]]\n\"shear.confining_pressure\" = 100\n\
                [[list]]\n\"shear.confining_pressure\" = \"100kPa\"\n";
    let (_d, file, out) = study_dir("warn", text);
    let (_, _, err) = run_study(&file, &out, &["--backend", "cpu", "--dry-run"]);
    assert_holds(
        &err,
        &["task 0: warning: shear.confining_pressure = 100 Pa is below 1 kPa"],
    );
    assert!(!err.contains("task 1: warning"), "{err}");
}

#[test]
fn a_command_line_set_wins_over_the_study_files_own_value_and_says_so() {
    // critical_state.toml's every [[list]] entry sets shear.max_axial_strain: `--set
    // shear.max_axial_strain=0.58` went into base.toml only and every task ran to 0.5, exit 0
    // (here 0.3 % against the entries' 2 % and 1 %).
    let text = "name = \"cs\"\n[grid]\n\"sample.seed\" = [1]\n\
                [[list]]\n\"shear.max_axial_strain\" = 0.02\n\
                [[list]]\npath = \"cv\"\n\"shear.max_axial_strain\" = 0.01\n\
                [[list]]\n\"sample.seed\" = 2\n";
    let (_d, file, out) = study_dir("set-wins", text);
    let flags = ["--backend", "cpu", "--dry-run"];
    let mut args = study_args(&file, &out, &flags);
    args.extend(["--set", "shear.max_axial_strain=0.3%"]);
    let (ok, _, err) = triax(&args);
    assert!(ok, "{err}");
    // Every task's config is the --set's: tasks.csv leaves the key to base.toml.
    let tasks = std::fs::read_to_string(out.join("tasks.csv")).unwrap();
    assert!(!tasks.contains("max_axial_strain"), "{tasks}");
    let base = std::fs::read_to_string(out.join("base.toml")).unwrap();
    assert!(base.contains("max_axial_strain = 0.003"), "{base}");
    assert_holds(
        &err,
        &["--set shear.max_axial_strain=0.3% replaces the study file's own shear.max_axial_strain: 0.02 in task 0, 0.01 in task 1"],
    );
    // A grid key the --set replaces is one value for every task: the grid's tasks are one.
    let (_d, file, out) = study_dir(
        "set-grid",
        "[grid]\n\"sample.seed\" = [1, 2, 3]\npath = [\"ctc\", \"psc\"]\n",
    );
    let mut args = study_args(&file, &out, &flags);
    args.extend(["--set", "sample.seed=7"]);
    let (ok, _, err) = triax(&args);
    assert!(ok, "{err}");
    let tasks = std::fs::read_to_string(out.join("tasks.csv")).unwrap();
    assert_eq!(tasks.lines().count(), 3, "{tasks}");
    assert_holds(
        &err,
        &["--set sample.seed=7 replaces the study file's grid of sample.seed (1, 2, 3): 6 tasks are 2"],
    );
}
