//! The two triangular solves L y = b, Lᵀ x = y for W interleaved columns (three for a
//! frame, three per frame of a batch), over a factor by columns or by supernodes; the
//! AVX-512 and AVX2 builds of the same loops are picked at run time.

use std::cell::Cell;
use std::ops::Range;

use super::factor::{Own, Supernodes};
use super::lanes3;

impl Own {
    /// Solves L Lᵀ x = b in place for W interleaved columns: three for a frame,
    /// three per frame for a batch. Each column's arithmetic is the same whatever W.
    pub(super) fn substitute<const W: usize>(&self, x: &mut [[f64; W]]) {
        #[cfg(target_arch = "x86_64")]
        if W > 3 {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F (checked just above).
                return unsafe { self.substitute_avx512(x) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                return unsafe { self.substitute_avx2(x) };
            }
        }
        self.substitute_any(x)
    }

    /// [`Self::substitute`] compiled for AVX-512 and AVX2: a batch's rows are long
    /// enough to fill eight lanes or four (×16 the cat: 5.8 ms a batched frame's
    /// substitution with AVX2, 4.7 with AVX-512). No fused multiply-add (not enabled),
    /// so the same bits as without.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn substitute_avx512<const W: usize>(&self, x: &mut [[f64; W]]) {
        self.substitute_any(x)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn substitute_avx2<const W: usize>(&self, x: &mut [[f64; W]]) {
        self.substitute_any(x)
    }

    #[inline(always)]
    fn substitute_any<const W: usize>(&self, x: &mut [[f64; W]]) {
        match self {
            Own::Columns {
                col_ptr,
                row_idx,
                values,
                diag_inv,
            } => substitute_columns(col_ptr, row_idx, values, diag_inv, x),
            Own::Supernodes(sn) => {
                let x = Cell::from_mut(x).as_slice_of_cells();
                for s in 0..sn.count() {
                    forward_block(&sn.block(s), x);
                }
                for s in (0..sn.count()).rev() {
                    if s > 0 {
                        sn.prefetch_block(s - 1);
                    }
                    backward_block(&sn.block(s), x);
                }
            }
        }
    }
}

impl Supernodes {
    pub(super) fn count(&self) -> usize {
        self.start.len() - 1
    }

    /// Asks for the first [`PREFETCH_LINES`] cache lines of supernode `s`'s entries
    /// and its first rows (a hint). The backward pass walks the supernodes down while
    /// each one's entries run up in memory, a saw the hardware prefetcher does not
    /// follow: asking for the next supernode's entries while this one is solved took
    /// 12–15 % off a 640 K frame's substitution (256 lines against none, 2026-12-25).
    #[inline(always)]
    pub(super) fn prefetch_block(&self, s: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let v = &self.values[self.val_ptr[s]..self.val_ptr[s + 1]];
            let rows = &self.pattern[self.pattern_ptr[s] as usize..];
            // SAFETY: SSE is part of x86_64; a prefetch is a hint and reads nothing, so
            // an address past the block's end is harmless.
            unsafe {
                for i in 0..=(v.len() / 8).min(PREFETCH_LINES) {
                    _mm_prefetch::<_MM_HINT_T0>(v.as_ptr().wrapping_add(8 * i).cast::<i8>());
                }
                _mm_prefetch::<_MM_HINT_T0>(rows.as_ptr().cast::<i8>());
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = s;
    }

    /// Supernode `s`'s block.
    #[inline(always)]
    pub(super) fn block(&self, s: usize) -> Block<'_> {
        let (a, b) = (self.start[s] as usize, self.start[s + 1] as usize);
        Block {
            a,
            nc: b - a,
            rows: &self.pattern[self.pattern_ptr[s] as usize..self.pattern_ptr[s + 1] as usize],
            v: &self.values[self.val_ptr[s]..self.val_ptr[s + 1]],
            diag_inv: &self.diag_inv[a..b],
        }
    }
}

/// Cache lines (16 KB) of the next supernode asked for before the backward pass
/// reaches it ([`Supernodes::prefetch_block`]): more than 128 gained nothing more.
const PREFETCH_LINES: usize = 256;

/// Rows of a supernode's block that the substitution sums together: each row's sum is
/// a chain of dependent subtractions, so one row at a time waits on their latency;
/// four chains side by side keep the floating-point units busy.
pub(super) const GROUP: usize = 4;

/// `acc[j] −= Σₖ l[j][k] · y[k]` for each of `G` rows, k ascending (each row's
/// arithmetic is the one it gets alone).
#[inline(always)]
pub(super) fn sub_dots<const W: usize, const G: usize>(
    acc: &mut [[f64; W]; G],
    l: [&[f64]; G],
    y: &[Cell<[f64; W]>],
) {
    #[cfg(target_arch = "x86_64")]
    if W == 3 && G == lanes3::ROWS && y.len() >= lanes3::MIN_COLUMNS && lanes3::available() {
        let l: [&[f64]; lanes3::ROWS] = std::array::from_fn(|j| &l[j][..y.len()]);
        // SAFETY: W = 3 and G = lanes3::ROWS (checked above), so the casts are to the same
        // types; the CPU has AVX2 and each row holds y.len() entries (sliced above).
        unsafe {
            let acc = &mut *(acc as *mut [[f64; W]; G]).cast::<[[f64; 3]; lanes3::ROWS]>();
            let y = std::slice::from_raw_parts(y.as_ptr().cast::<Cell<[f64; 3]>>(), y.len());
            return lanes3::sub_dots(acc, l, y);
        }
    }
    sub_dots_scalar(acc, l, y)
}

