//! The GPU's forces, springs and lists against the f64 CPU reference on the same state, within
//! the f32 arithmetic's error budget, and a compression run that agrees with the CPU's.

use super::*;

#[test]
fn gpu_finds_exactly_the_cpu_pairs() {
    let phys = physics(0.5);
    let mut cases = vec![
        lattice(10, 4.0e-3, (1.5e-3, 2.25e-3), 0.3, 1),
        // Three cells per axis at most, two along some: neighbouring cells must not be visited twice.
        lattice(3, 4.4e-3, (1.5e-3, 2.25e-3), 0.4, 2),
    ];
    cases.push(scattered_gas());
    for (c, s) in cases.iter().enumerate() {
        let Some(mut g) = gpu(s, phys) else { return };
        let want = brute_pairs(s, phys.skin);
        let got = g.pairs().unwrap();
        assert!(!want.is_empty());
        assert_eq!(
            got, want,
            "case {c}: GPU neighbour pairs differ from the f64 reference"
        );
        // The contacts the CPU engine reports after one step are the same set too.
        let mut cpu = CpuEngine::new(s, phys, 1).unwrap();
        cpu.advance(1, [0.0; 3]).unwrap();
        g.advance(1, [0.0; 3]).unwrap();
        let key = |st: State| st.contacts.iter().map(|c| (c.i, c.j)).collect::<Vec<_>>();
        assert_eq!(
            key(g.state().unwrap()),
            key(cpu.state().unwrap()),
            "case {c}: contacts"
        );
    }
}

// ---- The f32 arithmetic's error budget (the parity bars below are derived from it) ----
// In units of U, the unit roundoff of f32 (2^-24): a correctly rounded +, -, × errs by at most
// U relative. Vulkan (and WGSL) let a device round x/y within 2.5 ulp and inverseSqrt within 2 ulp,
// sqrt inherited from 1/inverseSqrt; an ulp is at most 2U, so a quotient errs by 5U and a root by
// 4U + 5U = 9U. Lavapipe rounds both correctly; NVIDIA's are approximate. Each budget below adds
// the errors of the operations of shaders/forces.wgsl on its path (the double-float geometry from
// exact fixed-point positions contributes ~2^-44: nothing at this scale).

/// f32 unit roundoff.
const U: f64 = 1.0 / 16777216.0;
const DIV: f64 = 5.0;
const SQRT: f64 = 9.0;
/// The branch length d = sqrt(d2.x): d2's dropped low part U/2, the root's own SQRT.
const D: f64 = 0.5 + SQRT;
/// The normal force kn·e/(R + d): e rounded once (1), R + d (R's rounding 1, d, the sum 1), the
/// quotient, the product with kn (1).
const FN: f64 = 1.0 + (1.0 + D + 1.0) + DIV + 1.0;
/// The normal n = x/d: x rounded once (1), d, the quotient.
const NORMAL: f64 = 1.0 + D + DIV;
/// A spring that sticks, relative to its magnitude: its f32 storage (1), the removal of its
/// normal part (dot 3, x 1, the difference 1), the rescaling sqrt(num/den) (num 5, den 6, the
/// quotient, the root halving them and adding its own, the product 1), the increment's sum (1).
const STICK: f64 = 1.0 + 5.0 + ((5.0 + 6.0 + DIV) / 2.0 + SQRT + 1.0) + 1.0;
/// A spring that slides, relative to μ·fn: its direction as a sticking one's, its magnitude
/// μ·fn·(1/|f|)·|f| (cap FN + 1, |f| from f·f 3/2 and the root, the quotient, the product 1).
const SLIDE: f64 = STICK + (FN + 1.0) + (1.5 + SQRT) + DIV + 1.0;
/// The spring increment kt·dt·vt relative to kt·dt·(|v_i| + |v_j| + r_i|ω_i| + r_j|ω_j| + |ε̇ s|):
/// the f32 velocities (1), their differences (1), ω × n (n, the cross 2), vt's normal part
/// (dot 3, the quotient), the products with kt·dt (2).
const INCREMENT: f64 = 1.0 + 1.0 + (NORMAL + 2.0) + (3.0 + DIV) + 2.0;

