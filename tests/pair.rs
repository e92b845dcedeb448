//! The hard parts of the contact law, on a ring of four touching spheres: tangential springs that
//! store energy, spin that loads them through the ω × n term, and branch vectors that turn so that
//! the springs must be rotated into the new tangent plane. Without damping and below the Coulomb
//! cap the ring is a conservative system: its energy (translation, rotation, normal and
//! tangential springs) must hold to the integrator's accuracy.

mod common;
use common::{assert_ring_sticks_and_keeps_energy, cpu, energy_readings, physics, ring, state};
use triax::engine::Engine;

const R: f64 = 2.0e-3;

#[test]
fn a_sticking_spinning_ring_conserves_energy_through_its_tangential_springs() {
    let s = ring(R, 2.0e-7, 2.0e-3, 2.0);
    let r = energy_readings(&mut cpu(&s, physics(0.5, 0.0, 2.0e-8)), 400);
    // Measured: the largest change is 4.9e-3 of the kinetic energy (leapfrog at 2e-8 s); the bar
    // is twice that.
    assert_ring_sticks_and_keeps_energy(&r);
}

#[test]
fn spin_alone_loads_the_spring_through_omega_cross_n_and_is_braked() {
    // Sphere 0 spins about z against sphere 1 at rest along x: the relative surface velocity at
    // the contact is −r ω × n = −r ω ŷ, so after one step the spring on 0 is exactly kt dt (−r ω ŷ)
    // and its torque r n × ft slows the spin by the closed form.
    let (w, delta, dt) = (10.0, 1.0e-6, 1.0e-7);
    let d = 2.0 * R - delta;
    let mut s = state(
        0.05,
        &[[0.02, 0.02, 0.02], [0.02 + d, 0.02, 0.02]],
        &[[0.0; 3]; 2],
        &[R; 2],
    );
    s.omega[0] = [0.0, 0.0, w];
    let phys = physics(0.5, 0.0, dt);
    let mut e = cpu(&s, phys);
    e.advance(1, [0.0; 3]).unwrap();
    let after = e.state().unwrap();
    let ft = after
        .contacts
        .iter()
        .find(|c| (c.i, c.j) == (0, 1))
        .expect("one contact")
        .ft;
    let kt = phys.law.reference_stiffness(R).1;
    let expect = -kt * dt * R * w;
    // The spring's torque r n × ft = r kt dt r ω (−ẑ) on each sphere, over one step: the spin
    // drops by kt dt² r² ω / I on sphere 0 and sphere 1 turns the other way by as much (a gear).
    let dw = kt * dt * dt * R * R * w / phys.body(R).inertia;
    let (dw0, w1) = (w - after.omega[0][2], after.omega[1][2]);
    eprintln!(
        "ft y {:.2e} off, x {:.2e}; spin drop {:.2e} and {:.2e} off the closed form {dw:.4e} rad/s",
        (ft[1] - expect).abs() / expect.abs(),
        ft[0].abs() / expect.abs(),
        dw0 / dw - 1.0,
        -w1 / dw - 1.0
    );
    // Measured exactly 0: the bar is a few hundred ulp of the product kt dt r ω.
    assert!(
        (ft[1] - expect).abs() < 1e-13 * expect.abs(),
        "ft {ft:?}, expected y {expect:e}"
    );
    assert!(
        ft[0].abs() < 1e-13 * expect.abs() && ft[2] == 0.0,
        "ft {ft:?}"
    );
    // Measured 3.7e-14 and 0 off: the drop is read as a difference of spins near 10 rad/s, where
    // one ulp is 6e-13 of it, so the bar on sphere 0 is 3 ulp; sphere 1 starts at rest (a few ulp).
    assert!(
        (dw0 / dw - 1.0).abs() < 2e-12,
        "the spring must brake the spin by {dw:e}: ω {:?}",
        after.omega[0]
    );
    assert!(
        (-w1 / dw - 1.0).abs() < 1e-13,
        "and turn the other sphere the other way by as much: ω {:?}",
        after.omega[1]
    );
}
