//! The GPU engine's two precisions (`GpuPrecision`): native f64 for the position step and the
//! pair geometry where the adapter has SHADER_F64, double-float everywhere. Each against the f64
//! CPU engine, the same measurements printed for both. The f64 tests skip (with the reason) on an
//! adapter without SHADER_F64, where the double-float ones still run. These tests take one lock
//! among themselves: lavapipe is CPU-heavy, and each opens an engine per precision.

use super::*;
use common::assert_holds;
use common::gpu::{adapter_name, gpu_spec, response_differences};
use std::sync::Mutex;
use triax::config::Config;
use triax::engine::{EngineSpec, GpuPrecision};
use triax::protocol;
use triax::records::StressPath;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn lock() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The precisions the test adapter runs, f64 first where it has SHADER_F64 (else said, and left
/// out), then double-float.
fn precisions(state: &State, phys: Physics) -> Vec<GpuPrecision> {
    let Some(name) = test_adapter() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    match GpuEngine::with_precision(state, phys, Some(&name), GpuPrecision::F64) {
        Ok(e) => {
            assert_eq!(e.precision(), GpuPrecision::F64);
            out.push(GpuPrecision::F64);
        }
        Err(e) => {
            let e = format!("{e:#}");
            assert!(e.contains("SHADER_F64"), "{e}");
            eprintln!("f64 path not tested: {e}");
        }
    }
    out.push(GpuPrecision::Df);
    out
}

/// The GPU engine on the test adapter in precision `p`.
fn gpu_in(state: &State, phys: Physics, p: GpuPrecision) -> GpuEngine {
    let e = GpuEngine::with_precision(state, phys, Some(&adapter_name()), p).unwrap();
    assert_eq!(e.precision(), p);
    e
}

#[test]
fn both_precisions_list_exactly_the_cpu_pairs_and_contacts() {
    // The listing gap and the touching gap decide on an exact threshold: a geometry off by a
    // sign, a scale or a lost low word lists other pairs: a random gas has pairs at the cutoff.
    let _one = lock();
    let phys = physics(0.5);
    let gas = scattered_gas();
    let dense = lattice(10, 4.0e-3, (1.5e-3, 2.25e-3), 0.3, 1);
    for s in [&gas, &dense] {
        let want = brute_pairs(s, phys.skin);
        assert!(!want.is_empty());
        let mut cpu = CpuEngine::new(s, phys, 1).unwrap();
        cpu.advance(1, [0.0; 3]).unwrap();
        let key = |st: State| st.contacts.iter().map(|c| (c.i, c.j)).collect::<Vec<_>>();
        let touching = key(cpu.state().unwrap());
        for p in precisions(s, phys) {
            let mut g = gpu_in(s, phys, p);
            assert_eq!(g.pairs().unwrap(), want, "{p}: listed pairs");
            g.advance(1, [0.0; 3]).unwrap();
            assert_eq!(key(g.state().unwrap()), touching, "{p}: contacts");
        }
    }
}

/// `pairs` sphere pairs far apart in a 20 cm cell, each at a centre distance of
/// (r_a + r_b + `extra`)(1 ± 2e-10), the sign alternating, in a random direction; every fourth
/// straddles the periodic boundary. 2e-10 of 4 mm is 8e-13 m: f32 geometry (2.4e-10 m at 4 mm) or
/// a lost low word of the positions (2^-32 of the cell, 4.7e-11 m) decides some of them wrongly,
/// double-float (~2^-44) and f64 do not.
fn on_the_threshold(pairs: usize, extra: f64, seed: u64) -> State {
    let l = 0.2;
    let mut rng = SplitMix64::new(seed);
    let (mut x, mut r) = (Vec::new(), Vec::new());
    for k in 0..pairs {
        let (ra, rb) = (
            1.5e-3 + 0.75e-3 * rng.next_f64(),
            1.5e-3 + 0.75e-3 * rng.next_f64(),
        );
        let eps = if k % 2 == 0 { 2e-10 } else { -2e-10 };
        let dist = (ra + rb + extra) * (1.0 + eps);
        let z = 2.0 * rng.next_f64() - 1.0;
        let phi = std::f64::consts::TAU * rng.next_f64();
        let h = (1.0 - z * z).sqrt();
        let dir = [h * phi.cos(), h * phi.sin(), z];
        // Centres 50 mm apart on a 4×4×4 grid, the boundary ones moved to the cell's face (25 mm
        // from the next): spheres of different pairs are 15 mm apart at least.
        let g = [k % 4, (k / 4) % 4, k / 16];
        let mut c = g.map(|g| (g as f64 + 0.5) * l / 4.0);
        if k % 4 == 0 {
            c[0] = l * 1e-5;
        }
        x.push(c);
        x.push(std::array::from_fn(|a| c[a] + dir[a] * dist));
        r.extend([ra, rb]);
    }
    let v = vec![[0.0; 3]; x.len()];
    common::state(l, &x, &v, &r)
}

#[test]
fn both_precisions_decide_pairs_on_the_threshold_as_the_cpu() {
    // Listing (r_i + r_j + skin) and touching (r_i + r_j) decided at 2e-10 of the distance from
    // the threshold, half of the pairs inside: what the geometry's precision beyond f32 is for.
    let _one = lock();
    let phys = physics(0.5);
    let listing = on_the_threshold(48, phys.skin, 7);
    let touching = on_the_threshold(48, 0.0, 8);
    let want = brute_pairs(&listing, phys.skin);
    assert_eq!(want.len(), 24, "half the pairs inside the cutoff");
    let mut cpu = CpuEngine::new(&touching, phys, 1).unwrap();
    cpu.advance(1, [0.0; 3]).unwrap();
    let key = |st: State| st.contacts.iter().map(|c| (c.i, c.j)).collect::<Vec<_>>();
    let contacts = key(cpu.state().unwrap());
    assert_eq!(contacts.len(), 24, "half the pairs touching");
    for p in precisions(&listing, phys) {
        assert_eq!(
            gpu_in(&listing, phys, p).pairs().unwrap(),
            want,
            "{p}: listed"
        );
        let mut g = gpu_in(&touching, phys, p);
        g.advance(1, [0.0; 3]).unwrap();
        assert_eq!(key(g.state().unwrap()), contacts, "{p}: touching");
    }
}

#[test]
fn the_precisions_run_different_arithmetic_each_repeatably() {
    // The choice reaches the kernels: the two precisions round the geometry differently, so a
    // run of a few hundred colliding steps differs between them, while each is bit for bit
    // repeatable.
    let _one = lock();
    let phys = physics(0.5);
    let mut s = lattice(6, 4.0e-3, (1.7e-3, 2.2e-3), 0.2, 41);
    let mut rng = SplitMix64::new(42);
    for v in s.vel.iter_mut() {
        *v = [0; 3].map(|_| 0.05 * (2.0 * rng.next_f64() - 1.0));
    }
    let ps = precisions(&s, phys);
    let run = |p| {
        let mut g = gpu_in(&s, phys, p);
        g.advance(300, [-0.3; 3]).unwrap();
        g.state().unwrap()
    };
    let mut ends = Vec::new();
    for &p in &ps {
        let a = run(p);
        assert_eq!(a, run(p), "{p}: two runs differ");
        ends.push(a);
    }
    if ends.len() == 2 {
        assert_ne!(
            ends[0].pos, ends[1].pos,
            "f64 and df ran the same arithmetic"
        );
    }
}

#[test]
fn both_position_steps_follow_the_f64_map() {
    // parity.rs `gpu_affine_deformation_keeps_every_increment` on both paths: 1e5 steps of
    // the paper's strain increment on free spheres, positions against the f64 map. The
    // double-float step rounds each step's displacement in units of the hi word to f32 before
    // taking its floor and fraction; the f64 step takes the exact product. A step that loses an
    // increment, a carry or the floor of a negative displacement is off by a whole unit.
    let _one = lock();
    let (s, phys, rate, steps) = free_spheres_under_the_paper_strain();
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    cpu.advance(steps, rate).unwrap();
    let sc = cpu.state().unwrap();
    let resolution = sc.cell.length[0] / 4294967296.0;
    let mut worst = Vec::new();
    for p in precisions(&s, phys) {
        let mut g = gpu_in(&s, phys, p);
        for _ in 0..steps / 1000 {
            g.advance(1000, rate).unwrap();
        }
        assert_eq!(g.cell(), cpu.cell());
        let sg = g.state().unwrap();
        let w = (0..s.len())
            .flat_map(|q| {
                let (ds, _) = sc.cell.branch(&sc.pos[q], &sg.pos[q]);
                (0..3).map(move |k| (ds[k] * sc.cell.length[k]).abs())
            })
            .fold(0.0, f64::max);
        println!("{p}: largest deviation from the f64 map after {steps} steps: {w:.2e} m (hi-word unit {resolution:.1e} m)");
        worst.push((p, w));
    }
    // Measured on lavapipe: 2.60e-12 m on both paths, a sixth of the hi-word unit: what remains
    // is the f32 displacement v·dt and the f32 metres-to-units factor, which integrate.wgsl hands
    // to either step alike, not the step's own rounding. Half the unit: 3.1× margin.
    for (p, w) in worst {
        assert!(w <= resolution / 2.0, "{p}: deviation {w:.3e} m");
    }
}

#[test]
fn both_precisions_agree_with_the_cpu_on_a_short_ctc() {
    // The committed 1000-sphere sample sheared in CTC to 0.2 % on the CPU and on each GPU path
    // through the real protocol (the choice through TRIAX_GPU_PRECISION, as `--gpu-precision`
    // passes it): σ1/σ3 and εv RMS differences from the CPU, printed for both paths.
    let _one = lock();
    let Some(name) = test_adapter() else { return };
    let sample = common::sample1000();
    let cfg = Config::from_toml(
        "",
        &[
            "shear.max_axial_strain=0.002".into(),
            "shear.output_interval=0.0001".into(),
        ],
    )
    .unwrap();
    let shear = |spec: &EngineSpec| {
        common::shear_one(
            &cfg,
            spec,
            protocol::ShearStart::Fresh(&sample.state),
            StressPath::Ctc,
            common::no_outputs(),
        )
        .unwrap()
    };
    let c = shear(&EngineSpec::cpu(0));
    let ps = precisions(
        &sample.state,
        protocol::physics(&cfg, cfg.material.friction),
    );
    let mut measured = Vec::new();
    for &p in &ps {
        let g = shear(&gpu_spec(&name, p));
        let words = match p {
            GpuPrecision::F64 => "pair geometry in f64",
            _ => "pair geometry in double-float",
        };
        assert!(g.summary.device.contains(words), "{}", g.summary.device);
        let (r, e) = response_differences(&g.rows, &c.rows);
        println!(
            "{p}: CTC to 0.2 %: σ1/σ3 RMS rel. difference from the CPU {r:.3e}, εv RMS difference {e:.3e} of its range; peak ratio GPU {:.6} CPU {:.6}",
            g.summary.peak_ratio, c.summary.peak_ratio
        );
        measured.push((p, r, e));
    }
    // Measured on lavapipe: σ1/σ3 1.09e-7 (f64) and 1.12e-7 (df), εv 1.54e-7 and 1.61e-7 of its
    // range: the same to 3 %, because what differs from the CPU is the f32 contact law, the f32
    // velocities and the f32 force sums, which both paths share (the double-float geometry is
    // already good to ~2^-44). One bar for both, 1e-6: 6–9× the measured, room for a device's
    // 2.5-ulp quotients, and 1200× tighter than tests/gpu_protocol.rs's CTC bars at 0.5 %.
    let line: Vec<String> = measured
        .iter()
        .map(|(p, r, e)| format!("{p} σ1/σ3 {r:.2e} εv {e:.2e}"))
        .collect();
    println!("CTC to 0.2 % against the CPU: {}", line.join(", "));
    for (p, r, e) in measured {
        assert!(r <= CTC_BAR, "{p}: σ1/σ3 differs by {r:.3e} RMS");
        assert!(e <= CTC_BAR, "{p}: εv differs by {e:.3e} of its range");
    }
}

/// Both paths' bar on the σ1/σ3 (relative) and εv (of its range) RMS differences from the CPU.
const CTC_BAR: f64 = 1e-6;

#[test]
fn the_precision_flag_reaches_the_engine_and_bad_values_are_refused() {
    // `--gpu-precision df` runs double-float on any adapter and says so in the bench's device;
    // an unknown value is exit 2 naming the choices, through the flag or the environment.
    let _one = lock();
    let Some(name) = test_adapter() else { return };
    let dir = common::cli::TempDir::new("gpu-precision");
    let json = dir.join("bench.json");
    let sample = common::cli::SAMPLE1000;
    let bench = |extra: &[&str]| {
        let mut a: Vec<String> = [
            "bench",
            "--backend",
            "gpu",
            "--adapter",
            &name,
            "--sample",
            sample,
            "--particles",
            "1000",
            "--steps",
            "20",
            "--json",
        ]
        .map(String::from)
        .to_vec();
        a.push(json.to_string_lossy().into_owned());
        a.extend(extra.iter().map(|s| s.to_string()));
        common::cli::triax_quiet(&a)
    };
    let o = bench(&["--gpu-precision", "df"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&json).unwrap();
    assert!(text.contains("pair geometry in double-float"), "{text}");
    let o = bench(&["--gpu-precision", "f32"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = bench(&[])
        .env(triax::engine::GPU_PRECISION_ENV, "quad")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_holds(&err, &["TRIAX_GPU_PRECISION", "auto, f64, df"]);
    // `triax devices` says which precisions each adapter runs.
    let o = std::process::Command::new(common::cli::BIN)
        .arg("devices")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("precisions: "), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}
