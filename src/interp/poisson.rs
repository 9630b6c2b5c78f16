//! The Poisson system of the reference pose (paper §5.4): least-squares vertex
//! positions whose per-triangle gradients best match target gradients, with one
//! pinned vertex per connected piece. Factored once (sparse Cholesky, faer); every
//! frame is one back-substitution with three right-hand sides.
//!
//! Energy Σ_t A_t ‖Σ_k x_k ∇φ_kᵀ − T_t‖²_F over reference triangles t (area A_t, hat
//! function gradients ∇φ_k). Normal equations: K x = b with
//! K_ik = Σ_t A_t ∇φ_i·∇φ_k (the cotangent Laplacian) and b_i = Σ_t A_t T_t ∇φ_i.
//! A target T only acts through the triangle's plane, so a deformation gradient with
//! any normal column gives the same frame; exact gradients reproduce a pose exactly.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Conj, Mat, Par, Side};

use crate::math::{Matrix3, Point, Vector};
use crate::mesh::Topology;

/// Why the system could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoissonError {
    #[error("the mesh has no triangle with non-zero area in the reference pose")]
    NoArea,
    #[error("sparse Cholesky failed: {0}")]
    Factorization(String),
}

/// Hat-function gradients and area of one reference triangle.
#[derive(Clone, Copy, Debug)]
struct TriangleGeometry {
    corners: [u32; 3],
    area: f64,
    grad: [Vector; 3],
}

/// The factored system of a reference pose; `Send + Sync`, shared by all frames.
pub struct PoissonSystem {
    vertex_count: usize,
    /// The right-hand side's terms, one per non-degenerate triangle, and each term's
    /// weighted gradients (apart: a caller with its own products never reads them).
    terms: Vec<RhsTerm>,
    term_grads: Vec<[Vector; 2]>,
    /// Each term's A∇φᵢ·∇φⱼ for i, j ∈ {0, 1}: (00, 01, 11), for targets given as
    /// corner positions ([`Self::solve_corners`]).
    term_gram: Vec<[f64; 3]>,
    /// Row of each free vertex in the reduced system, `None` if pinned or unused.
    row: Vec<Option<u32>>,
    /// One pinned vertex per connected piece (of the non-degenerate triangles).
    pins: Vec<u32>,
    /// Vertices no non-degenerate triangle uses: their position comes from the caller.
    floating: Vec<u32>,
    /// K restricted to (free row, index into `pins`): b −= K_ip · x_p.
    coupling: Vec<(u32, u32, f64)>,
    free_count: usize,
    factor: Factor,
}

/// One triangle's part of the right-hand side: b_r += T · (A ∇φ_k) for each corner k
/// with a reduced row r (16 bytes: a frame streams through these). A ∇φ₀ and A ∇φ₁
/// (weighted area) are in `term_grads`; A ∇φ₂ = −(A ∇φ₀ + A ∇φ₁).
#[derive(Clone, Copy, Debug)]
struct RhsTerm {
    triangle: u32,
    /// Reduced row of each corner, `u32::MAX` for pinned corners.
    rows: [u32; 3],
}

/// The Cholesky factor of the reduced system.
enum Factor {
    /// Solved by our own substitution ([`Own`]).
    Own(Own),
    /// A factor beyond 32-bit indices (and tests): faer's solve.
    Faer {
        symbolic: Box<SymbolicCholesky<usize>>,
        values: Vec<f64>,
        solve_scratch: faer::dyn_stack::StackReq,
    },
}

/// The factor in the form our substitution reads: rows renumbered to the factor's
/// order (no permutation copies), a frame's three columns interleaved (one cache line
/// per row update), 32-bit indices, reciprocal diagonal. Measured faster than faer's
/// solves of three right-hand sides: its generic simplicial one on the cat, its
/// supernodal one at ×16 the cat on two threads and in batches.
enum Own {
    /// A simplicial factor by columns (strictly lower part).
    Columns {
        col_ptr: Vec<u32>,
        row_idx: Vec<u32>,
        values: Vec<f64>,
        diag_inv: Vec<f64>,
    },
    /// A supernodal factor: per supernode (columns `start[s]..start[s + 1]`), its
    /// diagonal block (dense, row-major, strictly lower part used) and the rows below
    /// it (`pattern`, each row's entries for the supernode's columns contiguous), so
    /// each such row of x is read and written once per supernode.
    Supernodes {
        start: Vec<u32>,
        pattern_ptr: Vec<u32>,
        pattern: Vec<u32>,
        /// Offsets of each supernode's diagonal block, then its rows below.
        val_ptr: Vec<usize>,
        values: Vec<f64>,
        diag_inv: Vec<f64>,
    },
}

/// Per-thread workspace of [`PoissonSystem::solve`]: no allocation per frame.
pub struct PoissonScratch {
    /// Right-hand side, then solution, per reduced row (x, y, z).
    x: Vec<[f64; 3]>,
    /// The second half's right-hand side, on large systems ([`SPLIT_TERMS`]).
    half: Vec<[f64; 3]>,
    /// The columns split between two threads' substitutions, on large systems.
    xy: Vec<[f64; 2]>,
    z: Vec<[f64; 1]>,
    /// faer's layout and workspace (supernodal factors only).
    mat: Mat<f64>,
    stack: MemBuffer,
}

impl PoissonSystem {
    /// Builds and factors the system of `topo` in the `reference` positions. Each
    /// connected piece gets one pinned vertex: the first of `preferred` in the piece,
    /// else its lowest vertex.
    pub fn new(
        topo: &Topology,
        reference: &[Point],
        preferred: &[u32],
    ) -> Result<PoissonSystem, PoissonError> {
        Self::weighted(topo, reference, preferred, None)
    }

    /// As [`new`](Self::new), with a weight per triangle multiplying its area in the
    /// energy (a stiffer triangle keeps its target gradient more closely).
    pub fn weighted(
        topo: &Topology,
        reference: &[Point],
        preferred: &[u32],
        weights: Option<&[f64]>,
    ) -> Result<PoissonSystem, PoissonError> {
        Self::build(
            topo,
            reference,
            preferred,
            weights,
            SupernodalThreshold::AUTO,
            false,
        )
    }

