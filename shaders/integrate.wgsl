// Per-particle gather of the contact slots in a fixed order (own pairs, then the pairs where the
// particle is second, by pair index), the damped leapfrog kick and the fixed-point drift. CPU twin:
// `CpuEngine::particle_pass` with `engine::Kick` (src/engine/mod.rs). With P.fire set, the kick is
// followed by FIRE's velocity mixing and restarts, mirroring `engine::FireState::next` and
// `engine::FireSums`: `fire_decide` adds the previous step's per-workgroup partial sums in a fixed
// order once, every workgroup reads its decision, and leaves its own partial for the next step.

fn kick(v: vec3<f32>, f: vec3<f32>, a: f32, b: f32) -> vec3<f32> {
    return a * v + b * f;
}

var<workgroup> fsum: array<vec3<f32>, WG>;
// |displacement since the build|², |v|², |Δv|² for the list rule as f32 bits, maxed over the
// workgroup so that one invocation per workgroup does the global atomics. A max of
// non-negative floats is their bits' integer max in any order, so each invocation adds its own
// with an atomic and one barrier ends it (a tree took seven: on a CPU driver each barrier switches
// every invocation of the workgroup).
var<workgroup> wmax: array<atomic<u32>, 3>;

// Tree sum of `fsum` over the workgroup (fixed order); every invocation gets the total.
fn workgroup_total(lid: u32) -> vec3<f32> {
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        if lid < s {
            fsum[lid] += fsum[lid + s];
        }
        workgroupBarrier();
    }
    let t = fsum[0];
    workgroupBarrier();
    return t;
}

// FIRE's decision for this step from the previous step's partial sums
// (`engine::FireState::next`), taken once a step by `fire_decide` and read by every integrate
// workgroup: the state after it is (α, steps of positive power, the mixing factor), and a restart
// is 0 steps of positive power (α is then 0 for the step).
struct FireStep {
    restart: bool,
    alpha: f32,
    mix: f32,
}

fn fire_state_at(parity: u32) -> u32 {
    return br + P.red_fire + 2u * FIRE_WORDS * P.wg_n + parity * FIRE_WORDS;
}

fn fire_read(cur: u32) -> FireStep {
    let o = fire_state_at(cur);
    let restart = red[o + 1u] == 0.0;
    return FireStep(restart, select(red[o], 0.0, restart), red[o + 2u]);
}

// One workgroup a system, before integrate: the previous step's partials in a fixed order (each
// invocation a strided share, then the tree), the decision, and the state for this step.
@compute @workgroup_size(WG)
fn fire_decide(@builtin(local_invocation_id) lidv: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    if P.sys[wid.z].running == 0u {
        return;
    }
    enter(wid.z);
    let lid = lidv.x;
    let cur = ST[sy].steps_done & 1u;
    let prev = 1u - cur;
    var acc = vec3<f32>(0.0);
    for (var g = lid; g < P.wg_n; g += WG) {
        let o = br + P.red_fire + (prev * P.wg_n + g) * FIRE_WORDS;
        acc += vec3<f32>(red[o], red[o + 1u], red[o + 2u]);
    }
    fsum[lid] = acc;
    workgroupBarrier();
    let last = workgroup_total(lid);
    var a = red[fire_state_at(prev)];
    var positive = red[fire_state_at(prev) + 1u];
    var mix = 0.0;
    if last.x > 0.0 {
        positive += 1.0;
        if positive > f32(P.fire_nmin) {
            a *= P.fire_falpha;
        }
        mix = select(0.0, a * sqrt(last.z / last.y), last.y > 0.0);
    } else {
        positive = 0.0;
        a = P.fire_alpha0;
    }
    if lid == 0u {
        red[fire_state_at(cur)] = a;
        red[fire_state_at(cur) + 1u] = positive;
        red[fire_state_at(cur) + 2u] = mix;
    }
}

// Force and torque on particle i: its own pairs, then those where it is second, in a fixed order.
struct Gathered {
    f: vec3<f32>,
    t: vec3<f32>,
    // The rolling moments (zero without rolling resistance).
    m: vec3<f32>,
}

fn gather(i: u32) -> Gathered {
    let ob = ST[sy].parity * (P.n + 1u);
    var f = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    var m = vec3<f32>(0.0);
    let rolling = ROLLING;
    let s = idx[bx + P.off_own + ob + i];
    let e = idx[bx + P.off_own + ob + i + 1u];
    for (var k = s; k < e; k++) {
        f += pforce[bf + k].f;
        t += pforce[bf + k].t;
        if rolling {
            m += pforce[bf + P.cap + k].f;
        }
    }
    let rs = idx[bx + P.off_rev_start + i];
    let re = idx[bx + P.off_rev_start + i + 1u];
    for (var r = rs; r < re; r++) {
        let k = idx[bx + P.off_rev + r];
        f -= pforce[bf + k].f;
        t += pforce[bf + k].t;
        if rolling {
            m -= pforce[bf + P.cap + k].f;
        }
    }
    return Gathered(f, t, m);
}

