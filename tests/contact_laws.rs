//! The contact laws other than the paper's on the engines: a Hertzian head-on impact against its
//! analytic contact time, the restitution dashpot against the restitution it is calibrated to, a
//! frictional spinning ring with Mindlin's springs that must keep its energy, and (with the GPU
//! feature) the GPU engine against the CPU's with Hertz–Mindlin and the dashpot.

mod common;
use common::{
    assert_holds, assert_ring_sticks_and_keeps_energy, cpu, energy_readings, physics, ring, state,
};
use triax::config::MaterialConfig;
use triax::contact::damping::DampingModel;
use triax::contact::normal::NormalModel;
use triax::contact::tangential::TangentialModel;
use triax::contact::ContactLaw;
use triax::engine::{Engine, Physics, State};
use triax::vec3::norm;

const R: f64 = 2.0e-3;
const DENSITY: f64 = 2650.0;
/// Glass.
const YOUNG: f64 = 7.0e10;
const POISSON: f64 = 0.25;

/// Hertz–Mindlin of glass at friction μ, with the restitution dashpot where `restitution` says.
fn hertz_mindlin(friction: f64, restitution: Option<f64>) -> ContactLaw {
    let m = MaterialConfig {
        normal: NormalModel::Hertz,
        tangential: TangentialModel::Mindlin,
        young_modulus: Some(YOUNG),
        poisson_ratio: Some(POISSON),
        contact_damping: restitution.map_or(DampingModel::None, |_| DampingModel::Restitution),
        restitution,
        density: DENSITY,
        ..MaterialConfig::default()
    };
    ContactLaw::new(&m, friction).expect("a valid law")
}

/// The physics of `law` without body damping at time step `dt`.
fn with_law(law: ContactLaw, dt: f64) -> Physics {
    Physics {
        law,
        density: DENSITY,
        ..physics(law.friction, 0.0, dt)
    }
}

/// Two spheres of radius `R` a hair apart along x, closing head-on at relative speed `v`.
fn head_on(v: f64) -> State {
    let (l, gap) = (0.05, 1e-7);
    let x0 = 0.5 * l - R - 0.5 * gap;
    state(
        l,
        &[
            [x0, 0.5 * l, 0.5 * l],
            [x0 + 2.0 * R + gap, 0.5 * l, 0.5 * l],
        ],
        &[[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]],
        &[R; 2],
    )
}

/// The head-on impact at relative speed `v` with `law`, a step of `dt`: the contact's duration
/// (s) and the restitution (the relative speed after over before).
fn impact(law: ContactLaw, v: f64, dt: f64) -> (f64, f64) {
    let mut e = cpu(&head_on(v), with_law(law, dt));
    let (mut steps, mut began) = (0u64, None);
    loop {
        e.advance(1, [0.0; 3]).unwrap();
        steps += 1;
        let touching = e.sums().unwrap().n_contacts > 0;
        match (began, touching) {
            (None, true) => began = Some(steps),
            (Some(b), false) => {
                let s = e.state().unwrap();
                let after = s.vel[1][0] - s.vel[0][0];
                return ((steps - b) as f64 * dt, after / v);
            }
            _ => {}
        }
        assert!(steps < 1_000_000, "the spheres never parted");
    }
}

/// Hertz's contact time of two spheres of radius `R` at relative speed `v`:
/// t = 2.87 (m*²/(R* E*² v))^(1/5) (Johnson, Contact Mechanics §11.4).
fn hertz_contact_time(v: f64) -> f64 {
    let m = DENSITY * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let (m_star, r_star) = (0.5 * m, 0.5 * R);
    let e_star = YOUNG / (2.0 * (1.0 - POISSON * POISSON));
    2.87 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2)
}

/// A head-on Hertzian impact at `v` (m/s), its dashpot calibrated to `restitution` (None: none),
/// at a step of 1/2000 of the analytic contact time: (contact time, analytic contact time (s),
/// restitution).
fn hertz_impact(v: f64, restitution: Option<f64>) -> (f64, f64, f64) {
    let t = hertz_contact_time(v);
    let (time, e) = impact(hertz_mindlin(0.5, restitution), v, t / 2000.0);
    (time, t, e)
}

/// Assert `got` within the fraction `bar` of `want`, printing both and the relative error.
fn assert_relative(what: &str, got: f64, want: f64, bar: f64) {
    let off = got / want - 1.0;
    eprintln!("{what}: {got:.6e}, expected {want:.6e} ({off:+.2e})");
    assert!(
        off.abs() < bar,
        "{what}: {got:e}, expected {want:e} within {bar:e}"
    );
}

#[test]
fn a_hertzian_head_on_impact_lasts_the_analytic_contact_time_and_is_elastic() {
    for v in [0.1, 1.0] {
        let (time, t, e) = hertz_impact(v, None);
        assert_relative(&format!("v {v} m/s: contact time (s)"), time, t, 1e-2);
        // An elastic impact gives all its speed back.
        assert_relative(&format!("v {v} m/s: restitution"), e, 1.0, 1e-3);
    }
}

