//! Every exit code of the README's table, asserted by value through the real binary, with the
//! message naming the problem and no result file left behind.

mod common;

use common::cli::{prepare_of, run, sets, shear_of, Args, Run, TempDir, PAPER, SAMPLE1000};
use std::ffi::OsStr;
use std::path::Path;

fn tmp(name: &str) -> TempDir {
    TempDir::new(&format!("exit-{name}"))
}

/// Run triax with `args`; assert its exit `code` and that stderr says `says`.
fn expect<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>, code: i32, says: &str) -> Run {
    let r = run(args);
    r.expect_code(code).says(says);
    r
}

/// A preparation into `sample` with `args`: assert it exits `code` saying `says` and leaves no
/// sample behind.
fn refused_preparation(sample: &Path, args: &[&str], code: i32, says: &str) -> Run {
    let r = expect(prepare_of(sample, args), code, says);
    assert!(!sample.exists(), "{} was written", sample.display());
    r
}

fn no_result_in(dir: &Path) {
    for f in ["series.csv", "summary.json"] {
        let p = dir.join(f);
        let kept = p.exists() && std::fs::read_to_string(&p).unwrap().contains("\"ok\"");
        assert!(!kept, "{} looks like a result", p.display());
    }
}

/// A copy of the committed sample with sphere 0 given `vel` (the codec writes a valid file).
fn sample_with_velocity(dir: &Path, vel: [f64; 3]) -> String {
    let file = common::sample1000();
    let mut state = file.state;
    state.vel[0] = vel;
    let p = dir.join("fast.bin");
    triax::sample::save(&p, &state, &file.config).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn bad_input_is_exit_2() {
    let d = tmp("bad");
    let out = d.join("run");
    let out = out.to_str().unwrap();
    let shear = |extra: &[&str], says: &str| {
        let extra = [extra, &["--backend", "cpu"]].concat();
        expect(shear_of(SAMPLE1000, "ctc", Path::new(out), &extra), 2, says);
        no_result_in(Path::new(out));
    };
    shear(&["--set", "material.kn=-1"], "material.kn");
    shear(&["--set", "run.dt=1e-5"], "stable limit");
    shear(&["--set", "no.such_key=1"], "unknown config key 'no'");
    shear(&["--backend", "tpu"], "tpu");
    // The same checks from a config file, and before a preparation or a paper run writes anything.
    let cfg = d.join("kn.toml");
    std::fs::write(&cfg, "[material]\nkn = -1.0e6\n").unwrap();
    let sample = d.join("s.bin");
    let sample = sample.to_str().unwrap();
    let prepare = |more: &[&str], says: &str| {
        expect([&["prepare", "--out", sample], more].concat(), 2, says);
        assert!(!Path::new(sample).exists());
    };
    prepare(
        &["--config", cfg.to_str().unwrap(), "--backend", "cpu"],
        "material.kn",
    );
    // A preparation with more friction than the shear's (a shear leaves `prepare.*` sets out:
    // its sample's own apply, tests/cli.rs); a cell aspect is three ratios, each in its range.
    for (set, says) in [
        ("prepare.overshot=2", "prepare.overshot"),
        ("prepare.friction=0.6", "prepare.friction = 0.6 is above"),
        (
            "sample.aspect=[2, 1]",
            "sample.aspect = [2.0, 1.0] must be three length ratios",
        ),
        ("sample.aspect=[2, 1, 20]", "[0.1, 10]"),
    ] {
        prepare(&["--config", PAPER, "--set", set], says);
    }
    let paper = d.join("paper");
    run([
        "paper",
        "--out",
        paper.to_str().unwrap(),
        "--set",
        "run.dt=1e-5",
    ])
    .expect_code(2)
    .says("run.dt")
    .says("stable");
    assert!(!paper.join("sample.bin").exists());
    // An output directory that cannot be made is bad input, found before any work is done.
    let unmakeable = Path::new("/proc/triax/s.bin");
    expect(
        prepare_of(unmakeable, &["--backend", "cpu"]),
        2,
        "cannot be written",
    );
    // A sample cut short, and one with a flipped bit (its checksum fails).
    let bytes = std::fs::read(SAMPLE1000).unwrap();
    let trunc = d.join("trunc.bin");
    std::fs::write(&trunc, &bytes[..5000]).unwrap();
    let mut flipped = bytes.clone();
    flipped[5000] ^= 1;
    let bad = d.join("bad.bin");
    std::fs::write(&bad, &flipped).unwrap();
    for (damaged, says) in [(&trunc, "truncated or corrupt"), (&bad, "corrupt")] {
        let a = shear_of(
            damaged.to_str().unwrap(),
            "ctc",
            Path::new(out),
            &["--backend", "cpu"],
        );
        expect(a, 2, says);
        assert!(!Path::new(out).join("series.csv").exists());
        no_result_in(Path::new(out));
    }
    let small = d.join("s8.bin");
    let few = ["--set", "sample.particles=8"];
    refused_preparation(&small, &few, 2, "use at least 31 particles");
}

#[test]
fn a_sample_too_large_for_memory_is_refused_before_it_is_allocated() {
    let d = tmp("huge");
    let s = d.join("s.bin");
    let huge = ["--set", "sample.particles=2000000000"];
    expect(prepare_of(&s, &huge), 2, "at most about");
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0, "nothing written");
}

