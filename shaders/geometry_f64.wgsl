// The position step and the pair geometry in native f64 (`GpuPrecision::F64`, on an adapter with
// SHADER_F64): the twin of shaders/geometry_df.wgsl, the same names and signatures, the
// buffers unchanged (positions stay 64-bit fixed point, the rest f32). Nothing here is an
// error-free transform, so nothing needs an `opaque` pin: a compiler that fuses or reassociates
// these f64 operations moves the result by an f64 rounding, not an f32 one.

const TWO_M32: f64 = 2.3283064365386963e-10lf;

// fixed_step of shaders/geometry_df.wgsl: hi:lo moved by dx·scale units of `hi`. The product of
// two f32s is exact in f64, and so are its floor and fraction (|u| < 2^31), so the fraction
// placed into lo is that of the exact product.
fn fixed_step(hi: u32, lo: u32, dx: f32, scale: f32) -> vec2<u32> {
    let u = f64(dx) * f64(scale);
    let fl = floor(u);
    return fixed_add(hi, lo, i32(fl), u32(min((u - fl) * 4294967296.0lf, 4294967295.0lf)));
}

// The pair (i, j) as shaders/geometry_df.wgsl's `Geom`, with |branch|² also kept whole (`d2w`)
// for `gap2`; `d2` is its double-float split, for the kernels that read `d2.x`.
struct Geom {
    x: vec3<f32>,
    ds: vec3<f32>,
    d2: vec2<f32>,
    d2w: f64,
}

fn geom(i: u32, j: u32) -> Geom {
    return geom_of(body[bn + i], body[bn + j]);
}

// `geom` of the bodies a kernel has already read (the force pass reads their velocities too).
fn geom_of(bi: Body, bj: Body) -> Geom {
    var g: Geom;
    var d2 = 0.0lf;
    for (var k = 0u; k < 3u; k++) {
        let f = fixed_diff(bi, bj, k);
        // The minimum-image difference in units of `hi`, rounded once (53 of its 64 bits).
        let d = f64(f.hi) + f64(f.lo) * TWO_M32;
        let x = d * ((f64(cell_hi[k]) + f64(cell_lo[k])) * TWO_M32);
        d2 += x * x;
        g.x[k] = f32(x);
        g.ds[k] = f32(d * TWO_M32);
    }
    g.d2w = d2;
    let h = f32(d2);
    g.d2 = vec2<f32>(h, f32(d2 - f64(h)));
    return g;
}

// R² − d² for a sum of radii R (a double-float, exact in f64), rounded to f32 once.
fn gap2(r: vec2<f32>, g: Geom) -> f32 {
    let rr = f64(r.x) + f64(r.y);
    return f32(rr * rr - g.d2w);
}
