//! Runs that survive their scheduler and their neighbours, through the real binary: SIGTERM,
//! SIGINT and SIGUSR1 stop a run at its next restart boundary (the quench's too) with a
//! checkpoint, a summary `interrupted` and exit 5, within 30 s, and `--resume` continues it
//! byte-identically; a second signal ends it at once; a second run into a locked directory is
//! refused at once. Every signal is sent on a line of the run's log, never after a fixed time.

use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

mod common;

use common::cli::{self, finish_logged, signal, status_of, Log, TempDir, ROOT};

fn tmp(name: &str) -> TempDir {
    TempDir::new(&format!("signals-{name}"))
}

/// `triax shear` CTC of the committed sample to 2 % on the CPU, as tests/golden.rs runs it.
fn ctc_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut threads = vec!["--threads", "1", "--set", "shear.max_axial_strain=0.02"];
    threads.extend(extra);
    cli::ctc_of_sample1000(out, &threads)
}

/// `triax ARGS` spawned, once its log has said `line`: the child and the rest of its log.
fn spawn_until(args: Vec<String>, line: &str) -> (Child, Log) {
    let mut child = cli::spawn(args);
    let mut log = Log::of(&mut child);
    log.wait_for_line(line);
    (child, log)
}

/// The digest of a series.csv's paper columns (`records::paper_columns_csv`), as the golden
/// data holds it.
fn paper_digest(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let paper = triax::records::paper_columns_csv(&text);
    format!("{:016x}", triax::sample::fnv1a(paper.as_bytes()))
}

/// Whether `sig` was sent to `child` and not yet delivered (its bit in the pending masks of
/// /proc/PID/status; false where there is no /proc).
fn pending(child: &Child, sig: i32) -> bool {
    let status =
        std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap_or_default();
    status
        .lines()
        .filter(|l| l.starts_with("SigPnd:") || l.starts_with("ShdPnd:"))
        .filter_map(|l| u64::from_str_radix(l.split_whitespace().nth(1)?, 16).ok())
        .any(|mask| mask >> (sig - 1) & 1 == 1)
}

/// Signal `child` and wait for it: (exit code, log), and how long it took to answer.
fn answer(child: Child, log: Log, sig: i32) -> (i32, String, Duration) {
    signal(&child, sig);
    let t = Instant::now();
    let r = finish_logged(child, log);
    (r.code, r.stderr, t.elapsed())
}

/// Every phase answers a stop within this (Slurm's default KillWait): `stop::GRACE` and the
/// checkpoint.
const ANSWER: Duration = Duration::from_secs(30);

#[test]
fn a_locked_shear_refuses_a_second_run_at_once() {
    // A CTC to 40 % (2e6 steps of 1000 spheres on one thread: far longer than a process start on
    // any machine), under way, holds its directory: a second run into it is refused at once,
    // naming the holder.
    let d = tmp("lock");
    let out = d.join("ctc");
    let (child, started) = spawn_until(
        ctc_args(&out, &["--set", "shear.max_axial_strain=0.4"]),
        "spheres on cpu",
    );
    let t = Instant::now();
    let mut psc = ctc_args(&out, &[]);
    let at = psc.iter().position(|a| a == "ctc").unwrap();
    psc[at] = "psc".into();
    let cli::Run {
        code, stderr: err, ..
    } = cli::run(&psc);
    let refused = t.elapsed();
    eprintln!("refused after {refused:?}");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&format!("pid {}", child.id())), "{err}");
    // Issue 18's bar (< 1 s), not a measurement: measured 10 ms, the rest is a loaded machine's
    // process start.
    assert!(
        refused < Duration::from_secs(1),
        "refused after {refused:?}"
    );
    let (code, log, _) = answer(child, started, libc::SIGKILL);
    assert_eq!(code, 128 + libc::SIGKILL, "{log}");
}

