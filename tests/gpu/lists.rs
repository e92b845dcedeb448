//! The neighbour lists on the GPU: the pair kernels' grid, padded rows, an overflow that grows the
//! list, readbacks kept in order through it, and the rebuild interval that changes only the work.

use super::*;
use triax::engine::GpuPrecision;

/// The GPU engine on the test adapter with its 2-D pair grid `pair_x` workgroups wide (narrowed so
/// that a small sample runs on several rows).
fn narrow_grid(s: &State, phys: Physics, pair_x: u32) -> GpuEngine {
    let adapter = adapter_name();
    GpuEngine::new_batch_in(&[s], &[phys], Some(&adapter), pair_x, GpuPrecision::Df).unwrap()
}

/// Soft springs (kn = kt = 1 N/m) on 216 spheres that touch none, so that they follow the
/// affine compression of [`overflow_compression`]: from no neighbours at all to 9 listed pairs
/// per sphere, beyond the slots allocated at open.
fn overflowing() -> (Physics, State) {
    let mut phys = physics(0.0);
    phys.law = ContactLaw::linear(1.0, 1.0, phys.law.friction);
    (phys, lattice(6, 3.0e-3, (1.0e-3, 1.0e-3), 0.0, 61))
}

/// The steps and the rate that compress `s` to 1.35/3 of its length.
fn overflow_compression(s: &State, phys: &Physics) -> (u32, [f64; 3]) {
    let l = s.cell.length[0];
    let steps = 500;
    (
        steps,
        [-(1.0 - 1.35 / 3.0) * l / (steps as f64 * phys.dt); 3],
    )
}

#[test]
fn gpu_pair_kernels_on_a_2d_grid_give_the_same_run() {
    // The pair, particle and cell kernels (binning, list build, forces, integrate with FIRE's
    // per-workgroup partial sums, the reductions) run on a 2-D grid of workgroups so that lists and
    // samples beyond 65 535 workgroups fit one dispatch. With the grid narrowed to 2 workgroups
    // across, this small packing runs on several rows: every pair and particle must still be
    // handled exactly once and every partial land in its place, so the run is bit-identical to the
    // one on a single row, in damped dynamics and under FIRE.
    let phys = physics(0.5);
    let s = loaded_lattice(&phys, 0.02, 20.0, 11);
    let rate = [-0.3, -0.3, -0.3];
    let Some(mut a) = gpu(&s, phys) else { return };
    let mut b = narrow_grid(&s, phys, 2);
    let rows = b.pairs().unwrap().len().div_ceil(64 * 2);
    assert!(rows >= 4, "{rows} rows of pair workgroups: too few to test");
    assert!(
        s.len().div_ceil(64 * 2) >= 4,
        "too few rows of particle workgroups"
    );
    let (ra, rb) = (run_sums(&mut a, 20, rate), run_sums(&mut b, 20, rate));
    assert!(ra.last().unwrap().n_contacts > 100);
    assert_eq!(ra, rb);
    assert_eq!(a.forces().unwrap(), b.forces().unwrap());
    let fire = Physics {
        damping: 0.0,
        fire: Some(triax::engine::Fire::default()),
        ..phys
    };
    let mut a = gpu(&s, fire).unwrap();
    let mut b = narrow_grid(&s, fire, 2);
    assert_eq!(run_sums(&mut a, 20, rate), run_sums(&mut b, 20, rate));
    assert_eq!(a.state().unwrap().vel, b.state().unwrap().vel);
}

#[test]
fn gpu_padded_grid_rows_leave_fire_exact() {
    // A grid 3 workgroups across cannot hold 16 particle workgroups in full rows: the last row is
    // padded with 2 workgroups that own no particle. They must write nothing that others read —
    // FIRE's per-workgroup partials and its state, the reduction partials — so the run under FIRE
    // is bit-identical to the one on a single row. (On 9cb5424 the padding workgroups wrote zero
    // partials over the previous step's and over FIRE's state.)
    let phys = Physics {
        damping: 0.0,
        fire: Some(triax::engine::Fire::default()),
        ..physics(0.5)
    };
    let s = loaded_lattice(&phys, 0.02, 20.0, 21);
    let groups = s.len().div_ceil(64) as u32;
    assert!(
        groups > 3 && !groups.is_multiple_of(3),
        "{groups} workgroups fill whole rows of 3"
    );
    let rate = [-0.3, -0.3, -0.3];
    let Some(mut a) = gpu(&s, phys) else { return };
    let mut b = narrow_grid(&s, phys, 3);
    let (ra, rb) = (run_sums(&mut a, 20, rate), run_sums(&mut b, 20, rate));
    assert!(ra.last().unwrap().n_contacts > 100);
    assert!(ra.last().unwrap().kinetic_energy > 0.0);
    assert_eq!(ra, rb);
    assert_eq!(a.state().unwrap(), b.state().unwrap());
}

