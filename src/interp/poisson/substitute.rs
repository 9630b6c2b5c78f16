//! The two triangular solves L y = b, Lᵀ x = y for W interleaved columns (three for a
//! frame, three per frame of a batch), over a factor by columns or by supernodes; the
//! AVX-512 and AVX2 builds of the same loops are picked at run time.

use super::factor::Own;
#[cfg(doc)]
use super::BATCH_FRAMES;

impl Own {
    /// Solves L Lᵀ x = b in place for W interleaved columns: three for a frame,
    /// 3·[`BATCH_FRAMES`] for a batch. Each column's arithmetic is the same whatever W.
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
            Own::Supernodes {
                start,
                pattern_ptr,
                pattern,
                val_ptr,
                values,
                diag_inv,
            } => {
                let ns = start.len() - 1;
                let block = |s: usize| {
                    let (a, b) = (start[s] as usize, start[s + 1] as usize);
                    Block {
                        a,
                        nc: b - a,
                        rows: &pattern[pattern_ptr[s] as usize..pattern_ptr[s + 1] as usize],
                        v: &values[val_ptr[s]..val_ptr[s + 1]],
                        diag_inv: &diag_inv[a..b],
                    }
                };
                for s in 0..ns {
                    forward_block(&block(s), x);
                }
                for s in (0..ns).rev() {
                    backward_block(&block(s), x);
                }
            }
        }
    }
}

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
    y: &[[f64; W]],
) {
    let l = l.map(|row| &row[..y.len()]);
    for (k, yk) in y.iter().enumerate() {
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
    a: usize,
    nc: usize,
    rows: &'a [u32],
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
pub(super) fn forward_block<const W: usize>(block: &Block, x: &mut [[f64; W]]) {
    let (a, nc, diag_inv) = (block.a, block.nc, block.diag_inv);
    let row = |i: usize| block.row(i);
    // The diagonal block, four rows at a time: the columns solved before them, then
    // the small triangle among them.
    let mut c = 0;
    while c < nc {
        let g = GROUP.min(nc - c);
        let mut acc = [[0.0; W]; GROUP];
        acc[..g].copy_from_slice(&x[a + c..a + c + g]);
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
                let xk = &x[a + c + k];
                for w in 0..W {
                    y[w] -= l * xk[w];
                }
            }
            let d = diag_inv[c + j];
            x[a + c + j] = y.map(|t| t * d);
        }
        c += g;
    }
    // The rows below, four at a time (distinct rows beyond the supernode's columns).
    let mut groups = block.rows.chunks_exact(GROUP);
    let mut i = nc;
    for r in groups.by_ref() {
        let mut acc: [[f64; W]; GROUP] = std::array::from_fn(|j| x[r[j] as usize]);
        let l = std::array::from_fn(|j| row(i + j));
        sub_dots(&mut acc, l, &x[a..a + nc]);
        for j in 0..GROUP {
            x[r[j] as usize] = acc[j];
        }
        i += GROUP;
    }
    for &r in groups.remainder() {
        let mut acc = [x[r as usize]];
        sub_dots(&mut acc, [row(i)], &x[a..a + nc]);
        x[r as usize] = acc[0];
        i += 1;
    }
}

/// Lᵀ x = y for one supernode: the rows below first, then the diagonal block bottom
/// up.
#[inline(always)]
pub(super) fn backward_block<const W: usize>(block: &Block, x: &mut [[f64; W]]) {
    let (a, nc, diag_inv) = (block.a, block.nc, block.diag_inv);
    let row = |i: usize| block.row(i);
    // x_k −= Σᵢ L_ik x_i over the rows below: four rows' products summed apart from
    // x_k, so its chain of subtractions is a quarter as long.
    let mut groups = block.rows.chunks_exact(GROUP);
    let mut i = nc;
    for r in groups.by_ref() {
        let xr: [[f64; W]; GROUP] = std::array::from_fn(|j| x[r[j] as usize]);
        let l: [&[f64]; GROUP] = std::array::from_fn(|j| row(i + j));
        for (k, xk) in x[a..a + nc].iter_mut().enumerate() {
            let m = [l[0][k], l[1][k], l[2][k], l[3][k]];
            for w in 0..W {
                xk[w] -= (m[0] * xr[0][w] + m[1] * xr[1][w]) + (m[2] * xr[2][w] + m[3] * xr[3][w]);
            }
        }
        i += GROUP;
    }
    for &r in groups.remainder() {
        let xr = x[r as usize];
        for (xk, &l) in x[a..a + nc].iter_mut().zip(row(i)) {
            for w in 0..W {
                xk[w] -= l * xr[w];
            }
        }
        i += 1;
    }
    // The diagonal block bottom up, four rows at a time: the columns solved after
    // them (entries L_kc, k > c, four adjacent in a row), then the triangle among them.
    let mut hi = nc;
    while hi > 0 {
        let g = GROUP.min(hi);
        let lo = hi - g;
        let mut acc = [[0.0; W]; GROUP];
        acc[..g].copy_from_slice(&x[a + lo..a + hi]);
        for k in hi..nc {
            let l = &row(k)[lo..hi];
            let xk = x[a + k];
            for (acc, &l) in acc[..g].iter_mut().zip(l) {
                for w in 0..W {
                    acc[w] -= l * xk[w];
                }
            }
        }
        for j in (0..g).rev() {
            let mut t = acc[j];
            for k in j + 1..g {
                let l = row(lo + k)[lo + j];
                let xk = &x[a + lo + k];
                for w in 0..W {
                    t[w] -= l * xk[w];
                }
            }
            let d = diag_inv[lo + j];
            x[a + lo + j] = t.map(|u| u * d);
        }
        hi = lo;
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
