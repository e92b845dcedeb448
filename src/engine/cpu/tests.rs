//! The engine's contracts: no result depends on the thread count or the vector unit, and the servo's reading is the
//! full reading's bits but for the fabric split by force.

use super::unit::VectorUnit;
use super::CpuEngine;
use crate::engine::{Engine, Fire, Physics, State, Sums, Want};

fn sample() -> (State, Physics) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/sample1000.bin");
    let s = crate::sample::load(std::path::Path::new(path)).unwrap();
    let phys = crate::protocol::physics(&s.config, 0.5);
    (s.state, phys)
}

/// The sample shaken, so that the lists are rebuilt and FIRE restarts.
fn shaken(s: &State) -> State {
    let mut s = s.clone();
    for (i, v) in s.vel.iter_mut().enumerate() {
        let x = (i as f64 * 0.618_033_988_75).fract() - 0.5;
        *v = [4.0 * x, -3.0 * x, 4.0 * (0.5 - x.abs())];
    }
    s
}

/// The sample's particles renumbered in order of x (contacts too), so that the threads'
/// segments are slabs that share few pairs and the step runs fused (`segments.rs`).
fn sorted_along_x(s: &State) -> State {
    let mut order: Vec<usize> = (0..s.len()).collect();
    order.sort_by(|&a, &b| s.pos[a][0].total_cmp(&s.pos[b][0]));
    renumbered(s, &order)
}

/// The sample's particles in an order with no locality (617 is prime to the 1000 particles):
/// the threads' segments share so many pairs that the step runs as two phases.
fn shuffled(s: &State) -> State {
    let order: Vec<usize> = (0..s.len()).map(|i| i * 617 % s.len()).collect();
    renumbered(s, &order)
}

/// Particle `order[k]` of `s` as particle k, contacts too.
fn renumbered(s: &State, order: &[usize]) -> State {
    let mut new = vec![0u32; s.len()];
    for (to, &from) in order.iter().enumerate() {
        new[from] = to as u32;
    }
    let pick = |v: &[[f64; 3]]| order.iter().map(|&i| v[i]).collect();
    let mut contacts: Vec<_> = s
        .contacts
        .iter()
        .map(|c| {
            let (i, j) = (new[c.i as usize], new[c.j as usize]);
            // The spring is the force on the pair's first particle.
            let ft = if i < j { c.ft } else { c.ft.map(|x| -x) };
            crate::engine::ContactHistory {
                i: i.min(j),
                j: i.max(j),
                ft,
                ..*c
            }
        })
        .collect();
    contacts.sort_by_key(|c| (c.i, c.j));
    State {
        cell: s.cell,
        radius: order.iter().map(|&i| s.radius[i]).collect(),
        pos: pick(&s.pos),
        vel: pick(&s.vel),
        omega: pick(&s.omega),
        contacts,
    }
}

/// What a run leaves: the final state, forces, full sums, every reading and the list builds.
type Outcome = (State, Vec<[f64; 3]>, Sums, Vec<Sums>, u64);

/// 300 steps at `rate` in intervals of 10, each with a servo or a stress reading in turn (as the
/// preparation and a shear take them), on `threads` threads; the segments made again in the
/// middle of a list (as where their times are uneven) after 50.
fn run(s: &State, phys: Physics, threads: usize, rate: [f64; 3]) -> Outcome {
    run_on(s, phys, threads, rate, VectorUnit::widest())
}

/// `run` with every pass on `unit`.
fn run_on(s: &State, phys: Physics, threads: usize, rate: [f64; 3], unit: VectorUnit) -> Outcome {
    let mut e = CpuEngine::on(s, phys, threads, unit).unwrap();
    let mut readings = Vec::new();
    for k in 0..30 {
        if k == 5 {
            e.segment();
        }
        e.advance(10, rate).unwrap();
        e.request_sums([Want::Servo, Want::Stress][k % 2]).unwrap();
        readings.push(e.take_sums().unwrap().0);
    }
    let f = e.forces().unwrap().0;
    let rebuilds = e.rebuilds();
    (e.state().unwrap(), f, e.sums().unwrap(), readings, rebuilds)
}

