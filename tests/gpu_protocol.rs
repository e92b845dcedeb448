//! The GPU engine under the real protocol: CTC and PSC from the same 1000-sphere sample on GPU and
//! CPU. Trajectories of a granular packing diverge chaotically, so the bars are on the macroscopic
//! response (σ1/σ3 and εv RMS differences within 5× those measured on lavapipe), plus the path
//! invariants.
#![cfg(feature = "gpu")]

use std::path::PathBuf;
use std::sync::OnceLock;
use triax::config::Config;
use triax::engine::EngineSpec;
use triax::protocol;
use triax::records::StressPath;

mod common;

use common::cli::{self, TempDir};
use common::gpu::{response_differences, rms, test_adapter};
use common::sample1000;

/// The GPU engine on `adapter`, in double-float: these tests' bars were set on it (docs/gpu.md,
/// Precision).
fn gpu_spec(adapter: &str) -> EngineSpec {
    common::gpu::gpu_spec(adapter, triax::engine::GpuPrecision::Df)
}

/// CTC and PSC of the committed sample to 0.5 %, a row every 0.02 %, and with
/// checkpoint_minutes = 0 a checkpoint at the restart boundary (20 000 steps) where one is asked.
fn shear_config() -> Config {
    Config::from_toml(
        "",
        &[
            "shear.max_axial_strain=0.005".into(),
            "shear.output_interval=0.0002".into(),
            "run.checkpoint_minutes=0".into(),
        ],
    )
    .unwrap()
}