#[test]
fn a_missing_input_file_is_exit_2_and_says_how_one_is_made() {
    let d = tmp("missing");
    let nosuch = d.join("nosuch.bin");
    let out = d.join("run");
    for cmd in ["shear", "paper"] {
        let mut args = vec![cmd, "--sample", nosuch.to_str().unwrap()];
        args.extend(["--out", out.to_str().unwrap(), "--backend", "cpu"]);
        expect(&args, 2, "does not exist").says("triax prepare --out");
        assert!(!out.exists(), "{cmd}: {} was created", out.display());
    }
    // A run directory given as the sample names the sample file inside it.
    let run_dir = d.join("prepared");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::fs::copy(SAMPLE1000, run_dir.join("sample.bin")).unwrap();
    let args = shear_of(
        run_dir.to_str().unwrap(),
        "ctc",
        &out,
        &["--backend", "cpu"],
    );
    expect(args, 2, "is a directory").says("sample.bin");
    let report = d.join("nosuch");
    expect(["report", report.to_str().unwrap()], 2, "does not exist");
    let study = d.join("nosuch.toml");
    // The missing file is named even before the missing --out.
    expect(["study", study.to_str().unwrap()], 2, "does not exist").says("configs/studies/");
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "only the copied run"
    );
}

#[test]
fn an_unknown_path_is_refused_listing_the_choices() {
    let d = tmp("path");
    let out = d.join("run");
    let r = run(shear_of(SAMPLE1000, "foo", &out, &[]));
    r.expect_code(2);
    r.says("ctc").says("psc");
    assert!(!out.exists());
}

#[test]
fn no_such_gpu_is_exit_3() {
    let d = tmp("gpu");
    let out = d.join("run");
    let no_card = ["--backend", "gpu", "--adapter", "no-such-card"];
    expect(
        shear_of(SAMPLE1000, "ctc", &out, &no_card),
        3,
        "no-such-card",
    );
    no_result_in(&out);
    let s = d.join("s.bin");
    let small = [&no_card[..], &["--set", "sample.particles=125"]].concat();
    refused_preparation(&s, &small, 3, "no-such-card");
}

#[test]
fn a_preparation_out_of_steps_is_exit_4() {
    let d = tmp("steps");
    let s = d.join("s.bin");
    let short = sets(&["sample.particles=300", "prepare.max_steps=200"]);
    refused_preparation(&s, &short, 4, "prepare.max_steps = 200");
    // A preparation stopped far too early is not at rest: a physical failure too.
    let early = sets(&[
        "sample.particles=300",
        "prepare.unbalanced_tolerance=0.5",
        "prepare.stress_tolerance=0.05",
        "prepare.hold_tolerance=0.001",
    ]);
    // (Into a file of its own: the run above left its checkpoint, a run of another config.)
    let s = d.join("early.bin");
    let a = [&["--backend", "cpu"], &early[..]].concat();
    refused_preparation(&s, &a, 4, "not at rest");
}