/// NaN-aware bitwise equality of two readings.
fn same_bits(a: &Sums, b: &Sums) -> bool {
    serde_json::to_string(a).unwrap() == serde_json::to_string(b).unwrap()
        && a.force_branch.map(|r| r.map(f64::to_bits))
            == b.force_branch.map(|r| r.map(f64::to_bits))
}

/// Two runs left the same state, forces, sums and readings, to the bit.
fn assert_same_run(a: &Outcome, b: &Outcome, what: &str) {
    assert_eq!(a.0, b.0, "{what}: state");
    assert_eq!(a.1, b.1, "{what}: forces");
    assert!(same_bits(&a.2, &b.2), "{what}: sums");
    assert!(
        a.3.iter().zip(&b.3).all(|(x, y)| same_bits(x, y)),
        "{what}: readings"
    );
}

/// The shear's law, FIRE's frictionless one and the shear's with rolling resistance, each at
/// its rate: the shear's spheres move enough to go past the skin; FIRE's are stopped at its
/// first restart, so its cell is quenched (0.015 % a step) past it.
fn three_laws(s: &State, shear: Physics) -> [(&'static str, Physics, [f64; 3]); 3] {
    let shear_rate = [-0.5 * s.cell.length[0], 0.0, 0.0];
    let quench = s.cell.length.map(|l| -150.0 * l);
    let fire = Physics {
        law: crate::contact::ContactLaw {
            friction: 0.0,
            ..shear.law
        },
        damping: 0.0,
        fire: Some(Fire::default()),
        ..shear
    };
    // Rolling resistance: the copies' rolling springs and moments too.
    let rolling = Physics {
        law: crate::contact::ContactLaw {
            rolling: Some(crate::contact::rolling::Rolling::Epsd(
                crate::contact::rolling::Epsd {
                    friction: 0.1,
                    spring: 2.25,
                    damping: 0.3,
                    density: 2650.0,
                },
            )),
            ..shear.law
        },
        ..shear
    };
    [
        ("shear", shear, shear_rate),
        ("fire", fire, quench),
        ("rolling", rolling, shear_rate),
    ]
}

#[test]
fn one_two_and_three_threads_give_the_same_bits() {
    let (s, shear) = sample();
    // A shuffled order runs the step as two phases on two and three threads; the sample tiled
    // to 8000 spheres in order of x, fused, with copies of the pairs the segments share (a
    // thousand spheres' slabs on three threads share too many).
    let scattered = shuffled(&shaken(&s));
    let slabs = sorted_along_x(&crate::bench::tile(&shaken(&s), 2));
    for (order, start, fused) in [("shuffled", &scattered, false), ("by x", &slabs, true)] {
        for threads in [2, 3] {
            let e = CpuEngine::new(start, shear, threads).unwrap();
            let copies = e.segments.copies();
            assert_eq!(e.segments.fused, fused, "{order}, {threads} threads");
            assert!(
                !fused || copies > 0,
                "{order}, {threads} threads: no copies"
            );
        }
        for (what, phys, rate) in three_laws(&s, shear) {
            let one = run(start, phys, 1, rate);
            assert!(one.4 > 1, "{what}: the lists are rebuilt on the way");
            for threads in [2, 3] {
                let other = run(start, phys, threads, rate);
                assert_same_run(&one, &other, &format!("{what}, {order}, {threads} threads"));
            }
        }
    }
}

/// Every vector unit this CPU has gives the same bits (the portable passes are what a CPU
/// without AVX2 runs, and the golden data must hold there too): each law on the committed
/// sample on one thread, and on the sample tiled to 8000 spheres on two threads, where the
/// stress reading runs on the team.
#[test]
fn every_vector_unit_gives_the_same_bits() {
    let (s, shear) = sample();
    let small = shaken(&s);
    let slabs = sorted_along_x(&crate::bench::tile(&small, 2));
    let units = VectorUnit::here();
    for (start, threads) in [(&small, 1), (&slabs, 2)] {
        for (what, phys, rate) in three_laws(&s, shear) {
            let portable = run_on(start, phys, threads, rate, units[0]);
            for &unit in &units[1..] {
                let other = run_on(start, phys, threads, rate, unit);
                let what = format!("{what}, {} spheres on {unit:?}", start.len());
                assert_same_run(&portable, &other, &what);
            }
        }
    }
}

/// The skin decides which open pairs the list carries, never a contact: a run at the
/// preparation's skin and one at a skin forty times thinner (rebuilt far more often) leave the
/// same bits.
#[test]
fn the_skin_changes_no_bit_of_a_run() {
    let (s, phys) = sample();
    let shaken = shaken(&s);
    let rate = [-0.5 * s.cell.length[0], 0.0, 0.0];
    let wide = run(&shaken, phys, 1, rate);
    let thin = Physics {
        skin: phys.skin / 40.0,
        ..phys
    };
    let thin = run(&shaken, thin, 2, rate);
    assert!(
        thin.4 > 2 * wide.4,
        "rebuilds: {} against {}",
        thin.4,
        wide.4
    );
    assert_same_run(&wide, &thin, "a thin skin");
}

/// A rebuild that filters the outer list lists exactly the pairs that binning the same state
/// does, and so does one that bins the outer list first; on five threads (the rebuild's shares
/// side by side) it carries every listed contact's spring, its gather order and chunks are the
/// one-thread engine's, and each particle's gather adds its own pairs, then those where it is
/// second, in pair order.
#[test]
fn a_list_taken_from_the_outer_one_is_the_binned_list() {
    let (s, phys) = sample();
    let rate = [-0.5 * s.cell.length[0], 0.0, 0.0];
    // A thin skin, so that the outer list goes stale too.
    let phys = Physics {
        skin: phys.skin / 20.0,
        ..phys
    };
    let mut e = CpuEngine::new(&shaken(&s), phys, 5).unwrap();
    let mut filtered = 0;
    for _ in 0..30 {
        e.advance(40, rate).unwrap();
        let builds = e.outer.builds;
        let before = e.history();
        e.rebuild_carrying();
        filtered += (e.outer.builds == builds) as u32;
        // Every contact still listed keeps its spring, and no other pair is in contact.
        let listed = |h: &&crate::engine::ContactHistory| e.pairs.contains(&[h.i, h.j]);
        let kept: Vec<_> = before.iter().filter(listed).collect();
        assert!(kept.len() > 1000, "springs carried: {}", kept.len());
        assert!(kept
            .iter()
            .map(|h| (h.i, h.j, h.ft))
            .eq(e.history().iter().map(|h| (h.i, h.j, h.ft))));
        let binned = CpuEngine::new(&e.state().unwrap(), phys, 1).unwrap();
        assert!(e.pairs.len() > 2000, "a dense sample: {}", e.pairs.len());
        assert_eq!(e.pairs, binned.pairs);
        assert_eq!(e.own_start, binned.own_start);
        assert_eq!(e.adj_start, binned.adj_start);
        assert_eq!(e.adj, binned.adj);
        assert_eq!(e.force_chunks, binned.force_chunks);
    }
    for i in 0..e.bodies.len() {
        let own = e.own_start[i]..e.own_start[i + 1];
        let second = (0..e.pairs.len() as u32).filter(|&k| e.pairs[k as usize][1] as usize == i);
        let order: Vec<u32> = own.chain(second.map(|k| k | super::SECOND)).collect();
        assert_eq!(
            e.adj[e.adj_start[i] as usize..e.adj_start[i + 1] as usize],
            order
        );
    }
    assert!(
        filtered >= 10 && e.outer.builds >= 5,
        "{filtered} filters, {} builds",
        e.outer.builds
    );
}

/// A reading of kind `want` and the full reading at the same state, 200 steps into a shear.
fn beside_full(want: Want) -> (Sums, Sums) {
    let (s, phys) = sample();
    let mut e = CpuEngine::new(&s, phys, 2).unwrap();
    e.advance(200, [-0.5 * s.cell.length[0], 0.0, 0.0]).unwrap();
    e.request_sums(want).unwrap();
    e.request_sums(Want::Full).unwrap();
    (e.take_sums().unwrap().0, e.take_sums().unwrap().0)
}

/// `full` as a reading that leaves out the fabric, the sliding count and the elastic energy
/// (`Want::Servo`) gives it.
fn without_fabric(full: &Sums) -> Sums {
    let nan = [[f64::NAN; 3]; 3];
    Sums {
        fabric: nan,
        fabric_strong: nan,
        fabric_weak: nan,
        elastic_energy: f64::NAN,
        n_sliding: 0,
        ..full.clone()
    }
}

#[test]
fn the_servo_reading_is_the_stress_reading_and_the_net_force() {
    let (servo, full) = beside_full(Want::Servo);
    assert!(full.n_contacts > 1000, "a dense sample");
    assert!(
        full.sum_net_force > 0.0,
        "a sheared sample is out of balance"
    );
    for a in 0..3 {
        for b in 0..3 {
            let split = full.fabric_strong[a][b] + full.fabric_weak[a][b];
            assert!((split - full.fabric[a][b]).abs() <= 1e-9 * full.n_contacts as f64);
        }
    }
    assert!(
        same_bits(&servo, &without_fabric(&full)),
        "the stress, stiffness, checks and net force are the full reading's bits: {servo:?}"
    );
}

#[test]
fn the_stress_reading_is_the_full_reading_but_what_the_shear_servo_does_not_read() {
    let (stress, full) = beside_full(Want::Stress);
    assert!(
        full.n_sliding > 0 && full.elastic_energy > 0.0,
        "a sheared sample"
    );
    let left_out = Sums {
        sum_net_force: f64::NAN,
        ..without_fabric(&full)
    };
    assert!(
        same_bits(&stress, &left_out),
        "the stress, stiffness and checks are the full reading's bits: {stress:?}"
    );
}

/// The stress reading of a fresh engine is the law's stress of the state's contacts, summed pair
/// by pair here: Σ f_j ⊗ l, Σ kn (l_a n_a)², Σ fn and the contact count (a sign, a branch or
/// a normal gone wrong in the reading fails it).
#[test]
fn the_stress_reading_is_the_stress_of_the_laws_contacts() {
    let (s, phys) = sample();
    let mut e = CpuEngine::new(&shaken(&s), phys, 2).unwrap();
    // Springs and rebuilds behind the state read.
    e.advance(60, [-0.5 * s.cell.length[0], 0.0, 0.0]).unwrap();
    assert!(e.rebuilds() > 1, "{} builds", e.rebuilds());
    let at = e.state().unwrap();
    assert!(
        at.contacts.iter().any(|c| c.ft != [0.0; 3]),
        "springs carried"
    );
    let fresh = CpuEngine::new(&at, phys, 1).unwrap();
    let sums = fresh.all_sums(Want::Stress).unwrap();
    let law = phys.law;
    let (mut fb, mut stiffness, mut fn_sum, mut contacts) = ([[0.0; 3]; 3], [0.0; 3], 0.0, 0);
    for (k, &[i, j]) in fresh.pairs.iter().enumerate() {
        let (i, j) = (i as usize, j as usize);
        let (_, branch) = at.cell.branch(&at.pos[i], &at.pos[j]);
        let kin = crate::contact::PairKinematics {
            branch,
            dv: [0.0; 3],
            omega_i: [0.0; 3],
            omega_j: [0.0; 3],
            ri: at.radius[i],
            rj: at.radius[j],
        };
        // A zero-length step: the fresh engine's spring, rotated into the tangent plane again.
        let mut ft = fresh.spring_ft(k);
        let Some(f) = law.evaluate(&kin, 0.0, &mut ft) else {
            continue;
        };
        let d = crate::vec3::norm(branch);
        for a in 0..3 {
            for b in 0..3 {
                fb[a][b] += -f.force[a] * branch[b];
            }
            let overlap = kin.ri + kin.rj - d;
            stiffness[a] +=
                law.affine_stiffness(branch[a] * branch[a] / d, overlap, kin.ri, kin.rj);
        }
        fn_sum += law.normal_force(kin.ri, kin.rj, d);
        contacts += 1;
    }
    assert!(
        contacts > 1000 && sums.n_contacts == contacts,
        "{} contacts",
        sums.n_contacts
    );
    let scale = fb[0][0].abs() + fb[1][1].abs() + fb[2][2].abs();
    for a in 0..3 {
        for b in 0..3 {
            let got = sums.force_branch[a][b];
            assert!(
                (got - fb[a][b]).abs() < 1e-9 * scale,
                "({a}, {b}): {got} vs {}",
                fb[a][b]
            );
        }
        assert!((sums.stiffness[a] - stiffness[a]).abs() < 1e-9 * stiffness[a]);
    }
    assert!((sums.sum_normal_force - fn_sum).abs() < 1e-9 * fn_sum);
}

#[test]
fn each_contact_adds_a_unit_normal_and_the_stress_of_a_packing_at_rest_is_symmetric() {
    let (s, phys) = sample();
    for threads in [1, 2] {
        let e = CpuEngine::new(&s, phys, threads).unwrap();
        let sums = e.all_sums(Want::Full).unwrap();
        let n = sums.n_contacts as f64;
        let trace = sums.fabric[0][0] + sums.fabric[1][1] + sums.fabric[2][2];
        assert!(
            n > 1000.0 && (trace - n).abs() < 1e-9 * n,
            "Σ n·n = {trace}, {n} contacts"
        );
        let strong_weak: f64 = (0..3)
            .map(|a| sums.fabric_strong[a][a] + sums.fabric_weak[a][a])
            .sum();
        assert!(
            (strong_weak - n).abs() < 1e-9 * n,
            "strong + weak: {strong_weak}"
        );
        let f = sums.force_branch;
        let p = (f[0][0] + f[1][1] + f[2][2]) / 3.0;
        assert!(p > 0.0, "compressive");
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            assert!(
                (f[a][b] - f[b][a]).abs() < 1e-3 * p,
                "σ{a}{b} = σ{b}{a}: {f:?}"
            );
        }
        assert!(sums.stiffness.iter().all(|&k| k > 0.0));
    }
}

