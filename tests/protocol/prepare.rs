//! The preparation: isotropic compression to its target at rest, seeds, friction, the hold,
//! rattlers, thread counts; sample files and tiling.

use super::*;

#[test]
fn isotropic_compression_reaches_its_target_in_equilibrium() {
    let (state, info) = prepared();
    let cfg = small_config(300);
    // The stresses were within their tolerance when the stop criterion was met; the saved
    // stresses are those after the hold, which moved the mean stress by the recorded change and
    // may shift load between the axes a little (a packing this small has few contacts per axis).
    // (The hold change and the unbalanced ratio are not asserted: `prepare` itself refuses a
    // packing past their tolerances.)
    let mean = info.stress.iter().sum::<f64>() / 3.0;
    eprintln!(
        "mean stress {:.2e} off, axes {:.2e} {:.2e} {:.2e}",
        (mean - 100e3).abs() / 100e3,
        (info.stress[0] - 100e3).abs() / 100e3,
        (info.stress[1] - 100e3).abs() / 100e3,
        (info.stress[2] - 100e3).abs() / 100e3
    );
    // A contract (the stop criterion's tolerance), not a measurement: the mean here is 3.7e-5 off,
    // on 1000-sphere preparations of seeds 1–3 up to 1.3e-3 (an axis's mean over seeds).
    assert!(
        (mean - 100e3).abs() / 100e3
            <= cfg.prepare.stress_tolerance + info.hold_pressure_change.abs(),
        "mean stress {mean}"
    );
    // Measured 5.1e-3 on the worst axis after the hold (1.02× the tolerance): bar 2× the tolerance.
    // A frictionless random packing at rest is dense and isostatic. Measured at 300 spheres: e0
    // 0.5617, CN0 6.033; the bands are ±0.015 and ±0.12, about 4× the seed scatter at 1000
    // spheres (README: e0 0.557–0.562) scaled to 300 by 1/√N.
    assert_isotropic_at_e0(info, &cfg, 0.5617);
    assert!((info.cn0 - 6.033).abs() < 0.12, "cn0 = {}", info.cn0);
    assert_eq!(state.len(), 300);
}

/// A cell of aspect [2, 1, 1] is prepared to an isotropic stress with its ratios: the quench
/// shrinks every side alike and the servo drives each side to the target on its own, by the
/// fraction of a per cent it takes from jamming to 100 kPa.
#[test]
fn a_long_cell_is_prepared_isotropic_with_its_aspect() {
    let sets = [
        "sample.particles=1000".into(),
        "sample.aspect=[2, 1, 1]".into(),
    ];
    let cfg = Config::from_toml("", &sets).unwrap();
    let grid = sample::generate(&cfg);
    let (state, info) = common::prepare_fresh(&cfg, &EngineSpec::cpu(2), &grid).unwrap();
    let [l1, l2, l3] = state.cell.length;
    eprintln!(
        "L1/L2 {:.5} L1/L3 {:.5} L2/L3 {:.5}; stresses {:?}; e0 {:.4}",
        l1 / l2,
        l1 / l3,
        l2 / l3,
        info.stress,
        info.e0
    );
    // Bar: each ratio within 1 % of the aspect's (the servo's strains after jamming are a
    // fraction of a per cent: measured below).
    for (ratio, want) in [(l1 / l2, 2.0), (l1 / l3, 2.0), (l2 / l3, 1.0)] {
        assert!(
            (ratio / want - 1.0).abs() < 0.01,
            "ratio {ratio}, want {want}"
        );
    }
    // Isotropic: every principal stress within the stop criterion of the cube's test (2× the
    // tolerance after the hold), whichever side is the long one; the same dense random packing as
    // in a cube (e0 0.557–0.562 at 1000 spheres, seeds 1–3).
    assert_isotropic_at_e0(&info, &cfg, 0.56);
}

/// Every principal stress of a preparation to 100 kPa within 2× `prepare.stress_tolerance` of it
/// (after the hold), and its void ratio within ±0.015 of `e0`.
fn assert_isotropic_at_e0(info: &PrepareInfo, cfg: &Config, e0: f64) {
    for s in info.stress {
        assert!(
            (s - 100e3).abs() / 100e3 <= 2.0 * cfg.prepare.stress_tolerance,
            "stress {s}"
        );
    }
    assert!((info.e0 - e0).abs() < 0.015, "e0 = {}", info.e0);
}

