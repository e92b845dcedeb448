//! `triax study` end to end on a tiny study: the local runner, skip on re-run, collect, and the
//! Slurm runner's dry run.

use std::path::PathBuf;
use std::process::Command;

fn triax(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_triax"))
        .args(args)
        .env_remove("TRIAX_ADAPTER")
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A small, quick base: 125 spheres, a loose preparation, 0.1 % of shear.
const SETS: [&str; 10] = [
    "--set",
    "sample.particles=125",
    "--set",
    "prepare.hold_steps=2000",
    "--set",
    "prepare.unbalanced_tolerance=0.01",
    "--set",
    "shear.max_axial_strain=0.001",
    "--set",
    "shear.output_interval=0.0002",
];

/// A fresh directory holding the study file `text`: (directory, study file, output directory).
fn study_dir(name: &str, text: &str) -> (PathBuf, String, String) {
    let d = std::env::temp_dir().join(format!("triax-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let file = d.join("study.toml");
    std::fs::write(&file, text).unwrap();
    let out = d.join("s").to_string_lossy().into_owned();
    (d, file.to_string_lossy().into_owned(), out)
}

/// `triax study FILE --out OUT EXTRA… SETS…`.
fn study_args<'a>(file: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["study", file, "--out", out];
    a.extend(extra);
    a.extend(SETS);
    a
}

#[test]
fn a_local_study_runs_skips_what_is_done_and_collects() {
    let (d, file, out_s) = study_dir(
        "study",
        "name = \"tiny\"\n[grid]\npath = [\"ctc\", \"psc\"]\n\"shear.strain_per_step\" = [2e-7, 4e-7]\n",
    );
    let out = PathBuf::from(&out_s);
    let args = study_args(&file, &out_s, &["--backend", "cpu"]);
    let (ok, stdout, err) = triax(&args);
    assert!(ok, "{err}");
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
    let o = Command::new(env!("CARGO_BIN_EXE_triax"))
        .args(&other)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let (ok, stdout, _) = triax(&["study", "collect", out.to_str().unwrap()]);
    assert!(ok && stdout.contains("4 of 4"), "{stdout}");

    // A summary cut in half is named, marked corrupt, and collect exits 1; the study redoes it.
    let summary = out.join("runs/t0002/summary.json");
    let text = std::fs::read_to_string(&summary).unwrap();
    std::fs::write(&summary, &text[..text.len() / 2]).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_triax"))
        .args(["study", "collect", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("task 2") && err.contains("corrupt"), "{err}");
    let csv_text = std::fs::read_to_string(out.join("study.csv")).unwrap();
    assert!(csv_text.contains(",corrupt,"), "{csv_text}");
    let (ok, _, err) = triax(&args);
    assert!(ok && err.contains("started task t0002"), "{err}");

    // The Slurm runner's dry run writes the scripts and prints the two submissions.
    let slurm = d.join("slurm");
    let slurm_s = slurm.to_string_lossy().into_owned();
    let a = study_args(&file, &slurm_s, &["--runner", "slurm", "--dry-run"]);
    let (ok, stdout, err) = triax(&a);
    assert!(ok, "{err}");
    assert!(stdout.contains("sbatch --parsable") && stdout.contains("--dependency=afterok:"));
    let script = std::fs::read_to_string(slurm.join("study.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-3%16"), "{script}");
    assert!(slurm.join("prep.sbatch").exists() && slurm.join("tasks.csv").exists());
    assert!(
        !slurm.join("runs/t0000/summary.json").exists(),
        "a dry run runs nothing"
    );
    std::fs::remove_dir_all(&d).ok();
}

/// `triax ARGS`: its exit code and stderr.
fn triax_code(args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_triax"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn an_unknown_path_or_backend_is_refused_with_the_choices() {
    let choices = [
        ("path", "choices: ctc, psc"),
        ("backend", "choices: cpu, gpu, auto"),
    ];
    // In a study file.
    for ((key, listed), bad) in choices.iter().zip(["foo", "tpu"]) {
        let (d, file, out) = study_dir(
            &format!("names-{key}"),
            &format!("[grid]\n{key} = [\"{bad}\"]\n"),
        );
        let (code, err) = triax_code(&study_args(&file, &out, &["--dry-run"]));
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(listed) && err.contains(bad), "{err}");
        std::fs::remove_dir_all(&d).ok();
    }
    // In tasks.csv, as a runner's child reads it.
    let (d, file, out) = study_dir("names-csv", "[grid]\n\"sample.seed\" = [1]\n");
    let (code, err) = triax_code(&study_args(&file, &out, &["--dry-run"]));
    assert_eq!(code, Some(0), "{err}");
    let tasks = PathBuf::from(&out).join("tasks.csv");
    let good = std::fs::read_to_string(&tasks).unwrap();
    for ((from, to), (_, listed)) in [(",ctc,,", ",foo,,"), (",ctc,,", ",ctc,tpu,")]
        .iter()
        .zip(choices)
    {
        std::fs::write(&tasks, good.replace(from, to)).unwrap();
        let (code, err) = triax_code(&["study", "task", &out, "0"]);
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(listed), "{err}");
    }
    std::fs::remove_dir_all(&d).ok();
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

#[test]
fn a_slurm_study_runs_as_two_dependent_job_arrays() {
    if !slurm_up() {
        if std::env::var_os("CI").is_some() {
            panic!("no Slurm: CI must start one (scripts/slurm-single-node.sh)");
        }
        eprintln!("skipping the Slurm study: no cluster answers sinfo");
        return;
    }
    let (d, file, out_s) = study_dir(
        "slurm",
        "name = \"ci\"\n[grid]\npath = [\"ctc\", \"psc\"]\n\"sample.seed\" = [1, 2]\n[slurm]\ncpus_per_task = 1\n",
    );
    let out = PathBuf::from(&out_s);
    let args = study_args(&file, &out_s, &["--runner", "slurm"]);
    let (ok, stdout, err) = triax(&args);
    assert!(ok, "{err}");
    // "... as job 9 and tasks as job 10; ..."
    let words: Vec<&str> = stdout.split_whitespace().collect();
    let jobs: Vec<String> = words
        .windows(2)
        .filter(|w| w[0] == "job")
        .map(|w| w[1].trim_end_matches(';').to_string())
        .collect();
    assert_eq!(jobs.len(), 2, "{stdout}");
    // Wait for both arrays to leave the queue (at most three minutes).
    for _ in 0..360 {
        let q = Command::new("squeue")
            .args(["-h", "-j", &jobs.join(",")])
            .output()
            .unwrap();
        if String::from_utf8_lossy(&q.stdout).trim().is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    let (ok, stdout, _) = triax(&["study", "collect", out.to_str().unwrap()]);
    assert!(ok && stdout.contains("4 of 4 tasks finished"), "{stdout}");
    assert_eq!(
        std::fs::read_to_string(out.join("study.csv"))
            .unwrap()
            .lines()
            .filter(|l| l.contains(",ok,"))
            .count(),
        4
    );
    std::fs::remove_dir_all(&d).ok();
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

#[cfg(target_os = "linux")]
#[test]
fn a_killed_local_study_takes_its_tasks_with_it_and_the_rerun_finishes_the_rest() {
    let (d, file, out_s) = study_dir(
        "kill",
        "name = \"kill\"\n[[list]]\n\"shear.max_axial_strain\" = 0.002\n[[list]]\n\"shear.max_axial_strain\" = 0.1\n[[list]]\n\"shear.max_axial_strain\" = 0.1\n",
    );
    let out = PathBuf::from(&out_s);
    // The first task is short, the others take seconds (5e5 steps), so the second is under way
    // when the runner is killed and would outlive it by seconds if it could.
    let args = study_args(&file, &out_s, &["--backend", "cpu", "--jobs", "1"]);
    let mut runner = Command::new(env!("CARGO_BIN_EXE_triax"))
        .args(&args)
        .env_remove("TRIAX_ADAPTER")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    // Wait for the first task to finish and the next to be running.
    let child = loop {
        assert!(t0.elapsed().as_secs() < 300, "the study never got going");
        std::thread::sleep(std::time::Duration::from_millis(50));
        if out.join("runs/t0000/summary.json").exists() {
            if let Some(&c) = children_of(runner.id()).first() {
                break c;
            }
        }
    };
    runner.kill().unwrap();
    runner.wait().unwrap();
    let gone = (0..20).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        live_parent(child).is_none()
    });
    assert!(gone, "task process {child} outlived its killed runner");
    let (ok, stdout, err) = triax(&args);
    assert!(ok, "{err}");
    assert!(!err.contains("started task t0000"), "{err}");
    assert!(stdout.contains("3 of 3 tasks finished"), "{stdout}");
    std::fs::remove_dir_all(&d).ok();
}

/// `[slurm]`'s account, qos, memory, time and setup lines reach the batch scripts, and
/// `--set slurm.KEY=VALUE` sets them from the command line (an unknown key lists the keys).
#[test]
fn slurm_options_come_from_the_study_file_and_the_command_line() {
    let (d, file, out) = study_dir(
        "study-slurm-keys",
        "[grid]\npath = [\"ctc\"]\n[slurm]\nmem = \"4G\"\nsetup = [\"module load cuda/12\"]\n",
    );
    let (ok, stdout, err) = triax(&[
        "study",
        &file,
        "--out",
        &out,
        "--runner",
        "slurm",
        "--dry-run",
        "--set",
        "slurm.account=geo",
        "--set",
        "slurm.qos=long",
        "--set",
        "slurm.time=08:00:00",
        "--set",
        "sample.particles=125",
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("sbatch"), "{stdout}");
    for script in ["prep.sbatch", "study.sbatch"] {
        let text = std::fs::read_to_string(PathBuf::from(&out).join(script)).unwrap();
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
    let (ok, _, err) = triax(&[
        "study",
        &file,
        "--out",
        &out,
        "--runner",
        "slurm",
        "--dry-run",
        "--set",
        "slurm.acount=geo",
    ]);
    assert!(!ok);
    assert!(
        err.contains("slurm.acount=geo") && err.contains("the [slurm] keys: cpus_per_task"),
        "{err}"
    );
    std::fs::remove_dir_all(&d).ok();
}
