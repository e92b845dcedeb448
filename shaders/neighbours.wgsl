// Neighbour-list build on the GPU, decided on the GPU: a half list (i < j) of pairs closer than
// r_i + r_j + skin, sorted by (i, j), with the tangential springs carried over from the old list by
// a per-particle merge, and the reverse CSR (pairs where a particle is second, by pair index) that
// the gather needs. CPU twin: `CpuEngine::needs_rebuild` and `CpuEngine::rebuild` (src/engine/cpu/list.rs).
//
// The two lists live in the two halves of `pairs` and of the `own` CSR; `Status.parity` names the current
// one, so the old list stays intact until the new one is complete and an overflow leaves a
// consistent state behind.

// Indirect dispatch arguments (`args`): three words per kernel class (ARGS_*,
// src/engine/gpu/shared.rs).

// Every dispatch spans the systems along z.
fn set_args(a: u32, x: u32) {
    args[3u * a] = x;
    args[3u * a + 1u] = 1u;
    args[3u * a + 2u] = P.nsys;
}

// Arguments of a pair dispatch of `g` workgroups on the 2-D grid (see `pair_index`).
fn set_pair_args(a: u32, g: u32) {
    args[3u * a] = min(g, P.pair_x);
    args[3u * a + 1u] = (g + P.pair_x - 1u) / P.pair_x;
    args[3u * a + 2u] = P.nsys;
}

fn zero_all_args() {
    for (var a = 0u; a < ARGS_SLOTS; a++) {
        set_args(a, 0u);
    }
}

// Start of every step, mirroring `engine::ListRule` and `CpuEngine::needs_rebuild`, for every
// system in turn (one invocation, so that one system's halt stops them all at the same step).
// MODE_DECIDE: rebuild if the list could go stale before the next decision, and set the
// workgroup counts that follow from it (the host records the rebuild chain on the steps where
// some system decides). MODE_GUARD: the exact guard; a stale list halts the engine at the start
// of this step before anything is changed, and the host replays from here with a fresh list for
// that system. MODE_IDLE: untouched.
// The largest affine strain of system s's cell since its last build.
fn affine_strain(s: u32) -> f32 {
    var strain = 0.0;
    for (var k = 0u; k < 3u; k++) {
        let dl = df_sub(vec2<f32>(P.sys[s].l_hi[k], P.sys[s].l_lo[k]), vec2<f32>(ST[s].lb_hi[k], ST[s].lb_lo[k]));
        strain = max(strain, abs((dl.x + dl.y) / ST[s].lb_hi[k]));
    }
    return strain;
}

fn halt_all() {
    for (var s = 0u; s < P.nsys; s++) {
        ST[s].building = 0u;
    }
    zero_all_args();
}

@compute @workgroup_size(1)
fn nb_decide() {
    var halted = false;
    for (var s = 0u; s < P.nsys; s++) {
        halted = halted || ST[s].halt != 0u;
    }
    if !halted {
        for (var s = 0u; s < P.nsys; s++) {
            if P.sys[s].running != 0u && P.sys[s].mode == MODE_GUARD {
                let maxd = sqrt(bitcast<f32>(atomicLoad(&ST[s].maxd2)));
                if 2.0 * maxd + affine_strain(s) * P.sys[s].cutoff >= P.skin {
                    ST[s].halt = HALT_STALE;
                    halted = true;
                }
            }
        }
    }
    if halted {
        halt_all();
        return;
    }
    var any = 0u;
    for (var s = 0u; s < P.nsys; s++) {
        ST[s].steps_done += P.count_step;
        ST[s].building = 0u;
        if P.sys[s].running == 0u || P.sys[s].mode == MODE_IDLE {
            continue;
        }
        let maxd = sqrt(bitcast<f32>(atomicExchange(&ST[s].maxd2, 0u)));
        if P.sys[s].mode != MODE_DECIDE {
            continue;
        }
        let vmax = sqrt(bitcast<f32>(atomicExchange(&ST[s].vmax2, 0u)));
        let amax = sqrt(bitcast<f32>(atomicExchange(&ST[s].dvmax2, 0u))) / P.sys[s].dt;
        let h = P.sys[s].horizon;
        let reach = vmax * h + 0.5 * amax * h * h;
        let rebuild = ST[s].force_rebuild != 0u
            || 2.0 * (maxd + reach) + (affine_strain(s) + P.sys[s].strain_ahead) * P.sys[s].cutoff >= P.skin;
        ST[s].force_rebuild = 0u;
        let on = select(0u, 1u, rebuild);
        ST[s].building = on;
        ST[s].rebuilds += on;
        any |= on;
    }
    set_pair_args(ARGS_N, P.wg_n * any);
    set_pair_args(ARGS_CELLS, P.wg_cells * any);
    set_args(ARGS_SCAN_CELLS, P.wg_scan_cells * any);
    set_args(ARGS_SCAN_N, P.wg_scan_n * any);
    set_pair_args(ARGS_INTEGRATE, P.wg_n);
    set_args(ARGS_FIRE, P.fire);
}