/// The GPU's CTC of [`shear_config`] with its checkpoint, run once per test binary: the CPU
/// comparison and the resume test read the same run.
fn gpu_ctc(name: &str) -> &'static (protocol::ShearResult, PathBuf) {
    static RUN: OnceLock<(protocol::ShearResult, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| {
        let sample = sample1000();
        let dir = std::env::temp_dir().join(format!("triax-gpu-ctc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ckpt = dir.join("shear.checkpoint");
        let whole = common::shear_one(
            &shear_config(),
            &gpu_spec(name),
            protocol::ShearStart::Fresh(&sample.state),
            StressPath::Ctc,
            protocol::ShearOutputs::rows(&mut |_| Ok(()), Some(&ckpt)),
        )
        .unwrap();
        (whole, ckpt)
    })
}

#[test]
fn gpu_and_cpu_agree_on_ctc_and_psc() {
    let Some(name) = test_adapter() else { return };
    let sample = sample1000();
    let cfg = shear_config();
    let gpu = gpu_spec(&name);
    for path in [StressPath::Ctc, StressPath::Psc] {
        let fresh = || protocol::ShearStart::Fresh(&sample.state);
        let own;
        let g = match path {
            StressPath::Ctc => &gpu_ctc(&name).0,
            _ => {
                own = common::shear_one(&cfg, &gpu, fresh(), path, common::no_outputs()).unwrap();
                &own
            }
        };
        let cpu = EngineSpec::cpu(0);
        let c = common::shear_one(&cfg, &cpu, fresh(), path, common::no_outputs()).unwrap();
        assert!(g.summary.backend == "gpu");
        let (ratio, ev) = response_differences(&g.rows, &c.rows);
        eprintln!(
            "{}: σ1/σ3 RMS rel. difference {ratio:.3e}, εv RMS difference {ev:.3e} of its range; peak ratio GPU {:.5} CPU {:.5}",
            path.name(), g.summary.peak_ratio, c.summary.peak_ratio
        );
        // Measured on lavapipe (after the fusion guard): CTC σ1/σ3 2.7e-4, εv 2.4e-4 of its range;
        // PSC 1.4e-5 and 8.1e-6. Bars: CTC 1.2e-3 and 1.0e-3, PSC 6e-5 and 3.5e-5 (4.1–4.4×).
        let (ratio_bar, ev_bar) = match path {
            StressPath::Ctc => (1.2e-3, 1.0e-3),
            StressPath::Psc => (6e-5, 3.5e-5),
            other => unreachable!("{other}: CTC and PSC only"),
        };
        assert!(
            ratio <= ratio_bar,
            "{}: σ1/σ3 differs by {ratio:.3e} RMS",
            path.name()
        );
        assert!(
            ev <= ev_bar,
            "{}: εv differs by {ev:.3e} of its range",
            path.name()
        );
        match path {
            StressPath::Ctc => {
                let worst_b = |rows: &[triax::records::Row]| {
                    rows.iter()
                        .filter(|r| r.s1 - r.s3 > 20e3)
                        .map(|r| r.b.abs())
                        .fold(0.0, f64::max)
                };
                eprintln!(
                    "ctc: largest |b| GPU {:.2e} CPU {:.2e}",
                    worst_b(&g.rows),
                    worst_b(&c.rows)
                );
                // The servo holds σ2 = σ3: |b| measured 2.2e-3 on the GPU (2.0e-3 on the CPU): 4.5×.
                for r in g.rows.iter().filter(|r| r.s1 - r.s3 > 20e3) {
                    assert!(r.b.abs() < 1e-2, "GPU CTC b = {}", r.b);
                }
            }
            StressPath::Psc => assert!(
                g.rows.iter().all(|r| r.eps2 == 0.0),
                "GPU PSC ε2 must be exactly 0"
            ),
            other => unreachable!("{other}: CTC and PSC only"),
        }
    }
}

/// A tied path on the GPU: the host servo sets its targets from the GPU's stresses each interval.
#[test]
fn true_triaxial_on_the_gpu_holds_b_and_p() {
    let Some(name) = test_adapter() else { return };
    let sample = sample1000();
    let cfg = Config::from_toml(
        "",
        &["shear.max_axial_strain=0.007".into(), "shear.b=0.4".into()],
    )
    .unwrap();
    let fresh = protocol::ShearStart::Fresh(&sample.state);
    let g = common::shear_one(
        &cfg,
        &gpu_spec(&name),
        fresh,
        StressPath::Tt,
        common::no_outputs(),
    )
    .unwrap();
    let h = &g.summary.held;
    eprintln!(
        "tt on the GPU: mean |b − 0.4| {:.2e}, mean |p/p0 − 1| {:.2e}",
        h.b_mean_error, h.p_mean_error
    );
    // The bars, over ε1 = 0.5–0.7 %: measured on lavapipe 1.1e-3 and 6.3e-4 (the CPU
    // engine holds 1.7e-3 and 7e-4 to 2 %).
    assert!(h.b_mean_error <= 0.01, "{h:?}");
    assert!(h.p_mean_error <= 0.005, "{h:?}");
    assert_eq!(h.b_target, 0.4);
}

#[test]
fn reduced_paper_run_on_the_gpu() {
    let Some(name) = test_adapter() else { return };
    let d = TempDir::new("gpu-paper");
    let out = d.join("paper");
    // Loose preparation tolerances keep this under a minute on a software adapter.
    let mut cmd = cli::triax([
        "paper",
        "--backend",
        "gpu",
        "--adapter",
        &name,
        "--out",
        out.to_str().unwrap(),
    ]);
    cmd.args([
        "--set",
        "sample.particles=300",
        "--set",
        "prepare.stages=[1.0]",
    ])
    .args([
        "--set",
        "prepare.stress_tolerance=0.05",
        "--set",
        "prepare.unbalanced_tolerance=0.05",
    ])
    .args([
        "--set",
        "prepare.hold_steps=1000",
        "--set",
        "shear.max_axial_strain=0.001",
    ]);
    cli::output(cmd).expect_ok();
    for (k, path) in ["ctc", "psc"].into_iter().enumerate() {
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(path).join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["backend"], "gpu");
        // Measured on lavapipe: peak σ1/σ3 2.419 (CTC) and 2.724 (PSC) at 0.1 %. Chaotic (a GPU's
        // FIRE goes its own way): 125-sphere samples of seeds 1–6 scatter by 3.9 % s.d. at 0.1 %
        // (tests/study.rs), more than these 300 do; the band is ±12 %, 3 of those s.d.
        let (peak, want) = (summary["peak_ratio"].as_f64().unwrap(), [2.419, 2.724][k]);
        assert!(
            (peak / want - 1.0).abs() < 0.12,
            "{path}: peak σ1/σ3 {peak}, measured {want}"
        );
    }
    assert!(
        out.join("report.md").exists() && out.join("fig12_ratio_vs_strong_fabric.png").exists()
    );
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sample.bin.json")).unwrap())
            .unwrap();
    assert_eq!(info["backend"], "gpu");
    // CTC and PSC ran as two systems of one GPU engine; each series is byte for byte the same
    // path sheared alone on the GPU from the same sample.
    for path in ["ctc", "psc"] {
        let alone = out.join(format!("alone-{path}"));
        let config = out.join(path).join("config.toml");
        let mut cmd = cli::triax(["shear", config.to_str().unwrap()]);
        cmd.args(["--sample", out.join("sample.bin").to_str().unwrap()])
            .args(["--path", path, "--backend", "gpu", "--adapter", &name])
            .args(["--out", alone.to_str().unwrap()]);
        cli::output(cmd).expect_ok();
        let summary = |d: &std::path::Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
        };
        assert_eq!(summary(&out.join(path))["systems_in_engine"], 2);
        assert_eq!(summary(&alone)["systems_in_engine"], 1);
        let series = |d: &std::path::Path| std::fs::read(d.join("series.csv")).unwrap();
        assert!(
            series(&out.join(path)) == series(&alone),
            "{path}: the batched series differs from the run alone"
        );
    }
}

