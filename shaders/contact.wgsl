// The contact law's sub-models, one function each, twins of src/contact/'s: the kernels
// (forces.wgsl's pair law, reduce.wgsl's sums) call them, and `ContactLaw` on the host fills
// the uniform's constants (`Normal::gpu`, `Tangential::gpu`, `Damping::gpu`, `Rolling::gpu`);
// the model codes are the pipelines' `override`s (shaders/common.wgsl).
// δ is the overlap (m), r* = ri rj/(ri + rj) (m). A code the host does not write never occurs;
// each function's last branch is the paper's model, so that its arithmetic is the one it was.

// Twin of `normal::Normal::force` (src/contact/normal.rs): kn δ (linear, code 0),
// (4/3) E* √(r* δ) δ (Hertz, code 1; normal_k = (4/3) E*).
fn normal_force(overlap: f32, r_star: f32) -> f32 {
    if NORMAL_MODEL == 1u {
        return P.normal_k * sqrt(r_star * max(overlap, 0.0)) * overlap;
    }
    return P.normal_k * overlap;
}

// Twin of `normal::Normal::stiffness`: dfn/dδ, kn (linear), 2 E* a = 1.5 normal_k √(r* δ) (Hertz).
fn normal_stiffness(overlap: f32, r_star: f32) -> f32 {
    if NORMAL_MODEL == 1u {
        return 1.5 * P.normal_k * sqrt(r_star * max(overlap, 0.0));
    }
    return P.normal_k;
}

// Twin of `normal::Normal::energy`: ½ kn δ² (linear), (2/5) fn δ (Hertz).
fn normal_energy(overlap: f32, r_star: f32) -> f32 {
    if NORMAL_MODEL == 1u {
        return 0.4 * normal_force(overlap, r_star) * overlap;
    }
    return 0.5 * P.normal_k * overlap * overlap;
}

// Twin of `tangential::Tangential::stiffness` (src/contact/tangential.rs): kt (linear, code 0),
// 8 G* √(r* δ) (Mindlin, code 1; tangential_k = 8 G*).
fn tangential_stiffness(overlap: f32, r_star: f32) -> f32 {
    if TANGENTIAL_MODEL == 1u {
        return P.tangential_k * sqrt(r_star * max(overlap, 0.0));
    }
    return P.tangential_k;
}

// Twin of `damping::Damping::normal_force` (src/contact/damping.rs): the elastic fn alone (no
// dashpot, code 0), fn + α √(m* fn/δ) dδ/dt (restitution, code 1; damping_k = α √(ρ 4π/3), so
// that m* is the radii's r_i³ r_j³/(r_i³ + r_j³) times ρ 4π/3).
fn damping_normal_force(fn_el: f32, overlap: f32, rate: f32, ri: f32, rj: f32) -> f32 {
    if DAMPING_MODEL == 1u {
        let ri3 = ri * ri * ri;
        let rj3 = rj * rj * rj;
        return fn_el + P.damping_k * sqrt(ri3 * rj3 / (ri3 + rj3) * fn_el / overlap) * rate;
    }
    return fn_el;
}

// Twin of `damping::Damping::cap_force`: the normal force that caps the slider (≥ 0 with a dashpot).
fn damping_cap_force(fn_mag: f32) -> f32 {
    if DAMPING_MODEL == 1u {
        return max(fn_mag, 0.0);
    }
    return fn_mag;
}

// The law's consequences that the reductions sum. Twin of `ContactLaw::affine_stiffness`
// (src/contact/mod.rs): k (l_a n_a)², k the normal model's tangent stiffness.
fn contact_stiffness(ln: f32, overlap: f32, r_star: f32) -> f32 {
    return normal_stiffness(overlap, r_star) * ln * ln;
}

// Twin of `ContactLaw::elastic_energy`: the normal model's and ½ |ft|²/kt (none where
// Mindlin's kt is zero, at δ ≤ 0, as `Tangential::energy`).
fn contact_elastic_energy(overlap: f32, r_star: f32, ft: vec3<f32>) -> f32 {
    let kt = tangential_stiffness(overlap, r_star);
    if TANGENTIAL_MODEL == 1u && kt <= 0.0 {
        return normal_energy(overlap, r_star);
    }
    return normal_energy(overlap, r_star) + 0.5 * dot(ft, ft) / kt;
}

// The rolling spring after a step and its moment on i (j receives the opposite).
struct Rolled {
    fr: vec3<f32>,
    m: vec3<f32>,
}

// Twin of `rolling::Epsd::evaluate` (src/contact/rolling.rs): v_r = R* (ω_i − ω_j) × n, the
// spring turned onto the contact's plane and loaded by −k_r v_r dt, capped at μr fn (the dashpot
// off there), the moment R* n × (spring − γ v_r) within the cap; k_r = (k_r/kn) kn, kn the
// normal model's stiffness at the contact (`normal_stiffness`).
fn rolling_moment(fr: vec3<f32>, n: vec3<f32>, wi: vec3<f32>, wj: vec3<f32>, pi: Props, pj: Props, fn_mag: f32, kn: f32, dt: f32) -> Rolled {
    let rs = pi.r_hi * pj.r_hi / (pi.r_hi + pj.r_hi);
    let vr = cross(wi - wj, n) * rs;
    let kr = P.roll.y * kn;
    var spring = fr - n * dot(fr, n);
    let p2 = dot(spring, spring);
    if p2 > 0.0 {
        spring = spring * sqrt(dot(fr, fr) / p2);
    }
    spring = spring - vr * (kr * dt);
    let cap = P.roll.x * fn_mag;
    let s2 = dot(spring, spring);
    var total = spring;
    if s2 > cap * cap {
        spring = spring * (cap / sqrt(s2));
        total = spring;
    } else {
        let ir = 1.0 / (1.0 / (pi.inertia + pi.m * pi.r_hi * pi.r_hi) + 1.0 / (pj.inertia + pj.m * pj.r_hi * pj.r_hi));
        total = spring - vr * (2.0 * P.roll.z * sqrt(ir * kr) / rs);
        let t2 = dot(total, total);
        if t2 > cap * cap {
            total = total * (cap / sqrt(t2));
        }
    }
    return Rolled(spring, cross(n, total) * rs);
}

// Twin of `rolling::Epsd::elastic_energy`: ½ |fr|² / k_r at normal stiffness kn.
fn rolling_elastic_energy(fr: vec3<f32>, kn: f32) -> f32 {
    return 0.5 * dot(fr, fr) / (P.roll.y * kn);
}
