//! A lone frame's substitution kernels (three columns, four rows of a supernode) as
//! AVX2 lanes. With three columns the scalar loops cannot fill a vector, so the lanes
//! run across what is independent: forward, the four rows' sums (each row's chain of
//! subtractions keeps its order); backward, four of the supernode's columns at once
//! (each entry's products summed as the scalar loop sums them). Multiplies and
//! subtractions stay separate (no fused multiply-add), so every entry gets the scalar
//! loop's bits, and a lone frame stays the frame of a batch.

use std::cell::Cell;

/// The rows of a supernode the kernels take at once (the substitution's group).
pub(super) const ROWS: usize = 4;

/// Whether this CPU runs the kernels (checked once; a cached load after that).
#[inline(always)]
pub(super) fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Below this many columns there is no chunk of four for the lanes: the scalar loops
/// do it all (at 640 K triangles 54 K of the 99 K supernodes have one column).
pub(super) const MIN_COLUMNS: usize = 4;

/// `acc[j][w] −= Σₖ l[j][k] · y[k][w]` for four rows, k ascending: the four rows are
/// the lanes, four columns of L turned into lanes by a 4 × 4 transpose.
///
/// # Safety
/// The CPU must have AVX2 ([`available`]); every `l[j]` holds at least `y.len()`
/// entries, and no other thread writes `y` meanwhile.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn sub_dots(acc: &mut [[f64; 3]; ROWS], l: [&[f64]; ROWS], y: &[Cell<[f64; 3]>]) {
    use std::arch::x86_64::*;
    let n = y.len();
    debug_assert!(l.iter().all(|r| r.len() >= n));
    // `Cell<[f64; 3]>` is `[f64; 3]` in memory (transparent).
    let yp = y.as_ptr().cast::<f64>();
    let lane = |w: usize| _mm256_setr_pd(acc[0][w], acc[1][w], acc[2][w], acc[3][w]);
    let mut a = [lane(0), lane(1), lane(2)];
    let mut k = 0;
    while k + 4 <= n {
        let r = l.map(|row| _mm256_loadu_pd(row.as_ptr().add(k)));
        let lo01 = _mm256_unpacklo_pd(r[0], r[1]);
        let hi01 = _mm256_unpackhi_pd(r[0], r[1]);
        let lo23 = _mm256_unpacklo_pd(r[2], r[3]);
        let hi23 = _mm256_unpackhi_pd(r[2], r[3]);
        // Column k + i of the four rows.
        let cols = [
            _mm256_permute2f128_pd::<0x20>(lo01, lo23),
            _mm256_permute2f128_pd::<0x20>(hi01, hi23),
            _mm256_permute2f128_pd::<0x31>(lo01, lo23),
            _mm256_permute2f128_pd::<0x31>(hi01, hi23),
        ];
        for (i, c) in cols.into_iter().enumerate() {
            let yk = yp.add(3 * (k + i));
            for (w, a) in a.iter_mut().enumerate() {
                *a = _mm256_sub_pd(*a, _mm256_mul_pd(c, _mm256_broadcast_sd(&*yk.add(w))));
            }
        }
        k += 4;
    }
    let mut out = [[0.0; 4]; 3];
    for (o, a) in out.iter_mut().zip(a) {
        _mm256_storeu_pd(o.as_mut_ptr(), a);
    }
    for (j, acc) in acc.iter_mut().enumerate() {
        *acc = [out[0][j], out[1][j], out[2][j]];
    }
    for (k, yk) in y.iter().enumerate().skip(k) {
        let yk = yk.get();
        for j in 0..ROWS {
            let ljk = l[j][k];
            for w in 0..3 {
                acc[j][w] -= ljk * yk[w];
            }
        }
    }
}

/// `cols[k][w] −= (l₀[k]·xr₀[w] + l₁[k]·xr₁[w]) + (l₂[k]·xr₂[w] + l₃[k]·xr₃[w])` for
/// every k: four columns' twelve numbers (contiguous in `cols`) as three vectors, each
/// row's entries spread to match.
///
/// # Safety
/// The CPU must have AVX2 ([`available`]); every `l[j]` holds at least `cols.len()`
/// entries, and no other thread reads or writes `cols` meanwhile.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn sub_products(
    cols: &[Cell<[f64; 3]>],
    l: [&[f64]; ROWS],
    xr: [[f64; 3]; ROWS],
) {
    use std::arch::x86_64::*;
    let n = cols.len();
    debug_assert!(l.iter().all(|r| r.len() >= n));
    // Through the cells' `UnsafeCell`: writes via a shared slice are theirs to allow.
    let cp = cols.as_ptr().cast::<f64>().cast_mut();
    // The twelve numbers of columns k..k + 4 are (k, w) = (0,0) (0,1) (0,2) (1,0) │
    // (1,1) (1,2) (2,0) (2,1) │ (2,2) (3,0) (3,1) (3,2): per row, xr's entries in that
    // order, and L's entries spread by the same pattern.
    let x = xr.map(|x| {
        [
            _mm256_setr_pd(x[0], x[1], x[2], x[0]),
            _mm256_setr_pd(x[1], x[2], x[0], x[1]),
            _mm256_setr_pd(x[2], x[0], x[1], x[2]),
        ]
    });
    let mut k = 0;
    while k + 4 <= n {
        let r = l.map(|row| _mm256_loadu_pd(row.as_ptr().add(k)));
        let spread = r.map(|r| {
            [
                _mm256_permute4x64_pd::<0x40>(r),
                _mm256_permute4x64_pd::<0xA5>(r),
                _mm256_permute4x64_pd::<0xFE>(r),
            ]
        });
        for p in 0..3 {
            let prod = |j: usize| _mm256_mul_pd(spread[j][p], x[j][p]);
            let sum = _mm256_add_pd(
                _mm256_add_pd(prod(0), prod(1)),
                _mm256_add_pd(prod(2), prod(3)),
            );
            let at = cp.add(3 * k + 4 * p);
            _mm256_storeu_pd(at, _mm256_sub_pd(_mm256_loadu_pd(at), sum));
        }
        k += 4;
    }
    for (k, xk) in cols.iter().enumerate().skip(k) {
        let mut v = xk.get();
        for w in 0..3 {
            v[w] -= (l[0][k] * xr[0][w] + l[1][k] * xr[1][w])
                + (l[2][k] * xr[2][w] + l[3][k] * xr[3][w]);
        }
        xk.set(v);
    }
}
