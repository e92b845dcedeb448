// Canary of the double-float error-free transforms (shaders/common.wgsl): two_prod, two_sum and
// df_mul of each case (a, b, c, d) in `red`, CANARY_WORDS words a case, written after it, for the
// host to check against f64 (`gpu::df_canary`, tests/gpu.rs). A driver that fuses or reassociates
// across `opaque` shows here first, before the pair geometry drifts from the CPU's.

@compute @workgroup_size(WG)
fn df_canary(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if k >= P.n {
        return;
    }
    let o = k * CANARY_WORDS;
    let a = red[o];
    let b = red[o + 1u];
    let p = two_prod(a, b);
    let s = two_sum(a, b);
    let m = df_mul(vec2<f32>(a, red[o + 2u]), vec2<f32>(b, red[o + 3u]));
    red[o + 4u] = p.x;
    red[o + 5u] = p.y;
    red[o + 6u] = s.x;
    red[o + 7u] = s.y;
    red[o + 8u] = m.x;
    red[o + 9u] = m.y;
}