#[test]
fn gpu_neighbour_overflow_grows_the_list() {
    // Soft springs, so the spheres follow the affine compression: from no neighbours at all to 9
    // listed pairs per sphere, beyond the slots allocated at open. The GPU halts at the overflowing
    // build, and the engine grows its buffers and replays the steps.
    let (phys, s) = overflowing();
    let Some(mut g) = gpu(&s, phys) else { return };
    let cap0 = g.capacity();
    let (steps, rate) = overflow_compression(&s, &phys);
    for _ in 0..steps / 10 {
        g.advance(10, rate).unwrap();
        g.sums().unwrap();
    }
    assert!(
        g.capacity() > cap0,
        "capacity {} did not grow",
        g.capacity()
    );
    // The list of the last build is within the skin of some earlier positions: list now to compare.
    g.rebuild_now().unwrap();
    let st = g.state().unwrap();
    let want = brute_pairs(&st, phys.skin);
    assert!(want.len() > cap0 as usize);
    assert_eq!(g.pairs().unwrap(), want);
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    cpu.advance(steps, rate).unwrap();
    assert_eq!(g.sums().unwrap().n_contacts, cpu.sums().unwrap().n_contacts);
}

#[test]
fn gpu_pipelined_readbacks_keep_their_order_through_an_overflow() {
    // The overflow scenario above, read back as the protocol does, with a second interval queued
    // before the sums of the first are taken: each readback must come back for its own request (the
    // cell it was asked in), also when an overflow halts the GPU with readbacks in flight and the
    // engine replays them; a blocking `sums()` in between must leave the queue as it was.
    let (phys, s) = overflowing();
    let Some(mut g) = gpu(&s, phys) else { return };
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    let cap0 = g.capacity();
    let (steps, rate) = overflow_compression(&s, &phys);
    let mut asked = std::collections::VecDeque::new();
    for k in 0..steps / 10 {
        g.advance(10, rate).unwrap();
        cpu.advance(10, rate).unwrap();
        g.request_sums(Want::Full).unwrap();
        asked.push_back(cpu.cell());
        if k == 20 {
            // Blocking sums of the newest state, with a request still outstanding.
            assert_eq!(g.sums().unwrap().n_contacts, cpu.sums().unwrap().n_contacts);
        }
        if asked.len() > 1 {
            let (_, cell) = g.take_sums().unwrap();
            assert_eq!(
                cell,
                asked.pop_front().unwrap(),
                "readback {k} out of order"
            );
        }
    }
    let (last, cell) = g.take_sums().unwrap();
    assert_eq!(cell, asked.pop_front().unwrap());
    assert!(
        g.take_sums().is_err(),
        "a take without a request must be an error"
    );
    assert!(g.capacity() > cap0, "the scenario must overflow the list");
    assert_eq!(last.n_contacts, cpu.sums().unwrap().n_contacts);
}

#[test]
fn gpu_rebuild_interval_changes_nothing_but_the_work() {
    // As on the CPU (tests/physics.rs): deciding every step or every 20 steps, guards and replays
    // included, gives the same run bit for bit.
    let mut s = lattice(6, 4.0e-3, (1.8e-3, 2.2e-3), 0.2, 31);
    randomise_motion(&mut s, 0.3, 0.0, 32);
    let run = |every: u32| {
        let phys = Physics {
            check_every: every,
            ..physics(0.5)
        };
        let mut g = gpu(&s, phys)?;
        for _ in 0..6 {
            g.advance(50, [-1e-3, 0.0, 0.0]).unwrap();
            g.request_sums(Want::Full).unwrap();
        }
        for _ in 0..6 {
            g.take_sums().unwrap();
        }
        Some((g.state().unwrap(), g.counters().replays))
    };
    let Some((s1, r1)) = run(1) else { return };
    let (s20, r20) = run(20).unwrap();
    assert_eq!(r1, 0);
    assert!(
        r20 > 0,
        "the start is violent enough to make the guards fire"
    );
    assert!(
        s20.pos == s1.pos && s20.vel == s1.vel,
        "the interval changed the run"
    );
}

