// Per-particle gather of the contact slots in a fixed order (own pairs, then the pairs where the
// particle is second, by pair index), the damped leapfrog kick and the fixed-point drift. CPU twin:
// `CpuEngine::particle_pass` with `engine::Kick` (src/engine/mod.rs).

fn kick(v: vec3<f32>, f: vec3<f32>, a: f32, b: f32) -> vec3<f32> {
    return a * v + b * f;
}

@compute @workgroup_size(64)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= P.n {
        return;
    }
    let ob = S.parity * (P.n + 1u);
    var f = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    let s = idx[P.off_own + ob + i];
    let e = idx[P.off_own + ob + i + 1u];
    for (var k = s; k < e; k++) {
        f += pforce[k].f;
        t += pforce[k].t;
    }
    let rs = idx[P.off_rev_start + i];
    let re = idx[P.off_rev_start + i + 1u];
    for (var r = rs; r < re; r++) {
        let k = idx[P.off_rev + r];
        f -= pforce[k].f;
        t += pforce[k].t;
    }
    let pr = props[i];
    t = t * pr.r_hi;
    pout[i] = PartOut(vec4<f32>(f, 0.0), vec4<f32>(t, 0.0));

    var b = body[i];
    let v = kick(b.v.xyz, f, pr.kick_a, pr.kick_b);
    let w = kick(b.w.xyz, t, pr.spin_a, pr.spin_b);
    let dx = v * P.dt;
    let disp = b.disp.xyz + dx;
    // Displacement in units of the hi word: integer part into hi, the fraction into lo, with carry.
    let u = dx * P.drift.xyz;
    for (var k = 0u; k < 3u; k++) {
        let fl = floor(u[k]);
        let frac = u[k] - fl;
        let inc = u32(min(frac * 4294967296.0, 4294967040.0));
        let lo = b.lo[k] + inc;
        let carry = select(0u, 1u, lo < inc);
        b.lo[k] = lo;
        b.hi[k] = b.hi[k] + bitcast<u32>(i32(fl)) + carry;
    }
    b.v = vec4<f32>(v, 0.0);
    b.w = vec4<f32>(w, 0.0);
    b.disp = vec4<f32>(disp, 0.0);
    body[i] = b;
    atomicMax(&S.maxd2, bitcast<u32>(dot(disp, disp)));
}