    /// [`weighted`](Self::weighted) with faer's choice of simplicial or supernodal
    /// factorization overridden, and `faer_solve` keeping faer's own solve (tests of
    /// every solve path). The steps: each
    /// triangle's geometry, one pin per connected piece, the numbering of the free
    /// vertices, assembly, factorization, and the right-hand side's terms.
    fn build(
        topo: &Topology,
        reference: &[Point],
        preferred: &[u32],
        weights: Option<&[f64]>,
        supernodal: SupernodalThreshold,
        faer_solve: bool,
    ) -> Result<PoissonSystem, PoissonError> {
        let nv = topo.vertex_count();
        let triangles = triangle_geometry(topo, reference, weights);
        if triangles.iter().all(Option::is_none) {
            return Err(PoissonError::NoArea);
        }
        let (pins, used) = pins_of_pieces(nv, &triangles, preferred);
        let floating: Vec<u32> = (0..nv as u32).filter(|&v| !used[v as usize]).collect();
        let mut rows = Numbering::new(&used, &pins);
        let (triplets, mut coupling) = assemble(&triangles, &rows);
        let n = rows.free as usize;
        let (symbolic, values) = factorize(n, &triplets, supernodal)?;
        let factor = if faer_solve {
            Factor::faer(symbolic, values)
        } else {
            Factor::new(symbolic, values, n, &mut rows.row, &mut coupling)
        };
        let (terms, term_grads) = rhs_terms(&triangles, &rows.row);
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
        Ok(PoissonSystem {
            vertex_count: nv,
            terms,
            term_grads,
            term_gram,
            row: rows.row,
            pins,
            floating,
            coupling,
            free_count: n,
            factor,
        })
    }

    /// The pinned vertex of each connected piece.
    pub fn pins(&self) -> &[u32] {
        &self.pins
    }

    /// Vertices no non-degenerate triangle uses (their position is the caller's).
    pub fn floating(&self) -> &[u32] {
        &self.floating
    }

