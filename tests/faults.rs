//! Fault injection through the real binary: a shear killed at random moments and resumed, a full
//! disk (under a run, a report and a study's collect), concurrent collects, and a run that fails
//! its checks before it may touch a finished run's directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;

use common::assert_holds;
use common::cli::{self, strings, TempDir, ROOT};

fn tmp(name: &str) -> TempDir {
    TempDir::new(&format!("faults-{name}"))
}

/// CTC to 0.8 % (40 000 steps, a restart boundary halfway) with a checkpoint at every boundary,
/// from `sample`.
fn short_ctc(sample: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = strings(&["shear", &format!("{ROOT}/configs/paper.toml"), "--sample"]);
    a.push(sample.to_string_lossy().into_owned());
    a.extend(strings(&[
        "--path",
        "ctc",
        "--backend",
        "cpu",
        "--threads",
        "1",
    ]));
    a.extend(strings(&["--set", "shear.max_axial_strain=0.008"]));
    a.extend(strings(&["--set", "run.checkpoint_minutes=0", "--out"]));
    a.push(out.to_string_lossy().into_owned());
    a.extend(strings(extra));
    a
}

/// `args` (of `short_ctc`) sheared to `strain` instead.
fn with_strain(mut args: Vec<String>, strain: f64) -> Vec<String> {
    let at = args
        .iter()
        .position(|a| a.starts_with("shear.max_axial_strain="))
        .unwrap();
    args[at] = format!("shear.max_axial_strain={strain}");
    args
}

fn prepare_125(dir: &Path) -> PathBuf {
    let s = dir.join("s125.bin");
    let mut a = strings(&["prepare", &format!("{ROOT}/configs/paper.toml")]);
    a.extend(strings(&[
        "--set",
        "sample.particles=125",
        "--backend",
        "cpu",
        "--out",
    ]));
    a.push(s.to_string_lossy().into_owned());
    cli::run(&a).expect_code(0);
    s
}

#[test]
fn a_shear_killed_at_twenty_random_moments_resumes_to_the_same_series() {
    let d = tmp("kills");
    let sample = prepare_125(&d);
    let whole = d.join("whole");
    let t0 = std::time::Instant::now();
    cli::run(short_ctc(&sample, &whole, &[])).expect_code(0);
    let span = t0.elapsed().as_secs_f64();
    let reference = std::fs::read(whole.join("series.csv")).unwrap();
    let mut rng = triax::sample::SplitMix64::new(20);
    let mut killed_after_a_checkpoint = 0;
    for seed in 0..20 {
        let out = d.join(format!("k{seed}"));
        let mut child = cli::triax(short_ctc(&sample, &out, &[]))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // The moments are fractions of the reference run's measured span, so they fall at the
        // same points of the run on a slow machine as on a fast one.
        // SIGKILL at a random moment of the run, or SIGTERM for every fourth seed; every odd
        // seed's moment counts from the first checkpoint's appearance (a fraction of the time
        // from there to the end), so that kills after a checkpoint do not hang on the machine
        // keeping the pace of the reference run.
        let fraction = rng.next_f64();
        if seed % 2 == 1 {
            cli::wait_for_file(&out.join("shear.checkpoint"), &mut child);
            std::thread::sleep(Duration::from_secs_f64(span * 0.4 * fraction));
        } else {
            std::thread::sleep(Duration::from_secs_f64(span * (0.05 + 0.9 * fraction)));
        }
        let sig = if seed % 4 == 3 {
            libc::SIGTERM
        } else {
            libc::SIGKILL
        };
        // SAFETY: kill(2) on our own child's pid, not yet reaped.
        unsafe { libc::kill(child.id() as i32, sig) };
        child.wait().unwrap();
        if out.join("shear.checkpoint").exists() {
            killed_after_a_checkpoint += 1;
        }
        cli::run(short_ctc(&sample, &out, &["--resume"])).expect_code(0);
        let got = std::fs::read(out.join("series.csv")).unwrap();
        assert!(got == reference, "seed {seed}: the resumed series differs");
    }
    eprintln!("{killed_after_a_checkpoint} of 20 kills came after a checkpoint");
    assert!(
        killed_after_a_checkpoint > 0,
        "no kill tested a resume from a checkpoint"
    );
}

#[test]
fn a_full_disk_is_reported_by_its_first_failed_write_and_leaves_nothing_torn() {
    let d = tmp("disk");
    let mount = d.dir("small");
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=300k", "tmpfs"])
        .arg(&mount)
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !mounted {
        eprintln!("skipped: cannot mount a 300 kB tmpfs here (needs root)");
        return;
    }
    let out = mount.join("run");
    let sample = PathBuf::from(cli::SAMPLE1000);
    let args = with_strain(short_ctc(&sample, &out, &[]), 0.02);
    let r = cli::run(&args);
    let listing: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let series = std::fs::read_to_string(out.join("series.csv")).unwrap_or_default();
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap_or_default();
    Command::new("umount").arg(&mount).status().unwrap();
    r.expect_code(1).says("No space left on device");
    assert!(
        !listing.iter().any(|f| f.ends_with(".partial")),
        "{listing:?}"
    );
    // Every line of series.csv is a whole row, and the summary says why the run stopped.
    let fields = series.lines().next().unwrap().split(',').count();
    assert!(series.ends_with('\n') && series.lines().all(|l| l.split(',').count() == fields));
    assert_holds(&summary, &["\"failed\"", "No space left"]);
}