#[test]
fn gpu_lists_a_cluster_in_a_box_of_more_cells_than_one_scan_block_sums() {
    // 512 spheres packed in one corner of a box 36 cutoffs wide: 46 656 cells, whose count scan
    // has more block totals than one workgroup holds, so it takes the three-pass scan
    // (scan_blocks, scan_add) where the samples take the fused one. The same pairs as the f64
    // brute force, and the same contacts as the CPU engine after a step.
    let phys = physics(0.5);
    let mut s = lattice(8, 3.0e-3, (1.45e-3, 1.55e-3), 0.2, 9);
    let wide = 0.12;
    for p in s.pos.iter_mut() {
        for k in 0..3 {
            p[k] *= s.cell.length[k] / wide;
        }
    }
    s.cell = Cell { length: [wide; 3] };
    let Some(mut g) = gpu(&s, phys) else { return };
    let want = brute_pairs(&s, phys.skin);
    assert!(!want.is_empty());
    assert_eq!(g.pairs().unwrap(), want);
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    cpu.advance(1, [0.0; 3]).unwrap();
    g.advance(1, [0.0; 3]).unwrap();
    let key = |st: State| st.contacts.iter().map(|c| (c.i, c.j)).collect::<Vec<_>>();
    assert_eq!(key(g.state().unwrap()), key(cpu.state().unwrap()));
}

#[test]
fn gpu_list_rule_sees_the_fastest_sphere_wherever_it_sits_in_its_workgroup() {
    // 216 spheres at rest, 0.2 mm apart (more than the skin: their pairs are not listed), but one,
    // in the middle of the third integrate workgroup (lid 22), shot at its neighbour at 5 m/s: the
    // list rule must see its speed and displacement (integrate's per-workgroup maxima), rebuild
    // in time and catch the collision, as the CPU engine does. A maximum that missed any
    // invocation but the workgroup's first would leave the list stale and let the sphere through.
    let mut s = lattice(6, 4.0e-3, (1.9e-3, 1.9e-3), 0.0, 1);
    let (shot, hit) = (150, 186);
    assert_eq!(s.pos[hit][1], s.pos[shot][1]);
    s.vel[shot] = [5.0, 0.0, 0.0];
    let phys = physics(0.5);
    let Some(mut g) = gpu(&s, phys) else { return };
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    g.advance(200, [0.0; 3]).unwrap();
    cpu.advance(200, [0.0; 3]).unwrap();
    let (gs, cs) = (g.state().unwrap(), cpu.state().unwrap());
    println!(
        "vx of the two: CPU {:?}, GPU {:?}",
        [cs.vel[shot][0], cs.vel[hit][0]],
        [gs.vel[shot][0], gs.vel[hit][0]]
    );
    assert!(
        cs.vel[hit][0] > 0.3,
        "the scenario must collide on the CPU: {:?}",
        cs.vel[hit]
    );
    let l = s.cell.length[0];
    for i in [shot, hit] {
        for k in 0..3 {
            let d = (gs.pos[i][k] - cs.pos[i][k]).abs() * l;
            let d = d.min(l - d);
            // f32 velocities over 200 steps of 5 µm: far under the 0.2 mm a missed collision makes.
            assert!(d < 1.0e-7, "sphere {i} axis {k}: {d:e} m from the CPU's");
        }
        let dv = (gs.vel[i][0] - cs.vel[i][0]).abs();
        assert!(
            dv < 1.0e-3 * 5.0,
            "sphere {i}: vx {} against the CPU's {}",
            gs.vel[i][0],
            cs.vel[i][0]
        );
    }
}
