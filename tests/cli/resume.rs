//! A run killed (SIGKILL) once a checkpoint is on disk resumes bit for bit: a preparation, a shear.

use super::*;
use std::process::Stdio;

#[test]
fn a_killed_preparation_resumes_bit_for_bit() {
    use std::path::Path;
    let d = tmp("resume");
    let paper = PAPER;
    // At the MD time step the FIRE stages take ~1e5 steps, several restart boundaries.
    let sets = [
        "sample.particles=1000",
        "run.checkpoint_minutes=0",
        "prepare.fire_time_step=1e-6",
    ];
    let mut args: Vec<String> = vec![
        "prepare".into(),
        paper.into(),
        "--backend".into(),
        "cpu".into(),
    ];
    for s in sets {
        args.push("--set".into());
        args.push(s.into());
    }
    let out = d.join("k.bin");
    let ckpt = triax::checkpoint::path_for(&out);
    let mut child = cli::triax(&args)
        .args(["--out", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill -9 once a checkpoint past the quench and the first restart boundary is on disk.
    let mut killed_at = 0;
    cli::wait_for("a checkpoint past the first restart boundary", || {
        let c = std::fs::read(&ckpt)
            .ok()
            .and_then(|b| triax::checkpoint::decode(&b).ok());
        if let Some(c) = c {
            let p: triax::records::PrepareProgress = serde_json::from_str(&c.progress).unwrap();
            killed_at = p.steps;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the preparation ended before its checkpoint"
        );
        killed_at >= triax::protocol::RESTART_EVERY
    });
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !out.exists(),
        "killed before the end, the sample must not exist"
    );
    let (ok, _, err) = {
        let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
        a.extend(["--out", out.to_str().unwrap(), "--resume"]);
        triax(&a)
    };
    assert!(ok, "{err}");
    assert!(
        err.contains(&format!("resuming at step {killed_at}")),
        "{err}"
    );
    assert!(
        !ckpt.exists(),
        "the finished sample supersedes its checkpoint"
    );
    // The same preparation, never interrupted, in this process.
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let cfg = triax::config::Config::load(Some(Path::new(paper)), &sets).unwrap();
    let grid = triax::sample::generate(&cfg);
    let (state, _) =
        common::prepare_fresh(&cfg, &triax::engine::EngineSpec::cpu(1), &grid).unwrap();
    assert!(
        std::fs::read(&out).unwrap() == triax::sample::encode(&state, &cfg),
        "the resumed sample differs from the uninterrupted one"
    );
    // A damaged checkpoint is refused as bad input.
    let bad = d.join("b.bin");
    std::fs::write(
        triax::checkpoint::path_for(&bad),
        b"TRIAXCKP\x01\x00\x00\x00garbage that is not a checkpoint",
    )
    .unwrap();
    let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
    a.extend(["--out", bad.to_str().unwrap(), "--resume"]);
    let (code, err) = triax_code(&a);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("checksum") || err.contains("truncated"),
        "{err}"
    );
}

#[test]
fn a_killed_shear_leaves_complete_rows_and_resumes_bit_for_bit() {
    let d = tmp("killshear");
    // 40 000 steps: one restart boundary (checkpoint) at 20 000, past which the run is killed.
    let args = |out: &std::path::Path| -> Vec<String> {
        cli::ctc_of_sample1000(
            out,
            &[
                "--threads",
                "1",
                "--set",
                "shear.max_axial_strain=0.008",
                "--set",
                "run.checkpoint_minutes=0",
            ],
        )
    };
    let out = d.join("ctc");
    let ckpt = triax::run::shear_checkpoint(&out);
    cli::killed_after_first_checkpoint(args(&out), &ckpt);
    assert!(
        !out.join("summary.json").exists(),
        "a killed run has no summary"
    );
    let series = out.join("series.csv");
    let text = std::fs::read_to_string(&series).unwrap();
    assert!(text.ends_with('\n'), "a partial last line");
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let width = r.headers().unwrap().len();
    assert_eq!(width, triax::records::Row::COLUMNS.len());
    let mut n = 0;
    for rec in r.records() {
        assert_eq!(rec.unwrap().len(), width);
        n += 1;
    }
    assert!(n >= 30, "{n} rows before the kill");
    // Its report would read the kill's last row as its end: refused (exit 5), unless asked for
    // as it stands.
    let rep = d.arg("rep");
    let killed = out.to_str().unwrap();
    cli::run(["report", killed, "--out", &rep])
        .expect_code(5)
        .says("no summary.json and no process writing it: killed")
        .says("--partial");
    assert!(!d.join("rep").exists(), "a refused report writes nothing");
    let partial = cli::run(["report", killed, "--out", &rep, "--partial"]);
    partial.expect_ok();
    assert!(partial.stdout.contains("partial: "), "{}", partial.stdout);

    let mut resumed = args(&out);
    resumed.push("--resume".into());
    let resumed: Vec<&str> = resumed.iter().map(String::as_str).collect();
    let (ok, _, err) = triax(&resumed);
    assert!(ok, "{err}");
    assert!(err.contains("resuming at step 20000"), "{err}");
    assert!(!ckpt.exists(), "the finished run supersedes its checkpoint");
    let whole = d.join("whole");
    let plain = args(&whole);
    let plain: Vec<&str> = plain.iter().map(String::as_str).collect();
    let (ok, _, err) = triax(&plain);
    assert!(ok, "{err}");
    assert!(
        std::fs::read(&series).unwrap() == std::fs::read(whole.join("series.csv")).unwrap(),
        "the resumed series.csv differs from the uninterrupted one"
    );
    // Resuming a finished run keeps it.
    let (ok, _, err) = triax(&resumed);
    assert!(ok && err.contains("finished already"), "{err}");
}
