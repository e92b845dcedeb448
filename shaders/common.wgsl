// Layouts shared by every kernel. `src/engine/gpu/buffers.rs` holds the bytemuck twins of these
// structs; a field added here must be added there in the same place (its layout test reflects
// this file with naga and compares every member's offset and size).
//
// Positions are 64-bit fixed-point reduced coordinates: `hi` holds the top 32 bits of s ∈ [0,1), `lo`
// the next 32. The wrapping difference of two `hi:lo` words is the minimum image, and a per-step
// displacement of 1e-9 m in a 0.07 m cell (≈ 60 units of `hi`) keeps ~32 further bits in `lo`, so
// neither the affine field (which lives in the cell length only) nor the fluctuations are rounded away.

// The contact law's sub-model codes and whether rolling resistance acts, fixed when the pipelines
// are made (twin: `device::Specialisation::of`, from the same `ContactLaw` that fills the
// uniform's codes): a branch on a constant folds away, a branch on the uniform cost lavapipe
// about 15 % of a step (docs/gpu.md).
override NORMAL_MODEL: u32 = 0u;
override TANGENTIAL_MODEL: u32 = 0u;
override DAMPING_MODEL: u32 = 0u;
override ROLLING: bool = false;

// What differs between the systems of one engine at a step (`engine::Batch`): the cell and its
// rates, the friction, the rebuild decision and whether the system runs at all.
struct SysStep {
    // Cell length at the start of the step as a double-float (hi + lo).
    l_hi: vec4<f32>,
    l_lo: vec4<f32>,
    rate: vec4<f32>,
    // 2^32 / L at mid-step: metres → units of `hi`.
    drift: vec4<f32>,
    // Cells per axis for binning; w = their product (≤ ncell_cap).
    nc: vec4<u32>,
    mu: f32,
    // MODE_GUARD, MODE_DECIDE or MODE_IDLE; on a decision (`engine::ListRule`) its horizon (s)
    // and the cell's affine strain over it.
    mode: u32,
    horizon: f32,
    strain_ahead: f32,
    // 0 for a stopped system: its workgroups return at once.
    running: u32,
    // 2·(largest radius) + skin.
    cutoff: f32,
    // Time step (s): 0 for the zero-length step that evaluates the contacts at open.
    dt: f32,
    _pad_a: u32,
}

struct Step {
    n: u32,
    cap: u32,
    count_step: u32,
    ncell_cap: u32,
    // The contact law (shaders/contact.wgsl): each sub-model's code and constant.
    normal_k: f32,
    tangential_k: f32,
    normal_model: u32,
    tangential_model: u32,
    damping_model: u32,
    damping_k: f32,
    skin_hi: f32,
    skin_lo: f32,
    skin: f32,
    wg_n: u32,
    wg_cells: u32,
    wg_scan_cells: u32,
    wg_scan_n: u32,
    off_own: u32,
    off_rev_start: u32,
    off_sorted: u32,
    off_cell_start: u32,
    off_blocks: u32,
    off_rev: u32,
    c_cell_count: u32,
    c_cell_fill: u32,
    c_ncount: u32,
    c_rev_count: u32,
    c_rev_fill: u32,
    red_strong: u32,
    red_part: u32,
    red_tot: u32,
    // Width of the 2-D pair grid in workgroups (see `pair_index`).
    pair_x: u32,
    // FIRE (`engine::Fire`): offset in `red` of the per-workgroup partial sums (two step parities)
    // and of the minimiser state after them; fire = 0 for plain damped dynamics.
    red_fire: u32,
    fire: u32,
    fire_alpha0: f32,
    fire_falpha: f32,
    fire_nmin: u32,
    // Always 0, but unknown to the compiler: `opaque` hides each error-free transform's result
    // behind it.
    zero: u32,
    // Systems in the engine, and the words (elements) each one's share of a buffer takes: every
    // system has the same layout, system s's at s times the stride.
    nsys: u32,
    s_pairs: u32,
    s_pforce: u32,
    s_idx: u32,
    s_cnt: u32,
    s_red: u32,
    // Rolling resistance (`Rolling::gpu`): μr, k_r/kn, η_r, density; μr = 0 without one. With it
    // each system's pair records hold the rolling springs after both lists (at + 2 cap) and
    // its force slots the rolling moments after the forces (at + cap).
    roll: vec4<f32>,
    sys: array<SysStep, MAX_SYSTEMS>,
}