/// A stress or servo reading large enough to be taken on the team (the sample tiled to 8000
/// spheres) is the one-thread reading to the bit, on two and three threads, reading after
/// reading (so whichever thread computes a chunk's terms, and whenever).
#[test]
fn a_reading_taken_on_the_team_is_the_one_thread_reading() {
    let (s, phys) = sample();
    let s = crate::bench::tile(&shaken(&s), 2);
    let rate = [-0.5 * s.cell.length[0], 0.0, 0.0];
    let readings = |threads: usize| {
        let mut e = CpuEngine::new(&s, phys, threads).unwrap();
        assert!(e.springs.len() >= super::sums::TEAM_BLOCKS);
        let mut out = Vec::new();
        for k in 0..12 {
            e.advance(3, rate).unwrap();
            out.push(e.all_sums([Want::Stress, Want::Servo][k % 2]).unwrap());
        }
        out
    };
    let one = readings(1);
    for threads in [2, 3] {
        let other = readings(threads);
        assert!(
            one.iter().zip(&other).all(|(a, b)| same_bits(a, b)),
            "{threads} threads"
        );
    }
}

/// The force pass's chunks split the blocks into runs as even as whole blocks allow, on any
/// thread count: in the committed sample the pairs whose first particle is in the first half of
/// the particles are more than half the pairs, so chunks taken by first particle left the first
/// thread's share with more of the pass.
#[test]
fn the_force_chunks_split_the_blocks_evenly() {
    let (s, phys) = sample();
    let e = CpuEngine::new(&s, phys, 1).unwrap();
    let half = e.own_start[e.bodies.len() / 2] as f64 / e.pairs.len() as f64;
    assert!(half > 0.52, "the first half's share of the pairs: {half}");
    for threads in [1, 2, 3] {
        let e = CpuEngine::new(&s, phys, threads).unwrap();
        let bounds = &e.force_chunks;
        assert_eq!(bounds.len(), e.chunks() + 1);
        assert_eq!((bounds[0], bounds[e.chunks()]), (0, e.springs.len() as u32));
        let sizes: Vec<u32> = bounds.windows(2).map(|w| w[1] - w[0]).collect();
        let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        assert!(
            hi - lo <= 1,
            "{threads} threads: chunks of {sizes:?} blocks"
        );
    }
}