// The fixed-point position moved by `dx` (m): `fixed_step` (shaders/common.wgsl) on each axis.
fn drift(b: Body, dx: vec3<f32>) -> Body {
    var m = b;
    for (var k = 0u; k < 3u; k++) {
        let x = fixed_step(m.hi[k], m.lo[k], dx[k], P.sys[sy].drift[k]);
        m.hi[k] = x.x;
        m.lo[k] = x.y;
    }
    return m;
}

// What one particle's step leaves for the workgroup: FIRE's (P, F², v²) and the list rule's
// (|displacement|², |v|², |Δv|²).
struct Moved {
    part: vec3<f32>,
    mx: vec3<f32>,
}

fn move_particle(i: u32, fs: FireStep) -> Moved {
    let g = gather(i);
    let f = g.f;
    let pr = props[bn + i];
    var t = g.t * pr.r_hi;
    if ROLLING {
        t += g.m;
    }
    pout[bn + i] = PartOut(vec4<f32>(f, 0.0), vec4<f32>(t, 0.0));

    var b = body[bn + i];
    var v0 = b.v.xyz;
    var w0 = b.w.xyz;
    if fs.restart {
        v0 = vec3<f32>(0.0);
        w0 = vec3<f32>(0.0);
    }
    var v = kick(v0, f, pr.kick_a, pr.kick_b);
    let w = kick(w0, t, pr.spin_a, pr.spin_b);
    var out = Moved(vec3<f32>(0.0), vec3<f32>(0.0));
    if P.fire != 0u {
        // The velocity at the time of the force (see `engine::FireSums`).
        let vs = 0.5 * (v0 + v);
        out.part = vec3<f32>(dot(f, vs), dot(f, f), dot(vs, vs));
        v = (1.0 - fs.alpha) * v + fs.mix * f;
    }
    // Pinned, so that the drift and the displacement the list rule watches move by the same dx.
    let dx = vec3<f32>(opaque(v.x * P.sys[sy].dt), opaque(v.y * P.sys[sy].dt), opaque(v.z * P.sys[sy].dt));
    let disp = b.disp.xyz + dx;
    b = drift(b, dx);
    b.v = vec4<f32>(v, 0.0);
    b.w = vec4<f32>(w, 0.0);
    b.disp = vec4<f32>(disp, 0.0);
    body[bn + i] = b;
    // Displacement, speed and velocity change for the rebuild decision (`engine::ListRule`).
    let dv = v - v0;
    out.mx = vec3<f32>(dot(disp, disp), dot(v, v), dot(dv, dv));
    return out;
}

@compute @workgroup_size(WG)
fn integrate(
    @builtin(local_invocation_id) lidv: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    // A stopped system's workgroups return at once (a uniform value: no barrier is skipped).
    if P.sys[wid.z].running == 0u {
        return;
    }
    enter(wid.z);
    // Particles on the 2-D grid of `pair_index`; `group` numbers the workgroups in that order.
    let i = pair_index(wid, nwg, lidv);
    let group = pair_group(wid, nwg);
    let lid = lidv.x;
    let cur = ST[sy].steps_done & 1u;
    var fs = FireStep(false, 0.0, 0.0);
    if P.fire != 0u {
        fs = fire_read(cur);
    }
    var moved = Moved(vec3<f32>(0.0), vec3<f32>(0.0));
    if i < P.n {
        moved = move_particle(i, fs);
    }
    // (Workgroup memory starts zeroed: 0 is the bits of +0.)
    atomicMax(&wmax[0], bitcast<u32>(moved.mx.x));
    atomicMax(&wmax[1], bitcast<u32>(moved.mx.y));
    atomicMax(&wmax[2], bitcast<u32>(moved.mx.z));
    workgroupBarrier();
    // The padding of the grid's last row (group ≥ wg_n) owns no particle and writes nothing.
    let real = group < P.wg_n;
    if lid == 0u && real {
        atomicMax(&ST[sy].maxd2, atomicLoad(&wmax[0]));
        atomicMax(&ST[sy].vmax2, atomicLoad(&wmax[1]));
        atomicMax(&ST[sy].dvmax2, atomicLoad(&wmax[2]));
    }
    if P.fire != 0u {
        fsum[lid] = moved.part;
        workgroupBarrier();
        let total = workgroup_total(lid);
        if lid == 0u && real {
            let o = br + P.red_fire + (cur * P.wg_n + group) * FIRE_WORDS;
            red[o] = total.x;
            red[o + 1u] = total.y;
            red[o + 2u] = total.z;
        }
    }
}