#[test]
fn gpu_and_cpu_prepare_alike() {
    // The FIRE preparation on both engines from the same grid. FIRE's restarts make trajectories
    // diverge (f32 against f64), so the bars are on the state they reach, against the scatter of
    // that state over seeds at this size: the CPU engine's e0 over seeds 1–6 at 125 spheres spans
    // 0.552–0.572 (standard deviation 0.0075) and CN0 5.98–6.14. So e0 within 0.025 (about three
    // standard deviations; measured 0.0051 on lavapipe) and CN0 within 0.3 (measured 0.22: one
    // contact more or less is 0.016 at 125 spheres, and the two reach different packings).
    let Some(name) = test_adapter() else { return };
    let cfg = Config::from_toml("", &["sample.particles=125".into()]).unwrap();
    let grid = triax::sample::generate(&cfg);
    let gpu = gpu_spec(&name);
    let (gs, g) = common::prepare_fresh(&cfg, &gpu, &grid).unwrap();
    let (_, c) = common::prepare_fresh(&cfg, &EngineSpec::cpu(1), &grid).unwrap();
    assert_eq!(g.backend, "gpu");
    // The GPU's sample as the f64 engine sees it: its stress, contacts and balance, against what
    // the GPU reported of the same state at the end of its hold.
    let n = gs.len();
    let mut reference = EngineSpec::cpu(1)
        .create(&gs, protocol::physics(&cfg, 0.0))
        .unwrap();
    // One step at a fixed cell: the engine sums the net force on each sphere as it steps.
    reference.advance(1, [0.0; 3]).unwrap();
    let rs = reference.sums().unwrap();
    let mean = |s: [f64; 3]| (s[0] + s[1] + s[2]) / 3.0;
    let cpu_stress = triax::measure::diag(&triax::measure::stress(&rs, &gs.cell));
    let stress_err = (mean(cpu_stress) / mean(g.stress) - 1.0).abs();
    let cpu_cn = triax::measure::coordination(rs.n_contacts, n);
    let cpu_unbalanced = triax::measure::unbalanced(&rs, n);
    eprintln!(
        "preparation: e0 gpu {:.5} cpu {:.5}, CN0 gpu {:.4} cpu {:.4}; the GPU sample in f64: mean \
         stress {stress_err:.2e} from the GPU's, CN0 {cpu_cn:.4}, unbalanced {cpu_unbalanced:.2e} \
         (GPU {:.2e}, tolerance {:.0e})",
        g.e0,
        c.e0,
        g.cn0,
        c.cn0,
        g.hold_unbalanced,
        cfg.prepare.unbalanced_tolerance
    );
    assert!((g.e0 - c.e0).abs() <= 0.025, "e0 gpu {} cpu {}", g.e0, c.e0);
    assert!(
        (g.cn0 - c.cn0).abs() <= 0.3,
        "cn0 gpu {} cpu {}",
        g.cn0,
        c.cn0
    );
    // (The hold change and unbalanced ratio of each preparation are within their tolerances by
    // construction: `prepare` fails otherwise, so asserting them here could not fail.)
    // The GPU's reported state is the state it returns, evaluated in f64: the same contacts
    // (measured: exactly), the same mean stress (measured 3.8e-8, f32 forces: bar 1.5e-7, 3.9×)
    // and at rest in f64 as the GPU found it (unbalanced measured 2.5e-7 against the GPU's 2.0e-7:
    // a bar at 4× the GPU's is a 3.2× margin; the preparation's tolerance is 1e-3).
    assert_eq!(
        cpu_cn, g.cn0,
        "the GPU counted other contacts than its state holds"
    );
    assert!(
        stress_err <= 1.5e-7,
        "mean stress {stress_err:.3e} from the GPU's"
    );
    assert!(
        cpu_unbalanced <= 4.0 * g.hold_unbalanced,
        "the GPU's sample is not at rest in f64: unbalanced {cpu_unbalanced:.3e}"
    );
}

