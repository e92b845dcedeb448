//! A GPU run's work: bit-identical reruns, kernel timestamps that leave it exact, at most four
//! dispatches a step, readbacks that skip only what is not wanted, and the (ignored) benchmark.

use super::*;
use triax::engine::Network;

/// Two GPU engines opened on one moving packing (512 spheres of a jittered lattice at up to
/// 0.05 m/s and 10 rad/s), for runs that must agree bit for bit; None without a test adapter.
fn two_engines() -> Option<(GpuEngine, GpuEngine)> {
    let phys = physics(0.5);
    let mut s = lattice(8, 4.0e-3, (1.6e-3, 2.2e-3), 0.2, 41);
    randomise_motion(&mut s, 0.05, 10.0, 42);
    let a = gpu(&s, phys)?;
    Some((a, gpu(&s, phys).unwrap()))
}

#[test]
fn gpu_runs_are_bit_identical() {
    let rate = [-0.3, -0.3, -0.3];
    let Some((mut a, mut b)) = two_engines() else {
        return;
    };
    let (ra, rb) = (run_sums(&mut a, 20, rate), run_sums(&mut b, 20, rate));
    assert!(ra.last().unwrap().n_contacts > 0);
    assert_eq!(ra, rb);
    assert_eq!(a.state().unwrap(), b.state().unwrap());
    assert_eq!(a.forces().unwrap(), b.forces().unwrap());
}

#[test]
fn gpu_kernel_timestamps_leave_the_run_exact() {
    // Timing every kernel (`time_kernels`, TRIAX_GPU_TIMESTAMPS=1) writes timestamps between the
    // dispatches and nothing else: the run is bit for bit the untimed one, every phase of a step
    // gets time, and the phases' GPU time fits in the wall time the steps took.
    let rate = [-0.3, -0.3, -0.3];
    let Some((mut a, mut b)) = two_engines() else {
        return;
    };
    if !b.time_kernels() {
        eprintln!("skipping: the test adapter has no timestamp queries inside passes");
        return;
    }
    let before = Engine::phase_times(&b).unwrap();
    let t = std::time::Instant::now();
    let rb = run_sums(&mut b, 20, rate);
    let after = Engine::phase_times(&b).unwrap();
    let wall = t.elapsed().as_secs_f64();
    assert_eq!(run_sums(&mut a, 20, rate), rb);
    assert_eq!(a.state().unwrap(), b.state().unwrap());
    let d = after.since(before);
    println!("GPU time of 200 steps: {d:?}, wall {wall:.3} s");
    // Steps submitted: the 200, and those replayed after a guard fired (this start is violent).
    assert!(d.steps >= 200, "{d:?}");
    assert!(
        d.force > 0.0 && d.particle > 0.0 && d.sums > 0.0 && d.rebuild > 0.0,
        "{d:?}"
    );
    assert!(
        d.force + d.particle + d.sums + d.rebuild <= wall,
        "{d:?} in {wall} s"
    );
}

#[test]
fn gpu_steady_shear_records_at_most_four_dispatches_a_step() {
    // The dispatch economy (issue bar: ≤ 4 per step over 2000 steps of a CTC-like bench): the
    // rebuild chain only on decision steps, forces and integrate on every step.
    let sample = common::sample1000();
    let cfg = triax::config::Config::default();
    let phys = triax::protocol::physics(&cfg, cfg.material.friction);
    let Some(name) = test_adapter() else { return };
    let spec = triax::engine::EngineSpec {
        backend: triax::engine::Backend::Gpu,
        threads: 0,
        adapter: Some(name),
        gpu_precision: precision(),
    };
    let r = triax::bench::run(&spec, &sample.state, phys, 2e-7, 200, 2000, 1).unwrap();
    eprintln!(
        "{:.2} dispatches/step, {} replays, {:.0} steps/s",
        r.dispatches_per_step, r.list_replays, r.steps_per_second
    );
    assert!(r.dispatches_per_step <= 4.0, "{}", r.dispatches_per_step);
    assert_eq!(r.list_replays, 0);
    // Two systems in one engine share every dispatch: the same count per step as one.
    let two = triax::bench::run(&spec, &sample.state, phys, 2e-7, 200, 2000, 2).unwrap();
    assert_eq!(two.systems_in_engine, 2);
    assert_eq!(two.dispatches_per_step, r.dispatches_per_step);
    assert_eq!(two.submits_per_step, r.submits_per_step);
}

/// 512 spheres of a jittered lattice, in motion, on the test adapter (None without one), 30 steps
/// in: past the start's guards.
fn moving_lattice_past_its_guards() -> Option<GpuEngine> {
    let mut s = lattice(8, 3.0e-3, (1.45e-3, 1.55e-3), 0.2, 7);
    randomise_motion(&mut s, 1e-3, 1.0, 3);
    let mut g = gpu(&s, physics(0.5))?;
    g.advance(30, [0.0; 3]).unwrap();
    Some(g)
}

