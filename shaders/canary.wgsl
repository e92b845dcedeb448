// Canary of the error-free transforms (shaders/common.wgsl): for each case (a, b, c, d) in `red`,
// CANARY_WORDS words a case, it writes after them two_prod(a, b), two_sum(a, b),
// quick_two_sum(a, b) (the larger magnitude first), df_add(a + c, b + d), df_mul(a + c, b + d),
// each as (hi, lo), and fixed_step from the position hi:lo = bits of (c, d) by a·b units, as
// 16-bit halves (exact in f32), for the host to check against f64 (`gpu::df_canary`,
// tests/gpu.rs). A driver that fuses or reassociates across `opaque` shows here first, before the
// pair geometry drifts from the CPU's.

fn put2(o: u32, x: vec2<f32>) {
    red[o] = x.x;
    red[o + 1u] = x.y;
}

fn put_word(o: u32, w: u32) {
    red[o] = f32(w >> 16u);
    red[o + 1u] = f32(w & 0xffffu);
}

@compute @workgroup_size(WG)
fn df_canary(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if k >= P.n {
        return;
    }
    let o = k * CANARY_WORDS;
    let a = red[o];
    let b = red[o + 1u];
    let c = red[o + 2u];
    let d = red[o + 3u];
    put2(o + 4u, two_prod(a, b));
    put2(o + 6u, two_sum(a, b));
    let big = select(b, a, abs(a) >= abs(b));
    let small = select(a, b, abs(a) >= abs(b));
    put2(o + 8u, quick_two_sum(big, small));
    put2(o + 10u, df_add(vec2<f32>(a, c), vec2<f32>(b, d)));
    put2(o + 12u, df_mul(vec2<f32>(a, c), vec2<f32>(b, d)));
    let x = fixed_step(bitcast<u32>(c), bitcast<u32>(d), a, b);
    put_word(o + 14u, x.x);
    put_word(o + 16u, x.y);
}
