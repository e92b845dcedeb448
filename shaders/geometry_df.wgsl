// The position step and the pair geometry in double-float (`GpuPrecision::Df`), from the
// error-free transforms of shaders/common.wgsl. shaders/geometry_f64.wgsl is its twin in native
// f64, with the same names and signatures: each kernel module is composed with one of the two
// (`device::module_sources`), so the kernels that call them are one text for both.

// The fixed-point coordinate hi:lo (see the top of shaders/common.wgsl) moved by dx·scale units of `hi`:
// the integer part into hi, the fraction into lo, with carry. The product is rounded once and
// pinned, so that the floor and the fraction are taken of the same value (a product fused into
// `u - floor(u)` would give a fraction of another number, off by up to half an ulp of u).
fn fixed_step(hi: u32, lo: u32, dx: f32, scale: f32) -> vec2<u32> {
    let u = opaque(dx * scale);
    let fl = floor(u);
    let frac = opaque(u - fl);
    return fixed_add(hi, lo, i32(fl), u32(min(frac * 4294967296.0, 4294967040.0)));
}

// Geometry of the pair (i, j) at the current positions: the minimum-image branch from i to j, its
// reduced counterpart (for the affine velocity), and |branch|² as a double-float so that overlaps of
// 1e-6 m are not lost in the cancellation of 4e-3 m distances.
struct Geom {
    x: vec3<f32>,
    ds: vec3<f32>,
    d2: vec2<f32>,
}

fn geom(i: u32, j: u32) -> Geom {
    return geom_of(body[bn + i], body[bn + j]);
}

// `geom` of the bodies a kernel has already read (the force pass reads their velocities too).
fn geom_of(bi: Body, bj: Body) -> Geom {
    var g: Geom;
    g.d2 = vec2<f32>(0.0, 0.0);
    for (var k = 0u; k < 3u; k++) {
        let f = fixed_diff(bi, bj, k);
        // hi = a·2^16 + b with both halves exact in f32, so the sum is exact as a double-float.
        let a = f.hi >> 16u;
        let b = bitcast<u32>(f.hi) & 0xffffu;
        var d = two_sum(f32(a) * 65536.0, f32(b));
        d = df_add(d, vec2<f32>(f32(f.lo) * 2.3283064365386963e-10, 0.0));
        let lk = vec2<f32>(cell_hi[k], cell_lo[k]) * 2.3283064365386963e-10;
        let x = df_mul(d, lk);
        g.d2 = df_add(g.d2, df_mul(x, x));
        g.x[k] = x.x + x.y;
        g.ds[k] = (d.x + d.y) * 2.3283064365386963e-10;
    }
    return g;
}

// R² − d² for a sum of radii R as a double-float, rounded to f32 once at the end: positive when the
// spheres are closer than R.
fn gap2(r: vec2<f32>, g: Geom) -> f32 {
    let e = df_sub(df_mul(r, r), g.d2);
    return e.x + e.y;
}