#[test]
fn a_gpu_shear_resumes_from_its_checkpoint() {
    // 25 000 steps: a restart boundary, and with checkpoint_minutes = 0 a checkpoint, at 20 000.
    // The resumed rows must be the uninterrupted run's bit for bit: the GPU engine's reductions run
    // in a fixed order and the checkpoint holds its full state. The uninterrupted run is the one
    // the CPU comparison reads.
    let Some(name) = test_adapter() else { return };
    let cfg = shear_config();
    let gpu = gpu_spec(&name);
    let (whole, ckpt) = gpu_ctc(&name);
    let c = triax::checkpoint::load(ckpt, "shear", &cfg).unwrap();
    let progress: triax::records::ShearProgress = serde_json::from_str(&c.progress).unwrap();
    assert_eq!(progress.step, protocol::RESTART_EVERY);
    let emitted = progress.emitted;
    let mut tail = Vec::new();
    let resumed = common::shear_one(
        &cfg,
        &gpu,
        protocol::ShearStart::Resume(Box::new((c.state, progress))),
        StressPath::Ctc,
        protocol::ShearOutputs {
            sink: &mut |r| {
                tail.push(r.clone());
                Ok(())
            },
            snapshots: None,
            checkpoint: None,
        },
    )
    .unwrap();
    assert_eq!(resumed.rows.len(), whole.rows.len());
    assert_eq!(emitted + tail.len(), whole.rows.len());
    // As CSV text: the rows hold NaN (the dilatancy index at the ends), which never equals itself,
    // so `==` on the rows is false even when every bit agrees.
    let csv = |rows: &[triax::records::Row]| triax::records::series_csv(rows).unwrap();
    let rel: Vec<f64> = tail
        .iter()
        .zip(&whole.rows[emitted..])
        .map(|(a, b)| a.ratio / b.ratio - 1.0)
        .collect();
    eprintln!(
        "GPU resume: σ1/σ3 RMS rel. difference {:.2e} over {} rows (series identical: {}, tail identical: {})",
        rms(&rel),
        rel.len(),
        csv(&resumed.rows) == csv(&whole.rows),
        csv(&tail) == csv(&whole.rows[emitted..])
    );
    // The GPU engine is deterministic (fixed-order reductions, a checkpoint holds the full state):
    // the resumed run is the uninterrupted one bit for bit.
    assert!(
        csv(&resumed.rows) == csv(&whole.rows),
        "the resumed GPU series differs from the uninterrupted one"
    );
    assert!(
        csv(&tail) == csv(&whole.rows[emitted..]),
        "the rows emitted after the resume differ from the uninterrupted run's"
    );
    std::fs::remove_dir_all(ckpt.parent().unwrap()).ok();
}

#[test]
fn a_gpu_study_shears_its_tasks_in_one_engine_as_each_alone() {
    // Two paths at two pressures from one saved sample: on a GPU the local runner starts the four
    // tasks as one job, one engine holding them; each run is byte for byte the task run alone.
    let Some(name) = test_adapter() else { return };
    let d = TempDir::new("gpu-study");
    let sample = cli::SAMPLE1000;
    let file = d.join("study.toml");
    std::fs::write(
        &file,
        format!(
            "name = \"batched\"\nsample = {sample:?}\n[grid]\npath = [\"ctc\", \"psc\"]\n\
             \"shear.confining_pressure\" = [1e5, 2e5]\n"
        ),
    )
    .unwrap();
    let run = |args: &[&str]| {
        let mut cmd = cli::triax(args);
        cmd.args(["--backend", "gpu", "--adapter", &name])
            .args(["--set", "shear.max_axial_strain=0.0005"]);
        cli::output(cmd).expect_ok().stderr.clone()
    };
    let (a, b) = (d.join("a"), d.join("b"));
    let err = run(&[
        "study",
        file.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
    ]);
    assert!(
        err.contains("started tasks t0000+t0001+t0002+t0003 (one engine)"),
        "{err}"
    );
    // The same plan, each task on its own.
    run(&[
        "study",
        file.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--dry-run",
    ]);
    for k in 0..4 {
        let mut cmd = cli::triax(["study", "task", b.to_str().unwrap(), &k.to_string()]);
        cmd.args(["--backend", "gpu", "--adapter", &name]);
        cli::output(cmd).expect_ok();
    }
    for k in 0..4 {
        let dir = |s: &std::path::Path| s.join(format!("runs/t{k:04}"));
        let summary = |s: &std::path::Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(dir(s).join("summary.json")).unwrap())
                .unwrap()
        };
        assert_eq!(summary(&a)["systems_in_engine"], 4);
        assert_eq!(summary(&b)["systems_in_engine"], 1);
        assert!(
            std::fs::read(dir(&a).join("series.csv")).unwrap()
                == std::fs::read(dir(&b).join("series.csv")).unwrap(),
            "task {k}: the batched series differs from the task alone"
        );
    }
}