#[test]
fn sigterm_checkpoints_a_shear_and_resume_continues_it_byte_identically() {
    // The golden CTC to 2 %, signalled as it starts stepping (five restart boundaries before its
    // end, however fast the machine): it stops at its first boundary; resumed, it is the golden
    // run byte for byte, and the rows it wrote before the stop are the golden's first.
    let d = tmp("term");
    let out = d.join("ctc");
    let (child, started) = spawn_until(ctc_args(&out, &[]), "spheres on cpu");
    let (code, err, took) = answer(child, started, libc::SIGTERM);
    assert_eq!(code, 5, "an interrupted run exits 5: {err}");
    assert!(took < ANSWER, "answered after {took:?}");
    assert_eq!(status_of(&out), "interrupted");
    assert!(out.join("shear.checkpoint").exists(), "{err}");
    let cut = std::fs::read(out.join("series.csv")).unwrap();
    // A report of it would take its last row for its end: refused (exit 5) until it is resumed.
    let rep = d.join("rep");
    cli::run([
        "report".as_ref(),
        out.as_os_str(),
        "--out".as_ref(),
        rep.as_os_str(),
    ])
    .expect_code(5)
    .says("interrupted")
    .says("--partial");
    assert!(
        !rep.join("report.md").exists(),
        "a refused report writes nothing"
    );
    cli::run(ctc_args(&out, &["--resume"])).expect_ok();
    assert_eq!(status_of(&out), "ok");
    cli::run([
        "report".as_ref(),
        out.as_os_str(),
        "--out".as_ref(),
        rep.as_os_str(),
    ])
    .expect_ok();
    let whole = std::fs::read(out.join("series.csv")).unwrap();
    assert_eq!(
        paper_digest(&out.join("series.csv")),
        golden_digest_of("ctc")
    );
    assert!(
        cut.len() > 1000 && whole.starts_with(&cut),
        "the rows written before the stop are not the golden run's first ({} bytes)",
        cut.len()
    );
}

#[test]
fn a_second_signal_ends_the_run_at_once() {
    let d = tmp("twice");
    let out = d.join("ctc");
    // Both signals once the shear is under way and long before its first restart boundary (step
    // 20 000, 1.6 s of this run on the development machine), where the first signal alone would
    // end the run (exit 5): the shear logs its engine as it starts stepping.
    let (child, started) = spawn_until(ctc_args(&out, &[]), "spheres on cpu");
    signal(&child, libc::SIGINT);
    // The second only once the first is delivered: two sent while one is pending are one.
    cli::wait_for("the first SIGINT delivered", || {
        !pending(&child, libc::SIGINT)
    });
    let t = Instant::now();
    signal(&child, libc::SIGINT);
    let cli::Run {
        code, stderr: log, ..
    } = finish_logged(child, started);
    let took = t.elapsed();
    eprintln!("ended {took:?} after the second signal");
    assert_eq!(code, 128 + libc::SIGINT, "{log}");
    // Issue 18's bar ("at once": < 1 s), not a measurement: measured 0.8 ms.
    assert!(took < Duration::from_secs(1), "took {took:?}");
}

#[test]
fn resume_on_an_empty_directory_starts_afresh() {
    // What a requeued Slurm task does when its first attempt was stopped before any checkpoint.
    let d = tmp("fresh");
    let out = d.join("ctc");
    let args = ctc_args(&out, &["--resume", "--set", "shear.max_axial_strain=0.001"]);
    cli::run(&args).expect_ok();
    assert_eq!(status_of(&out), "ok");
}

