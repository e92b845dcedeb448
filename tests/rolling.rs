//! Rolling resistance (`material.rolling = "epsd"`, `triax::contact::rolling`) in the engine: a
//! ring of four touching spheres spinning as gears (each against its neighbours, so the
//! tangential springs stay unloaded and only the rolling springs act), whose spin oscillates at
//! the rolling spring's frequency below the cap and decays at the capped moment μr·R*·fn above
//! it; the springs carried across list rebuilds and engine handovers; a shear with rolling
//! resistance resumed from its checkpoint bit for bit.

mod common;
use common::{cpu, physics, state};
use triax::config::Config;
use triax::contact::rolling::{Epsd, Rolling};
use triax::engine::{Engine, EngineSpec, Physics, State};
use triax::protocol;
use triax::records::{Row, StressPath};
use triax::sample;

const R: f64 = 2.0e-3;
/// Overlap of each contact (m): fn = kn δ = 1 N.
const DELTA: f64 = 1.0e-6;
const KN: f64 = 1.0e6;
const MU_R: f64 = 0.1;

/// Four spheres of radius `R` on a ring along x (the last touches the first through the periodic
/// face), alternately spinning about z at ±`w`, and translating along y at `v` all alike.
fn ring(w: f64, v: f64) -> State {
    let d = 2.0 * R - DELTA;
    let l = 4.0 * d;
    let x: Vec<[f64; 3]> = (0..4)
        .map(|i| [(i as f64 + 0.5) * d, 0.5 * l, 0.5 * l])
        .collect();
    let mut s = state(l, &x, &[[0.0, v, 0.0]; 4], &[R; 4]);
    let sign = |i: usize| if i.is_multiple_of(2) { 1.0 } else { -1.0 };
    s.omega = (0..4).map(|i| [0.0, 0.0, sign(i) * w]).collect();
    s
}

/// Undamped dynamics at `dt` with μ = 0.5 and the EPSD rolling resistance of damping `eta`.
fn rolling_physics(eta: f64, dt: f64) -> Physics {
    let mut p = physics(0.5, 0.0, dt);
    p.law.rolling = Some(Rolling::Epsd(Epsd {
        friction: MU_R,
        spring: 2.25,
        damping: eta,
        density: 2650.0,
    }));
    p
}

fn inertia(phys: &Physics) -> f64 {
    phys.body(R).inertia
}

/// Sphere 0's spin about z every `every` steps, `count` times.
fn spins(e: &mut impl Engine, every: u32, count: usize) -> Vec<f64> {
    (0..count)
        .map(|_| {
            e.advance(every, [0.0; 3]).unwrap();
            e.state().unwrap().omega[0][2]
        })
        .collect()
}

/// Below the cap, each contact's relative rolling angle 2θ loads a moment k_r R*² 2θ on either
/// sphere, so I θ'' = −4 k_r R*² θ = −k_r R² θ: the spin oscillates at ω0 = R √(k_r / I), its
/// amplitude kept (undamped), and the ring's energy (rotation and the rolling springs) holds.
#[test]
fn below_the_cap_the_spin_oscillates_at_the_rolling_spring_frequency() {
    let dt = 1.0e-7;
    let phys = rolling_physics(0.0, dt);
    let kr = 2.25 * MU_R * MU_R * KN;
    let omega0 = R * (kr / inertia(&phys)).sqrt();
    let period = 2.0 * std::f64::consts::PI / omega0;
    let w = 5.0;
    let mut e = cpu(&ring(w, 0.0), phys);
    let e0 = {
        let s = e.sums().unwrap();
        s.kinetic_energy + s.elastic_energy
    };
    let every = 5;
    let steps_per_period = period / dt;
    let count = (steps_per_period / every as f64) as usize + 1;
    let s = spins(&mut e, every, count);
    // The first sign change of the spin: a quarter period.
    let k = s
        .iter()
        .position(|&x| x < 0.0)
        .expect("the spin turns round");
    let quarter = ((k as f64 + 0.5) * every as f64) * dt;
    let rel = (quarter - 0.25 * period).abs() / (0.25 * period);
    let least = s.iter().cloned().fold(f64::MAX, f64::min);
    let sums = e.sums().unwrap();
    let drift = (sums.kinetic_energy + sums.elastic_energy - e0).abs() / e0;
    eprintln!(
        "ω0 {omega0:.1} rad/s, quarter period {quarter:.4e} s (want {:.4e}, rel {rel:.1e}), least spin {least:.4} (want −{w}), energy drift {drift:.1e}",
        0.25 * period
    );
    assert_eq!(sums.n_contacts, 4);
    assert_eq!(sums.n_sliding, 0, "the gears do not slide");
    assert!(rel < 1e-2, "quarter period off by {rel:e}");
    assert!((least + w).abs() < 1e-2 * w, "amplitude {least}");
    assert!(drift < 1e-3, "energy drift {drift:e}");
}