    /// Bytes this system holds on the heap (geometry, numbering, the factor), for
    /// cache accounting.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.terms.capacity() * size_of::<RhsTerm>()
            + self.term_grads.capacity() * size_of::<[Vector; 2]>()
            + self.term_gram.capacity() * size_of::<[f64; 3]>()
            + self.row.capacity() * size_of::<Option<u32>>()
            + (self.pins.capacity() + self.floating.capacity()) * 4
            + self.coupling.capacity() * size_of::<(u32, u32, f64)>()
            + match &self.factor {
                Factor::Own(own) => own.heap_bytes(),
                // Values, their row indices, column pointers and permutations.
                Factor::Faer { values, .. } => {
                    values.capacity() * (8 + size_of::<usize>())
                        + 4 * self.free_count * size_of::<usize>()
                }
            }
    }

    /// Each vertex's row in the reduced system (`None`: pinned or floating) and the
    /// number of rows: the vertices a step of the positions may move.
    pub(super) fn reduced_rows(&self) -> (&[Option<u32>], usize) {
        (&self.row, self.free_count)
    }

    /// Entries of the Cholesky factor (its values, with a supernodal factor's dense
    /// blocks whole): the size of another factor with this pattern.
    pub fn factor_len(&self) -> usize {
        match &self.factor {
            Factor::Own(Own::Columns { values, .. } | Own::Supernodes { values, .. }) => {
                values.len()
            }
            Factor::Faer { values, .. } => values.len(),
        }
    }

    /// A workspace for [`solve`](Self::solve) (one per thread).
    pub fn scratch(&self) -> PoissonScratch {
        let (mat, stack) = match &self.factor {
            Factor::Faer { solve_scratch, .. } => (
                Mat::zeros(self.free_count, 3),
                MemBuffer::new(*solve_scratch),
            ),
            Factor::Own(_) => (Mat::zeros(0, 0), MemBuffer::new(StackReq::EMPTY)),
        };
        let split = self.terms.len() >= SPLIT_TERMS;
        PoissonScratch {
            x: vec![[0.0; 3]; self.free_count],
            half: vec![[0.0; 3]; if split { self.free_count } else { 0 }],
            xy: Vec::with_capacity(if split { self.free_count } else { 0 }),
            z: Vec::with_capacity(if split { self.free_count } else { 0 }),
            mat,
            stack,
        }
    }

    /// Solves for the positions whose gradients best match `target(t)` for each welded
    /// triangle t (degenerate triangles are not asked), with `pinned[k]` the position of
    /// `pins()[k]` and `floating(v)` the position of each floating vertex.
    pub fn solve(
        &self,
        target: impl Fn(usize) -> Matrix3 + Sync,
        pinned: &[Point],
        floating: impl Fn(u32) -> Point,
        scratch: &mut PoissonScratch,
        out: &mut Vec<Point>,
    ) {
        self.solve_products(
            |term, t| {
                let m = target(t);
                self.term_grads[term].map(|g| m * g)
            },
            pinned,
            floating,
            scratch,
            out,
        )
    }

    /// K⁻¹ applied in place to the reduced right-hand side in `scratch.x`.
    fn solve_in_place(&self, scratch: &mut PoissonScratch) {
        match &self.factor {
            Factor::Own(own)
                if self.terms.len() >= SPLIT_TERMS && rayon::current_num_threads() > 1 =>
            {
                // x and y on one thread, z on the other (when there are two): each
                // column's arithmetic is the same as in one pass, so are the results.
                let PoissonScratch { x, xy, z, .. } = scratch;
                xy.clear();
                xy.extend(x.iter().map(|v| [v[0], v[1]]));
                z.clear();
                z.extend(x.iter().map(|v| [v[2]]));
                rayon::join(|| own.substitute(xy), || own.substitute(z));
                for ((v, a), b) in x.iter_mut().zip(xy.iter()).zip(z.iter()) {
                    *v = [a[0], a[1], b[0]];
                }
            }
            Factor::Own(own) => own.substitute(&mut scratch.x),
            Factor::Faer {
                symbolic, values, ..
            } if !scratch.x.is_empty() => {
                let (x, mat) = (&mut scratch.x, &mut scratch.mat);
                for (r, v) in x.iter().enumerate() {
                    for c in 0..3 {
                        mat[(r, c)] = v[c];
                    }
                }
                LltRef::<'_, usize, f64>::new(symbolic, values).solve_in_place_with_conj(
                    Conj::No,
                    mat.as_mut(),
                    Par::Seq,
                    MemStack::new(&mut scratch.stack),
                );
                for (r, v) in x.iter_mut().enumerate() {
                    for c in 0..3 {
                        v[c] = mat[(r, c)];
                    }
                }
            }
            Factor::Faer { .. } => {}
        }
    }

    /// Solves K u = g with g given per vertex (the gradient of a function of the
    /// positions): u is 0 at pinned and floating vertices, which no step moves.
    pub fn solve_vertex_rhs(
        &self,
        g: impl Fn(u32) -> Vector,
        scratch: &mut PoissonScratch,
        out: &mut Vec<Vector>,
    ) {
        for (v, r) in self.row.iter().enumerate() {
            if let Some(r) = r {
                let b = g(v as u32);
                scratch.x[*r as usize] = [b.x, b.y, b.z];
            }
        }
        self.solve_in_place(scratch);
        out.clear();
        out.resize(self.vertex_count, Vector::zeros());
        for (v, r) in self.row.iter().enumerate() {
            if let Some(r) = r {
                let [a, b, c] = scratch.x[*r as usize];
                out[v] = Vector::new(a, b, c);
            }
        }
    }

    /// [`Self::solve`] with each triangle's target given by corner positions X₀, X₁, X₂
    /// as `corners(t)` = [X₀ − X₂, X₁ − X₂] (where the triangle sits does not matter):
    /// the target gradient Σ_k X_k ∇φ_kᵀ times A∇φⱼ is Σ_k X_k (A∇φ_k·∇φⱼ).
    pub fn solve_corners(
        &self,
        corners: impl Fn(usize) -> [Vector; 2] + Sync,
        pinned: &[Point],
        floating: impl Fn(u32) -> Point,
        scratch: &mut PoissonScratch,
        out: &mut Vec<Point>,
    ) {
        self.solve_products(
            |term, t| {
                let [d0, d1] = corners(t);
                let g = &self.term_gram[term];
                [d0 * g[0] + d1 * g[1], d0 * g[1] + d1 * g[2]]
            },
            pinned,
            floating,
            scratch,
            out,
        )
    }

    /// Per triangle (None where degenerate): the weighted gradients A∇φ₀ and A∇φ₁ of
    /// its first two corners, the vectors [`Self::solve_products`] multiplies.
    pub fn weighted_gradients(&self) -> Vec<Option<[Vector; 2]>> {
        let n = self
            .terms
            .iter()
            .map(|t| t.triangle as usize + 1)
            .max()
            .unwrap_or(0);
        let mut out = vec![None; n];
        for (term, g) in self.terms.iter().zip(&self.term_grads) {
            out[term.triangle as usize] = Some(*g);
        }
        out
    }

    /// [`Self::solve`] given `products(term, t)`: T·(A∇φ₀), T·(A∇φ₁) for triangle t's
    /// target T and weighted gradients (`term` numbers the calls): a caller that keeps
    /// the stretch part of T already multiplied by them saves a matrix product per
    /// triangle, and the gradients are not read.
    pub fn solve_products(
        &self,
        products: impl Fn(usize, usize) -> [Vector; 2] + Sync,
        pinned: &[Point],
        floating: impl Fn(u32) -> Point,
        scratch: &mut PoissonScratch,
        out: &mut Vec<Point>,
    ) {
        self.rhs_into(&products, pinned, &mut scratch.x, &mut scratch.half);
        self.solve_in_place(scratch);
        self.positions(|r| scratch.x[r], pinned, floating, out);
    }

    /// Whether [`Self::solve_columns`] of several frames is faster per frame than one
    /// at a time: whenever there is a row to solve. A batch's right-hand sides are
    /// built with its frames as SIMD lanes and its substitution reads the factor once
    /// for eight frames (the cat: 0.42 ms a frame in eights against 1.1 alone; measured
    /// in docs/decisions.md, "Frames in batches").
    pub fn batches(&self) -> bool {
        self.free_count > 0
    }

    /// A workspace for [`Self::solve_columns`] of up to `frames` (at most
    /// [`BATCH_FRAMES`]) frames.
    pub fn batch_scratch(&self, frames: usize) -> BatchScratch {
        let frames = frames.clamp(1, BATCH_FRAMES);
        // faer's many-column layout only where faer solves.
        let (mat, solve) = match &self.factor {
            Factor::Faer { symbolic, .. } => (
                Mat::zeros(self.free_count, 3 * frames),
                symbolic.solve_in_place_scratch::<f64>(3 * frames, Par::Seq),
            ),
            Factor::Own(_) => (Mat::zeros(0, 0), StackReq::EMPTY),
        };
        let split = self.terms.len() >= SPLIT_TERMS;
        BatchScratch {
            frames,
            count: 0,
            wide: vec![[0.0; WIDE]; self.free_count],
            half: vec![[0.0; WIDE]; if split { self.free_count } else { 0 }],
            lone: Vec::new(),
            pinned: vec![Vec::new(); frames],
            mat,
            stack: MemBuffer::new(solve),
        }
    }

    /// The right-hand sides of a batch's `pinned.len()` frames in one pass over the
    /// triangles: `products(term, t, out)` gives every frame's (frame k in lane k) as
    /// [`Self::solve_products`] takes one frame's, and each frame's sums are the ones
    /// it gets alone.
    pub fn batch_rhs(
        &self,
        products: impl Fn(usize, usize, &mut [[[f64; BATCH_FRAMES]; 3]; 2]) + Sync,
        pinned: &[Vec<Point>],
        scratch: &mut BatchScratch,
    ) {
        let count = pinned.len();
        assert!(
            count <= scratch.frames,
            "{count} frames in a batch of {}",
            scratch.frames
        );
        let (x, half) = (&mut scratch.wide, &mut scratch.half);
        x.fill([0.0; WIDE]);
        if self.terms.len() >= SPLIT_TERMS {
            half.fill([0.0; WIDE]);
            let mid = self.split_point();
            let (first, second) = self.terms.split_at(mid);
            rayon::join(
                || accumulate_wide(first, 0, &products, x),
                || accumulate_wide(second, mid, &products, half),
            );
            for (a, b) in x.iter_mut().zip(half.iter()) {
                for c in 0..WIDE {
                    a[c] += b[c];
                }
            }
        } else {
            accumulate_wide(&self.terms, 0, &products, x);
        }
        for &(r, k, w) in &self.coupling {
            let xr = &mut x[r as usize];
            for (f, pins) in pinned.iter().enumerate() {
                let p = pins[k as usize];
                xr[f] -= w * p.x;
                xr[BATCH_FRAMES + f] -= w * p.y;
                xr[2 * BATCH_FRAMES + f] -= w * p.z;
            }
        }
        for (mine, theirs) in scratch.pinned.iter_mut().zip(pinned) {
            mine.clear();
            mine.extend_from_slice(theirs);
        }
        scratch.count = count;
    }

    /// Solves the batch's frames (from [`Self::batch_rhs`]) in one pass over the
    /// factor, their columns interleaved; a lone frame's three columns alone.
    pub fn solve_columns(&self, scratch: &mut BatchScratch) {
        let count = scratch.count;
        let wide = &mut scratch.wide;
        match &self.factor {
            Factor::Own(own) if count == 1 => {
                let lone = &mut scratch.lone;
                lone.clear();
                lone.extend(wide.iter().map(|w| lane(w, 0)));
                own.substitute(lone);
                for (w, v) in wide.iter_mut().zip(lone.iter()) {
                    for c in 0..3 {
                        w[c * BATCH_FRAMES] = v[c];
                    }
                }
            }
            Factor::Own(own) => own.substitute(wide),
            Factor::Faer {
                symbolic, values, ..
            } if self.free_count > 0 => {
                let mat = &mut scratch.mat;
                for c in 0..3 * count {
                    let mut col = mat.col_mut(c);
                    for (r, v) in wide.iter().enumerate() {
                        col[r] = v[c % 3 * BATCH_FRAMES + c / 3];
                    }
                }
                LltRef::<'_, usize, f64>::new(symbolic, values).solve_in_place_with_conj(
                    Conj::No,
                    mat.as_mut().subcols_mut(0, 3 * count),
                    Par::Seq,
                    MemStack::new(&mut scratch.stack),
                );
                for c in 0..3 * count {
                    let col = mat.col(c);
                    for (r, v) in wide.iter_mut().enumerate() {
                        v[c % 3 * BATCH_FRAMES + c / 3] = col[r];
                    }
                }
            }
            Factor::Faer { .. } => {}
        }
    }

    /// The batch's positions after [`Self::solve_columns`], frame k's into `outs[k]`
    /// (`floating(k, v)`: its floating vertices'), in one pass over the rows.
    pub fn batch_positions(
        &self,
        floating: impl Fn(usize, u32) -> Point,
        scratch: &BatchScratch,
        outs: &mut [Vec<Point>],
    ) {
        let outs = &mut outs[..scratch.count];
        for out in outs.iter_mut() {
            out.clear();
            out.resize(self.vertex_count, Point::origin());
        }
        for (v, r) in self.row.iter().enumerate() {
            if let Some(r) = r {
                let row = &scratch.wide[*r as usize];
                for (k, out) in outs.iter_mut().enumerate() {
                    let [a, b, c] = lane(row, k);
                    out[v] = Point::new(a, b, c);
                }
            }
        }
        for (k, out) in outs.iter_mut().enumerate() {
            for (i, &p) in self.pins.iter().enumerate() {
                out[p as usize] = scratch.pinned[k][i];
            }
            for &v in &self.floating {
                out[v as usize] = floating(k, v);
            }
        }
    }

    /// Where a large system's right-hand side is cut in two (a whole number of
    /// blocks), the same for one frame and a batch.
    fn split_point(&self) -> usize {
        self.terms.len() / 2 / RHS_BLOCK * RHS_BLOCK
    }

    /// The reduced right-hand side of `products` with the pins `pinned` into `x`
    /// (`half`: the second half's buffer on large systems).
    fn rhs_into(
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

    /// Every vertex's position from the solved reduced rows (`x(r)`), the pins and the
    /// floating vertices.
    fn positions(
        &self,
        x: impl Fn(usize) -> [f64; 3],
        pinned: &[Point],
        floating: impl Fn(u32) -> Point,
        out: &mut Vec<Point>,
    ) {
        out.clear();
        out.resize(self.vertex_count, Point::origin());
        for (v, r) in self.row.iter().enumerate() {
            if let Some(r) = r {
                let [a, b, c] = x(*r as usize);
                out[v] = Point::new(a, b, c);
            }
        }
        for (k, &p) in self.pins.iter().enumerate() {
            out[p as usize] = pinned[k];
        }
        for &v in &self.floating {
            out[v as usize] = floating(v);
        }
    }
}