/// The digest tests/golden.rs holds for the uninterrupted `path` run of the committed sample.
fn golden_digest_of(path: &str) -> String {
    let text = std::fs::read_to_string(format!("{ROOT}/tests/data/golden/{path}.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["series_fnv1a64"].as_str().unwrap().to_string()
}

/// Resume the preparation cut short into `cut` (`args`: its command line by output and extra
/// arguments): the same sample as the uninterrupted one in `whole`. Its stderr.
fn resume_to_the_same_sample(
    args: impl Fn(&Path, &[&str]) -> Vec<String>,
    cut: &Path,
    whole: &Path,
) -> String {
    let err = cli::run(args(cut, &["--resume"]))
        .expect_ok()
        .stderr
        .clone();
    let same = std::fs::read(cut).unwrap() == std::fs::read(whole).unwrap();
    assert!(same, "the samples differ");
    err
}

/// A preparation (`args`, into `dir`) run whole, then again stopped by SIGTERM at its first
/// stderr line holding `line`: it must answer within `ANSWER` with exit 5, its checkpoint and no
/// sample, and resume to the whole run's sample. The stop's and the resume's stderr.
fn stop_and_resume_a_preparation(
    dir: &Path,
    args: impl Fn(&Path, &[&str]) -> Vec<String>,
    line: &str,
) -> (String, String) {
    let (whole, cut) = (dir.join("whole.bin"), dir.join("cut.bin"));
    cli::run(args(&whole, &[])).expect_ok();
    let (child, log) = spawn_until(args(&cut, &[]), line);
    let (code, err, took) = answer(child, log, libc::SIGTERM);
    assert_eq!(code, 5, "{err}");
    assert!(took < ANSWER, "answered after {took:?}");
    assert!(
        !cut.exists() && dir.join("cut.bin.checkpoint").exists(),
        "{err}"
    );
    let resumed = resume_to_the_same_sample(args, &cut, &whole);
    (err, resumed)
}

#[test]
fn sigterm_into_a_preparation_checkpoints_and_resumes_to_the_same_sample() {
    let d = tmp("prep");
    let args = |out: &Path, extra: &[&str]| {
        let sets = cli::sets(&["sample.particles=1000"]);
        cli::prepare_of(out, &[&sets[..], &["--backend", "cpu"], extra].concat())
    };
    let (whole, cut) = (d.join("whole.bin"), d.join("cut.bin"));
    cli::run(args(&whole, &[])).expect_ok();
    // Signalled once its stages are under way (at least 20 000 steps before it would finish: the
    // rest of the stages and the hold), not after a fixed time, which a faster build outruns.
    let (child, stages) = spawn_until(args(&cut, &[]), "relaxed at the quench's cell");
    signal(&child, libc::SIGTERM);
    let cli::Run {
        code, stderr: err, ..
    } = finish_logged(child, stages);
    assert_eq!(code, 5, "{err}");
    assert!(
        !cut.exists() && d.join("cut.bin.checkpoint").exists(),
        "{err}"
    );
    resume_to_the_same_sample(args, &cut, &whole);
}

#[test]
fn sigterm_into_the_preparations_hold_stops_it_within_a_block_and_resumes_to_the_same_sample() {
    // The hold (prepare.hold_steps = 20 000) looks at the stop flag between blocks sized in
    // sphere-steps (5000 steps at 1000 spheres); it took 10 000-step blocks, so a stop seen
    // after the first block's progress line waited for the hold's end.
    let d = tmp("hold");
    let args = |out: &Path, extra: &[&str]| {
        let sets = ["--set", "sample.particles=1000", "--backend", "cpu"];
        cli::prepare_of(out, &[&sets[..], extra].concat())
    };
    // The hold's first progress line comes after its first block.
    let (err, resumed) = stop_and_resume_a_preparation(&d, args, "prepare hold:");
    let at: u64 = err
        .split("prepare (hold) stopped by SIGTERM at step ")
        .nth(1)
        .and_then(|rest| rest.split(',').next()?.parse().ok())
        .unwrap_or_else(|| panic!("no stop in the hold: {err}"));
    assert!(at < 20_000, "the hold stopped only at its end: {err}");
    assert!(resumed.contains("at the hold"), "{resumed}");
}

#[test]
fn sigterm_into_the_paper_stops_both_shears_and_resume_finishes_them_identically() {
    let d = tmp("paper");
    let out = d.join("paper");
    let args = |extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = vec![
            "paper".into(),
            "--sample".into(),
            cli::SAMPLE1000.into(),
            "--backend".into(),
            "cpu".into(),
            "--set".into(),
            "shear.max_axial_strain=0.02".into(),
            "--out".into(),
            out.to_string_lossy().into_owned(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    // Signalled once both shears are stepping (each five restart boundaries before its end).
    let (child, mut started) = spawn_until(args(&[]), "spheres on cpu");
    started.wait_for_line("spheres on cpu");
    let (code, err, took) = answer(child, started, libc::SIGTERM);
    assert_eq!(code, 5, "{err}");
    assert!(took < ANSWER, "answered after {took:?}");
    for p in ["ctc", "psc"] {
        assert_eq!(status_of(&out.join(p)), "interrupted", "{p}: {err}");
    }
    cli::run(args(&["--resume"])).expect_ok();
    for p in ["ctc", "psc"] {
        assert_eq!(
            paper_digest(&out.join(p).join("series.csv")),
            golden_digest_of(p),
            "{p}"
        );
    }
}

#[test]
fn sigterm_into_a_slow_quench_is_answered_at_its_boundary_and_resumes_to_the_same_sample() {
    // At prepare.compression_rate = 2e-6 the quench alone is 1.5e5 steps (7 restart boundaries);
    // before the quench had boundaries, a stop waited for its end.
    let d = tmp("quench");
    let args = |out: &Path, extra: &[&str]| {
        let sets = cli::sets(&["sample.particles=1000", "prepare.compression_rate=2e-6"]);
        let one_cpu = ["--backend", "cpu", "--threads", "1"];
        cli::prepare_of(out, &[&sets[..], &one_cpu, extra].concat())
    };
    // The quench logs its engine as it starts.
    let (err, resumed) = stop_and_resume_a_preparation(&d, args, "spheres on cpu");
    assert!(err.contains("prepare (quench) stopped by SIGTERM"), "{err}");
    assert!(resumed.contains("in the quench"), "{resumed}");
}

/// In this process: the stop flag is the process's, and no other test of this file steps an
/// engine here (they run the binary).
#[test]
fn a_stop_whose_next_boundary_is_too_far_ends_the_run_from_its_last_checkpoint() {
    use std::cell::Cell;
    use triax::protocol::{ShearOutputs, ShearStart};
    // A series sink that takes 1.5 s a row stands for a machine too slow for its run: 20 rows a
    // segment make 30 s between restart boundaries, more than a stop waits (stop::GRACE, 20 s).
    let d = tmp("overdue");
    let ckpt = d.join("shear.checkpoint");
    let sample = common::sample1000();
    let sets: Vec<String> = [
        "shear.max_axial_strain=0.02",
        "shear.output_interval=0.0002",
        "run.checkpoint_minutes=1000",
    ]
    .map(String::from)
    .to_vec();
    let cfg = triax::config::Config::from_toml(&sample.config.to_toml(), &sets).unwrap();
    let asked: Cell<Option<Instant>> = Cell::new(None);
    let mut sink = |_: &triax::records::Row| -> anyhow::Result<()> {
        // Asked to stop once the first boundary's checkpoint (due: that segment was slow) is on
        // disk: the next boundary is about 30 s of rows away.
        if asked.get().is_none() && ckpt.exists() {
            triax::stop::request(libc::SIGTERM);
            asked.set(Some(Instant::now()));
        }
        std::thread::sleep(Duration::from_millis(1500));
        Ok(())
    };
    let outputs = ShearOutputs::rows(&mut sink, Some(&ckpt));
    let spec = triax::engine::EngineSpec::cpu(1);
    let start = ShearStart::Fresh(&sample.state);
    let Err(e) = common::shear_one(&cfg, &spec, start, triax::records::StressPath::Ctc, outputs)
    else {
        panic!("the run finished");
    };
    triax::stop::clear();
    let took = asked.get().expect("no checkpoint came").elapsed();
    let msg = format!("{e:#}");
    assert_eq!(triax::error::class_of(&e).exit_code(), 5, "{msg}");
    assert!(
        msg.contains("next restart boundary was more than 20 s away"),
        "{msg}"
    );
    assert!(
        took >= triax::stop::GRACE && took < ANSWER,
        "answered after {took:?}"
    );
    let c = triax::checkpoint::decode(&std::fs::read(&ckpt).unwrap()).unwrap();
    let p: triax::records::ShearProgress = serde_json::from_str(&c.progress).unwrap();
    assert_eq!(
        p.step, 20_000,
        "the checkpoint of the slow segment's boundary"
    );
}

/// A finished one-task study in `d/s` whose task's series.csv is now a FIFO: whoever collects it
/// opens its reading end, which opens the writing end, so a signal sent then lands inside the
/// collect however fast the machine is. The study's command line, its directory, every top-level
/// file the finished study holds (name and bytes: its collect's among them) and the series' rows.
#[cfg(target_os = "linux")]
fn a_finished_study_collecting_from_a_fifo(
    d: &Path,
) -> (Vec<String>, std::path::PathBuf, Files, Vec<u8>) {
    let file = d.join("study.toml");
    let text = format!(
        "name = \"stop-in-collect\"\nsample = \"{}\"\n[grid]\npath = [\"ctc\"]\n",
        cli::SAMPLE1000
    );
    std::fs::write(&file, text).unwrap();
    let out = d.join("s");
    let args: Vec<String> = cli::Args::new("study")
        .arg(&file)
        .out(&out)
        .cpu()
        .opt("--threads", "1")
        .sets(&["shear.max_axial_strain=0.001"])
        .into_iter()
        .collect();
    cli::run(&args).expect_ok();
    let top = top_files(&out);
    let series = out.join("runs/t0000/series.csv");
    let rows = std::fs::read(&series).unwrap();
    std::fs::remove_file(&series).unwrap();
    let c_path = std::ffi::CString::new(series.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo(3) on a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0);
    (args, out, top, rows)
}

/// Files by name and bytes.
#[cfg(target_os = "linux")]
type Files = Vec<(String, Vec<u8>)>;

/// The top-level files of a study directory `out` (its plan, study.csv, the readings, the
/// figures), by name and bytes.
#[cfg(target_os = "linux")]
fn top_files(out: &Path) -> Files {
    let mut files: Files = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    files.sort();
    files
}

/// The writing end of the FIFO `path`, once `child` has opened its reading end (a child that ends
/// first fails the test instead of leaving it blocked in open(2)).
#[cfg(target_os = "linux")]
fn fifo_writer(path: &Path, child: &mut Child) -> std::fs::File {
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    let mut opened = None;
    cli::wait_for("the collect opening its series FIFO", || {
        assert!(
            child.try_wait().unwrap().is_none(),
            "triax ended before it read {}",
            path.display()
        );
        // Without a reader a non-blocking open for writing fails (ENXIO).
        opened = std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)
            .ok();
        opened.is_some()
    });
    let fifo = opened.unwrap();
    // SAFETY: fcntl(2) on the open descriptor: back to blocking writes.
    assert_eq!(
        unsafe { libc::fcntl(fifo.as_raw_fd(), libc::F_SETFL, 0) },
        0
    );
    fifo
}

/// `triax ARGS` run on the study `out` prepared by `a_finished_study_collecting_from_a_fifo`,
/// SIGINT sent once its collect opens the FIFO (then fed `rows`): its exit and logs.
#[cfg(target_os = "linux")]
fn collect_under_a_sigint(args: &[String], out: &Path, rows: &[u8]) -> cli::Run {
    use std::io::Write;
    use std::process::Stdio;
    let mut child = cli::triax(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = Log::of(&mut child);
    let mut fifo = fifo_writer(&out.join("runs/t0000/series.csv"), &mut child);
    signal(&child, libc::SIGINT);
    cli::wait_for("the SIGINT delivered", || !pending(&child, libc::SIGINT));
    // Killed by the signal, it reads no more (a broken pipe here).
    (fifo.write_all(rows)).expect("triax stopped reading its series: ended by the SIGINT?");
    drop(fifo);
    finish_logged(child, log)
}

/// A stop that lands while `triax study` runs its own collect (every task done) is not lost: the
/// collect, a handful of atomic writes, is finished, and the study says so and exits 5.
#[cfg(target_os = "linux")]
#[test]
fn a_stop_during_a_studys_own_collect_finishes_it_and_exits_5() {
    let d = tmp("collect");
    // Its one task done, the re-run goes straight to the collect.
    let (args, out, _, rows) = a_finished_study_collecting_from_a_fifo(&d);
    let r = collect_under_a_sigint(&args, &out, &rows);
    r.expect_code(5)
        .says("stopped by SIGINT during its collect");
    assert!(r.stdout.contains("1 of 1 tasks finished"), "{}", r.stdout);
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
}

/// `triax study collect DIR` alone, stopped inside its collect, finishes it as the study's own
/// collect does: study.csv written anew and every file the same as the unstopped collect's, exit
/// 5, said so. It died of the SIGINT (exit 130), which could leave study.csv newer than the
/// readings.
#[cfg(target_os = "linux")]
#[test]
fn a_stop_during_a_standalone_collect_finishes_it_and_exits_5() {
    use std::os::unix::fs::MetadataExt;
    let d = tmp("collect-alone");
    let (_, out, whole, rows) = a_finished_study_collecting_from_a_fifo(&d);
    let inode = || std::fs::metadata(out.join("study.csv")).unwrap().ino();
    let before = inode();
    let collect: Vec<String> = cli::Args::new("study")
        .arg("collect")
        .arg(&out)
        .into_iter()
        .collect();
    collect_under_a_sigint(&collect, &out, &rows)
        .expect_code(5)
        .says("stopped by SIGINT during its collect, which was finished first");
    // Written atomically (a new file renamed over the old), after the stop.
    assert_ne!(inode(), before, "study.csv was not written");
    let now = top_files(&out);
    let names = |f: &Files| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&now), names(&whole));
    for ((name, a), (_, b)) in now.iter().zip(&whole) {
        assert!(a == b, "{name} differs from the unstopped collect's");
    }
}
