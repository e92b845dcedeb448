//! Several systems in one GPU engine: each runs bit for bit as alone, an overflow or a replay in
//! one leaves the others exact, and the test adapter holds eight paper systems.

use super::*;

#[test]
fn gpu_the_test_adapter_holds_eight_paper_systems() {
    // The limits the engine is sized by, as `triax devices` prints them (the device run prints
    // them first): the test adapter must hold the paper's 8000 spheres eight times over in one
    // engine. (A sample over the limit is refused at open: `engine::gpu::limits` unit tests and
    // the CLI.)
    let Some(name) = test_adapter() else { return };
    let lines = triax::engine::gpu::describe_devices().unwrap();
    eprintln!("{}", lines.join("\n"));
    let ours = lines
        .iter()
        .find(|l| l.to_lowercase().contains(&name.to_lowercase()))
        .expect("the test adapter is described");
    let tail = ours.split("at most ").nth(1).expect("the largest sample");
    let most: Vec<u64> = tail
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .map(|w| w.parse().unwrap())
        .collect();
    // One system, then each of MAX_SYSTEMS.
    assert!(most[0] >= 64_000 && most[1] >= 8000, "{ours}");
}

/// Run `alone` as its own engine: per-interval full readings, the final state and the replays.
fn alone_run(state: &State, phys: Physics, rates: &[[f64; 3]]) -> (Vec<String>, State, u64) {
    let mut e = GpuEngine::with_precision(state, phys, Some(&adapter_name()), precision()).unwrap();
    let mut out = Vec::new();
    for &r in rates {
        e.advance(10, r).unwrap();
        e.request_sums(Want::Full).unwrap();
        out.push(bits(&e.take_sums().unwrap().0));
    }
    (out, e.state().unwrap(), e.counters().replays)
}

/// Ten steps of the batch `g` at `rates` (one per system): each system's full reading as `bits`,
/// None for a stopped one.
fn batch_interval(g: &mut GpuEngine, rates: &[[f64; 3]]) -> Vec<Option<String>> {
    use triax::engine::Batch;
    Batch::advance(g, 10, rates).unwrap();
    Batch::request_sums(g, Want::Full).unwrap();
    let got = Batch::take_sums(g).unwrap();
    got.iter()
        .map(|r| r.as_ref().map(|(s, _)| bits(s)))
        .collect()
}

#[test]
fn gpu_batched_systems_run_bit_for_bit_as_alone() {
    use triax::engine::Batch;
    // Two systems with nothing in common but their size: one whose collisions outrun the
    // decision interval (the list guards fire and it replays), one compressed with another
    // friction, time step and damping, stopped halfway. In one engine each must give, reading
    // for reading, the bits it gives alone, and the stopped one must cost no steps.
    let phys = physics(0.5);
    let phys_b = Physics {
        dt: 0.6e-6,
        damping: 0.1,
        ..physics(0.2)
    };
    let base = lattice(6, 4.0e-3, (1.8e-3, 2.2e-3), 0.2, 21);
    let mut a = base.clone();
    randomise_motion(&mut a, 0.3, 0.0, 23);
    let mut b = base.clone();
    randomise_motion(&mut b, 0.01, 50.0, 5);
    if test_adapter().is_none() {
        return;
    }
    let intervals = 30;
    let stop_b = 15;
    let ra: Vec<[f64; 3]> = vec![[0.0; 3]; intervals];
    let rb: Vec<[f64; 3]> = (0..intervals)
        .map(|k| [-0.02 - 0.001 * k as f64, -0.01, 0.005])
        .collect();
    let (want_a, end_a, _) = alone_run(&a, phys, &ra);
    let (want_b, end_b, _) = alone_run(&b, phys_b, &rb[..stop_b]);

    let mut g = GpuEngine::new_batch_in(
        &[&a, &b],
        &[phys, phys_b],
        Some(&adapter_name()),
        2,
        precision(),
    )
    .unwrap();
    assert_eq!(g.systems_in_engine(), 2);
    for k in 0..intervals {
        if k == stop_b {
            g.set_active(1, false);
        }
        let got = batch_interval(&mut g, &[ra[k], rb[k]]);
        assert_eq!(got[0].as_ref(), Some(&want_a[k]), "system 0, interval {k}");
        if k < stop_b {
            assert_eq!(got[1].as_ref(), Some(&want_b[k]), "system 1, interval {k}");
        } else {
            assert!(got[1].is_none(), "a stopped system reads None");
        }
    }
    assert!(
        Batch::counters(&g).replays > 0,
        "the guards must fire in system 0"
    );
    let (ga, gb) = (
        Batch::state(&mut g, 0).unwrap(),
        Batch::state(&mut g, 1).unwrap(),
    );
    assert_eq!(ga.pos, end_a.pos);
    assert_eq!(ga.vel, end_a.vel);
    assert_eq!(ga.contacts, end_a.contacts);
    assert_eq!(
        gb.pos, end_b.pos,
        "the stopped system stays where it stopped"
    );
    assert_eq!(gb.cell, end_b.cell);
    assert_eq!(gb.contacts, end_b.contacts);
}

