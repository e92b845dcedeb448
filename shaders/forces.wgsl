// Contact force and torque of every listed pair into its own slot. Mirrors `ContactLaw::law`
// (src/contact/mod.rs) step for step, with the sub-models of shaders/contact.wgsl, and `CpuEngine::force_pass` around it. Where the host reorders a
// quotient to shorten a CPU core's chain of dependent roots and quotients (1/d as d·(1/d²), the
// spring's rotation and the slider's factor as a root times a quotient), this keeps the direct
// form: the same law to rounding, and a GPU hides that latency across its threads.

@compute @workgroup_size(WG)
fn forces(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    enter(wid.z);
    let k = pair_index(wid, nwg, lid);
    if P.sys[sy].running == 0u || k >= ST[sy].npairs {
        return;
    }
    let rec = bp + ST[sy].parity * P.cap + k;
    // The slot's `.i` is nb_fill's and stays: the pass writes only the force and torque words.
    // Each body and its properties are read once (on lavapipe every load is a per-lane loop).
    let i = pforce[bf + k].i;
    let j = pairs[rec].w & JMASK;
    let bi = body[bn + i];
    let bj = body[bn + j];
    let g = geom_of(bi, bj);
    let pi = props[bn + i];
    let pj = props[bn + j];
    let rs = df_add(vec2<f32>(pi.r_hi, pi.r_lo), vec2<f32>(pj.r_hi, pj.r_lo));
    let e = gap2(rs, g);
    if e <= 0.0 {
        // A contact that opens forgets its tangential spring (and its rolling spring).
        pairs[rec] = vec4<u32>(0u, 0u, 0u, j);
        pforce[bf + k].f = vec3<f32>(0.0);
        pforce[bf + k].t = vec3<f32>(0.0);
        if ROLLING {
            pairs[rec + 2u * P.cap] = vec4<u32>(0u);
            var none: PairForce;
            pforce[bf + P.cap + k] = none;
        }
        return;
    }
    let d = sqrt(g.d2.x);
    let n = g.x / d;
    let rsum = rs.x + rs.y;
    let overlap = e / (rsum + d);

    let ri = pi.r_hi;
    let rj = pj.r_hi;
    let dv = bj.v.xyz - bi.v.xyz + P.sys[sy].rate.xyz * g.ds;
    let r_star = ri * rj / (ri + rj);
    let fn_mag = damping_normal_force(normal_force(overlap, r_star), overlap, -dot(dv, g.x) / d, ri, rj);
    let wsum = bi.w.xyz * ri + bj.w.xyz * rj;
    // Projections on n taken on the branch, as the host law does (here divided by d).
    let vt = dv - cross(wsum, n) - n * (dot(dv, g.x) / d);

    let ft = bitcast<vec3<f32>>(pairs[rec].xyz);
    let fb = dot(ft, g.x);
    var f = ft - n * (fb / d);
    let num = dot(ft, ft) * g.d2.x;
    let den = num - fb * fb;
    if den > 0.0 {
        f = f * sqrt(num / den);
    }
    f = f + vt * (tangential_stiffness(overlap, r_star) * P.sys[sy].dt);
    let cap = P.sys[sy].mu * damping_cap_force(fn_mag);
    let mag2 = dot(f, f);
    let over = mag2 > cap * cap;
    if over && mag2 > 0.0 {
        f = f * (cap / sqrt(mag2));
    }
    // A frictionless contact never slides (its cap of zero only clears the spring).
    let sliding = over && P.sys[sy].mu > 0.0;
    pairs[rec] = vec4<u32>(bitcast<vec3<u32>>(f), j | CONTACT | select(0u, SLIDING, sliding));
    pforce[bf + k].f = n * -fn_mag + f;
    pforce[bf + k].t = cross(n, f);
    if ROLLING {
        let rr = rec + 2u * P.cap;
        let kn = normal_stiffness(overlap, r_star);
        let r = rolling_moment(bitcast<vec3<f32>>(pairs[rr].xyz), n, bi.w.xyz, bj.w.xyz, pi, pj, fn_mag, kn, P.sys[sy].dt);
        pairs[rr] = vec4<u32>(bitcast<vec3<u32>>(r.fr), 0u);
        var moment: PairForce;
        moment.f = r.m;
        pforce[bf + P.cap + k] = moment;
    }
}