struct Status {
    halt: u32,
    // Pair count that did not fit, when a build overflowed.
    overflow: u32,
    // Which half of `pairs` and of the `own` CSR holds the current list.
    parity: u32,
    npairs: u32,
    steps_done: u32,
    rebuilds: u32,
    force_rebuild: u32,
    // Largest |displacement|² since the last build, as f32 bits: non-negative floats order like
    // their bits, so an integer atomicMax is an exact, order-independent float max.
    maxd2: atomic<u32>,
    lb_hi: vec4<f32>,
    lb_lo: vec4<f32>,
    // Whether the current step rebuilds the list (set by nb_decide, cleared on overflow).
    building: u32,
    // Largest |v|² and per-step |Δv|² since the last decision, as f32 bits (see maxd2).
    vmax2: atomic<u32>,
    dvmax2: atomic<u32>,
    _pad0: u32,
}

struct Body {
    hi: vec4<u32>,
    lo: vec4<u32>,
    v: vec4<f32>,
    w: vec4<f32>,
    // Displacement since the last build (m).
    disp: vec4<f32>,
}

struct Props {
    r_hi: f32,
    r_lo: f32,
    // Leapfrog kick v⁺ = a·v⁻ + b·F for translation (kick_*) and rotation (spin_*): `engine::Kick`.
    kick_a: f32,
    kick_b: f32,
    spin_a: f32,
    spin_b: f32,
    m: f32,
    inertia: f32,
}

// Per-contact force slot, written by `forces` and gathered by `integrate`.
struct PairForce {
    f: vec3<f32>,
    i: u32,
    t: vec3<f32>,
    _pad: u32,
}

struct PartOut {
    f: vec4<f32>,
    t: vec4<f32>,
}

struct ScanSel {
    in_off: u32,
    out_off: u32,
    len: u32,
    parity_stride: u32,
}

// Pair record (vec4<u32>): xyz = bits of the tangential force on i, w = j | flags (JMASK,
// CONTACT, SLIDING). These, the argument slots (ARGS_*), the workgroup sizes (WG, WG_SCAN), the
// halt reasons (HALT_*) and the totals layout (T_*, NQ) come from the generated prelude
// (src/engine/gpu/shared.rs).

// The bindings (P, ST, body, …, SC, args) are declared by the generated prelude too
// (src/engine/gpu/bindings.rs).

// The system a workgroup works for and where its share of each buffer starts (in elements):
// bodies, properties and per-particle outputs (bn), pair records (bp), force slots (bf), index
// words (bx), counters (bc) and reduction words (br). Every kernel calls `enter` first.
var<private> sy: u32;
var<private> bn: u32;
var<private> bp: u32;
var<private> bf: u32;
var<private> bx: u32;
var<private> bc: u32;
var<private> br: u32;
// The system's cell length (double-float) and cell counts, loaded once: the pair geometry and the
// neighbour search read them for every candidate.
var<private> cell_hi: vec4<f32>;
var<private> cell_lo: vec4<f32>;
var<private> ncell: vec4<u32>;

fn enter(z: u32) {
    let s = z;
    sy = s;
    bn = s * P.n;
    bp = s * P.s_pairs;
    bf = s * P.s_pforce;
    bx = s * P.s_idx;
    bc = s * P.s_cnt;
    br = s * P.s_red;
    cell_hi = P.sys[s].l_hi;
    cell_lo = P.sys[s].l_lo;
    ncell = P.sys[s].nc;
}

// ---- fixed-point positions, in integers (both geometry files build on these) ----

// The minimum-image difference of coordinate k from i to j in units of `hi`: its signed whole
// units and the 32 bits of its fraction.
struct FixedDiff {
    hi: i32,
    lo: u32,
}

fn fixed_diff(bi: Body, bj: Body, k: u32) -> FixedDiff {
    let borrow = select(0u, 1u, bj.lo[k] < bi.lo[k]);
    return FixedDiff(bitcast<i32>(bj.hi[k] - bi.hi[k] - borrow), bj.lo[k] - bi.lo[k]);
}