#[test]
fn gpu_an_overflow_in_one_system_leaves_the_other_exact() {
    use triax::engine::Batch;
    // The overflow scenario of `gpu_neighbour_overflow_grows_the_list` in system 1, beside a
    // system held still: the engine grows its buffers for both and replays; both go on bit for
    // bit as alone (where only one of them overflows).
    let mut phys = physics(0.0);
    phys.law = ContactLaw::linear(1.0, 1.0, phys.law.friction);
    let squeezed = lattice(6, 3.0e-3, (1.0e-3, 1.0e-3), 0.0, 61);
    let mut still = lattice(6, 3.0e-3, (1.2e-3, 1.4e-3), 0.1, 62);
    randomise_motion(&mut still, 1e-3, 0.0, 63);
    if test_adapter().is_none() {
        return;
    }
    let l = squeezed.cell.length[0];
    let steps = 500;
    let rate = [-(1.0 - 1.35 / 3.0) * l / (steps as f64 * phys.dt); 3];
    let rs = vec![rate; steps / 10];
    let r0 = vec![[0.0; 3]; steps / 10];
    let (want_still, _, _) = alone_run(&still, phys, &r0);
    let (want_sq, end_sq, _) = alone_run(&squeezed, phys, &rs);
    let mut g = GpuEngine::new_batch_in(
        &[&still, &squeezed],
        &[phys; 2],
        Some(&adapter_name()),
        2,
        precision(),
    )
    .unwrap();
    let cap0 = g.capacity();
    for k in 0..steps / 10 {
        let got = batch_interval(&mut g, &[r0[k], rs[k]]);
        assert_eq!(got[0].as_ref(), Some(&want_still[k]), "still, interval {k}");
        assert_eq!(got[1].as_ref(), Some(&want_sq[k]), "squeezed, interval {k}");
    }
    assert!(g.capacity() > cap0, "the scenario must overflow the list");
    assert_eq!(Batch::state(&mut g, 1).unwrap().pos, end_sq.pos);
}

#[test]
fn gpu_a_replay_in_a_sparse_system_leaves_a_denser_one_exact() {
    use triax::engine::Batch;
    // A sparse system whose collisions outrun the decision interval (the guards fire and it
    // replays) beside a dense, calm one with several times its pairs. The build before a replay
    // rebuilds the sparse system only; the pair dispatch after it must still span the dense
    // system's list (on 2dc1188 it was sized from the rebuilding system alone, and the dense
    // system's last pairs went without forces or spring updates until it rebuilt itself).
    let phys = physics(0.5);
    let mut sparse = lattice(6, 4.0e-3, (1.5e-3, 1.8e-3), 0.3, 83);
    randomise_motion(&mut sparse, 0.4, 0.0, 84);
    // Nearly touching neighbours with little overlap: many listed pairs, no guard fires.
    let mut dense = lattice(6, 4.0e-3, (1.9e-3, 1.98e-3), 0.02, 83);
    randomise_motion(&mut dense, 1e-3, 0.0, 84);
    let Some(name) = test_adapter() else { return };
    let count = |s: &State| {
        GpuEngine::with_precision(s, phys, Some(&name), precision())
            .unwrap()
            .pairs()
            .unwrap()
            .len()
    };
    let (ns, nd) = (count(&sparse), count(&dense));
    println!("pairs at open: sparse {ns}, dense {nd}");
    assert!(nd >= 3 * ns, "{nd} pairs are not many more than {ns}");
    let intervals = 30;
    let r0 = vec![[0.0; 3]; intervals];
    let (want_s, end_s, replays_s) = alone_run(&sparse, phys, &r0);
    let (want_d, end_d, replays_d) = alone_run(&dense, phys, &r0);
    println!("replays alone: sparse {replays_s}, dense {replays_d}");
    assert!(replays_s > 0, "the guards must fire in the sparse system");
    assert_eq!(replays_d, 0, "the dense system must not replay itself");
    let mut g =
        GpuEngine::new_batch_in(&[&sparse, &dense], &[phys; 2], Some(&name), 2, precision())
            .unwrap();
    for k in 0..intervals {
        let got = batch_interval(&mut g, &[r0[k], r0[k]]);
        assert_eq!(
            got[0].as_ref(),
            Some(&want_s[k]),
            "sparse system, interval {k}"
        );
        assert_eq!(
            got[1].as_ref(),
            Some(&want_d[k]),
            "dense system, interval {k}"
        );
    }
    assert_eq!(Batch::counters(&g).replays, replays_s);
    let (gs, gd) = (
        Batch::state(&mut g, 0).unwrap(),
        Batch::state(&mut g, 1).unwrap(),
    );
    assert_eq!(gs, end_s);
    assert_eq!(gd, end_d);
}