/// [`sub_dots`] one number at a time.
#[inline(always)]
pub(super) fn sub_dots_scalar<const W: usize, const G: usize>(
    acc: &mut [[f64; W]; G],
    l: [&[f64]; G],
    y: &[Cell<[f64; W]>],
) {
    let l = l.map(|row| &row[..y.len()]);
    for (k, yk) in y.iter().enumerate() {
        let yk = yk.get();
        for j in 0..G {
            let ljk = l[j][k];
            for w in 0..W {
                acc[j][w] -= ljk * yk[w];
            }
        }
    }
}

/// One supernode: columns `a..a + nc`, its diagonal block (`v`'s first `nc` rows,
/// row-major), the rows below it (`rows`, `v`'s next rows) and the reciprocals of its
/// diagonal.
pub(super) struct Block<'a> {
    pub(super) a: usize,
    pub(super) nc: usize,
    pub(super) rows: &'a [u32],
    v: &'a [f64],
    diag_inv: &'a [f64],
}

impl Block<'_> {
    /// Row `i` of the block's entries: the diagonal block's first, then those below.
    #[inline(always)]
    fn row(&self, i: usize) -> &[f64] {
        &self.v[i * self.nc..(i + 1) * self.nc]
    }
}

/// L y = b for one supernode: its diagonal block, then the rows below it.
#[inline(always)]
pub(super) fn forward_block<const W: usize>(block: &Block, x: &[Cell<[f64; W]>]) {
    forward_diagonal(block, x);
    forward_below(block, 0..block.rows.len(), x);
}

/// The supernode's own columns of L y = b: its diagonal block four rows at a time,
/// the columns solved before them, then the small triangle among them.
#[inline(always)]
pub(super) fn forward_diagonal<const W: usize>(block: &Block, x: &[Cell<[f64; W]>]) {
    let (a, nc, diag_inv) = (block.a, block.nc, block.diag_inv);
    let row = |i: usize| block.row(i);
    let mut c = 0;
    while c < nc {
        let g = GROUP.min(nc - c);
        let mut acc = [[0.0; W]; GROUP];
        for (acc, x) in acc[..g].iter_mut().zip(&x[a + c..a + c + g]) {
            *acc = x.get();
        }
        if g == GROUP {
            let l = std::array::from_fn(|j| &row(c + j)[..c]);
            sub_dots(&mut acc, l, &x[a..a + c]);
        } else {
            for (j, acc) in acc[..g].iter_mut().enumerate() {
                sub_dots(std::array::from_mut(acc), [&row(c + j)[..c]], &x[a..a + c]);
            }
        }
        for j in 0..g {
            let mut y = acc[j];
            for k in 0..j {
                let l = row(c + j)[c + k];
                let xk = x[a + c + k].get();
                for w in 0..W {
                    y[w] -= l * xk[w];
                }
            }
            let d = diag_inv[c + j];
            x[a + c + j].set(y.map(|t| t * d));
        }
        c += g;
    }
}

/// The rows `below` (indices into the supernode's rows below its columns) of L y = b,
/// once its columns are solved, four at a time; each row's arithmetic is the same
/// whatever rows go with it.
#[inline(always)]
pub(super) fn forward_below<const W: usize>(
    block: &Block,
    below: Range<usize>,
    x: &[Cell<[f64; W]>],
) {
    let (a, nc) = (block.a, block.nc);
    let row = |i: usize| block.row(i);
    let y = &x[a..a + nc];
    let mut i = nc + below.start;
    let mut groups = block.rows[below].chunks_exact(GROUP);
    for r in groups.by_ref() {
        let mut acc: [[f64; W]; GROUP] = std::array::from_fn(|j| x[r[j] as usize].get());
        let l = std::array::from_fn(|j| row(i + j));
        sub_dots(&mut acc, l, y);
        for j in 0..GROUP {
            x[r[j] as usize].set(acc[j]);
        }
        i += GROUP;
    }
    for &r in groups.remainder() {
        let mut acc = [x[r as usize].get()];
        sub_dots(&mut acc, [row(i)], y);
        x[r as usize].set(acc[0]);
        i += 1;
    }
}

