//! The commands end to end on small runs: `paper`, `sweep`, `prepare --out DIR`, `bench`.

use super::*;

#[test]
fn reduced_paper_run_writes_every_output() {
    let d = tmp("paper");
    let small = ["sample.particles=300", "shear.max_axial_strain=0.003"];
    let (ok, stdout, err) = triax(Args::new("paper").out(&d).cpu().sets(&small));
    assert!(ok, "{err}");
    assert!(stdout.contains("e0 ="), "{stdout}");
    for f in [
        "sample.bin",
        "sample.bin.json",
        "ctc/series.csv",
        "ctc/summary.json",
        "ctc/config.toml",
        "psc/series.csv",
        "report.md",
        "report.json",
    ] {
        assert!(d.join(f).exists(), "missing {f}");
    }
    for n in 2..=12 {
        let pngs: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| {
                e.file_name()
                    .to_string_lossy()
                    .starts_with(&format!("fig{n:02}_"))
            })
            .collect();
        assert_eq!(pngs.len(), 2, "figure {n}: a PNG and an SVG");
    }
    let series = std::fs::read_to_string(d.join("psc/series.csv")).unwrap();
    let header = series.lines().next().unwrap();
    // The paper's columns first and unchanged, the micromechanical ones appended after them.
    let paper = "step,time,eps1,eps2,eps3,epsv,s1,s2,s3,ratio,b,di,void_ratio,cn,n_contacts,sliding_fraction,h11,h22,h33,hs11,hs22,hs33,hw11,hw22,hw33,kinetic_energy,unbalanced";
    assert!(header.starts_with(&format!("{paper},a_c,")), "{header}");
    assert_eq!(header, triax::records::Row::COLUMNS.join(","));
    assert_eq!(series.lines().count(), 1 + 31);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("psc/summary.json")).unwrap())
            .unwrap();
    for key in [
        "backend",
        "device",
        "threads",
        "particles",
        "steps",
        "wall_seconds",
        "particle_steps_per_second",
        "e0",
        "cn0",
        "peak_ratio",
        "eps1_at_peak",
        "b_at_peak",
        "ratio_at_end",
        "b_at_end",
        "eps1_end",
        "servo_mean_dev_pa",
        "servo_max_dev_pa",
        "max_offdiag_stress_ratio",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
}

