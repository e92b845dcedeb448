//! Every exit code of the README's table, asserted by value through the real binary, with the
//! message naming the problem and no result file left behind.

use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn paper() -> String {
    format!("{ROOT}/configs/paper.toml")
}

fn sample1000() -> String {
    format!("{ROOT}/tests/data/sample1000.bin")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("triax-exit-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run triax; (exit code, stderr).
fn triax(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_triax"))
        .args(args)
        .env_remove("TRIAX_ADAPTER")
        .output()
        .unwrap();
    let code = out.status.code().expect("exited, not killed");
    (code, String::from_utf8_lossy(&out.stderr).into_owned())
}

fn expect(args: &[&str], code: i32, says: &str) {
    let (got, err) = triax(args);
    assert_eq!(got, code, "triax {}: {err}", args.join(" "));
    assert!(
        err.contains(says),
        "triax {}: expected {says:?} in: {err}",
        args.join(" ")
    );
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
    let file = triax::sample::load(Path::new(&sample1000())).unwrap();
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
    let s = sample1000();
    let shear = |extra: &[&str], says: &str| {
        let mut a = vec![
            "shear",
            "configs/paper.toml",
            "--sample",
            &s,
            "--path",
            "ctc",
        ];
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--backend", "cpu", "--out", out]);
        let a: Vec<String> = a
            .iter()
            .map(|x| x.replace("configs/paper.toml", &paper()))
            .collect();
        expect(&a.iter().map(String::as_str).collect::<Vec<_>>(), 2, says);
        no_result_in(Path::new(out));
    };
    shear(&["--set", "material.kn=-1"], "material.kn");
    shear(&["--set", "run.dt=1e-5"], "stable limit");
    shear(
        &["--set", "prepare.friction=0.6"],
        "prepare.friction = 0.6 is above",
    );
    shear(&["--set", "no.such_key=1"], "no");
    shear(&["--backend", "tpu"], "tpu");
    let trunc = d.join("trunc.bin");
    std::fs::write(&trunc, &std::fs::read(&s).unwrap()[..5000]).unwrap();
    expect(
        &[
            "shear",
            &paper(),
            "--sample",
            trunc.to_str().unwrap(),
            "--path",
            "ctc",
            "--out",
            out,
        ],
        2,
        "truncated or corrupt",
    );
    let small = d.join("s8.bin");
    expect(
        &[
            "prepare",
            &paper(),
            "--set",
            "sample.particles=8",
            "--out",
            small.to_str().unwrap(),
        ],
        2,
        "use at least 31 particles",
    );
    assert!(!small.exists());
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_sample_too_large_for_memory_is_refused_before_it_is_allocated() {
    let d = tmp("huge");
    let s = d.join("s.bin");
    expect(
        &[
            "prepare",
            &paper(),
            "--set",
            "sample.particles=2000000000",
            "--out",
            s.to_str().unwrap(),
        ],
        2,
        "at most about",
    );
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0, "nothing written");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn an_unknown_path_is_refused_listing_the_choices() {
    let d = tmp("path");
    let out = d.join("run");
    let (code, err) = triax(&[
        "shear",
        &paper(),
        "--sample",
        &sample1000(),
        "--path",
        "foo",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("ctc") && err.contains("psc"), "{err}");
    assert!(!out.exists());
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn no_such_gpu_is_exit_3() {
    let d = tmp("gpu");
    let out = d.join("run");
    expect(
        &[
            "shear",
            &paper(),
            "--sample",
            &sample1000(),
            "--path",
            "ctc",
            "--backend",
            "gpu",
            "--adapter",
            "no-such-card",
            "--out",
            out.to_str().unwrap(),
        ],
        3,
        "no-such-card",
    );
    no_result_in(&out);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_preparation_out_of_steps_is_exit_4() {
    let d = tmp("steps");
    let s = d.join("s.bin");
    expect(
        &[
            "prepare",
            &paper(),
            "--set",
            "sample.particles=300",
            "--set",
            "prepare.max_steps=200",
            "--out",
            s.to_str().unwrap(),
        ],
        4,
        "prepare.max_steps = 200",
    );
    assert!(!s.exists());
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_shear_that_would_shorten_the_cell_below_two_images_is_refused_up_front() {
    // 31 spheres pass the config's check for the default 10 % of shear, but a CTC to 30 % would
    // shorten the cell past 2.2 d_max: refused before any step (exit 2, the count needed named),
    // where it used to run into the cell's own guard (exit 4, `Cell::check_images`, unit-tested).
    let d = tmp("cell");
    let s = d.join("s31.bin");
    let s = s.to_str().unwrap();
    let (code, err) = triax(&[
        "prepare",
        &paper(),
        "--set",
        "sample.particles=31",
        "--out",
        s,
    ]);
    assert_eq!(code, 0, "{err}");
    let out = d.join("run");
    expect(
        &[
            "shear",
            &paper(),
            "--sample",
            s,
            "--path",
            "ctc",
            "--set",
            "shear.max_axial_strain=0.3",
            "--set",
            "shear.strain_per_step=2e-6",
            "--out",
            out.to_str().unwrap(),
        ],
        2,
        "use at least 66 particles",
    );
    no_result_in(&out);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_run_that_blows_up_is_exit_4() {
    // A sphere shot at 1e200 m/s: its kinetic energy is not finite at the first reading.
    let d = tmp("blow");
    let s = sample_with_velocity(&d, [1e200, 0.0, 0.0]);
    let out = d.join("run");
    let (code, err) = triax(&[
        "shear",
        &paper(),
        "--sample",
        &s,
        "--path",
        "ctc",
        "--backend",
        "cpu",
        "--set",
        "shear.max_axial_strain=0.001",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 4, "{err}");
    assert!(err.contains("the run failed physically"), "{err}");
    no_result_in(&out);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_report_into_a_directory_that_cannot_be_written_is_exit_2() {
    let d = tmp("report");
    let run = d.join("ctc");
    let (code, err) = triax(&[
        "shear",
        &paper(),
        "--sample",
        &sample1000(),
        "--path",
        "ctc",
        "--backend",
        "cpu",
        "--set",
        "shear.max_axial_strain=0.0005",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    // A file where the directory would go (a read-only mode stops no root), and, where this
    // test is not root, a read-only directory.
    let file = d.join("file");
    std::fs::write(&file, "").unwrap();
    let mut outs = vec![file.join("report")];
    let ro = d.join("ro");
    std::fs::create_dir_all(&ro).unwrap();
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        outs.push(ro.clone());
    }
    for out in outs {
        expect(
            &[
                "report",
                run.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            2,
            "cannot be written",
        );
    }
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn no_gpu_for_a_paper_run_is_exit_3_before_anything_is_created() {
    let d = tmp("gpu-paper");
    let out = d.join("paper");
    expect(
        &[
            "paper",
            "--backend",
            "gpu",
            "--adapter",
            "no-such-card",
            "--set",
            "sample.particles=1000",
            "--out",
            out.to_str().unwrap(),
        ],
        3,
        "no-such-card",
    );
    assert!(
        !out.exists(),
        "the directory (and its sample's lock) was created"
    );
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_damaged_checkpoint_is_exit_2_and_the_message_says_to_delete_it() {
    // A requeued job passes --resume every time: the message must say what ends the loop.
    let d = tmp("ckpt");
    let out = d.join("run");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("shear.checkpoint"), b"TRIAX-CKPT but cut short").unwrap();
    expect(
        &[
            "shear",
            &paper(),
            "--sample",
            &sample1000(),
            "--path",
            "ctc",
            "--backend",
            "cpu",
            "--resume",
            "--out",
            out.to_str().unwrap(),
        ],
        2,
        "delete it to start the run afresh",
    );
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_quench_too_fast_for_a_wide_size_ratio_names_the_compression_rate() {
    // d_max = 10 d_min: the quench at the default rate blows up in its first thousand steps
    // (measured: 0.258 of a radius); at a third of the rate it prepares.
    let d = tmp("ratio");
    let s = d.join("s.bin");
    let (code, err) = triax(&[
        "prepare",
        &paper(),
        "--set",
        "sample.particles=1000",
        "--set",
        "sample.d_max=30e-3",
        "--backend",
        "cpu",
        "--out",
        s.to_str().unwrap(),
    ]);
    assert_eq!(code, 4, "{err}");
    assert!(
        err.contains("blew up") && err.contains("lower prepare.compression_rate"),
        "{err}"
    );
    assert!(!s.exists());
    std::fs::remove_dir_all(d).unwrap();
}