#[test]
fn same_seed_same_sample_and_other_seed_another() {
    let cfg = small_config(500);
    assert_eq!(sample::generate(&cfg), sample::generate(&cfg));
    let mut other = cfg.clone();
    other.sample.seed = 2;
    assert_ne!(
        sample::generate(&cfg).radius,
        sample::generate(&other).radius
    );
    // 16 classes evenly spaced over 3.0–4.5 mm, all drawn.
    let s = sample::generate(&cfg);
    let mut d: Vec<u64> = s.radius.iter().map(|r| (2e7 * r).round() as u64).collect();
    d.sort_unstable();
    d.dedup();
    assert_eq!(d.len(), 16);
    assert_eq!((d[0], d[15]), (30_000, 45_000));
}

#[test]
fn sample_file_round_trips_and_rejects_damage() {
    let (state, _) = prepared();
    let cfg = small_config(300);
    let bytes = sample::encode(state, &cfg);
    let (back, back_cfg) = sample::decode(&bytes).unwrap();
    assert_eq!(&back, state);
    assert_eq!(back_cfg, cfg);
    assert_eq!(
        sample::encode(&back, &back_cfg),
        bytes,
        "re-encoding is bit-identical"
    );

    let err = |b: &[u8]| format!("{:#}", sample::decode(b).unwrap_err());
    // A flipped bit anywhere is caught.
    for at in [20, 100, bytes.len() / 2, bytes.len() - 20, bytes.len() - 1] {
        let mut bad = bytes.clone();
        bad[at] ^= 0x10;
        let e = err(&bad);
        assert!(
            e.contains("corrupt")
                || e.contains("version")
                || e.contains("magic")
                || e.contains("truncated"),
            "{e}"
        );
    }
    assert!(err(&bytes[..bytes.len() - 100]).contains("truncated"));
    assert!(err(&bytes[..10]).contains("truncated"));
    let mut v2 = bytes.clone();
    v2[8] = 2;
    assert!(err(&v2).contains("version 2"));
    assert!(err(b"hello world, not a sample").contains("magic"));
}

#[test]
fn tiling_a_periodic_sample_keeps_its_stress_and_contacts() {
    use triax::engine::Engine;
    let s = sample1000();
    let phys = protocol::physics(&s.config, 0.5);
    let tiled = triax::bench::tile(&s.state, 2);
    assert_eq!(tiled.len(), 8000);
    assert_eq!(tiled.contacts.len(), 8 * s.state.contacts.len());
    let mut a = triax::engine::cpu::CpuEngine::new(&s.state, phys, 2).unwrap();
    let mut b = triax::engine::cpu::CpuEngine::new(&tiled, phys, 2).unwrap();
    let (sa, sb) = (a.sums().unwrap(), b.sums().unwrap());
    assert_eq!(sb.n_contacts, 8 * sa.n_contacts);
    let (ca, cb) = (a.cell(), b.cell());
    let (ta, tb) = (
        triax::measure::diag(&triax::measure::stress(&sa, &ca)),
        triax::measure::diag(&triax::measure::stress(&sb, &cb)),
    );
    // Measured 1.9e-14 to 4.9e-14 (the eight copies' sums in another order): bar 4.1×.
    for k in 0..3 {
        assert!(
            (ta[k] - tb[k]).abs() < 2e-13 * ta[k],
            "σ{k}{k}: {} vs {}",
            ta[k],
            tb[k]
        );
    }
}

#[test]
fn prepared_sample_is_at_rest_and_records_the_proof() {
    let (state, info) = prepared();
    let cfg = small_config(300);
    assert_eq!(info.method, "fire");
    assert_eq!(info.hold_steps, cfg.prepare.hold_steps);
    assert!(info.hold_steps >= 20_000);
    assert!(
        info.hold_pressure_change.abs() <= cfg.prepare.hold_tolerance,
        "hold drift {}",
        info.hold_pressure_change
    );
    assert!(info.hold_unbalanced <= cfg.prepare.unbalanced_tolerance);
    assert!(info.quench_steps > 0 && info.quench_steps < info.steps);
    // Rattlers carry no load: the rest is at least isostatic (z ≥ 6 for frictionless spheres).
    let rattler = triax::measure::rattlers(state.len(), &state.contacts, 0.0);
    let n_r = rattler.iter().filter(|&&r| r).count();
    // Measured 0 off (the same quotient): bar a few ulp of it.
    assert!((info.rattler_fraction - n_r as f64 / 300.0).abs() < 1e-17);
    // Measured 0.027 rattlers (bar 5.6×) and 6.19 force-carrying contacts per sphere: the bound 6
    // is isostaticity's, a contract.
    assert!(info.rattler_fraction < 0.15, "{}", info.rattler_fraction);
    assert!(info.cn_force_carrying >= 6.0, "{}", info.cn_force_carrying);
}