/// What the budget allows each quantity of one force pass to differ from the f64 reference by:
/// each particle's force and torque (per component) and each contact's spring after the pass,
/// and the net contact force (per component).
struct Budget {
    force: Vec<f64>,
    torque: Vec<f64>,
    spring: Vec<f64>,
    net: f64,
}

/// The budget of the force pass that took the state `s` (its positions and velocities) to the
/// springs `after` (the reference engine's contacts after the step, in order), at the strain
/// rate `rate`. Per contact c, with w_c the increment's velocity scale: the spring errs by
/// e_s ≤ SLIDE·U·(|ft_c| + w_c) + INCREMENT·U·w_c, the force by (FN + NORMAL + 1)·U·fn_c + e_s,
/// its torque cross(n, f_c)·r by (NORMAL + 2 + 1)·U·(|ft_c| + w_c) + e_s (n, the cross, the
/// radius). The gather sums m contacts in f32: γ_(m-1) ≤ (m - 1)·U of Σ|f_c|, the same on
/// every device (correctly rounded sums), which also bounds the net force: each slot is added to
/// one sphere and subtracted from the other, so only the gathers' rounding remains.
fn force_budget(s: &State, after: &[ContactHistory], phys: &Physics, rate: [f64; 3]) -> Budget {
    let n = s.len();
    let (mut mag, mut tmag, mut err, mut terr) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut m = vec![0usize; n];
    let mut spring = Vec::with_capacity(after.len());
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    for c in after {
        let (i, j) = (c.i as usize, c.j as usize);
        let (ds, dx) = s.cell.branch(&s.pos[i], &s.pos[j]);
        let (kn, kt) = phys.law.reference_stiffness(1.0);
        let fn_c = kn * (s.radius[i] + s.radius[j] - norm(dx)).max(0.0);
        let affine: [f64; 3] = std::array::from_fn(|k| rate[k] * ds[k]);
        let w_c = kt
            * phys.dt
            * (norm(s.vel[i])
                + norm(s.vel[j])
                + s.radius[i] * norm(s.omega[i])
                + s.radius[j] * norm(s.omega[j])
                + norm(affine));
        // The old spring is at most the new one plus the increment.
        let t_c = norm(c.ft) + w_c;
        let e_s = SLIDE * U * t_c + INCREMENT * U * w_c;
        spring.push(e_s);
        let e_f = (FN + NORMAL + 1.0) * U * fn_c + e_s;
        let e_t = (NORMAL + 2.0 + 1.0) * U * t_c + e_s;
        for (p, r) in [(i, s.radius[i]), (j, s.radius[j])] {
            m[p] += 1;
            mag[p] += fn_c + t_c;
            tmag[p] += r * t_c;
            err[p] += e_f;
            terr[p] += r * e_t;
        }
    }
    let sum_err = |p: usize, x: f64| m[p].saturating_sub(1) as f64 * U * x;
    Budget {
        force: (0..n).map(|p| err[p] + sum_err(p, mag[p])).collect(),
        torque: (0..n).map(|p| terr[p] + sum_err(p, tmag[p])).collect(),
        spring,
        net: (0..n).map(|p| sum_err(p, mag[p])).sum(),
    }
}

/// The largest ratio of |a - b| (per component) to its bound, with the index it is at.
fn worst_ratio(a: &[[f64; 3]], b: &[[f64; 3]], bound: &[f64]) -> (f64, usize) {
    let mut worst = (0.0, 0);
    for (p, ((x, y), &e)) in a.iter().zip(b).zip(bound).enumerate() {
        let r = (0..3).map(|k| (x[k] - y[k]).abs()).fold(0.0, f64::max) / e;
        if r > worst.0 {
            worst = (r, p);
        }
    }
    worst
}

