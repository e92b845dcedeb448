// The Sums, reduced in a fixed order: per-workgroup tree partials in a fixed layout, then one
// workgroup sums the partials with a fixed stride and tree. Counts are summed as integers, the
// largest overlap with max; no float atomics anywhere. CPU twin: `CpuEngine::all_sums`
// (src/engine/cpu/sums.rs). The strong fabric needs the mean normal force first, so it is a second pass
// over the contacts after the first totals (the same two passes as the CPU).
//
// Layout of one contact partial (NQ words, stride PARTIAL_STRIDE; indices T_* in the prelude): 0..9 Σ f_a l_b, 9..18 Σ n_a n_b, 18..21
// stiffness, 21 Σ fn, 22 elastic energy, 23 max overlap ratio, 24 contacts, 25 sliding (u32 bits).
// Totals at P.red_tot: 0..26 as above, 26..35 strong fabric (fn > mean), 35..44 weak fabric, 44
// kinetic energy, 45 Σ|F|.

var<workgroup> acc: array<f32, NQ * WG>;
var<workgroup> fin: array<f32, WG_SCAN>;

fn combine(q: u32, a: f32, b: f32) -> f32 {
    if q == T_MAX_OVERLAP {
        return max(a, b);
    }
    if q == T_CONTACTS || q == T_SLIDING {
        return bitcast<f32>(bitcast<u32>(a) + bitcast<u32>(b));
    }
    return a + b;
}

// Tree over the 64 lanes of `acc` for quantities 0..nq (fixed pairing order); `counted` says the
// quantities follow the contact-partial layout (counts and max), otherwise all are plain sums.
fn tree64(lid: u32, nq: u32, counted: bool) {
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        workgroupBarrier();
        if lid < s {
            for (var q = 0u; q < nq; q++) {
                let qq = select(0u, q, counted);
                acc[q * WG + lid] = combine(qq, acc[q * WG + lid], acc[q * WG + lid + s]);
            }
        }
    }
    workgroupBarrier();
}

struct ContactView {
    on: bool,
    sliding: bool,
    x: vec3<f32>,
    n: vec3<f32>,
    f: vec3<f32>,
    fn_mag: f32,
    overlap: f32,
    // The effective radius ri rj/(ri + rj) (m).
    r_star: f32,
    ratio: f32,
    ft: vec3<f32>,
    // The rolling spring (zero without rolling resistance).
    fr: vec3<f32>,
}

fn contact_view(k: u32) -> ContactView {
    var c: ContactView;
    c.on = false;
    if k >= ST[sy].npairs {
        return c;
    }
    let rec = pairs[bp + ST[sy].parity * P.cap + k];
    if (rec.w & CONTACT) == 0u {
        return c;
    }
    let i = pforce[bf + k].i;
    let j = rec.w & JMASK;
    let g = geom(i, j);
    let rs = df_add(radius_df(i), radius_df(j));
    let d = sqrt(g.d2.x);
    c.on = true;
    c.sliding = (rec.w & SLIDING) != 0u;
    c.x = g.x;
    c.n = g.x / d;
    c.f = -pforce[bf + k].f;
    c.fn_mag = dot(c.f, c.n);
    c.overlap = gap2(rs, g) / (rs.x + rs.y + d);
    let ri = props[bn + i].r_hi;
    let rj = props[bn + j].r_hi;
    c.r_star = ri * rj / (ri + rj);
    c.ratio = c.overlap / min(ri, rj);
    c.ft = bitcast<vec3<f32>>(rec.xyz);
    c.fr = vec3<f32>(0.0);
    if ROLLING {
        c.fr = bitcast<vec3<f32>>(pairs[bp + (2u + ST[sy].parity) * P.cap + k].xyz);
    }
    return c;
}

// Enter system z's workgroup: whether it runs (the reductions do nothing for the others).
fn entered(z: u32) -> bool {
    enter(z);
    return P.sys[z].running != 0u;
}

// A pass over the contacts: this invocation's contact, its slots of quantities 0..nq cleared.
fn contact_pass(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>, nq: u32) -> ContactView {
    for (var q = 0u; q < nq; q++) {
        acc[q * WG + lid.x] = 0.0;
    }
    return contact_view(pair_index(wid, nwg, lid));
}

// The end of a pass over the contacts: the tree of its nq quantities (`counted` as in `tree64`),
// written as the workgroup's partial at red[br + at + group · stride ..]. Only the workgroups the
// final sums read write one (not the padding of the last row).
fn store_contact_partial(wid: vec3<u32>, nwg: vec3<u32>, l: u32, nq: u32, counted: bool, at: u32, stride: u32) {
    tree64(l, nq, counted);
    let g = pair_group(wid, nwg);
    if l == 0u && g < pair_groups() {
        for (var q = 0u; q < nq; q++) {
            red[br + at + g * stride + q] = acc[q * WG];
        }
    }
}

