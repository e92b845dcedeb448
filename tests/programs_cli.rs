//! Loading programs through `triax shear`: refusals before any output (exit 2), and a program
//! killed inside its third stage resumes byte for byte.

use std::path::{Path, PathBuf};
use std::process::Child;

mod common;

use common::cli::{self, Log, TempDir, SAMPLE1000};

/// `triax shear CONFIG --sample sample1000 --backend cpu --threads 1 EXTRA… --out OUT`.
fn program_args(config: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = cli::strings(&["shear", "--config"]);
    a.push(config.to_string_lossy().into_owned());
    a.extend(cli::strings(&[
        "--sample",
        SAMPLE1000,
        "--backend",
        "cpu",
        "--threads",
        "1",
    ]));
    a.extend(extra.iter().map(|s| s.to_string()));
    a.extend(["--out".to_string(), out.to_string_lossy().into_owned()]);
    a
}

#[test]
fn programs_that_cannot_run_are_refused_before_any_output() {
    let d = TempDir::new("programs-refused");
    for (name, text, says) in [
        ("empty", "[program]\n", "the program is empty"),
        (
            "nothing",
            "[[program.stage]]\nrepeat = 3\n",
            "repeat = 3 of nothing",
        ),
        (
            "quantity",
            "[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"strength\", above = 1 }\n",
            "unknown quantity \"strength\" (choices: eps1, epsv, epsq, p, q, q/p",
        ),
        (
            "unreachable",
            "[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"q\", below = -1000 }\n",
            "the stage compresses x1, which takes q the other way",
        ),
        (
            "held",
            "[[program.stage]]\npath = \"tc-p\"\nuntil = { quantity = \"p\", above = 2e5 }\n",
            "holds p",
        ),
        (
            "beyond",
            "[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"q/p\", above = 3.5 }\n",
            "no state of a granular packing gets there",
        ),
        (
            "no-until",
            "[[program.stage]]\npath = \"ctc\"\n",
            "program.stage.1: the stage has no until",
        ),
        (
            "two-bounds",
            "[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"q\", above = 1, below = 2 }\n",
            "give exactly one",
        ),
        (
            "wrong-unit",
            "[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"q\", above = \"50 mm\" }\n",
            "program.stage.1.until.above = \"50 mm\" has the wrong unit: mm is a unit of length; program.stage.1.until.above is a pressure in Pa",
        ),
        (
            "unknown-builtin",
            "[program]\nbuiltin = \"creep\"\n",
            "unknown built-in program \"creep\" (choices: k0, unload-reload, cyclic, isotropic-loop",
        ),
    ] {
        let config = d.write(&format!("{name}.toml"), text);
        let out = d.join(name);
        let r = cli::run(program_args(&config, &out, &[]));
        r.expect_code(2).says(says);
        assert!(!out.exists(), "{name}: a refused program wrote {}", out.display());
    }
}

/// A program of three stages, the third long (150 000 steps, 7 restart boundaries), every
/// boundary checkpointed.
const THREE_STAGES: &str = r#"
[run]
checkpoint_minutes = 0.0

[shear]
output_interval = 0.0002

[[program.stage]]
path = "ctc"
until = { quantity = "eps1", above = 0.001 }

[[program.stage]]
path = "cte"
until = { quantity = "q", below = 0.0 }

[[program.stage]]
path = "ctc"
until = { quantity = "eps1", above = 0.03 }
"#;

/// The stage under way in `out`'s checkpoint (0: none yet).
fn checkpoint_stage(out: &Path) -> u64 {
    let (ckpt, config) = (out.join("shear.checkpoint"), out.join("config.toml"));
    let (Ok(text), true) = (std::fs::read_to_string(&config), ckpt.exists()) else {
        return 0;
    };
    let cfg = triax::config::Config::from_toml(&text, &[]).unwrap();
    let Ok(c) = triax::checkpoint::load(&ckpt, "shear", &cfg) else {
        return 0;
    };
    let p: triax::records::ShearProgress = serde_json::from_str(&c.progress).unwrap();
    p.mark.stage
}

/// Kill `child` (-9) once its checkpoint is of stage 3; false where it ended first.
fn kill_in_stage_three(mut child: Child, out: &Path) -> bool {
    let mut log = Log::of(&mut child);
    log.wait_for_line("spheres on cpu");
    let mut killed = false;
    cli::wait_for("a checkpoint in stage 3 or the end", || {
        if checkpoint_stage(out) >= 3 {
            killed = child.kill().is_ok();
            return true;
        }
        matches!(child.try_wait(), Ok(Some(_)))
    });
    let _ = child.wait();
    killed
}

/// The program `text` written to `d/name`, run to its end into `d/whole` and started into `d/cut`:
/// the config, the two directories and the started run.
fn whole_and_started(d: &TempDir, name: &str, text: &str) -> (PathBuf, PathBuf, PathBuf, Child) {
    let config = d.write(name, text);
    let (whole, cut) = (d.join("whole"), d.join("cut"));
    cli::run(program_args(&config, &whole, &[])).expect_ok();
    let child = cli::spawn(program_args(&config, &cut, &[]));
    (config, whole, cut, child)
}