#[test]
fn a_run_that_fails_its_checks_leaves_a_finished_run_as_it_was() {
    let d = tmp("start");
    let out = d.join("run");
    let sample = PathBuf::from(cli::SAMPLE1000);
    let mut args = with_strain(short_ctc(&sample, &out, &[]), 0.001);
    cli::run(&args).expect_code(0);
    let before: Vec<Vec<u8>> = ["series.csv", "summary.json", "config.toml"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    let backend = args.iter().position(|a| a == "--backend").unwrap() + 1;
    args[backend] = "gpu".into();
    args.extend(strings(&["--adapter", "no-such-card"]));
    cli::run(&args).expect_code(3);
    let after: Vec<Vec<u8>> = ["series.csv", "summary.json", "config.toml"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    assert!(before == after, "the finished run was changed");
}

/// A tmpfs of `size` mounted at `dir` (root only; None where it cannot be), unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(dir.to_path_buf()))
    }

    /// Fill it up to `left` free bytes.
    fn fill_to(&self, left: u64) {
        // SAFETY: statvfs into a zeroed struct, on a NUL-terminated path.
        let free = unsafe {
            let mut st: libc::statvfs = std::mem::zeroed();
            let path = std::ffi::CString::new(self.0.to_str().unwrap()).unwrap();
            assert_eq!(libc::statvfs(path.as_ptr(), &mut st), 0);
            st.f_bavail as u64 * st.f_frsize as u64
        };
        let filler = vec![0u8; free.saturating_sub(left) as usize];
        std::fs::write(self.0.join("filler"), filler).unwrap();
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        Command::new("umount").arg(&self.0).status().ok();
    }
}

/// Names in `dir` (and below) that hold "partial": a temporary file left behind.
fn partial_files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if e.path().is_dir() {
            out.extend(partial_files(&e.path()));
        } else if name.contains("partial") {
            out.push(name);
        }
    }
    out
}

/// A finished study of two CTCs of the committed sample at two strain rates (0.1 %), which
/// `collect` draws a figure for: its directory.
fn two_rate_study(d: &Path) -> PathBuf {
    let file = d.join("rates.toml");
    std::fs::write(
        &file,
        format!(
            "name = \"rates\"\nsample = \"{ROOT}/tests/data/sample1000.bin\"\n[grid]\n\"shear.strain_per_step\" = [2e-7, 4e-7]\n"
        ),
    )
    .unwrap();
    let dir = d.join("study");
    let mut a = strings(&[
        "study",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    a.extend(strings(&[
        "--backend",
        "cpu",
        "--set",
        "shear.max_axial_strain=0.001",
    ]));
    cli::run(&a).expect_code(0);
    assert!(dir.join("study_friction_angle.png").exists());
    dir
}

#[test]
fn a_full_disk_leaves_no_temporary_figure_after_a_report_or_a_collect() {
    let d = tmp("disk-figures");
    let sample = PathBuf::from(cli::SAMPLE1000);
    let runs: Vec<PathBuf> = ["ctc", "psc"]
        .iter()
        .map(|p| {
            let out = d.join(p);
            let mut a = with_strain(short_ctc(&sample, &out, &[]), 0.001);
            let at = a.iter().position(|x| x == "ctc").unwrap();
            a[at] = p.to_string();
            cli::run(&a).expect_code(0);
            out
        })
        .collect();
    let study = two_rate_study(&d);
    let Some(disk) = Tmpfs::mount(&d.join("small"), "2m") else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    // The report: its first figures fit, a later one does not.
    disk.fill_to(120_000);
    let rep = disk.0.join("report");
    let mut a = strings(&["report"]);
    a.extend(runs.iter().map(|r| r.to_string_lossy().into_owned()));
    a.extend(["--out".into(), rep.to_string_lossy().into_owned()]);
    cli::run(&a).expect_code(1).says("No space left on device");
    assert!(partial_files(&rep).is_empty(), "{:?}", partial_files(&rep));
    std::fs::remove_dir_all(&rep).unwrap();
    std::fs::remove_file(disk.0.join("filler")).unwrap();
    // The collect: study.csv fits, the 50 kB figure does not.
    let copy = disk.0.join("study");
    let cp = Command::new("cp")
        .arg("-r")
        .arg(&study)
        .arg(&copy)
        .status()
        .unwrap();
    assert!(cp.success());
    for f in ["study_friction_angle.png", "study_friction_angle.svg"] {
        std::fs::remove_file(copy.join(f)).unwrap();
    }
    disk.fill_to(20_000);
    cli::run(strings(&["study", "collect", copy.to_str().unwrap()]))
        .expect_code(1)
        .says("No space left on device");
    assert!(
        partial_files(&copy).is_empty(),
        "{:?}",
        partial_files(&copy)
    );
    drop(disk);
}

#[test]
fn concurrent_collects_of_one_study_all_succeed_and_tear_nothing() {
    let d = tmp("collects");
    let study = two_rate_study(&d);
    let want = std::fs::read(study.join("study.csv")).unwrap();
    let collect = || {
        let study = study.clone();
        std::thread::spawn(move || {
            (0..12)
                .map(|_| cli::run(["study", "collect", study.to_str().unwrap()]))
                .filter(|r| !r.ok())
                .map(|r| (r.code, r.stderr))
                .collect::<Vec<_>>()
        })
    };
    let (a, b) = (collect(), collect());
    let failed: Vec<(i32, String)> = [a, b].into_iter().flat_map(|t| t.join().unwrap()).collect();
    assert!(
        failed.is_empty(),
        "{} collects failed: {:?}",
        failed.len(),
        failed.first()
    );
    assert!(std::fs::read(study.join("study.csv")).unwrap() == want);
    assert!(
        partial_files(&study).is_empty(),
        "{:?}",
        partial_files(&study)
    );
}