#[test]
fn gpu_forces_match_cpu() {
    // One force pass on a dense state with springs, sliding ones included, against the f64
    // engine: every sphere's force and torque and every contact's spring within the f32 budget
    // above, which holds for any device Vulkan allows and still catches a law that is wrong by
    // a few per cent of one step's spring increment (kt 3 % short) or drops ω × n. The speeds
    // make the increment large enough for that (0.2 m/s, 200 rad/s: ~0.4 N on ~270 N forces).
    let phys = physics(0.5);
    let s = loaded_lattice(&phys, 0.2, 200.0, 11);
    assert!(s.contacts.len() > 500, "{} contacts", s.contacts.len());
    let Some(mut g) = gpu(&s, phys) else { return };
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    let rate = [-0.01, 0.004, 0.0];
    let (on_g, on_c) = one_step_of_each(&mut g, &mut cpu, rate);
    let b = force_budget(&s, &on_c.contacts, &phys, rate);
    let (rf, pf) = worst_ratio(&on_g.force, &on_c.force, &b.force);
    let (rt, pt) = worst_ratio(&on_g.torque, &on_c.torque, &b.torque);
    let (rs, ps) = worst_ratio(&on_g.springs(), &on_c.springs(), &b.spring);
    let net: [f64; 3] = std::array::from_fn(|k| on_g.force.iter().map(|f| f[k]).sum::<f64>());
    let rn = net.iter().map(|x| x.abs()).fold(0.0, f64::max) / b.net;
    println!(
        "of the f32 budget: force {rf:.3} (sphere {pf}), torque {rt:.3} (sphere {pt}), spring \
         {rs:.3} (contact {ps}), net force {rn:.2e}"
    );
    assert!(rf <= 1.0, "sphere {pf}: force error {rf:.2} of its budget");
    assert!(rt <= 1.0, "sphere {pt}: torque error {rt:.2} of its budget");
    assert!(
        rs <= 1.0,
        "contact {ps}: spring error {rs:.2} of its budget"
    );
    assert!(rn <= 1.0, "net force {net:?}: {rn:.2} of its budget");
    let (sg, sc) = (g.sums().unwrap(), cpu.sums().unwrap());
    // Touching is decided in double-float from exact positions (2^-44 of R²): the same set.
    assert_eq!(sg.n_contacts, sc.n_contacts);
    // Sliding is decided in f32 (|f|² against (μ fn)², within the budget SLIDE): a spring that
    // sits on the cap may go either way, ±1.
    assert!(
        sg.n_sliding.abs_diff(sc.n_sliding) <= 1,
        "sliding gpu {} cpu {}",
        sg.n_sliding,
        sc.n_sliding
    );
    assert!(
        sc.n_sliding > 50,
        "{} sliding: too few to test the cap",
        sc.n_sliding
    );
}