// Whether the pair (i, j) is within the listing cutoff r_i + r_j + skin (f64 order of the CPU).
fn listed(i: u32, j: u32) -> bool {
    let rc = df_add(df_add(radius_df(i), radius_df(j)), vec2<f32>(P.skin_hi, P.skin_lo));
    return gap2(rc, geom(i, j)) > 0.0;
}

// Distinct neighbouring cells along an axis with m cells: fewer than 3 cells give no duplicates.
fn axis_skip(d: u32, m: u32) -> bool {
    return (m == 1u && d != 1u) || (m == 2u && d == 0u);
}

// Visit the candidates j > i of particle i in the 27 surrounding cells; store the first `room` of
// them at pairs[out ..] in visiting order. Returns how many there are.
fn visit(i: u32, out: u32, room: u32) -> u32 {
    let ci = cell_of(body[bn + i].hi);
    var count = 0u;
    for (var dx = 0u; dx < 3u; dx++) {
        if axis_skip(dx, ncell.x) {
            continue;
        }
        let cx = (ci.x + ncell.x + dx - 1u) % ncell.x;
        for (var dy = 0u; dy < 3u; dy++) {
            if axis_skip(dy, ncell.y) {
                continue;
            }
            let cy = (ci.y + ncell.y + dy - 1u) % ncell.y;
            for (var dz = 0u; dz < 3u; dz++) {
                if axis_skip(dz, ncell.z) {
                    continue;
                }
                let cz = (ci.z + ncell.z + dz - 1u) % ncell.z;
                let cf = (cx * ncell.y + cy) * ncell.z + cz;
                let s = idx[bx + P.off_cell_start + cf];
                let e = idx[bx + P.off_cell_start + cf + 1u];
                for (var p = s; p < e; p++) {
                    let j = idx[bx + P.off_sorted + p];
                    if j > i && listed(i, j) {
                        if count < room {
                            pairs[bp + out + count] = vec4<u32>(0u, 0u, 0u, j);
                        }
                        count++;
                    }
                }
            }
        }
    }
    return count;
}

@compute @workgroup_size(WG)
fn nb_count(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = rebuild_body(wid, nwg, lid);
    if i == P.n {
        return;
    }
    atomicStore(&cnt[bc + P.c_ncount + i], visit(i, 0u, 0u));
    atomicStore(&cnt[bc + P.c_rev_count + i], 0u);
    atomicStore(&cnt[bc + P.c_rev_fill + i], 0u);
    if i == 0u {
        atomicStore(&cnt[bc + P.c_ncount + P.n], 0u);
        atomicStore(&cnt[bc + P.c_rev_count + P.n], 0u);
    }
}

// After the scan of the counts: every building system's new pair total, checked against the
// capacity. An overflow in any system halts the engine at the start of this step (nothing else
// runs until the host grows the buffers): the step is uncounted, and the systems that were
// building rebuild again at the replay (force_rebuild), their build here uncounted too.
@compute @workgroup_size(1)
fn nb_finish() {
    var over = false;
    var any = false;
    for (var s = 0u; s < P.nsys; s++) {
        if ST[s].building == 0u {
            continue;
        }
        any = true;
        let q = 1u - ST[s].parity;
        let total = idx[s * P.s_idx + P.off_own + q * (P.n + 1u) + P.n];
        if total > P.cap {
            ST[s].halt = HALT_OVERFLOW;
            ST[s].overflow = total;
            over = true;
        }
    }
    if !any {
        return;
    }
    if over {
        for (var s = 0u; s < P.nsys; s++) {
            ST[s].steps_done -= P.count_step;
            if ST[s].building != 0u {
                ST[s].rebuilds -= 1u;
                ST[s].force_rebuild = 1u;
            }
        }
        halt_all();
        return;
    }
    // The pair grid spans the largest list of the batch, running or not: a build between steps
    // (open, the replay after a halt) runs only the systems it rebuilds, and the grid it leaves
    // serves every system until the next build.
    var most = 0u;
    for (var s = 0u; s < P.nsys; s++) {
        if ST[s].building != 0u {
            let q = 1u - ST[s].parity;
            ST[s].npairs = idx[s * P.s_idx + P.off_own + q * (P.n + 1u) + P.n];
        }
        most = max(most, ST[s].npairs);
    }
    set_pair_args(ARGS_PAIRS, (most + WG - 1u) / WG);
}