/// Above the cap each contact's moment is μr·R*·fn, the dashpot off (η_r = 0.3 here): the spin
/// decays linearly, I ω' = −2 μr R* fn, as long as it lasts.
#[test]
fn on_the_cap_the_spin_decays_at_the_capped_moment_with_the_dashpot_off() {
    let dt = 1.0e-7;
    let phys = rolling_physics(0.3, dt);
    let w = 2000.0;
    let fn_mag = KN * DELTA;
    let decay = 2.0 * MU_R * 0.5 * R * fn_mag / inertia(&phys);
    let mut e = cpu(&ring(w, 0.0), phys);
    let every = 1000;
    let s = spins(&mut e, every, 10);
    for (k, &got) in s.iter().enumerate() {
        let t = ((k + 1) * every as usize) as f64 * dt;
        let want = w - decay * t;
        // The spring reaches the cap within a few steps (k_r dt v_r per step against μr fn).
        assert!(
            (got - want).abs() < 1e-4 * w,
            "after {t:e} s: spin {got}, the capped moment says {want}"
        );
    }
    eprintln!(
        "spin {w} → {:.3} rad/s over {:e} s (decay {decay:.1} rad/s², capped)",
        s[9],
        10.0 * every as f64 * dt
    );
}

/// A ring translating along y rebuilds its list (each sphere's displacement passes the skin)
/// and must spin as the ring at rest, which never rebuilds: the rolling springs are carried
/// over. A handover (the state into a fresh engine) carries them too, to the bit here (the
/// springs lie exactly in the contacts' planes, so the fresh engine's zero-length step leaves
/// them as they are).
#[test]
fn the_rolling_springs_survive_list_rebuilds_and_handovers() {
    let dt = 1.0e-7;
    let phys = rolling_physics(0.3, dt);
    let w = 5.0;
    let mut resting = cpu(&ring(w, 0.0), phys);
    let mut moving = cpu(&ring(w, 2.0), phys);
    let (a, b) = (spins(&mut resting, 100, 30), spins(&mut moving, 100, 30));
    assert!(
        moving.rebuilds() > resting.rebuilds() + 3,
        "{} rebuilds moving, {} at rest",
        moving.rebuilds(),
        resting.rebuilds()
    );
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "rebuilds {} vs {}: largest spin difference {worst:e} rad/s",
        moving.rebuilds(),
        resting.rebuilds()
    );
    assert!(worst < 1e-9 * w, "spins differ by {worst:e} rad/s");
    // The springs are loaded: the spin has turned well down from w.
    assert!(a.iter().any(|&x| x < 0.5 * w));

    let mut whole = cpu(&ring(w, 0.0), phys);
    whole.advance(3000, [0.0; 3]).unwrap();
    let mut first = cpu(&ring(w, 0.0), phys);
    first.advance(1500, [0.0; 3]).unwrap();
    let half = first.state().unwrap();
    assert!(half.contacts.iter().all(|c| c.fr != [0.0; 3]));
    let mut second = cpu(&half, phys);
    second.advance(1500, [0.0; 3]).unwrap();
    let bits = |s: &State| -> Vec<u64> { s.omega.iter().flatten().map(|x| x.to_bits()).collect() };
    assert_eq!(
        bits(&whole.state().unwrap()),
        bits(&second.state().unwrap())
    );
}