#[test]
fn the_restitution_dashpot_gives_its_restitution_at_any_speed() {
    for want in [0.3, 0.7] {
        for v in [0.1, 1.0] {
            let (_, _, e) = hertz_impact(v, Some(want));
            assert_relative(&format!("v {v} m/s: restitution"), e, want, 1e-2);
        }
    }
    // And on the paper's linear spring: the damped oscillator's closed form.
    let m = MaterialConfig {
        contact_damping: DampingModel::Restitution,
        restitution: Some(0.5),
        ..MaterialConfig::default()
    };
    let law = ContactLaw::new(&m, 0.5).unwrap();
    let (_, e) = impact(law, 0.1, 1e-7);
    assert_relative("linear: restitution", e, 0.5, 1e-2);
}

#[test]
fn a_sticking_spinning_ring_with_mindlin_springs_keeps_its_energy() {
    let mut e = cpu(
        &ring(R, 2.0e-7, 2.0e-3, 2.0),
        with_law(hertz_mindlin(0.5, None), 2.0e-8),
    );
    let r = energy_readings(&mut e, 400);
    let (drift, kinetic0) = assert_ring_sticks_and_keeps_energy(&r);
    let spring = e
        .state()
        .unwrap()
        .contacts
        .iter()
        .map(|c| norm(c.ft))
        .fold(0.0, f64::max);
    eprintln!(
        "{:.2e} of the kinetic energy; a spring at the end {spring:e} N",
        drift / kinetic0
    );
    assert!(spring > 0.0, "the springs must be loaded");
}

#[test]
fn a_hertz_config_without_its_elastic_constants_is_refused_by_name() {
    let m = MaterialConfig {
        normal: NormalModel::Hertz,
        young_modulus: Some(YOUNG),
        ..MaterialConfig::default()
    };
    let e = format!("{:#}", ContactLaw::new(&m, 0.5).unwrap_err());
    assert_holds(&e, &["material.normal", "material.poisson_ratio"]);
}

/// The GPU engine against the CPU's with Hertz–Mindlin and the restitution dashpot.
#[cfg(feature = "gpu")]
mod gpu {
    use super::*;
    use common::one_step_of_each;
    use triax::engine::cpu::CpuEngine;
    use triax::engine::gpu::GpuEngine;
    use triax::engine::Sums;
    use triax::sample::SplitMix64;

    /// Hertz–Mindlin of a soft solid (E = 1 GPa: stiffnesses near the paper's kn at these
    /// overlaps, so that its 1 µs step is stable), dashpot e = 0.5, at μ = 0.5.
    fn soft() -> Physics {
        let m = MaterialConfig {
            normal: NormalModel::Hertz,
            tangential: TangentialModel::Mindlin,
            young_modulus: Some(1e9),
            poisson_ratio: Some(POISSON),
            contact_damping: DampingModel::Restitution,
            restitution: Some(0.5),
            density: DENSITY,
            ..MaterialConfig::default()
        };
        Physics {
            damping: 0.05,
            skin: 1.5e-4,
            ..with_law(ContactLaw::new(&m, 0.5).unwrap(), 1e-6)
        }
    }

    /// The GPU engine on TRIAX_ADAPTER (default llvmpipe), or None with the reason printed where
    /// there is none (under CI, which installs lavapipe, a missing adapter fails).
    fn open(s: &State, phys: Physics) -> Option<GpuEngine> {
        let name = std::env::var("TRIAX_ADAPTER").unwrap_or_else(|_| "llvmpipe".into());
        match GpuEngine::new(s, phys, Some(&name)) {
            Ok(g) => Some(g),
            Err(e) if std::env::var_os("CI").is_none() => {
                eprintln!("skipping GPU test: {e:#}");
                None
            }
            Err(e) => panic!("CI must provide a GPU adapter: {e:#}"),
        }
    }