#[test]
fn a_program_killed_inside_its_third_stage_resumes_byte_for_byte() {
    let d = TempDir::new("programs-kill");
    let (config, whole, cut, child) = whole_and_started(&d, "three.toml", THREE_STAGES);
    assert!(
        kill_in_stage_three(child, &cut),
        "the program ended before a checkpoint of its third stage"
    );
    assert!(!cut.join("summary.json").exists() || cli::status_of(&cut) != "ok");
    cli::run(program_args(&config, &cut, &["--resume"]))
        .expect_ok()
        .says("resuming at step");
    let read = |dir: &Path, f: &str| std::fs::read(dir.join(f)).unwrap();
    assert!(
        read(&cut, "series.csv") == read(&whole, "series.csv"),
        "the resumed series differs from the uninterrupted program's"
    );
    let stages = |dir: &Path| {
        let v: serde_json::Value = serde_json::from_slice(&read(dir, "summary.json")).unwrap();
        v["stages"].clone()
    };
    assert_eq!(stages(&cut), stages(&whole));
    assert_eq!(stages(&whole).as_array().unwrap().len(), 3);
    let text = String::from_utf8(read(&whole, "series.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.ends_with(",stage"), "{header}");
}

#[test]
fn the_report_of_a_program_draws_its_stages_and_tables_their_readings() {
    let d = TempDir::new("programs-report");
    let config = Path::new(cli::ROOT).join("configs/programs/unload-reload.toml");
    let run = d.join("ur");
    cli::run(program_args(
        &config,
        &run,
        &["--set", "shear.max_axial_strain=0.002"],
    ))
    .expect_ok()
    // Named by its program wherever it is named, not by its first stage's path.
    .says("shear program unload-reload: 1000 spheres on cpu")
    .says("program unload-reload: peak");
    let out = d.join("report");
    cli::run([
        "report".as_ref(),
        run.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ])
    .expect_ok();
    for f in ["program_q.png", "program_volume.svg"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Stages of program unload-reload"), "{md}");
    // Three stages: loading, unloading (its modulus), reloading.
    assert!(
        md.contains("| 2 | – | cte (x1 extend, x2 confined, x3 confined) | q ≤ 0 | until met"),
        "{md}"
    );
}

/// A `probes` program of four probes, each 30 000 steps long: a checkpoint at its restart
/// boundary (step 20 000), 10 000 steps before its end.
const FOUR_PROBES: &str = r#"
[run]
checkpoint_minutes = 0.0

[shear]
output_interval = 0.0002

[program]
builtin = "probes"
q_ratio = 0.3
directions = 4
probe_strain = 6e-3
"#;

/// What says a file was not written again: its bytes, inode and modification time.
fn stamp(f: &Path) -> (Vec<u8>, u64, std::time::SystemTime) {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(f).unwrap();
    (std::fs::read(f).unwrap(), m.ino(), m.modified().unwrap())
}

#[test]
fn a_probes_program_killed_inside_its_third_probe_resumes_to_the_same_probes() {
    let d = TempDir::new("programs-probes-kill");
    let (config, whole, cut, mut child) = whole_and_started(&d, "probes.toml", FOUR_PROBES);
    let third = cut.join("probes/p3");
    assert!(
        cli::wait_for_file(&third.join("shear.checkpoint"), &mut child),
        "the program ended before a checkpoint of its third probe"
    );
    child.kill().unwrap();
    let _ = child.wait();
    assert!(
        !third.join("summary.json").exists(),
        "the third probe finished before the kill landed"
    );
    assert!(!cut.join("probes/p4").exists(), "the fourth probe began");
    let kept: Vec<_> = ["p1", "p2"]
        .iter()
        .flat_map(|p| ["series.csv", "summary.json"].map(|f| cut.join("probes").join(p).join(f)))
        .map(|f| (stamp(&f), f))
        .collect();
    cli::run(program_args(&config, &cut, &["--resume"]))
        .expect_ok()
        .says("finished already, kept")
        .says("p3: continuing from its checkpoint at step 20000");
    for (was, f) in &kept {
        assert!(stamp(f) == *was, "{} was written again", f.display());
    }
    let read = |dir: &Path, f: &str| std::fs::read(dir.join(f)).unwrap();
    assert!(read(&cut, "series.csv") == read(&whole, "series.csv"));
    for p in 1..=4 {
        for f in ["series.csv", "summary.json"] {
            let at = format!("probes/p{p}/{f}");
            assert!(read(&cut, &at) == read(&whole, &at), "{at} differs");
        }
        assert!(!cut.join(format!("probes/p{p}/shear.checkpoint")).exists());
    }
    let probes = |dir: &Path| {
        let v: serde_json::Value = serde_json::from_slice(&read(dir, "summary.json")).unwrap();
        v["probes"].clone()
    };
    assert_eq!(probes(&cut), probes(&whole));
    let list = probes(&whole);
    assert_eq!(list.as_array().unwrap().len(), 4);
    // The probes' own summaries are the run's probes section, but for the seals of their files.
    let mut third: serde_json::Value =
        serde_json::from_slice(&read(&whole, "probes/p3/summary.json")).unwrap();
    let seals = third.as_object_mut().unwrap();
    assert!(seals.remove("digest").is_some() && seals.remove("series_digest").is_some());
    assert_eq!(third, list[2]);
    assert!(!cut.join("shear.checkpoint").exists());
}