#[test]
fn friction_during_preparation_jams_looser_with_fewer_contacts() {
    let sets = ["sample.particles=300".into(), "prepare.friction=0.3".into()];
    let cfg = Config::from_toml("", &sets).unwrap();
    let grid = sample::generate(&cfg);
    let (state, info) = common::prepare_fresh(&cfg, &EngineSpec::cpu(2), &grid).unwrap();
    let (_, dry) = prepared();
    assert_eq!((info.friction, dry.friction), (0.3, 0.0));
    // At rest by the same proof as the frictionless packing.
    assert!(info.hold_pressure_change.abs() <= cfg.prepare.hold_tolerance);
    assert!(info.hold_unbalanced <= cfg.prepare.unbalanced_tolerance);
    // Measured at 300 spheres, seeds 1–4: e0 0.707–0.727 against 0.556–0.564 frictionless, CN0
    // 4.17–4.40 against 6.03–6.08; the bars take 0.10 and 1.2, about 70 % of the smallest gap of
    // the four seeds (0.143, 1.63).
    assert!(info.e0 > dry.e0 + 0.10, "e0 {} vs {}", info.e0, dry.e0);
    assert!(info.cn0 < dry.cn0 - 1.2, "cn0 {} vs {}", info.cn0, dry.cn0);
    // A rigid frictional packing: 6 degrees of freedom per sphere against 3 force components per
    // contact, each shared by two spheres, so 2Nc/N ≥ 4 over the force carriers; measured 4.71.
    assert!(info.cn_force_carrying >= 4.0, "{}", info.cn_force_carrying);
    // The tangential springs carried force into the saved sample.
    assert!(state.contacts.iter().any(|c| c.ft != [0.0; 3]));
}

#[test]
fn hold_rejects_a_packing_stopped_too_early() {
    // A stop criterion a hundred times looser than the default ends the minimisation while the
    // packing still moves; held at a fixed cell its pressure drifts and the preparation refuses it.
    let cfg = Config::from_toml(
        "",
        &[
            "sample.particles=300".into(),
            "prepare.unbalanced_tolerance=0.5".into(),
            "prepare.stress_tolerance=0.05".into(),
            "prepare.hold_tolerance=0.001".into(),
        ],
    )
    .unwrap();
    let Err(err) = common::prepare_fresh(&cfg, &EngineSpec::cpu(1), &sample::generate(&cfg)) else {
        panic!("an early stop must fail the hold");
    };
    let msg = format!("{err:#}");
    assert!(msg.contains("not at rest"), "{msg}");
    assert!(msg.contains("prepare.hold_tolerance"), "{msg}");
}

#[test]
fn preparation_is_bit_identical_across_thread_counts() {
    let cfg = small_config(300);
    let (one, i1) =
        common::prepare_fresh(&cfg, &EngineSpec::cpu(1), &sample::generate(&cfg)).unwrap();
    let (two, i2) = prepared();
    assert_eq!(&one, two);
    assert_eq!(i1.steps, i2.steps);
    assert_eq!(i1.e0.to_bits(), i2.e0.to_bits());
}

#[test]
fn rattlers_are_removed_repeatedly() {
    use triax::engine::ContactHistory;
    let c = |i, j| ContactHistory {
        i,
        j,
        ft: [0.0; 3],
        fr: [0.0; 3],
    };
    // Spheres 0–4 form a complete graph (4 contacts each); 5 touches four of them, 6 touches only
    // 5: 6 is a rattler, and without it 5 still has four contacts, so it stays.
    let mut contacts = Vec::new();
    for i in 0..5 {
        for j in i + 1..5 {
            contacts.push(c(i, j));
        }
    }
    for i in 0..4 {
        contacts.push(c(i, 5));
    }
    contacts.push(c(5, 6));
    let r = triax::measure::rattlers(8, &contacts, 0.0);
    assert_eq!(
        r,
        vec![false, false, false, false, false, false, true, true]
    );
    // Take one contact of 5 away: 5 drops to three and becomes a rattler, and then 6 too.
    contacts.retain(|h| !(h.i == 3 && h.j == 5));
    let r = triax::measure::rattlers(8, &contacts, 0.0);
    assert_eq!(r, vec![false, false, false, false, false, true, true, true]);
    // With friction two contacts carry force: 5 (three) stays, 6 (one) and 7 (none) do not.
    let r = triax::measure::rattlers(8, &contacts, 0.3);
    assert_eq!(
        r,
        vec![false, false, false, false, false, false, true, true]
    );
}