/// Per-thread workspace of [`PoissonSystem::solve_columns`]: the batch's rows with
/// its frames' columns interleaved, their pins, and faer's many-column layout and
/// workspace.
pub struct BatchScratch {
    frames: usize,
    /// Frames in the batch now ([`PoissonSystem::batch_rhs`]).
    count: usize,
    wide: Vec<[f64; WIDE]>,
    /// The second half's right-hand sides, on large systems ([`SPLIT_TERMS`]).
    half: Vec<[f64; WIDE]>,
    /// A lone frame's rows, substituted three columns wide.
    lone: Vec<[f64; 3]>,
    pinned: Vec<Vec<Point>>,
    mat: Mat<f64>,
    stack: MemBuffer,
}

impl BatchScratch {
    /// How many frames one batch takes.
    pub fn frames(&self) -> usize {
        self.frames
    }
}

/// A batch's row: [`BATCH_FRAMES`] frames' x, then their y, then their z.
const WIDE: usize = 3 * BATCH_FRAMES;

/// Frame `k`'s x, y, z in a batch's row.
fn lane(row: &[f64; WIDE], k: usize) -> [f64; 3] {
    [row[k], row[BATCH_FRAMES + k], row[2 * BATCH_FRAMES + k]]
}

/// Right-hand sides of systems with at least this many terms (triangles) are built in
/// two halves (one per thread): ~×8 the cat, where a frame takes ~5 ms.
const SPLIT_TERMS: usize = 100_000;

