// Neighbour-list build on the GPU, decided on the GPU: a half list (i < j) of pairs closer than
// r_i + r_j + skin, sorted by (i, j), with the tangential springs carried over from the old list by
// a per-particle merge, and the reverse CSR (pairs where a particle is second, by pair index) that
// the gather needs. CPU twin: `CpuEngine::needs_rebuild` and `CpuEngine::rebuild` (src/engine/cpu.rs).
//
// The two lists live in the two halves of `pairs` and of the `own` CSR; S.parity names the current
// one, so the old list stays intact until the new one is complete and an overflow leaves a
// consistent state behind.

// Indirect dispatch arguments, three words per kernel class (ARGS_*, src/engine/gpu/shared.rs).
@group(2) @binding(0) var<storage, read_write> args: array<u32>;

fn set_args(a: u32, x: u32) {
    args[3u * a] = x;
    args[3u * a + 1u] = 1u;
    args[3u * a + 2u] = 1u;
}

// Arguments of a pair dispatch of `g` workgroups on the 2-D grid (see `pair_index`).
fn set_pair_args(a: u32, g: u32) {
    args[3u * a] = min(g, P.pair_x);
    args[3u * a + 1u] = (g + P.pair_x - 1u) / P.pair_x;
    args[3u * a + 2u] = 1u;
}

fn zero_all_args() {
    for (var a = 0u; a < ARGS_SLOTS; a++) {
        set_args(a, 0u);
    }
}

