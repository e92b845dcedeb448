// Cell-list binning by counting sort (integer atomics only), and the three-kernel exclusive prefix
// scan shared with the neighbour build. CPU twin: the counting sort at the top of
// `Bins::new` (src/engine/cpu/list.rs); the tests compare the pairs that come out of it.

// floor(h · m / 2^32) exactly, for m < 2^16: the cell of a fixed-point coordinate along one axis.
fn cell_axis(h: u32, m: u32) -> u32 {
    let a = h >> 16u;
    let b = h & 0xffffu;
    return (a * m + ((b * m) >> 16u)) >> 16u;
}

fn cell_of(hi: vec4<u32>) -> vec3<u32> {
    return vec3<u32>(cell_axis(hi.x, ncell.x), cell_axis(hi.y, ncell.y), cell_axis(hi.z, ncell.z));
}

fn flat_cell(c: vec3<u32>) -> u32 {
    return (c.x * ncell.y + c.y) * ncell.z + c.z;
}

@compute @workgroup_size(WG)
fn bin_clear(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    if !building(wid.z) {
        return;
    }
    let c = pair_index(wid, nwg, lid);
    if c <= P.ncell_cap {
        atomicStore(&cnt[bc + P.c_cell_count + c], 0u);
    }
    if c < P.ncell_cap {
        atomicStore(&cnt[bc + P.c_cell_fill + c], 0u);
    }
}

@compute @workgroup_size(WG)
fn bin_count(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = rebuild_body(wid, nwg, lid);
    if i == P.n {
        return;
    }
    let c = flat_cell(cell_of(body[bn + i].hi));
    body[bn + i].hi.w = c;
    atomicAdd(&cnt[bc + P.c_cell_count + c], 1u);
}

// The order within a cell depends on atomic scheduling; the neighbour build sorts what it finds, so
// the resulting list does not.
@compute @workgroup_size(WG)
fn bin_scatter(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = rebuild_body(wid, nwg, lid);
    if i == P.n {
        return;
    }
    let c = body[bn + i].hi.w;
    let slot = idx[bx + P.off_cell_start + c] + atomicAdd(&cnt[bc + P.c_cell_fill + c], 1u);
    idx[bx + P.off_sorted + slot] = i;
}

// Enter system s's workgroup: whether it rebuilds its list at this step (the binning, the scans
// and the list kernels do nothing for the others).
fn building(s: u32) -> bool {
    enter(s);
    return P.sys[s].running != 0u && ST[s].building != 0u;
}

// Enter system wid.z's workgroup: the body this invocation handles where the system rebuilds its
// list at this step, else P.n (none).
fn rebuild_body(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    if !building(wid.z) {
        return P.n;
    }
    return min(pair_index(wid, nwg, lid), P.n);
}

// ---- exclusive scan of cnt[in_off ..][..len] into idx[out ..], in blocks of 256 ----

var<workgroup> sh: array<u32, WG_SCAN>;
var<workgroup> wg_flag: u32;

fn scan_out() -> u32 {
    return bx + SC.out_off + (1u - ST[sy].parity) * SC.parity_stride;
}

// `building(s)` as a value uniform across the workgroup, for a kernel with barriers: every
// invocation enters (the private bases are per invocation), invocation `lid` 0 writes the flag
// and all read it.
fn building_uniformly(s: u32, lid: u32) -> bool {
    let on = building(s);
    if lid == 0u {
        wg_flag = select(0u, 1u, on);
    }
    return workgroupUniformLoad(&wg_flag) != 0u;
}

// Inclusive Hillis–Steele scan of sh; every invocation of the workgroup must call it.
fn scan_shared(lid: u32) {
    for (var o = 1u; o < WG_SCAN; o <<= 1u) {
        var t = 0u;
        if lid >= o {
            t = sh[lid - o];
        }
        workgroupBarrier();
        sh[lid] += t;
        workgroupBarrier();
    }
}

@compute @workgroup_size(WG_SCAN)
fn scan_local(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    if !building_uniformly(wid.z, lid.x) {
        return;
    }
    let g = wid.x * WG_SCAN + lid.x;
    var v = 0u;
    if g < SC.len {
        v = atomicLoad(&cnt[bc + SC.in_off + g]);
    }
    sh[lid.x] = v;
    workgroupBarrier();
    scan_shared(lid.x);
    if g < SC.len {
        idx[scan_out() + g] = sh[lid.x] - v;
    }
    if lid.x == WG_SCAN - 1u {
        idx[bx + P.off_blocks + wid.x] = sh[WG_SCAN - 1u];
    }
}

// One workgroup scans the block totals with a running carry, so any length works.
@compute @workgroup_size(WG_SCAN)
fn scan_blocks(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    if !building_uniformly(wid.z, lid.x) {
        return;
    }
    let nb = (SC.len + WG_SCAN - 1u) / WG_SCAN;
    var carry = 0u;
    for (var base = 0u; base < nb; base += WG_SCAN) {
        let k = base + lid.x;
        var v = 0u;
        if k < nb {
            v = idx[bx + P.off_blocks + k];
        }
        sh[lid.x] = v;
        workgroupBarrier();
        scan_shared(lid.x);
        if k < nb {
            idx[bx + P.off_blocks + k] = carry + sh[lid.x] - v;
        }
        carry += sh[255];
        workgroupBarrier();
    }
}

@compute @workgroup_size(WG_SCAN)
fn scan_add(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    if !building(wid.z) {
        return;
    }
    let g = wid.x * WG_SCAN + lid.x;
    if g < SC.len {
        idx[scan_out() + g] += idx[bx + P.off_blocks + wid.x];
    }
}

// scan_blocks and scan_add in one pass, where the blocks' totals fit one workgroup (the host
// picks it by the scan's length, `bin::record_scan`): each workgroup adds up the totals of the
// blocks before its own itself. Integer sums, so the same offsets as the two passes.
@compute @workgroup_size(WG_SCAN)
fn scan_add_fused(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    if !building_uniformly(wid.z, lid.x) {
        return;
    }
    var v = 0u;
    if lid.x < wid.x {
        v = idx[bx + P.off_blocks + lid.x];
    }
    sh[lid.x] = v;
    workgroupBarrier();
    scan_shared(lid.x);
    let g = wid.x * WG_SCAN + lid.x;
    if g < SC.len {
        idx[scan_out() + g] += sh[WG_SCAN - 1u];
    }
}