#[test]
fn sweep_charts_time_step_against_accuracy_and_refuses_an_unstable_step() {
    // Three time steps on the committed sample: the finest is the reference, 2 µs is close to it,
    // and 8 µs is past the stable limit √(m_min/kn) ≈ 6.1 µs, so it is refused, by name.
    let d = tmp("sweep");
    // The sample alone, without its sidecar (as a user may copy it): the sweep's study copies it
    // in. Inside the test's directory, so that it goes with it.
    let copy = d.join("alone.bin");
    std::fs::copy(SAMPLE1000, &copy).unwrap();
    let sample = copy.to_str().unwrap();
    let out = d.to_str().unwrap();
    let sweep = || {
        triax([
            "sweep",
            "--sample",
            sample,
            "--dts",
            "1,2,8",
            "--strain",
            "0.0004",
            "--backends",
            "cpu",
            "--out",
            out,
        ])
    };
    let (ok, md, err) = sweep();
    assert!(ok, "{err}");
    assert!(err.contains("started task"), "{err}");
    let csv = std::fs::read_to_string(d.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(
        rows[2].contains("refused") && rows[2].contains("run.dt"),
        "{}",
        rows[2]
    );
    // The 2 µs run is close to the 1 µs reference but not identical to it: measured RMS error of
    // σ1/σ3 3.3e-4 of its range; the bar is 4× that.
    let err2: f64 = rows[1].rsplit(',').nth(2).unwrap().parse().unwrap();
    assert!(err2 > 0.0 && err2 < 1.3e-3, "{}", rows[1]);
    assert!(md.contains("absolute f32"));
    for f in ["speed_accuracy.png", "precision.png", "sweep.md"] {
        assert!(d.join(f).exists(), "{f}");
    }
    // The sweep is a study: its two accepted runs are the study's tasks (the refused step is
    // not one), and a second sweep finds them done instead of running them again.
    let tasks = std::fs::read_to_string(d.join("study/tasks.csv")).unwrap();
    assert_eq!(tasks.lines().count(), 3, "{tasks}");
    let (ok, md2, err) = sweep();
    assert!(ok, "{err}");
    assert!(!err.contains("started task"), "{err}");
    assert_eq!(md2, md, "the same runs, the same table");
}

#[test]
fn a_sweep_refuses_a_set_of_what_it_sets_in_each_run() {
    // Each run's time step, strain rate, servo interval and strain are the sweep's own: a --set
    // of one was taken into the base, then overwritten by every run without a word.
    let d = tmp("sweep-sets");
    for (set, instead) in [
        ("shear.max_axial_strain=0.01", "--strain"),
        ("run.dt=2us", "--dts"),
        ("run.servo_interval=5", "each time step"),
    ] {
        let out = d.join("out");
        cli::run(["sweep", "--set", set, "--out", out.to_str().unwrap()])
            .expect_code(2)
            .says(set.split('=').next().unwrap())
            .says(instead);
        assert!(!out.exists(), "a refused sweep writes nothing");
    }
}

#[test]
fn a_normal_paper_run_without_a_gpu_says_no_error() {
    // Mesa's drivers print "error: XDG_RUNTIME_DIR is invalid…" when probed without a runtime
    // directory; the probe of `--backend auto` must not let that through.
    let d = tmp("quiet");
    let p = d.join("p");
    let mut cmd = cli::triax(["paper", "--out", p.to_str().unwrap()]);
    cmd.args([
        "--set",
        "sample.particles=300",
        "--set",
        "shear.max_axial_strain=0.0005",
    ])
    .args(["--set", "prepare.hold_steps=2000"])
    .env_remove("XDG_RUNTIME_DIR");
    let err = cli::output(cmd).expect_ok().stderr.clone();
    assert!(
        !err.lines()
            .any(|l| l.trim_start().to_lowercase().starts_with("error")),
        "{err}"
    );
}

#[test]
fn paper_of_a_sample_without_its_sidecar_takes_the_samples_size() {
    let d = tmp("nosidecar");
    let sample = d.join("s.bin");
    std::fs::copy(SAMPLE1000, &sample).unwrap();
    let out = d.join("p");
    let paper = Args::new("paper").opt("--sample", &sample);
    let short = ["shear.max_axial_strain=0.0005"];
    let (ok, stdout, err) = triax(paper.clone().cpu().sets(&short).out(&out));
    assert!(ok, "{err}");
    assert!(stdout.contains("1000 spheres"), "{stdout}");
    let cfg = std::fs::read_to_string(out.join("ctc/config.toml")).unwrap();
    assert!(cfg.contains("particles = 1000"), "{cfg}");
    // A sample file that is no sample is bad input.
    std::fs::write(&sample, b"not a sample").unwrap();
    let (code, err) = triax_code(paper.out(d.join("q")));
    assert_eq!(code, 2, "{err}");
}

#[test]
fn prepare_out_a_directory_writes_its_sample_bin() {
    let d = tmp("prepdir");
    let out = d.join("s300");
    let small = ["sample.particles=300", "prepare.hold_steps=2000"];
    let (ok, _, err) = triax(Args::new("prepare").out(&out).cpu().sets(&small));
    assert!(ok, "{err}");
    assert!(out.join("sample.bin").exists() && out.join("sample.bin.json").exists());
    let loaded = triax::sample::load(&out.join("sample.bin")).unwrap();
    assert_eq!(loaded.state.len(), 300);
}

/// `triax bench --threads 1,2` benches at each count and prints the scaling table: one row a
/// count, its speed-up the ratio of the two benches' throughputs (as the JSON array has them).
#[test]
fn bench_at_several_thread_counts_prints_the_scaling_table() {
    let d = tmp("bench-scaling");
    let json = d.join("bench.json");
    let (ok, out, err) = triax([
        "bench",
        "--backend",
        "cpu",
        "--threads",
        "1,2",
        "--sample",
        SAMPLE1000,
        "--particles",
        "1000",
        "--steps",
        "20",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let runs: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let threads: Vec<u64> = runs
        .iter()
        .map(|r| r["threads"].as_u64().unwrap())
        .collect();
    assert_eq!(threads, [1, 2]);
    let rate = |r: &serde_json::Value| r["particle_steps_per_second"].as_f64().unwrap();
    let speed_up = rate(&runs[1]) / rate(&runs[0]);
    let table: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("bench: scaling against 1 thread(s)"))
        .collect();
    assert_eq!(table.len(), 3, "{out}");
    assert!(
        table[1].contains("1.00x") && table[1].contains("100.0 %"),
        "{out}"
    );
    let row = table[2];
    assert!(row.contains("2 threads"), "{out}");
    assert!(
        row.contains(&format!("{speed_up:.2}x")),
        "{row} against {speed_up}"
    );
    assert!(row.contains(&format!("{:.1} %", 50.0 * speed_up)), "{row}");
}