@compute @workgroup_size(WG)
fn reduce_contacts(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if !entered(wid.z) {
        return;
    }
    let c = contact_pass(wid, nwg, lid, NQ);
    let l = lid.x;
    if c.on {
        for (var a = 0u; a < 3u; a++) {
            for (var b = 0u; b < 3u; b++) {
                acc[(a * 3u + b) * WG + l] = c.f[a] * c.x[b];
                acc[(T_FABRIC + a * 3u + b) * WG + l] = c.n[a] * c.n[b];
            }
            let s = c.x[a] * c.n[a];
            acc[(T_STIFFNESS + a) * WG + l] = contact_stiffness(s, c.overlap, c.r_star);
        }
        acc[T_FN * WG + l] = c.fn_mag;
        var energy = contact_elastic_energy(c.overlap, c.r_star, c.ft);
        if ROLLING {
            energy += rolling_elastic_energy(c.fr, normal_stiffness(c.overlap, c.r_star));
        }
        acc[T_ENERGY * WG + l] = energy;
        acc[T_MAX_OVERLAP * WG + l] = max(c.ratio, 0.0);
        acc[T_CONTACTS * WG + l] = bitcast<f32>(1u);
        acc[T_SLIDING * WG + l] = bitcast<f32>(select(0u, 1u, c.sliding));
    } else {
        acc[T_CONTACTS * WG + l] = bitcast<f32>(0u);
        acc[T_SLIDING * WG + l] = bitcast<f32>(0u);
    }
    store_contact_partial(wid, nwg, l, NQ, true, 0u, PARTIAL_STRIDE);
}

@compute @workgroup_size(WG)
fn reduce_particles(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if !entered(wid.z) {
        return;
    }
    let i = pair_index(wid, nwg, lid);
    let l = lid.x;
    acc[l] = 0.0;
    acc[WG + l] = 0.0;
    if i < P.n {
        let b = body[bn + i];
        let pr = props[bn + i];
        acc[l] = 0.5 * pr.m * dot(b.v.xyz, b.v.xyz) + 0.5 * pr.inertia * dot(b.w.xyz, b.w.xyz);
        acc[WG + l] = length(pout[bn + i].f.xyz);
    }
    tree64(l, N_PARTICLE_SUMS, false);
    if l == 0u && pair_group(wid, nwg) < P.wg_n {
        red[br + P.red_part + pair_group(wid, nwg) * N_PARTICLE_SUMS] = acc[0];
        red[br + P.red_part + pair_group(wid, nwg) * N_PARTICLE_SUMS + 1u] = acc[WG];
    }
}

// Sum `nparts` partials of quantity q (stride words apart, starting at src) in a fixed order.
fn final_sum(lid: u32, src: u32, stride: u32, nparts: u32, q: u32) -> f32 {
    // 0.0 is the identity of all three combinations (its bits are integer zero; ratios are ≥ 0).
    var v = 0.0;
    for (var p = lid; p < nparts; p += WG_SCAN) {
        v = combine(q, v, red[br + src + p * stride]);
    }
    fin[lid] = v;
    for (var s = WG_SCAN / 2u; s > 0u; s >>= 1u) {
        workgroupBarrier();
        if lid < s {
            fin[lid] = combine(q, fin[lid], fin[lid + s]);
        }
    }
    workgroupBarrier();
    let r = fin[0];
    workgroupBarrier();
    return r;
}

var<workgroup> wg_npairs: u32;

// Contact partials of this system: one per 64 listed pairs (what reduce_final sums).
fn pair_groups() -> u32 {
    return (ST[sy].npairs + WG - 1u) / WG;
}

// `pair_groups`, read once by the workgroup as a uniform value (the final sums loop over it);
// every invocation must call it.
fn uniform_pair_groups(lid: u32) -> u32 {
    if lid == 0u {
        wg_npairs = ST[sy].npairs;
    }
    return (workgroupUniformLoad(&wg_npairs) + WG - 1u) / WG;
}

// One workgroup per total (FINAL_GROUPS of them, in parallel): the NQ contact quantities, then
// the kinetic energy and Σ|F| from the particle partials. Each total is the same fixed-order sum
// whichever workgroup computes it.
@compute @workgroup_size(WG_SCAN)
fn reduce_final(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    if !entered(wid.z) {
        return;
    }
    let nc = uniform_pair_groups(lid.x);
    let q = wid.x;
    var r = 0.0;
    if q < NQ {
        r = final_sum(lid.x, q, PARTIAL_STRIDE, nc, q);
    } else {
        // Quantity index 0 stands for "plain sum" in `combine`.
        r = final_sum(lid.x, P.red_part + q - NQ, N_PARTICLE_SUMS, P.wg_n, 0u);
    }
    if lid.x == 0u {
        red[br + P.red_tot + select(q, T_KE + q - NQ, q >= NQ)] = r;
    }
}

@compute @workgroup_size(WG)
fn reduce_strong(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if !entered(wid.z) {
        return;
    }
    let c = contact_pass(wid, nwg, lid, N_SPLIT);
    let l = lid.x;
    let count = bitcast<u32>(red[br + P.red_tot + T_CONTACTS]);
    let mean = red[br + P.red_tot + T_FN] / f32(max(count, 1u));
    if c.on {
        let o = select(9u, 0u, c.fn_mag > mean);
        for (var a = 0u; a < 3u; a++) {
            for (var b = 0u; b < 3u; b++) {
                acc[(o + a * 3u + b) * WG + l] = c.n[a] * c.n[b];
            }
        }
    }
    store_contact_partial(wid, nwg, l, N_SPLIT, false, P.red_strong, N_SPLIT);
}

// One workgroup per component of the strong and weak fabric (N_SPLIT).
@compute @workgroup_size(WG_SCAN)
fn reduce_final_strong(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    if !entered(wid.z) {
        return;
    }
    let nc = uniform_pair_groups(lid.x);
    let q = wid.x;
    let r = final_sum(lid.x, P.red_strong + q, N_SPLIT, nc, 0u);
    if lid.x == 0u {
        red[br + P.red_tot + T_STRONG + q] = r;
    }
}
