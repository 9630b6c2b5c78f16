//! A frame's right-hand side: each triangle's target gradient times its weighted
//! hat-function gradients, summed into the rows of its corners (in blocks that stay
//! in L1; in two halves on two threads for large systems), minus the pins' coupling.

use crate::math::{Point, Vector};

use super::assembly::TriangleGeometry;

/// One triangle's part of the right-hand side: b_r += T · (A ∇φ_k) for each corner k
/// with a reduced row r (16 bytes: a frame streams through these). A ∇φ₀ and A ∇φ₁
/// (weighted area) are in `term_grads`; A ∇φ₂ = −(A ∇φ₀ + A ∇φ₁).
#[derive(Clone, Copy, Debug)]
pub(super) struct RhsTerm {
    pub(super) triangle: u32,
    /// Reduced row of each corner, `u32::MAX` for pinned corners.
    pub(super) rows: [u32; 3],
}

/// Per non-degenerate triangle: its rows and its area-weighted gradients (the third is
/// minus the sum of the two).
fn rhs_terms(
    triangles: &[Option<TriangleGeometry>],
    row: &[Option<u32>],
) -> (Vec<RhsTerm>, Vec<[Vector; 2]>) {
    triangles
        .iter()
        .enumerate()
        .filter_map(|(t, g)| {
            let g = g.as_ref()?;
            Some((
                RhsTerm {
                    triangle: t as u32,
                    rows: g.corners.map(|v| row[v as usize].unwrap_or(u32::MAX)),
                },
                [g.grad[0] * g.area, g.grad[1] * g.area],
            ))
        })
        .unzip()
}

/// Right-hand sides of systems with at least this many terms (triangles) are built in
/// two halves (one per thread): ~×8 the cat, where a frame takes ~5 ms.
pub(super) const SPLIT_TERMS: usize = 100_000;

/// Products are built a block at a time into a small buffer that stays in L1, then
/// scattered: one pass over the triangle data, and two tight loops rather than one that
/// runs out of registers.
pub(super) const RHS_BLOCK: usize = 64;

/// Adds the products of `terms` (the first is term `first`) into the rows of `x`.
pub(super) fn accumulate(
    terms: &[RhsTerm],
    first: usize,
    products: &(impl Fn(usize, usize) -> [Vector; 2] + Sync),
    x: &mut [[f64; 3]],
) {
    let mut buf = [[Vector::zeros(); 2]; RHS_BLOCK];
    for (b, block) in terms.chunks(RHS_BLOCK).enumerate() {
        for (j, term) in block.iter().enumerate() {
            for &r in &term.rows {
                prefetch_row(x, r);
            }
            buf[j] = products(first + b * RHS_BLOCK + j, term.triangle as usize);
        }
        for (j, term) in block.iter().enumerate() {
            let [b0, b1] = buf[j];
            let b2 = -(b0 + b1);
            for (r, b) in term.rows.iter().zip([b0, b1, b2]) {
                if *r != u32::MAX {
                    let xr = &mut x[*r as usize];
                    xr[0] += b.x;
                    xr[1] += b.y;
                    xr[2] += b.z;
                }
            }
        }
    }
}

/// The right-hand side's terms, one per non-degenerate triangle, each term's weighted
/// gradients (apart: a caller with its own products never reads them) and Gram
/// entries, and the coupling of free rows to pins.
pub(super) struct Rhs {
    pub(super) terms: Vec<RhsTerm>,
    pub(super) term_grads: Vec<[Vector; 2]>,
    /// Each term's A∇φᵢ·∇φⱼ for i, j ∈ {0, 1}: (00, 01, 11), for targets given as
    /// corner positions (`PoissonSystem::solve_corners`).
    pub(super) term_gram: Vec<[f64; 3]>,
    /// K restricted to (free row, index into the pins): b −= K_ip · x_p.
    pub(super) coupling: Vec<(u32, u32, f64)>,
}

impl Rhs {
    /// The terms of `triangles` with their corners' reduced rows `row`, and the
    /// pins' `coupling` (rows renumbered as `row`).
    pub(super) fn new(
        triangles: &[Option<TriangleGeometry>],
        row: &[Option<u32>],
        coupling: Vec<(u32, u32, f64)>,
    ) -> Rhs {
        let (terms, term_grads) = rhs_terms(triangles, row);
        let term_gram = terms
            .iter()
            .filter_map(|t| triangles[t.triangle as usize].as_ref())
            .map(|g| {
                let a = g.area;
                [
                    a * g.grad[0].dot(&g.grad[0]),
                    a * g.grad[0].dot(&g.grad[1]),
                    a * g.grad[1].dot(&g.grad[1]),
                ]
            })
            .collect();
        Rhs {
            terms,
            term_grads,
            term_gram,
            coupling,
        }
    }

    pub(super) fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.terms.capacity() * size_of::<RhsTerm>()
            + self.term_grads.capacity() * size_of::<[Vector; 2]>()
            + self.term_gram.capacity() * size_of::<[f64; 3]>()
            + self.coupling.capacity() * size_of::<(u32, u32, f64)>()
    }

    /// Where a large system's right-hand side is cut in two (a whole number of
    /// blocks), the same for one frame and a batch.
    pub(super) fn split_point(&self) -> usize {
        self.terms.len() / 2 / RHS_BLOCK * RHS_BLOCK
    }

    /// The reduced right-hand side of `products` with the pins `pinned` into `x`
    /// (`half`: the second half's buffer on large systems).
    pub(super) fn rhs_into(
        &self,
        products: &(impl Fn(usize, usize) -> [Vector; 2] + Sync),
        pinned: &[Point],
        x: &mut [[f64; 3]],
        half: &mut [[f64; 3]],
    ) {
        x.fill([0.0; 3]);
        if self.terms.len() >= SPLIT_TERMS {
            // Two halves into two buffers (on two threads when there are), then summed:
            // the same sums whatever the thread count.
            half.fill([0.0; 3]);
            let mid = self.split_point();
            let (first, second) = self.terms.split_at(mid);
            rayon::join(
                || accumulate(first, 0, products, x),
                || accumulate(second, mid, products, half),
            );
            for (a, b) in x.iter_mut().zip(half.iter()) {
                for c in 0..3 {
                    a[c] += b[c];
                }
            }
        } else {
            accumulate(&self.terms, 0, products, x);
        }
        for &(r, k, w) in &self.coupling {
            let p = pinned[k as usize];
            let xr = &mut x[r as usize];
            xr[0] -= w * p.x;
            xr[1] -= w * p.y;
            xr[2] -= w * p.z;
        }
    }
}

/// Asks for row `r` of x, every cache line of it (a hint: `u32::MAX`, a pinned
/// corner, points nowhere it reads). Rows are scattered over x in the factor's
/// order, so a frame's sums into them wait on memory unless asked for while the
/// block's products are computed.
#[inline(always)]
pub(super) fn prefetch_row<T>(x: &[T], r: u32) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let at = x.as_ptr().wrapping_add(r as usize).cast::<i8>();
        let size = std::mem::size_of::<T>();
        // SAFETY: SSE is part of x86_64; a prefetch is a hint and reads nothing.
        unsafe {
            for offset in (0..size).step_by(64) {
                _mm_prefetch::<_MM_HINT_T0>(at.wrapping_add(offset));
            }
            _mm_prefetch::<_MM_HINT_T0>(at.wrapping_add(size - 1));
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (x, r);
}