// hi:lo moved by `whole` units of `hi` and `frac` 2^-32 units, with the carry out of lo
// (`fixed_step`'s end in either precision).
fn fixed_add(hi: u32, lo: u32, whole: i32, frac: u32) -> vec2<u32> {
    let l = lo + frac;
    let carry = select(0u, 1u, l < frac);
    return vec2<u32>(hi + bitcast<u32>(whole) + carry, l);
}

// ---- double-float arithmetic (value = x + y, |y| ≤ ulp(x)/2) ----
// The split masks mantissa bits instead of Dekker's 4097·a trick, so that a driver contracting a·b+c
// into an fma cannot change it; every product of split halves is exact.
// WGSL lets a compiler fuse a rounded product into the sum that uses it and reassociate sums
// (gpuweb#2402), and naga marks nothing NoContraction: `x.x * y.x - p` may become
// fma(-a, b, x.x * y.x), and two_sum's `b - (s - a)` may become `(a + b) - s` = 0, so the
// double-float silently collapses to f32 (NVIDIA's compiler folds an inlined compensated sum so:
// shader-slang/slang#12285). So every rounded result of an error-free transform goes through
// `opaque`, each intermediate included: a bit-XOR with P.zero, which the compiler cannot see is 0,
// so it must round the operation there and cannot look through it to its operands. (`df_canary`
// checks every transform on the device; `gpu::canary::opaque_pins` lists the pins.)

fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ P.zero);
}

fn df_split(a: f32) -> vec2<f32> {
    let h = bitcast<f32>(bitcast<u32>(a) & 0xfffff000u);
    return vec2<f32>(h, opaque(a - h));
}

// Knuth's two_sum: s + e = a + b exactly.
fn two_sum(a: f32, b: f32) -> vec2<f32> {
    let s = opaque(a + b);
    let bb = opaque(s - a);
    let aa = opaque(s - bb);
    let ea = opaque(a - aa);
    let eb = opaque(b - bb);
    return vec2<f32>(s, opaque(ea + eb));
}

// Dekker's fast two_sum, for |a| ≥ |b|: s + e = a + b exactly.
fn quick_two_sum(a: f32, b: f32) -> vec2<f32> {
    let s = opaque(a + b);
    let bb = opaque(s - a);
    return vec2<f32>(s, opaque(b - bb));
}

// p + e = a·b exactly (the split halves' products are exact, each sum of them too).
fn two_prod(a: f32, b: f32) -> vec2<f32> {
    let p = opaque(a * b);
    let x = df_split(a);
    let y = df_split(b);
    let hh = opaque(x.x * y.x);
    let hl = opaque(x.x * y.y);
    let lh = opaque(x.y * y.x);
    let ll = opaque(x.y * y.y);
    let e1 = opaque(hh - p);
    let e2 = opaque(e1 + hl);
    let e3 = opaque(e2 + lh);
    return vec2<f32>(p, opaque(e3 + ll));
}

// The accurate sum of two double-floats (both parts' errors kept).
fn df_add(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let s = two_sum(a.x, b.x);
    let t = two_sum(a.y, b.y);
    let u = quick_two_sum(s.x, opaque(s.y + t.x));
    return quick_two_sum(u.x, opaque(t.y + u.y));
}

fn df_sub(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return df_add(a, -b);
}

fn df_mul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let p = two_prod(a.x, b.x);
    let cross = opaque(opaque(a.x * b.y) + opaque(a.y * b.x));
    return quick_two_sum(p.x, opaque(p.y + cross));
}

// A sphere's radius as a double-float (the pair geometry's radii, either precision).
fn radius_df(i: u32) -> vec2<f32> {
    return vec2<f32>(props[bn + i].r_hi, props[bn + i].r_lo);
}

// Pair, particle and cell kernels run on a 2-D grid of 64-wide workgroups, P.pair_x across, so
// that lists and samples beyond 65 535 workgroups (4.2 M pairs or spheres) fit one dispatch.
// Linear workgroup index, and the pair (particle, cell) a thread handles:
fn pair_group(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.x + wid.y * nwg.x;
}

fn pair_index(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return pair_group(wid, nwg) * WG + lid.x;
}