#[test]
fn gpu_history_survives_rebuild() {
    let phys = physics(0.5);
    let mut s = lattice(6, 4.0e-3, (1.8e-3, 2.2e-3), 0.2, 21);
    with_history(
        &mut s,
        phys.law.reference_stiffness(1.0).0,
        phys.law.friction,
        0.9,
        22,
    );
    let Some(mut g) = gpu(&s, phys) else { return };
    // The build at open carried every spring of the state over (to f32); both engines then
    // evaluate the state once with a zero-length step, which projects each spring into its tangent
    // plane and caps it, so compare with the CPU engine after its own open.
    let opened = g.state().unwrap().contacts;
    let reference = CpuEngine::new(&s, phys, 1)
        .unwrap()
        .state()
        .unwrap()
        .contacts;
    assert_eq!(opened.len(), reference.len());
    let open_err = opened
        .iter()
        .zip(&reference)
        .map(|(a, b)| {
            let m = b.ft.iter().map(|x| x.abs()).fold(0.0, f64::max);
            (0..3)
                .map(|k| (a.ft[k] - b.ft[k]).abs() / m)
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    println!("springs at open: worst deviation {open_err:.2e} of each spring's largest component");
    for (a, b) in opened.iter().zip(&reference) {
        assert_eq!((a.i, a.j), (b.i, b.j));
        // The f32 budget of a spring through one pass (`SLIDE`: storage, projection, cap), of
        // its magnitude: ~6e-6. (Lavapipe, which rounds its roots and quotients correctly,
        // measures 5.7e-8 of the largest component: the storage's half ulp.)
        let m = b.ft.iter().map(|x| x * x).sum::<f64>().sqrt();
        for k in 0..3 {
            assert!((a.ft[k] - b.ft[k]).abs() <= SLIDE * U * m, "{a:?} vs {b:?}");
        }
    }
    let before = g.rebuilds().unwrap();
    g.rebuild_now().unwrap();
    assert_eq!(g.rebuilds().unwrap(), before + 1);
    assert_eq!(
        g.state().unwrap().contacts,
        opened,
        "a rebuild changed the springs"
    );
    // Rebuilds the GPU decides itself, mid-run, keep the springs the CPU keeps.
    randomise_motion(&mut s, 0.3, 0.0, 23);
    let mut g = gpu(&s, phys).unwrap();
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    g.advance(300, [0.0; 3]).unwrap();
    cpu.advance(300, [0.0; 3]).unwrap();
    assert!(
        g.rebuilds().unwrap() >= 3,
        "{} rebuilds",
        g.rebuilds().unwrap()
    );
    assert_eq!(g.rebuilds().unwrap(), cpu.rebuilds());
    // Collisions at up to 0.3 m/s outrun a 20-step decision interval: the guards fire, the
    // schedule shortens the interval, and both engines replay at the same steps.
    let (rg, rc) = (g.counters().replays, cpu.counters().replays);
    assert_eq!(rg, rc, "replays gpu {rg} cpu {rc}");
    assert!(rc > 0 && rc <= 10, "{rc} replays");
    let (hg, hc) = (g.state().unwrap().contacts, cpu.state().unwrap().contacts);
    let key = |h: &[ContactHistory]| h.iter().map(|c| (c.i, c.j)).collect::<Vec<_>>();
    assert_eq!(key(&hg), key(&hc));
    // 300 steps of collisions at 0.3 m/s amplify f32 rounding: agreement to about 5e-4 of the
    // largest spring, where a lost history would be off by the whole spring.
    let scale = hc
        .iter()
        .map(|c| c.ft.iter().map(|x| x.abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    let worst = hg
        .iter()
        .zip(&hc)
        .flat_map(|(a, b)| (0..3).map(move |k| (a.ft[k] - b.ft[k]).abs()))
        .fold(0.0, f64::max);
    println!(
        "springs after 300 steps and {} rebuilds: worst deviation {:.2e} of the largest",
        cpu.rebuilds(),
        worst / scale
    );
    // Measured 4.8e-4 of the largest spring on lavapipe: 4.2× margin.
    assert!(
        worst <= 2e-3 * scale,
        "spring deviation {:.3e} of the largest",
        worst / scale
    );
}

#[test]
fn gpu_affine_deformation_keeps_every_increment() {
    // 1e5 steps of a strain increment 2e-7 per step (the paper's rate) on a few free spheres with
    // undamped peculiar velocities: the positions must follow the f64 map exactly, to the position
    // resolution, although each step's increments are far below f32 resolution of a position.
    let (s, phys, rate, steps) = free_spheres_under_the_paper_strain();
    let Some(mut g) = gpu(&s, phys) else { return };
    let mut cpu = CpuEngine::new(&s, phys, 1).unwrap();
    for _ in 0..steps / 1000 {
        g.advance(1000, rate).unwrap();
    }
    cpu.advance(steps, rate).unwrap();
    assert_eq!(g.cell(), cpu.cell());
    let (sg, sc) = (g.state().unwrap(), cpu.state().unwrap());
    let mut worst = 0.0f64;
    for p in 0..s.len() {
        let (ds, _) = sc.cell.branch(&sc.pos[p], &sg.pos[p]);
        let moved = Cell::min_image(sc.pos[p][0] - s.pos[p][0]) * sc.cell.length[0];
        assert!(moved.abs() > 0.0 || s.vel[p][0] == 0.0);
        for k in 0..3 {
            worst = worst.max((ds[k] * sc.cell.length[k]).abs());
        }
    }
    let resolution = sc.cell.length[0] / 4294967296.0;
    println!("largest deviation from the f64 map after {steps} steps: {worst:.2e} m (hi-word unit {resolution:.1e} m)");
    // Measured 2.6e-12 m, a sixth of the hi-word unit: half the unit is a 3.1× margin.
    assert!(worst <= resolution / 2.0, "deviation {worst:.3e} m");
}

#[test]
fn gpu_compression_run_agrees_with_cpu() {
    let phys = physics(0.5);
    let mut s = lattice(10, 4.0e-3, (1.75e-3, 2.2e-3), 0.2, 51);
    randomise_motion(&mut s, 0.01, 0.0, 52);
    let l = s.cell.length[0];
    // 2000 steps shortening every axis by 3 %.
    let rate = [-0.03 * l / 2.0e-3; 3];
    let Some(mut g) = gpu(&s, phys) else { return };
    let mut cpu = CpuEngine::new(&s, phys, 0).unwrap();
    let t = std::time::Instant::now();
    let sg = run_sums(&mut g, 200, rate);
    let tg = t.elapsed();
    let t = std::time::Instant::now();
    let sc = run_sums(&mut cpu, 200, rate);
    let tc = t.elapsed();
    let (a, b) = (sg.last().unwrap(), sc.last().unwrap());
    println!(
        "after 2000 steps: contacts {} / {}, stress trace {:.4e} / {:.4e}, KE {:.4e} / {:.4e} (GPU / CPU; {:.1?} / {:.1?})",
        a.n_contacts,
        b.n_contacts,
        stress_trace(a),
        stress_trace(b),
        a.kinetic_energy,
        b.kinetic_energy,
        tg,
        tc
    );
    assert!(
        b.n_contacts > 1500,
        "{} contacts: not dense enough",
        b.n_contacts
    );
    let fab = (0..3)
        .map(|k| rel(a.fabric[k][k], b.fabric[k][k]))
        .fold(0.0, f64::max);
    let stiff = (0..3)
        .map(|k| rel(a.stiffness[k], b.stiffness[k]))
        .fold(0.0, f64::max);
    println!(
        "relative differences: contacts {:.2e}, stress trace {:.2e}, KE {:.2e}, elastic {:.2e}, fabric {fab:.2e}, stiffness {stiff:.2e}",
        rel(a.n_contacts as f64, b.n_contacts as f64),
        rel(stress_trace(a), stress_trace(b)),
        rel(a.kinetic_energy, b.kinetic_energy),
        rel(a.elastic_energy, b.elastic_energy)
    );
    // Measured on lavapipe after 2000 steps (f32 trajectories drift from f64): contacts 1.0e-3
    // (2 of 1954), stress trace 9.6e-4, KE 2.7e-3, elastic energy 2.0e-3, fabric 4.5e-3, stiffness
    // 5.2e-3 (worst axis); each bar below is 4–5× its measured value.
    assert!(rel(a.n_contacts as f64, b.n_contacts as f64) < 5e-3);
    assert!(rel(stress_trace(a), stress_trace(b)) < 4e-3);
    assert!(rel(a.kinetic_energy, b.kinetic_energy) < 1.2e-2);
    assert!(rel(a.elastic_energy, b.elastic_energy) < 8e-3);
    assert!(fab < 2e-2, "fabric {fab:.3e}");
    assert!(stiff < 2.5e-2, "stiffness {stiff:.3e}");
    // A budget, not a measurement: 1 KiB a sphere (README: 751–756 bytes on lavapipe at 8000+).
    assert!(
        g.bytes_per_particle() <= 1024.0,
        "{} bytes per sphere",
        g.bytes_per_particle()
    );
}