@compute @workgroup_size(WG)
fn nb_fill(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = rebuild_body(wid, nwg, lid);
    if i == P.n {
        return;
    }
    let p = ST[sy].parity;
    let q = 1u - p;
    let start = idx[bx + P.off_own + q * (P.n + 1u) + i];
    let base = q * P.cap + start;
    // The segment nb_count sized; a count that differs now (listed() deciding a pair twice
    // differently) would write into the next particle's segment: clamp and halt instead.
    let room = idx[bx + P.off_own + q * (P.n + 1u) + i + 1u] - start;
    let found = visit(i, base, room);
    if found != room {
        ST[sy].halt = HALT_MISMATCH;
    }
    let m = min(found, room);
    for (var a = 1u; a < m; a++) {
        let key = pairs[bp + base + a];
        var b = a;
        while b > 0u && pairs[bp + base + b - 1u].w > key.w {
            pairs[bp + base + b] = pairs[bp + base + b - 1u];
            b--;
        }
        pairs[bp + base + b] = key;
    }
    // Both segments are sorted by j: one merge finds every old contact. An old pair missing from
    // the new list is farther apart than r_i + r_j + skin, so its spring is rightly forgotten.
    let ob = bp + p * P.cap;
    var o = idx[bx + P.off_own + p * (P.n + 1u) + i];
    let oe = idx[bx + P.off_own + p * (P.n + 1u) + i + 1u];
    for (var a = 0u; a < m; a++) {
        let j = pairs[bp + base + a].w;
        while o < oe && (pairs[ob + o].w & JMASK) < j {
            o++;
        }
        let carried = o < oe && (pairs[ob + o].w & JMASK) == j && (pairs[ob + o].w & CONTACT) != 0u;
        if carried {
            pairs[bp + base + a] = vec4<u32>(pairs[ob + o].xyz, j | CONTACT);
        }
        if ROLLING {
            // The rolling springs, after both lists' records (`Step::roll`).
            let old = select(vec4<u32>(0u), pairs[ob + 2u * P.cap + o], carried);
            pairs[bp + 2u * P.cap + base + a] = old;
        }
        var slot: PairForce;
        slot.i = i;
        pforce[bf + start + a] = slot;
        atomicAdd(&cnt[bc + P.c_rev_count + j], 1u);
    }
}

@compute @workgroup_size(WG)
fn nb_rev_fill(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = rebuild_body(wid, nwg, lid);
    if i == P.n {
        return;
    }
    let q = 1u - ST[sy].parity;
    let s = idx[bx + P.off_own + q * (P.n + 1u) + i];
    let e = idx[bx + P.off_own + q * (P.n + 1u) + i + 1u];
    for (var k = s; k < e; k++) {
        let j = pairs[bp + q * P.cap + k].w & JMASK;
        let r = idx[bx + P.off_rev_start + j] + atomicAdd(&cnt[bc + P.c_rev_fill + j], 1u);
        idx[bx + P.off_rev + r] = k;
    }
}

// Sort each reverse segment by pair index (the atomics above filled it in any order), and restart
// the displacement since the last build.
@compute @workgroup_size(WG)
fn nb_rev_sort(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let j = rebuild_body(wid, nwg, lid);
    if j == P.n {
        return;
    }
    let s = idx[bx + P.off_rev_start + j];
    let e = idx[bx + P.off_rev_start + j + 1u];
    for (var a = s + 1u; a < e; a++) {
        let key = idx[bx + P.off_rev + a];
        var b = a;
        while b > s && idx[bx + P.off_rev + b - 1u] > key {
            idx[bx + P.off_rev + b] = idx[bx + P.off_rev + b - 1u];
            b--;
        }
        idx[bx + P.off_rev + b] = key;
    }
    body[bn + j].disp = vec4<f32>(0.0);
}

@compute @workgroup_size(1)
fn nb_flip(@builtin(workgroup_id) wid: vec3<u32>) {
    if !building(wid.z) {
        return;
    }
    ST[sy].parity = 1u - ST[sy].parity;
    ST[sy].lb_hi = P.sys[sy].l_hi;
    ST[sy].lb_lo = P.sys[sy].l_lo;
    ST[sy].building = 0u;
}