#[test]
fn a_shear_that_would_shorten_the_cell_below_two_images_is_refused_up_front() {
    // 31 spheres pass the config's check for the default 10 % of shear, but a CTC to 30 % would
    // shorten the cell past 2.2 d_max: refused before any step (exit 2, the count needed named),
    // where it used to run into the cell's own guard (exit 4, `Cell::check_images`, unit-tested).
    let d = tmp("cell");
    let s = d.join("s31.bin");
    let s = s.to_str().unwrap();
    run(prepare_of(Path::new(s), &["--set", "sample.particles=31"])).expect_ok();
    let out = d.join("run");
    let far = sets(&["shear.max_axial_strain=0.3", "shear.strain_per_step=2e-6"]);
    expect(
        shear_of(s, "ctc", &out, &far),
        2,
        "use at least 66 particles",
    );
    no_result_in(&out);
}

#[test]
fn a_run_that_blows_up_is_exit_4() {
    // A sphere shot at 1e200 m/s: its kinetic energy is not finite at the first reading.
    let d = tmp("blow");
    let s = sample_with_velocity(&d, [1e200, 0.0, 0.0]);
    let out = d.join("run");
    let short = ["--backend", "cpu", "--set", "shear.max_axial_strain=0.001"];
    let r = run(shear_of(&s, "ctc", &out, &short));
    r.expect_code(4);
    r.says("the run failed physically");
    no_result_in(&out);
    // Its report is refused as the failure it is (exit 4), naming it.
    let rep = d.join("rep");
    run(Args::new("report").arg(&out).out(&rep))
        .expect_code(4)
        .says("failed: ")
        .says("--partial");
    // Springs far too soft for 100 kPa: overlaps run away during the compression.
    let soft = "[sample]\nparticles = 300\n[material]\nkn = 1.0e3\nkt = 1.0e3\n";
    let cfg = d.write("soft.toml", soft);
    let sample = d.join("s.bin");
    expect(
        Args::new("prepare").arg(&cfg).out(&sample).cpu(),
        4,
        "blew up",
    );
    assert!(!sample.exists());
}

#[test]
fn a_report_into_a_directory_that_cannot_be_written_is_exit_2() {
    let d = tmp("report");
    let ctc = d.join("ctc");
    let short = ["--set", "shear.max_axial_strain=0.0005"];
    run(common::cli::ctc_of_sample1000(&ctc, &short)).expect_ok();
    // A file where the directory would go (a read-only mode stops no root), and, where this
    // test is not root, a read-only directory.
    let file = d.join("file");
    std::fs::write(&file, "").unwrap();
    let mut outs = vec![file.join("report")];
    let ro = d.dir("ro");
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        outs.push(ro.clone());
    }
    for out in outs {
        expect(
            Args::new("report").arg(&ctc).out(&out),
            2,
            "cannot be written",
        );
    }
}

#[test]
fn no_gpu_for_a_paper_run_is_exit_3_before_anything_is_created() {
    let d = tmp("gpu-paper");
    let out = d.join("paper");
    let no_card = Args::new("paper")
        .opt("--backend", "gpu")
        .opt("--adapter", "no-such-card")
        .sets(&["sample.particles=1000"])
        .out(&out);
    expect(no_card, 3, "no-such-card");
    assert!(
        !out.exists(),
        "the directory (and its sample's lock) was created"
    );
}

#[test]
fn a_damaged_checkpoint_is_exit_2_and_the_message_says_to_delete_it() {
    // A requeued job passes --resume every time: the message must say what ends the loop.
    let d = tmp("ckpt");
    let out = d.dir("run");
    std::fs::write(out.join("shear.checkpoint"), b"TRIAX-CKPT but cut short").unwrap();
    let resume = ["--backend", "cpu", "--resume"];
    let a = shear_of(SAMPLE1000, "ctc", &out, &resume);
    expect(a, 2, "delete it to start the run afresh");
}

#[test]
fn a_quench_too_fast_for_a_wide_size_ratio_names_the_compression_rate() {
    // d_max = 10 d_min: the quench at the default rate blows up in its first thousand steps
    // (measured: 0.258 of a radius); at a third of the rate it prepares.
    let d = tmp("ratio");
    let s = d.join("s.bin");
    let wide = [
        &sets(&["sample.particles=1000", "sample.d_max=30e-3"])[..],
        &["--backend", "cpu"],
    ]
    .concat();
    refused_preparation(&s, &wide, 4, "blew up").says("lower prepare.compression_rate");
}