    /// `side`³ spheres of radius 1.75–2.2 mm on a jittered cubic lattice 4 mm apart, moving
    /// at up to `v` and spinning at up to `w`.
    fn lattice(side: usize, v: f64, w: f64, seed: u64) -> State {
        let mut rng = SplitMix64::new(seed);
        let mut u = move || rng.next_f64() - 0.5;
        let l = side as f64 * 4.0e-3;
        let n = side.pow(3);
        let x: Vec<[f64; 3]> = (0..n)
            .map(|p| [p / (side * side), (p / side) % side, p % side])
            .map(|g| g.map(|g| (g as f64 + 0.5) * 4.0e-3))
            .collect();
        let x: Vec<[f64; 3]> = x.iter().map(|p| p.map(|c| c + 0.8e-3 * u())).collect();
        let vel: Vec<[f64; 3]> = (0..n)
            .map(|_| [0.0; 3].map(|_: f64| 2.0 * v * u()))
            .collect();
        let r: Vec<f64> = (0..n).map(|_| 1.975e-3 + 0.45e-3 * u()).collect();
        let mut s = state(l, &x, &vel, &r);
        s.omega = (0..n)
            .map(|_| [0.0; 3].map(|_: f64| 2.0 * w * u()))
            .collect();
        s
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    fn trace(s: &Sums) -> f64 {
        (0..3).map(|a| s.force_branch[a][a]).sum()
    }

    #[test]
    fn gpu_hertz_mindlin_forces_match_the_cpu() {
        // One step from a dense lattice in motion, springs loaded (many to the cap) by 20 steps
        // on the CPU.
        let phys = soft();
        let mut s = lattice(8, 0.5, 500.0, 3);
        let mut c = CpuEngine::new(&s, phys, 1).unwrap();
        c.advance(20, [0.0; 3]).unwrap();
        s = c.state().unwrap();
        assert!(s.contacts.len() > 300, "{} contacts", s.contacts.len());
        let Some(mut g) = open(&s, phys) else { return };
        let mut c = CpuEngine::new(&s, phys, 1).unwrap();
        let (on_g, on_c) = one_step_of_each(&mut g, &mut c, [-0.01, 0.004, 0.0]);
        // Each sphere's error relative to the largest force (torque) of the sample.
        let worst = |a: &[[f64; 3]], b: &[[f64; 3]]| {
            let scale = b.iter().map(|v| norm(*v)).fold(0.0, f64::max);
            let err = a
                .iter()
                .zip(b)
                .map(|(x, y)| norm([x[0] - y[0], x[1] - y[1], x[2] - y[2]]))
                .fold(0.0, f64::max);
            err / scale
        };
        let (ef, et, es) = (
            worst(&on_g.force, &on_c.force),
            worst(&on_g.torque, &on_c.torque),
            worst(&on_g.springs(), &on_c.springs()),
        );
        let (sg, sc) = (g.sums().unwrap(), c.sums().unwrap());
        let (estiff, eenergy) = (
            (0..3)
                .map(|a| rel(sg.stiffness[a], sc.stiffness[a]))
                .fold(0.0, f64::max),
            rel(sg.elastic_energy, sc.elastic_energy),
        );
        println!(
            "GPU − CPU, of the largest: force {ef:.2e}, torque {et:.2e}, spring {es:.2e}; relative: stiffness {estiff:.2e}, elastic energy {eenergy:.2e}; sliding {} / {}",
            sg.n_sliding, sc.n_sliding
        );
        // Measured on lavapipe: force 2.0e-7, torque 3.3e-7, spring 2.0e-7, stiffness 3.5e-8,
        // elastic energy 3.9e-8 (f32 rounding); each bar 5× that. A sub-model wrong on one side
        // by a part in 1e5 (a constant's f32 rounding is 6e-8) fails them.
        assert!(ef < 1e-6, "force {ef:e}");
        assert!(et < 1.6e-6, "torque {et:e}");
        assert!(es < 1e-6, "spring {es:e}");
        assert!(estiff < 1.8e-7, "stiffness {estiff:e}");
        assert!(eenergy < 2e-7, "elastic energy {eenergy:e}");
        assert_eq!(sg.n_contacts, sc.n_contacts);
        assert!(sg.n_sliding.abs_diff(sc.n_sliding) <= 1);
        assert!(
            sc.n_sliding > 20,
            "{} sliding: too few to test the cap",
            sc.n_sliding
        );
    }

    #[test]
    fn gpu_hertz_mindlin_compression_agrees_with_the_cpu() {
        let phys = soft();
        let s = lattice(8, 0.01, 0.0, 5);
        let l = s.cell.length[0];
        // 2000 steps shortening every axis by 3 %.
        let rate = [-0.03 * l / 2.0e-3; 3];
        let Some(mut g) = open(&s, phys) else { return };
        let mut c = CpuEngine::new(&s, phys, 0).unwrap();
        let run = |e: &mut dyn Engine| {
            for _ in 0..200 {
                e.advance(10, rate).unwrap();
            }
            e.sums().unwrap()
        };
        let (a, b) = (run(&mut g), run(&mut c));
        let stiff = (0..3)
            .map(|k| rel(a.stiffness[k], b.stiffness[k]))
            .fold(0.0, f64::max);
        let d = [
            rel(a.n_contacts as f64, b.n_contacts as f64),
            rel(trace(&a), trace(&b)),
            rel(a.kinetic_energy, b.kinetic_energy),
            rel(a.elastic_energy, b.elastic_energy),
            stiff,
        ];
        println!(
            "after 2000 steps: contacts {} / {}; relative differences: contacts {:.2e}, stress trace {:.2e}, KE {:.2e}, elastic {:.2e}, stiffness {:.2e}",
            a.n_contacts, b.n_contacts, d[0], d[1], d[2], d[3], d[4]
        );
        assert!(
            b.n_contacts > 800,
            "{} contacts: not dense enough",
            b.n_contacts
        );
        // Measured on lavapipe: contacts the same (a bar of one contact in 1173), stress trace
        // 6.1e-7, KE 7.8e-6, elastic energy 1.1e-6, stiffness 3.1e-6; each bar 5× that.
        let bars = [1e-3, 3e-6, 4e-5, 5.5e-6, 1.5e-5];
        for (k, (d, bar)) in d.iter().zip(bars).enumerate() {
            assert!(d < &bar, "difference {k}: {d:e} above {bar:e}");
        }
    }
}