/// Products are built a block at a time into a small buffer that stays in L1, then
/// scattered: one pass over the triangle data, and two tight loops rather than one that
/// runs out of registers.
const RHS_BLOCK: usize = 64;

/// Adds the products of `terms` (the first is term `first`) into the rows of `x`.
fn accumulate(
    terms: &[RhsTerm],
    first: usize,
    products: &(impl Fn(usize, usize) -> [Vector; 2] + Sync),
    x: &mut [[f64; 3]],
) {
    let mut buf = [[Vector::zeros(); 2]; RHS_BLOCK];
    for (b, block) in terms.chunks(RHS_BLOCK).enumerate() {
        for (j, term) in block.iter().enumerate() {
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

/// [`accumulate`] for a batch's frames at once (lanes of `products`) into its rows:
/// one pass over the triangles, each frame's sums in the same order as alone.
fn accumulate_wide(
    terms: &[RhsTerm],
    first: usize,
    products: &(impl Fn(usize, usize, &mut [[[f64; BATCH_FRAMES]; 3]; 2]) + Sync),
    x: &mut [[f64; WIDE]],
) {
    let mut buf = [[[[0.0; BATCH_FRAMES]; 3]; 2]; WIDE_BLOCK];
    for (b, block) in terms.chunks(WIDE_BLOCK).enumerate() {
        for (j, term) in block.iter().enumerate() {
            products(
                first + b * WIDE_BLOCK + j,
                term.triangle as usize,
                &mut buf[j],
            );
        }
        for (j, term) in block.iter().enumerate() {
            let [b0, b1] = &buf[j];
            let mut b2 = [[0.0; BATCH_FRAMES]; 3];
            for c in 0..3 {
                for l in 0..BATCH_FRAMES {
                    b2[c][l] = -(b0[c][l] + b1[c][l]);
                }
            }
            for (r, b) in term.rows.iter().zip([b0, b1, &b2]) {
                if *r != u32::MAX {
                    let xr = &mut x[*r as usize];
                    for c in 0..3 {
                        for l in 0..BATCH_FRAMES {
                            xr[c * BATCH_FRAMES + l] += b[c][l];
                        }
                    }
                }
            }
        }
    }
}

/// [`RHS_BLOCK`] for a batch: its buffer holds every frame's products (6 KB).
const WIDE_BLOCK: usize = 16;

/// The lower triangle of K in compressed columns from (row, column, value) entries,
/// duplicates summed: a counting sort by column, then each short column sorted and
/// merged (faster than faer's general triplet constructor, which sorts globally).
pub(super) fn lower_csc(n: usize, entries: &[(u32, u32, f64)]) -> SparseColMat<usize, f64> {
    let mut start = vec![0usize; n + 1];
    for &(_, c, _) in entries {
        start[c as usize + 1] += 1;
    }
    for j in 0..n {
        start[j + 1] += start[j];
    }
    let mut fill = start.clone();
    let mut by_col = vec![(0u32, 0.0f64); entries.len()];
    for &(r, c, w) in entries {
        let slot = &mut fill[c as usize];
        by_col[*slot] = (r, w);
        *slot += 1;
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(entries.len() / 2);
    let mut values = Vec::with_capacity(entries.len() / 2);
    col_ptr.push(0usize);
    for j in 0..n {
        let col = &mut by_col[start[j]..start[j + 1]];
        col.sort_unstable_by_key(|e| e.0);
        for &(r, w) in col.iter() {
            if row_idx.len() > col_ptr[j] && *row_idx.last().unwrap() == r as usize {
                *values.last_mut().unwrap() += w;
            } else {
                row_idx.push(r as usize);
                values.push(w);
            }
        }
        col_ptr.push(row_idx.len());
    }
    SparseColMat::new(
        SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
        values,
    )
}

/// Frames a batch holds (its lanes; 3 columns each in the substitution), and so the
/// batch callers use: eight f64 lanes fill an AVX-512 register, two AVX2 ones.
pub const BATCH_FRAMES: usize = 8;

impl Own {
    /// Solves L Lᵀ x = b in place for W interleaved columns: three for a frame,
    /// 3·[`BATCH_FRAMES`] for a batch. Each column's arithmetic is the same whatever W.
    fn substitute<const W: usize>(&self, x: &mut [[f64; W]]) {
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

    fn heap_bytes(&self) -> usize {
        match self {
            Own::Columns {
                col_ptr,
                row_idx,
                values,
                diag_inv,
            } => {
                (col_ptr.capacity() + row_idx.capacity()) * 4
                    + (values.capacity() + diag_inv.capacity()) * 8
            }
            Own::Supernodes {
                start,
                pattern_ptr,
                pattern,
                val_ptr,
                values,
                diag_inv,
            } => {
                (start.capacity() + pattern_ptr.capacity() + pattern.capacity()) * 4
                    + val_ptr.capacity() * std::mem::size_of::<usize>()
                    + (values.capacity() + diag_inv.capacity()) * 8
            }
        }
    }
}

/// Rows of a supernode's block that the substitution sums together: each row's sum is
/// a chain of dependent subtractions, so one row at a time waits on their latency;
/// four chains side by side keep the floating-point units busy.
const GROUP: usize = 4;

/// `acc[j] −= Σₖ l[j][k] · y[k]` for each of `G` rows, k ascending (each row's
/// arithmetic is the one it gets alone).
#[inline(always)]
fn sub_dots<const W: usize, const G: usize>(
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
struct Block<'a> {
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
fn forward_block<const W: usize>(block: &Block, x: &mut [[f64; W]]) {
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
fn backward_block<const W: usize>(block: &Block, x: &mut [[f64; W]]) {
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
fn substitute_columns<const W: usize>(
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

/// The exact gradient of `pose` on each triangle relative to `reference` (in-plane
/// part; the normal column maps N to n), as [`crate::geom::deformation_gradient`].
pub fn pose_gradients(topo: &Topology, reference: &[Point], pose: &[Point]) -> Vec<Matrix3> {
    topo.triangles()
        .iter()
        .map(|&c| {
            let [a, b, d] = c.map(|v| reference[v as usize]);
            match crate::geom::triangle_frame(&a, &b, &d).try_inverse() {
                Some(inv) => {
                    let [pa, pb, pd] = c.map(|v| pose[v as usize]);
                    crate::geom::deformation_gradient(&inv, &pa, &pb, &pd)
                }
                None => Matrix3::identity(),
            }
        })
        .collect()
}

/// Each triangle's area (times its weight) and the gradients of its hat functions in
/// the reference pose; `None` for a zero-area one (welding makes some): it carries no
/// gradient.
fn triangle_geometry(
    topo: &Topology,
    reference: &[Point],
    weights: Option<&[f64]>,
) -> Vec<Option<TriangleGeometry>> {
    topo.triangles()
        .iter()
        .enumerate()
        .map(|(t, &c)| {
            let [a, b, d] = c.map(|v| reference[v as usize]);
            let n = (b - a).cross(&(d - a));
            let twice = n.norm();
            if twice <= 1e-300 || !twice.is_finite() {
                return None;
            }
            let unit = n / twice;
            let edge = |p: &Point, q: &Point| unit.cross(&(q - p)) / twice;
            let weight = weights
                .and_then(|w| w.get(t).copied())
                .filter(|x| x.is_finite() && *x > 0.0)
                .unwrap_or(1.0);
            Some(TriangleGeometry {
                corners: c,
                area: 0.5 * twice * weight,
                grad: [edge(&b, &d), edge(&d, &a), edge(&a, &b)],
            })
        })
        .collect()
}

/// One pinned vertex per connected piece of the non-degenerate triangles (the first of
/// `preferred` in it, else its lowest vertex), in the order of the pieces' roots; and
/// which vertices those triangles use.
fn pins_of_pieces(
    nv: usize,
    triangles: &[Option<TriangleGeometry>],
    preferred: &[u32],
) -> (Vec<u32>, Vec<bool>) {
    let mut sets = crate::union_find::UnionFind::new(nv);
    let mut used = vec![false; nv];
    for t in triangles.iter().flatten() {
        for &v in &t.corners {
            used[v as usize] = true;
        }
        for &v in &t.corners[1..] {
            sets.union(t.corners[0] as usize, v as usize);
        }
    }
    let mut pin_of_root: std::collections::BTreeMap<usize, u32> = Default::default();
    let candidates = preferred
        .iter()
        .copied()
        .filter(|&v| (v as usize) < nv)
        .chain(0..nv as u32);
    for v in candidates {
        if used[v as usize] {
            pin_of_root.entry(sets.find(v as usize)).or_insert(v);
        }
    }
    (pin_of_root.into_values().collect(), used)
}

/// Rows of the free vertices (used and not pinned), and each pin's slot.
struct Numbering {
    row: Vec<Option<u32>>,
    is_pin: Vec<bool>,
    pin_slot: Vec<u32>,
    free: u32,
}

impl Numbering {
    fn new(used: &[bool], pins: &[u32]) -> Numbering {
        let nv = used.len();
        let mut is_pin = vec![false; nv];
        let mut pin_slot = vec![0u32; nv];
        for (k, &p) in pins.iter().enumerate() {
            is_pin[p as usize] = true;
            pin_slot[p as usize] = k as u32;
        }
        let mut row = vec![None; nv];
        let mut free = 0u32;
        for v in 0..nv {
            if used[v] && !is_pin[v] {
                row[v] = Some(free);
                free += 1;
            }
        }
        Numbering {
            row,
            is_pin,
            pin_slot,
            free,
        }
    }
}

/// The lower triangle of K over the free vertices, and the coupling of free rows to
/// pins (row, pin slot, weight).
#[allow(clippy::type_complexity)]
fn assemble(
    triangles: &[Option<TriangleGeometry>],
    rows: &Numbering,
) -> (Vec<(u32, u32, f64)>, Vec<(u32, u32, f64)>) {
    let mut triplets = Vec::with_capacity(triangles.len() * 6);
    let mut coupling = Vec::new();
    for t in triangles.iter().flatten() {
        for i in 0..3 {
            for k in 0..3 {
                let w = t.area * t.grad[i].dot(&t.grad[k]);
                let (vi, vk) = (t.corners[i] as usize, t.corners[k] as usize);
                match (rows.row[vi], rows.row[vk]) {
                    (Some(ri), Some(rk)) if ri >= rk => triplets.push((ri, rk, w)),
                    (Some(ri), None) if rows.is_pin[vk] => {
                        coupling.push((ri, rows.pin_slot[vk], w))
                    }
                    _ => {}
                }
            }
        }
    }
    (triplets, coupling)
}

/// The symbolic and numeric Cholesky factorization of the `n × n` system (an empty
/// one when every vertex is pinned).
fn factorize(
    n: usize,
    triplets: &[(u32, u32, f64)],
    supernodal: SupernodalThreshold,
) -> Result<(SymbolicCholesky<usize>, Vec<f64>), PoissonError> {
    let failed = |e: &dyn std::fmt::Debug| PoissonError::Factorization(format!("{e:?}"));
    if n == 0 {
        let empty =
            SparseColMat::<usize, f64>::try_new_from_triplets(0, 0, &[]).map_err(|e| failed(&e))?;
        let sym = factorize_symbolic_cholesky(
            empty.symbolic(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| failed(&e))?;
        return Ok((sym, Vec::new()));
    }
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: supernodal,
        ..Default::default()
    };
    let k = lower_csc(n, triplets);
    let sym = factorize_symbolic_cholesky(k.symbolic(), Side::Lower, Default::default(), params)
        .map_err(|e| failed(&e))?;
    let mut values = vec![0.0; sym.len_val()];
    let mut buf =
        MemBuffer::new(sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()));
    sym.factorize_numeric_llt(
        &mut values,
        k.as_ref(),
        Side::Lower,
        Default::default(),
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|e| failed(&e))?;
    Ok((sym, values))
}

impl Factor {
    /// The factor in the form our solves use ([`Own`]), its rows (and the coupling's)
    /// renumbered to the factor's order; kept in faer's form only beyond 32-bit
    /// indices.
    fn new(
        symbolic: SymbolicCholesky<usize>,
        values: Vec<f64>,
        n: usize,
        row: &mut [Option<u32>],
        coupling: &mut [(u32, u32, f64)],
    ) -> Factor {
        if n == 0 || n >= u32::MAX as usize {
            return Factor::faer(symbolic, values);
        }
        let sim = match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(sim) if sim.row_idx().len() < u32::MAX as usize => sim,
            SymbolicCholeskyRaw::Supernodal(sup) if sup.len_val() < u32::MAX as usize => {
                let own = supernode_blocks(sup, &values, n);
                renumber(&symbolic, row, coupling);
                return Factor::Own(own);
            }
            _ => return Factor::faer(symbolic, values),
        };
        renumber(&symbolic, row, coupling);
        let (cp, ri) = (sim.col_ptr(), sim.row_idx());
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(ri.len().saturating_sub(n));
        let mut off = Vec::with_capacity(ri.len().saturating_sub(n));
        let mut diag_inv = Vec::with_capacity(n);
        col_ptr.push(0u32);
        for j in 0..n {
            // Each column starts with its diagonal.
            let (a, b) = (cp[j], cp[j + 1]);
            debug_assert_eq!(ri[a], j);
            diag_inv.push(1.0 / values[a]);
            for k in a + 1..b {
                row_idx.push(ri[k] as u32);
                off.push(values[k]);
            }
            col_ptr.push(row_idx.len() as u32);
        }
        Factor::Own(Own::Columns {
            col_ptr,
            row_idx,
            values: off,
            diag_inv,
        })
    }

    fn faer(symbolic: SymbolicCholesky<usize>, values: Vec<f64>) -> Factor {
        Factor::Faer {
            solve_scratch: symbolic.solve_in_place_scratch::<f64>(3, Par::Seq),
            symbolic: Box::new(symbolic),
            values,
        }
    }
}

/// Renumbers rows to the factor's order: faer solves P K Pᵀ with (P b)_i = b_fwd(i),
/// so original row r sits at inv(r).
fn renumber(
    symbolic: &SymbolicCholesky<usize>,
    row: &mut [Option<u32>],
    coupling: &mut [(u32, u32, f64)],
) {
    if let Some(perm) = symbolic.perm() {
        let inv = perm.arrays().1;
        for r in row.iter_mut().flatten() {
            *r = inv[*r as usize] as u32;
        }
        for c in coupling.iter_mut() {
            c.0 = inv[c.0 as usize] as u32;
        }
    }
}

/// A supernodal factor in [`Own::Supernodes`] form: faer keeps each supernode's
/// columns as one column-major block (the diagonal block's rows first, then the rows
/// below); we keep them row-major.
fn supernode_blocks(
    sup: &faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky<usize>,
    values: &[f64],
    n: usize,
) -> Own {
    let ns = sup.n_supernodes();
    let mut start = Vec::with_capacity(ns + 1);
    let mut pattern_ptr = Vec::with_capacity(ns + 1);
    let mut pattern = Vec::new();
    let mut val_ptr = Vec::with_capacity(ns + 1);
    let mut out = Vec::with_capacity(values.len());
    let mut diag_inv = Vec::with_capacity(n);
    pattern_ptr.push(0u32);
    for s in 0..ns {
        let (begin, end) = (sup.supernode_begin()[s], sup.supernode_end()[s]);
        let rows = sup.supernode(s).pattern();
        let ncols = end - begin;
        let nrows = ncols + rows.len();
        let block = &values[sup.col_ptr_for_val()[s]..sup.col_ptr_for_val()[s + 1]];
        start.push(begin as u32);
        val_ptr.push(out.len());
        for r in 0..nrows {
            out.extend((0..ncols).map(|c| block[c * nrows + r]));
        }
        diag_inv.extend((0..ncols).map(|c| 1.0 / block[c * nrows + c]));
        pattern.extend(rows.iter().map(|&p| p as u32));
        pattern_ptr.push(pattern.len() as u32);
    }
    start.push(n as u32);
    val_ptr.push(out.len());
    Own::Supernodes {
        start,
        pattern_ptr,
        pattern,
        val_ptr,
        values: out,
        diag_inv,
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Character, CharacterKind, CharacterParams, PoseRange};

    /// Also on a system large enough that its right-hand side is built in two halves.
    #[test]
    fn exact_gradients_reproduce_every_pose_with_one_factorization() {
        for (resolution, split) in [(30, false), (RESOLUTION_SPLIT, true)] {
            reproduces_poses(resolution, split);
        }
    }

    /// A star of this resolution has over [`SPLIT_TERMS`] triangles.
    const RESOLUTION_SPLIT: usize = 160;

    fn reproduces_poses(resolution: usize, split: bool) {
        let c = Character::new(
            CharacterKind::Star { arms: 3 },
            &CharacterParams {
                resolution,
                ..Default::default()
            },
        );
        let topo = Topology::new(c.rest.len(), c.triangles.clone());
        let sys = PoissonSystem::new(&topo, &c.rest, &[]).unwrap();
        assert_eq!(sys.pins().len(), 1);
        assert_eq!(
            sys.terms.len() >= SPLIT_TERMS,
            split,
            "{} terms",
            sys.terms.len()
        );
        let mut scratch = sys.scratch();
        let mut out = Vec::new();
        for seed in 0..3 {
            let pose = c.pose(&c.random_pose(seed, &PoseRange::default()));
            let g = pose_gradients(&topo, &c.rest, &pose);
            let pinned: Vec<Point> = sys.pins().iter().map(|&p| pose[p as usize]).collect();
            sys.solve(
                |t| g[t],
                &pinned,
                |v| pose[v as usize],
                &mut scratch,
                &mut out,
            );
            let err = out
                .iter()
                .zip(&pose)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            assert!(err < 1e-9, "pose {seed}: max error {err}");
        }
    }

    /// The synthetic biped at `resolution` and its topology.
    fn biped(resolution: usize) -> (Character, Topology) {
        let c = Character::new(
            CharacterKind::Biped,
            &CharacterParams {
                resolution,
                ..Default::default()
            },
        );
        let topo = Topology::new(c.rest.len(), c.triangles.clone());
        (c, topo)
    }

    #[test]
    fn a_batch_solves_each_frame_as_alone_on_every_factor() {
        let (c, topo) = biped(20);
        for (supernodal, faer_solve) in [
            (SupernodalThreshold::FORCE_SIMPLICIAL, false),
            (SupernodalThreshold::FORCE_SUPERNODAL, false),
            (SupernodalThreshold::FORCE_SUPERNODAL, true),
        ] {
            let sys =
                PoissonSystem::build(&topo, &c.rest, &[], None, supernodal, faer_solve).unwrap();
            assert!(sys.batches());
            let poses: Vec<Vec<Point>> = (0..3)
                .map(|s| c.pose(&c.random_pose(s, &PoseRange::default())))
                .collect();
            let grads: Vec<Vec<Matrix3>> = poses
                .iter()
                .map(|p| pose_gradients(&topo, &c.rest, p))
                .collect();
            let mut batch = sys.batch_scratch(3);
            let pinned: Vec<Vec<Point>> = poses
                .iter()
                .map(|p| sys.pins().iter().map(|&v| p[v as usize]).collect())
                .collect();
            let products = |term: usize, t: usize, lanes: &mut [[[f64; BATCH_FRAMES]; 3]; 2]| {
                for (k, g) in grads.iter().enumerate() {
                    for (lane, w) in lanes.iter_mut().zip(sys.term_grads[term]) {
                        let p = g[t] * w;
                        for c in 0..3 {
                            lane[c][k] = p[c];
                        }
                    }
                }
            };
            sys.batch_rhs(products, &pinned, &mut batch);
            sys.solve_columns(&mut batch);
            let mut outs = vec![Vec::new(); 3];
            sys.batch_positions(|k, v| poses[k][v as usize], &batch, &mut outs);
            let mut alone = Vec::new();
            for (k, ((p, g), batched)) in poses.iter().zip(&grads).zip(&outs).enumerate() {
                let pinned: Vec<Point> = sys.pins().iter().map(|&v| p[v as usize]).collect();
                sys.solve(
                    |t| g[t],
                    &pinned,
                    |v| p[v as usize],
                    &mut sys.scratch(),
                    &mut alone,
                );
                let diff = alone
                    .iter()
                    .zip(batched)
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max);
                let err = batched
                    .iter()
                    .zip(p)
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max);
                // Our substitution does each column's arithmetic alike whatever the width.
                let same = if faer_solve { 1e-12 } else { 0.0 };
                assert!(
                    diff <= same && err < 1e-9,
                    "pose {k}: {diff} from alone, {err} from the pose"
                );
            }
        }
    }

    #[test]
    fn our_solve_of_either_factorization_matches_faers() {
        let (c, topo) = biped(28);
        let build = |supernodal, faer_solve| {
            PoissonSystem::build(&topo, &c.rest, &[], None, supernodal, faer_solve).unwrap()
        };
        let systems = [
            build(SupernodalThreshold::FORCE_SIMPLICIAL, false),
            build(SupernodalThreshold::FORCE_SUPERNODAL, false),
            build(SupernodalThreshold::FORCE_SUPERNODAL, true),
        ];
        assert!(matches!(
            systems[0].factor,
            Factor::Own(Own::Columns { .. })
        ));
        assert!(matches!(
            systems[1].factor,
            Factor::Own(Own::Supernodes { .. })
        ));
        assert!(matches!(systems[2].factor, Factor::Faer { .. }));
        let pose = c.pose(&c.random_pose(7, &PoseRange::default()));
        // Gradients of a pose, perturbed so the solution is a least-squares compromise.
        let g: Vec<Matrix3> = pose_gradients(&topo, &c.rest, &pose)
            .iter()
            .enumerate()
            .map(|(t, m)| m * (1.0 + 0.1 * ((t as f64) * 0.7).sin()))
            .collect();
        let solutions: Vec<Vec<Point>> = systems
            .iter()
            .map(|sys| {
                let pinned: Vec<Point> = sys.pins().iter().map(|&p| pose[p as usize]).collect();
                let mut out = Vec::new();
                sys.solve(
                    |t| g[t],
                    &pinned,
                    |v| pose[v as usize],
                    &mut sys.scratch(),
                    &mut out,
                );
                out
            })
            .collect();
        for other in &solutions[1..] {
            let diff = solutions[0]
                .iter()
                .zip(other)
                .map(|(p, q)| (p - q).norm())
                .fold(0.0, f64::max);
            assert!(diff < 1e-10, "solutions differ by {diff}");
        }
    }
}