#[test]
fn gpu_servo_readbacks_skip_only_the_split_fabric() {
    // A servo reading (`Want::Servo`) reduces everything the servo and the stop criteria
    // use, bit for bit as a full reading of the same state does, leaves the strong/weak fabric
    // NaN (the buffer still holds an older full one), and costs two dispatches fewer.
    let Some(mut g) = moving_lattice_past_its_guards() else {
        return;
    };
    let d0 = g.counters().dispatches;
    g.request_sums(Want::Full).unwrap();
    let d1 = g.counters().dispatches;
    g.request_sums(Want::Servo).unwrap();
    let d2 = g.counters().dispatches;
    let (full, _) = g.take_sums().unwrap();
    let (servo, _) = g.take_sums().unwrap();
    assert_eq!(
        d1 - d0,
        d2 - d1 + 2,
        "the split fabric's two dispatches are left out"
    );
    assert!(full.n_contacts > 0 && full.fabric_strong[0][0].is_finite());
    assert!(servo.fabric_strong.iter().flatten().all(|x| x.is_nan()));
    assert!(servo.fabric_weak.iter().flatten().all(|x| x.is_nan()));
    let mut same = servo.clone();
    same.fabric_strong = full.fabric_strong;
    same.fabric_weak = full.fabric_weak;
    assert_eq!(same, full);
}

#[test]
fn gpu_row_network_is_one_copy_behind_the_rows_own_readback() {
    // A series row's micromechanics (`Engine::network`), taken right behind the row's full
    // readback: no reduction of its own (that readback's status blocks are current), one submit,
    // and only the 80-B bodies, the list's n + 1 offsets and its 16-B pair records; the same
    // network as the full state's. After more steps it reads a fresh status first. Past the
    // start's guards: the row's steps replay nothing.
    let Some(mut g) = moving_lattice_past_its_guards() else {
        return;
    };
    g.sums().unwrap();
    g.advance(10, [0.0; 3]).unwrap();
    g.request_sums(Want::Full).unwrap();
    let c0 = g.counters();
    let net = g.network().unwrap();
    let c1 = g.counters();
    assert_eq!(c1.replays, c0.replays);
    let listed = g.pairs().unwrap().len() as u64;
    assert_eq!(c1.dispatches, c0.dispatches, "no reduction of its own");
    let n = g.state().unwrap().len() as u64;
    assert_eq!(c1.submits - c0.submits, 1, "one copy");
    assert_eq!(
        c1.readback_bytes - c0.readback_bytes,
        80 * n + 4 * (n + 1) + 16 * listed
    );
    assert!(!net.contacts.is_empty());
    assert_eq!(net, Network::from(g.state().unwrap()));
    let (row, _) = g.take_sums().unwrap();
    assert!(row.n_contacts > 0, "the row's reading stays queued");
    g.advance(5, [0.0; 3]).unwrap();
    let d0 = g.counters().dispatches;
    let later = g.network().unwrap();
    assert!(
        g.counters().dispatches > d0,
        "a fresh status after the steps"
    );
    assert_ne!(later.pos, net.pos);
    assert_eq!(later, Network::from(g.state().unwrap()));
}

/// Throughput on a dense 8000-sphere packing, next to the CPU engine on the same state:
/// `cargo test --release --test gpu -- --ignored --nocapture gpu_benchmark`.
#[test]
#[ignore]
fn gpu_benchmark() {
    let phys = physics(0.5);
    let mut s = lattice(20, 4.0e-3, (1.9e-3, 2.2e-3), 0.2, 71);
    randomise_motion(&mut s, 0.01, 0.0, 72);
    let Some(mut g) = gpu(&s, phys) else { return };
    let mut cpu = CpuEngine::new(&s, phys, 0).unwrap();
    let rate = [-0.5, -0.5, -0.5];
    let intervals = 50;
    let n = s.len() as f64 * 10.0 * intervals as f64;
    run_sums(&mut g, 2, rate);
    let t = std::time::Instant::now();
    let last = run_sums(&mut g, intervals, rate).pop().unwrap();
    let gps = n / t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    run_sums(&mut cpu, intervals, rate);
    let cps = n / t.elapsed().as_secs_f64();
    println!(
        "{} spheres, {} contacts: GPU {:.3e} particle-steps/s on {}, CPU {:.3e} particle-steps/s with {} \
         threads; GPU memory {:.0} bytes per sphere",
        s.len(),
        last.n_contacts,
        gps,
        g.info().device,
        cps,
        cpu.info().threads,
        g.bytes_per_particle()
    );
}