/// A CTC with rolling resistance checkpoints at the restart boundary (22 500 steps: one at
/// 20 000) and, resumed from it, writes the rows of the run done at once, bit for bit: the
/// checkpoint carries the rolling springs. The same checkpoint without rolling resistance holds
/// no byte for them.
#[test]
fn a_shear_with_rolling_resistance_resumes_from_its_checkpoint_bit_for_bit() {
    let file = common::sample1000();
    let cfg = Config::from_toml(
        &file.config.to_toml(),
        &[
            "shear.max_axial_strain=0.0045".into(),
            "run.checkpoint_minutes=0".into(),
            "material.rolling=\"epsd\"".into(),
        ],
    )
    .unwrap();
    let dir = common::cli::TempDir::new("rolling-resume");
    let ckpt = dir.join("shear.checkpoint");
    let quiet = |_: &str| {};
    let run = |start, ckpt, sink| {
        protocol::ShearRun::new(
            &cfg,
            start,
            StressPath::Ctc,
            protocol::ShearOutputs::rows(sink, ckpt),
        )
    };
    let mut whole_rows = |_: &Row| Ok(());
    let spec = EngineSpec::cpu(1);
    let whole = protocol::shear(
        &spec,
        vec![run(
            protocol::ShearStart::Fresh(&file.state),
            Some(&ckpt),
            &mut whole_rows,
        )],
        &quiet,
    )
    .unwrap();
    let c = triax::checkpoint::load(&ckpt, "shear", &cfg).unwrap();
    let progress: triax::records::ShearProgress = serde_json::from_str(&c.progress).unwrap();
    assert_eq!(progress.step, protocol::RESTART_EVERY);
    assert!(
        c.state.contacts.iter().any(|h| h.fr != [0.0; 3]),
        "the checkpoint carries rolling springs"
    );
    let mut tail = Vec::new();
    let mut sink = |r: &Row| {
        tail.push(r.clone());
        Ok(())
    };
    let resumed = protocol::shear(
        &spec,
        vec![run(
            protocol::ShearStart::Resume(Box::new((c.state.clone(), progress))),
            None,
            &mut sink,
        )],
        &quiet,
    )
    .unwrap();
    let csv = |rows: &[Row]| triax::records::series_csv(rows).unwrap();
    assert!(
        csv(&resumed[0].rows) == csv(&whole[0].rows),
        "resumed rows differ"
    );
    // Without rolling resistance the same state is written as before: 32 bytes a contact.
    let plain = Config::from_toml(&file.config.to_toml(), &[]).unwrap();
    let with = sample::encode(&c.state, &cfg).len() - cfg.to_toml().len();
    let without = sample::encode(&c.state, &plain).len() - plain.to_toml().len();
    assert_eq!(with - without, 24 * c.state.contacts.len());
}

/// The GPU engine (f32, on the adapter TRIAX_ADAPTER, default llvmpipe; skipped with a printed
/// reason where there is none, failed under CI) against the CPU reference with rolling
/// resistance: the gear ring's spin over a period, and the 1000-sphere sample compressed with
/// rolling resistance, whose rolling moments change its spins far more than the engines differ.
#[cfg(feature = "gpu")]
mod on_the_gpu {
    use super::*;
    use triax::engine::gpu::GpuEngine;
    use triax::engine::Want;

    fn gpu(state: &State, phys: Physics) -> Option<GpuEngine> {
        let name = common::gpu::test_adapter()?;
        Some(GpuEngine::new(state, phys, Some(&name)).expect("opening the GPU engine"))
    }