/// A finished 0.2 % CTC of the committed sample in `d/NAME`.
fn finished_short_ctc(d: &TempDir, name: &str) -> std::path::PathBuf {
    let out = d.join(name);
    let extra = sets(&["shear.max_axial_strain=0.002"]);
    run(common::cli::ctc_of_sample1000(&out, &extra)).expect_ok();
    out
}

fn report_of(run_dir: &Path, out: &Path) -> Vec<String> {
    common::cli::strings(&[
        "report",
        &run_dir.to_string_lossy(),
        "--out",
        &out.to_string_lossy(),
    ])
}

#[test]
fn a_summary_edited_or_a_series_replaced_after_the_run_is_bad_input_to_a_report() {
    // A report takes its peak, φ, e0 and N from summary.json: one edited by hand, or one left
    // over a series.csv of another run, would be printed as the run's with exit 0.
    let d = tmp("sealed");
    let a = finished_short_ctc(&d, "a");
    run(report_of(&a, &d.join("ra"))).expect_ok();
    let edited = d.join("edited");
    std::fs::create_dir_all(&edited).unwrap();
    for f in ["identity.json", "config.toml", "series.csv", "summary.json"] {
        std::fs::copy(a.join(f), edited.join(f)).unwrap();
    }
    let summary = edited.join("summary.json");
    let text = std::fs::read_to_string(&summary).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let peak = v["peak_ratio"].as_f64().unwrap().to_string();
    assert!(text.contains(&peak), "{text}");
    std::fs::write(&summary, text.replacen(&peak, "9.9", 1)).unwrap();
    expect(report_of(&edited, &d.join("re")), 2, "summary.json").says("changed");
    assert!(!d.join("re").join("report.md").exists());
    // The series of a longer run under the summary of the short one.
    let swapped = d.join("swapped");
    std::fs::create_dir_all(&swapped).unwrap();
    for f in ["identity.json", "config.toml", "summary.json"] {
        std::fs::copy(a.join(f), swapped.join(f)).unwrap();
    }
    let series = std::fs::read_to_string(a.join("series.csv")).unwrap();
    let cut: Vec<&str> = series.lines().collect();
    let shorter = cut[..cut.len() - 3].join("\n") + "\n";
    std::fs::write(swapped.join("series.csv"), shorter).unwrap();
    expect(report_of(&swapped, &d.join("rs")), 2, "series.csv").says("--overwrite");
    assert!(!d.join("rs").join("report.md").exists());
}

#[test]
fn a_run_config_edited_after_the_run_is_bad_input_to_a_report() {
    // The report's caption (σ3, dt, the keys set) comes from config.toml; its identity.json
    // records what the run was made with.
    let d = tmp("config-edit");
    let a = finished_short_ctc(&d, "a");
    let cfg = a.join("config.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    let edited = text.replace(
        "confining_pressure = 100000.0",
        "confining_pressure = 200000.0",
    );
    assert_ne!(edited, text, "{text}");
    std::fs::write(&cfg, edited).unwrap();
    expect(report_of(&a, &d.join("r")), 2, "shear.confining_pressure").says("200000");
    assert!(!d.join("r").join("report.md").exists());
}

#[test]
fn a_sample_replaced_without_its_sidecar_is_bad_input_to_a_paper_run() {
    // `triax paper --sample` prints and reports e0, cn0 and the stresses of the preparation
    // from SAMPLE.json: a .bin copied over another would be reported with the other's.
    let d = tmp("sidecar");
    let (a, b) = (d.join("a.bin"), d.join("b.bin"));
    let quick = &common::cli::QUICK[..6];
    run(prepare_of(&a, &[quick, &["--backend", "cpu"]].concat())).expect_ok();
    let seed2 = [quick, &sets(&["sample.seed=2"]), &["--backend", "cpu"]].concat();
    run(prepare_of(&b, &seed2)).expect_ok();
    std::fs::copy(&b, &a).unwrap();
    let out = d.join("paper");
    let paper = Args::new("paper")
        .opt("--sample", &a)
        .cpu()
        .sets(&[
            "shear.max_axial_strain=0.001",
            "shear.output_interval=0.0002",
        ])
        .out(&out);
    expect(paper, 2, "a.bin.json").says("another sample");
    assert!(!out.join("report.md").exists());
}