/// Lᵀ x = y for one supernode: the rows below first, then the diagonal block bottom
/// up.
#[inline(always)]
pub(super) fn backward_block<const W: usize>(block: &Block, x: &[Cell<[f64; W]>]) {
    let (a, nc, diag_inv) = (block.a, block.nc, block.diag_inv);
    let row = |i: usize| block.row(i);
    let cols = &x[a..a + nc];
    // x_k −= Σᵢ L_ik x_i over the rows below, four rows at a time.
    let mut groups = block.rows.chunks_exact(GROUP);
    let mut i = nc;
    for r in groups.by_ref() {
        let xr: [[f64; W]; GROUP] = std::array::from_fn(|j| x[r[j] as usize].get());
        sub_products(cols, std::array::from_fn(|j| row(i + j)), xr);
        i += GROUP;
    }
    for &r in groups.remainder() {
        sub_products(cols, [row(i)], [x[r as usize].get()]);
        i += 1;
    }
    // The diagonal block bottom up, four rows at a time: the triangle among them,
    // then their products with the columns before them (rows read in step, as below).
    let mut hi = nc;
    while hi > 0 {
        let lo = hi.saturating_sub(GROUP);
        for j in (lo..hi).rev() {
            let mut t = cols[j].get();
            for (k, xk) in cols.iter().enumerate().take(hi).skip(j + 1) {
                let (l, xk) = (row(k)[j], xk.get());
                for w in 0..W {
                    t[w] -= l * xk[w];
                }
            }
            cols[j].set(t.map(|u| u * diag_inv[j]));
        }
        if lo > 0 {
            // hi − lo = GROUP: only the top group is shorter, and it has no columns
            // before it.
            let xr: [[f64; W]; GROUP] = std::array::from_fn(|j| cols[lo + j].get());
            sub_products(&cols[..lo], std::array::from_fn(|j| row(lo + j)), xr);
        }
        hi = lo;
    }
}

/// `cols[k] −= Σⱼ l[j][k] · xr[j]` for every k: G rows' products summed apart from
/// `cols[k]` (in pairs), so its chain of subtractions is 1/G as long.
#[inline(always)]
fn sub_products<const W: usize, const G: usize>(
    cols: &[Cell<[f64; W]>],
    l: [&[f64]; G],
    xr: [[f64; W]; G],
) {
    #[cfg(target_arch = "x86_64")]
    if W == 3 && G == lanes3::ROWS && cols.len() >= lanes3::MIN_COLUMNS && lanes3::available() {
        let l: [&[f64]; lanes3::ROWS] = std::array::from_fn(|j| &l[j][..cols.len()]);
        // SAFETY: W = 3 and G = lanes3::ROWS (checked above), so the casts are to the same
        // types; the CPU has AVX2 and each row holds cols.len() entries (sliced above).
        unsafe {
            let cols =
                std::slice::from_raw_parts(cols.as_ptr().cast::<Cell<[f64; 3]>>(), cols.len());
            let xr = std::array::from_fn(|j| [xr[j][0], xr[j][1], xr[j][2]]);
            return lanes3::sub_products(cols, l, xr);
        }
    }
    sub_products_scalar(cols, l, xr)
}

/// [`sub_products`] one number at a time.
#[inline(always)]
pub(super) fn sub_products_scalar<const W: usize, const G: usize>(
    cols: &[Cell<[f64; W]>],
    l: [&[f64]; G],
    xr: [[f64; W]; G],
) {
    let l = l.map(|row| &row[..cols.len()]);
    for (k, xk) in cols.iter().enumerate() {
        let mut v = xk.get();
        for w in 0..W {
            v[w] -= if G == GROUP {
                (l[0][k] * xr[0][w] + l[1][k] * xr[1][w])
                    + (l[2][k] * xr[2][w] + l[3][k] * xr[3][w])
            } else {
                (0..G).map(|j| l[j][k] * xr[j][w]).sum::<f64>()
            };
        }
        xk.set(v);
    }
}

/// [`Own::substitute`] of a factor by columns (reciprocal diagonal, strictly lower
/// part).
#[inline(always)]
pub(super) fn substitute_columns<const W: usize>(
    col_ptr: &[u32],
    row_idx: &[u32],
    values: &[f64],
    diag_inv: &[f64],
    x: &mut [[f64; W]],
) {
    let n = diag_inv.len();
    // L y = b, column by column.
    for j in 0..n {
        let d = diag_inv[j];
        let y = x[j].map(|v| v * d);
        x[j] = y;
        let (a, b) = (col_ptr[j] as usize, col_ptr[j + 1] as usize);
        for (&i, &l) in row_idx[a..b].iter().zip(&values[a..b]) {
            let xi = &mut x[i as usize];
            for c in 0..W {
                xi[c] -= l * y[c];
            }
        }
    }
    // Lᵀ x = y, backwards: x_j = (y_j − Σ_i L_ij x_i) / L_jj.
    for j in (0..n).rev() {
        let (a, b) = (col_ptr[j] as usize, col_ptr[j + 1] as usize);
        let mut s = x[j];
        for (&i, &l) in row_idx[a..b].iter().zip(&values[a..b]) {
            let xi = &x[i as usize];
            for c in 0..W {
                s[c] -= l * xi[c];
            }
        }
        let d = diag_inv[j];
        x[j] = s.map(|v| v * d);
    }
}