    #[test]
    fn the_gpu_rolls_as_the_cpu_reference() {
        let dt = 1.0e-7;
        let phys = rolling_physics(0.3, dt);
        let w = 5.0;
        // Translating, so that both engines rebuild their lists and carry the springs over.
        let Some(mut g) = gpu(&ring(w, 2.0), phys) else {
            return;
        };
        let mut c = cpu(&ring(w, 2.0), phys);
        let (a, b) = (spins(&mut c, 100, 30), spins(&mut g, 100, 30));
        let ring_diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
            / w;
        // The rolling springs are loaded: the spin has come well down from w.
        assert!(a.iter().any(|&x| x < 0.5 * w));
        let rebuilds = g.rebuilds().unwrap();
        assert!(rebuilds > 3, "{rebuilds} GPU list rebuilds");

        // The sample with a spin each, compressed along x1 with rolling resistance.
        let file = common::sample1000();
        let cfg = Config::from_toml(
            &file.config.to_toml(),
            &["material.rolling=\"epsd\"".into()],
        )
        .unwrap();
        let mut s = file.state.clone();
        let mut rng = triax::sample::SplitMix64::new(7);
        for w in &mut s.omega {
            *w = std::array::from_fn(|_| 20.0 * (rng.next_f64() - 0.5));
        }
        let rate = [-1e-2 * s.cell.length[0], 0.0, 0.0];
        let run = |e: &mut dyn Engine| {
            e.advance(400, rate).unwrap();
            e.request_sums(Want::Full).unwrap();
            (e.take_sums().unwrap().0, e.state().unwrap())
        };
        let rolling = protocol::shear_physics(&cfg);
        let plain = protocol::shear_physics(&file.config);
        let (cs, cst) = run(&mut triax::engine::cpu::CpuEngine::new(&s, rolling, 1).unwrap());
        let (gs, gst) = run(&mut gpu(&s, rolling).unwrap());
        let (_, pst) = run(&mut triax::engine::cpu::CpuEngine::new(&s, plain, 1).unwrap());
        let spin_rms = |a: &State, b: &State| {
            let sq: f64 = a
                .omega
                .iter()
                .zip(&b.omega)
                .flat_map(|(x, y)| (0..3).map(move |k| (x[k] - y[k]).powi(2)))
                .sum();
            (sq / (3 * a.len()) as f64).sqrt()
        };
        let trace = |s: &triax::engine::Sums| (0..3).map(|a| s.force_branch[a][a]).sum::<f64>();
        let stress_diff = (trace(&cs) - trace(&gs)).abs() / trace(&cs).abs();
        let energy_diff = (cs.elastic_energy - gs.elastic_energy).abs() / cs.elastic_energy;
        let (engines, rolling_effect) = (spin_rms(&cst, &gst), spin_rms(&cst, &pst));
        eprintln!(
            "GPU vs CPU with rolling: ring spin {ring_diff:.2e} of w; sample: stress trace {stress_diff:.2e}, elastic energy {energy_diff:.2e}, spins rms {engines:.2e} rad/s (rolling resistance itself moves them {rolling_effect:.2e} rad/s)"
        );
        // Bars: 5× the differences measured on lavapipe (2026-12-24): ring 1.2e-7 of w, stress
        // trace 1.6e-8, elastic energy 2.9e-9, spins 6.4e-6 rad/s rms (rolling moves them 0.13).
        assert!(ring_diff < 6e-7, "ring spin differs by {ring_diff:e} of w");
        assert!(
            stress_diff < 8e-8,
            "stress trace differs by {stress_diff:e}"
        );
        assert!(
            energy_diff < 1.5e-8,
            "elastic energy differs by {energy_diff:e}"
        );
        assert!(engines < 3.2e-5, "spins differ by {engines:e} rad/s rms");
        assert!(
            rolling_effect > 1e3 * engines,
            "rolling moves the spins {rolling_effect:e}"
        );
    }
}