// Start of every step, mirroring `engine::ListRule` and `CpuEngine::needs_rebuild`. On a decision
// step (P.decide): rebuild if the list could go stale before the next decision, and set the
// workgroup counts that follow from it (the host records the rebuild chain on these steps only).
// Between decisions: the exact guard; a stale list halts the engine at the start of this step, and
// the host replays from here with a fresh list.
@compute @workgroup_size(1)
fn nb_decide() {
    if S.halt != 0u {
        zero_all_args();
        S.building = 0u;
        return;
    }
    S.steps_done += P.count_step;
    let maxd = sqrt(bitcast<f32>(atomicExchange(&S.maxd2, 0u)));
    var strain = 0.0;
    for (var k = 0u; k < 3u; k++) {
        let dl = df_sub(vec2<f32>(P.l_hi[k], P.l_lo[k]), vec2<f32>(S.lb_hi[k], S.lb_lo[k]));
        strain = max(strain, abs((dl.x + dl.y) / S.lb_hi[k]));
    }
    if P.decide == 0u {
        if 2.0 * maxd + strain * P.cutoff >= P.skin {
            S.halt = HALT_STALE;
            S.building = 0u;
            S.steps_done -= P.count_step;
            zero_all_args();
        }
        return;
    }
    let vmax = sqrt(bitcast<f32>(atomicExchange(&S.vmax2, 0u)));
    let amax = sqrt(bitcast<f32>(atomicExchange(&S.dvmax2, 0u))) / P.dt;
    let reach = vmax * P.horizon + 0.5 * amax * P.horizon * P.horizon;
    let rebuild = S.force_rebuild != 0u
        || 2.0 * (maxd + reach) + (strain + P.strain_ahead) * P.cutoff >= P.skin;
    S.force_rebuild = 0u;
    let on = select(0u, 1u, rebuild);
    S.building = on;
    S.rebuilds += on;
    set_pair_args(ARGS_N, P.wg_n * on);
    set_pair_args(ARGS_CELLS, P.wg_cells * on);
    set_args(ARGS_SCAN_CELLS, P.wg_scan_cells * on);
    set_args(ARGS_SCAN_N, P.wg_scan_n * on);
    set_pair_args(ARGS_INTEGRATE, P.wg_n);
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

// Visit the candidates j > i of particle i in the 27 surrounding cells; with `write`, store them at
// pairs[out ..] in visiting order. Returns how many there are.
fn visit(i: u32, out: u32, write: bool) -> u32 {
    let ci = cell_of(body[i].hi);
    var count = 0u;
    for (var dx = 0u; dx < 3u; dx++) {
        if axis_skip(dx, P.nc.x) {
            continue;
        }
        let cx = (ci.x + P.nc.x + dx - 1u) % P.nc.x;
        for (var dy = 0u; dy < 3u; dy++) {
            if axis_skip(dy, P.nc.y) {
                continue;
            }
            let cy = (ci.y + P.nc.y + dy - 1u) % P.nc.y;
            for (var dz = 0u; dz < 3u; dz++) {
                if axis_skip(dz, P.nc.z) {
                    continue;
                }
                let cz = (ci.z + P.nc.z + dz - 1u) % P.nc.z;
                let cf = (cx * P.nc.y + cy) * P.nc.z + cz;
                let s = idx[P.off_cell_start + cf];
                let e = idx[P.off_cell_start + cf + 1u];
                for (var p = s; p < e; p++) {
                    let j = idx[P.off_sorted + p];
                    if j > i && listed(i, j) {
                        if write {
                            pairs[out + count] = vec4<u32>(0u, 0u, 0u, j);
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
    let i = pair_index(wid, nwg, lid);
    if i >= P.n {
        return;
    }
    atomicStore(&cnt[P.c_ncount + i], visit(i, 0u, false));
    atomicStore(&cnt[P.c_rev_count + i], 0u);
    atomicStore(&cnt[P.c_rev_fill + i], 0u);
    if i == 0u {
        atomicStore(&cnt[P.c_ncount + P.n], 0u);
        atomicStore(&cnt[P.c_rev_count + P.n], 0u);
    }
}

// After the scan of the counts: the new pair total, checked against the capacity. An overflow halts
// the engine at the start of this step (nothing else runs until the host grows the buffers).
@compute @workgroup_size(1)
fn nb_finish() {
    if S.building == 0u {
        return;
    }
    let q = 1u - S.parity;
    let total = idx[P.off_own + q * (P.n + 1u) + P.n];
    if total > P.cap {
        S.halt = HALT_OVERFLOW;
        S.overflow = total;
        S.building = 0u;
        S.steps_done -= P.count_step;
        zero_all_args();
        return;
    }
    S.npairs = total;
    set_pair_args(ARGS_PAIRS, (total + WG - 1u) / WG);
}

@compute @workgroup_size(WG)
fn nb_fill(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = pair_index(wid, nwg, lid);
    if i >= P.n {
        return;
    }
    let p = S.parity;
    let q = 1u - p;
    let start = idx[P.off_own + q * (P.n + 1u) + i];
    let base = q * P.cap + start;
    let m = visit(i, base, true);
    for (var a = 1u; a < m; a++) {
        let key = pairs[base + a];
        var b = a;
        while b > 0u && pairs[base + b - 1u].w > key.w {
            pairs[base + b] = pairs[base + b - 1u];
            b--;
        }
        pairs[base + b] = key;
    }
    // Both segments are sorted by j: one merge finds every old contact. An old pair missing from
    // the new list is farther apart than r_i + r_j + skin, so its spring is rightly forgotten.
    let ob = p * P.cap;
    var o = idx[P.off_own + p * (P.n + 1u) + i];
    let oe = idx[P.off_own + p * (P.n + 1u) + i + 1u];
    for (var a = 0u; a < m; a++) {
        let j = pairs[base + a].w;
        while o < oe && (pairs[ob + o].w & JMASK) < j {
            o++;
        }
        if o < oe && (pairs[ob + o].w & JMASK) == j && (pairs[ob + o].w & CONTACT) != 0u {
            pairs[base + a] = vec4<u32>(pairs[ob + o].xyz, j | CONTACT);
        }
        var slot: PairForce;
        slot.i = i;
        pforce[start + a] = slot;
        atomicAdd(&cnt[P.c_rev_count + j], 1u);
    }
}

@compute @workgroup_size(WG)
fn nb_rev_fill(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = pair_index(wid, nwg, lid);
    if i >= P.n {
        return;
    }
    let q = 1u - S.parity;
    let s = idx[P.off_own + q * (P.n + 1u) + i];
    let e = idx[P.off_own + q * (P.n + 1u) + i + 1u];
    for (var k = s; k < e; k++) {
        let j = pairs[q * P.cap + k].w & JMASK;
        let r = idx[P.off_rev_start + j] + atomicAdd(&cnt[P.c_rev_fill + j], 1u);
        idx[P.off_rev + r] = k;
    }
}

// Sort each reverse segment by pair index (the atomics above filled it in any order), and restart
// the displacement since the last build.
@compute @workgroup_size(WG)
fn nb_rev_sort(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let j = pair_index(wid, nwg, lid);
    if j >= P.n {
        return;
    }
    let s = idx[P.off_rev_start + j];
    let e = idx[P.off_rev_start + j + 1u];
    for (var a = s + 1u; a < e; a++) {
        let key = idx[P.off_rev + a];
        var b = a;
        while b > s && idx[P.off_rev + b - 1u] > key {
            idx[P.off_rev + b] = idx[P.off_rev + b - 1u];
            b--;
        }
        idx[P.off_rev + b] = key;
    }
    body[j].disp = vec4<f32>(0.0);
}

@compute @workgroup_size(1)
fn nb_flip() {
    if S.building == 0u {
        return;
    }
    S.parity = 1u - S.parity;
    S.lb_hi = P.l_hi;
    S.lb_lo = P.l_lo;
    S.building = 0u;
}
