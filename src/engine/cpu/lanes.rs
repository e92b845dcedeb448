//! AVX2 transposes between rows of four f64 (a `Body` group, a `PairOut` vector, a particle's
//! kicks) and lanes of four items, for the passes that load and store four items side by side.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;

/// Four f64 at `rows[l] + at` for each lane l, transposed: element e of every row in vector e.
/// Half rows are loaded and paired across lanes 0/2 and 1/3, so that only four shuffles are left.
///
/// # Safety
/// The CPU has AVX2, and each `rows[l] + at .. + 4` is readable.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn load_transposed(rows: [*const f64; 4], at: usize) -> [__m256d; 4] {
    let half = |l: usize, o: usize| _mm_loadu_pd(rows[l].add(at + o));
    let pair = |lo: __m128d, hi: __m128d| _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), hi);
    // [r0e0 r0e1 r2e0 r2e1], [r1e0 r1e1 r3e0 r3e1], and the same for elements 2 and 3.
    let (t0, t1) = (pair(half(0, 0), half(2, 0)), pair(half(1, 0), half(3, 0)));
    let (t2, t3) = (pair(half(0, 2), half(2, 2)), pair(half(1, 2), half(3, 2)));
    [
        _mm256_unpacklo_pd(t0, t1),
        _mm256_unpackhi_pd(t0, t1),
        _mm256_unpacklo_pd(t2, t3),
        _mm256_unpackhi_pd(t2, t3),
    ]
}

/// `load_transposed`'s inverse in registers: lanes of elements `[e0, e1, e2, e3]` into the four
/// rows `[e0 e1 e2 e3]` of lanes 0 to 3.
///
/// # Safety
/// The CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn rows_of(e: [__m256d; 4]) -> [__m256d; 4] {
    let [x, y, z, r] = e;
    // [x0 y0 x2 y2], [x1 y1 x3 y3], [z0 r0 z2 r2], [z1 r1 z3 r3]
    let (xy02, xy13) = (_mm256_unpacklo_pd(x, y), _mm256_unpackhi_pd(x, y));
    let (zr02, zr13) = (_mm256_unpacklo_pd(z, r), _mm256_unpackhi_pd(z, r));
    [
        _mm256_permute2f128_pd::<0x20>(xy02, zr02),
        _mm256_permute2f128_pd::<0x20>(xy13, zr13),
        _mm256_permute2f128_pd::<0x31>(xy02, zr02),
        _mm256_permute2f128_pd::<0x31>(xy13, zr13),
    ]
}

/// The four lanes of `v`.
///
/// # Safety
/// The CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn lanes_of(v: __m256d) -> [f64; 4] {
    let mut x = [0.0; 4];
    _mm256_storeu_pd(x.as_mut_ptr(), v);
    x
}

/// `vec3::dot(x, y)` of four lanes, added in its order.
///
/// # Safety
/// The CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn dot3(x: [__m256d; 3], y: [__m256d; 3]) -> __m256d {
    let m = |a: usize| _mm256_mul_pd(x[a], y[a]);
    _mm256_add_pd(_mm256_add_pd(m(0), m(1)), m(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_of_undoes_load_transposed() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let rows: [[f64; 6]; 4] =
            std::array::from_fn(|l| std::array::from_fn(|e| (10 * l + e) as f64));
        // SAFETY: AVX2 checked above; each row holds `at` + 4 elements.
        unsafe {
            let lanes = load_transposed(rows.each_ref().map(|r| r.as_ptr()), 2);
            for (e, v) in lanes.iter().enumerate() {
                let got = lanes_of(*v);
                assert_eq!(got, std::array::from_fn(|l| rows[l][2 + e]));
            }
            for (l, v) in rows_of(lanes).iter().enumerate() {
                let got = lanes_of(*v);
                assert_eq!(got, <[f64; 4]>::try_from(&rows[l][2..6]).unwrap());
            }
        }
    }
}
