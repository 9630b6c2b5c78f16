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
//!
//! The module's files, in the order a frame meets them: [`assembly`] builds K from the
//! reference triangles (and the pins, one per piece); [`factor`] factors it and keeps
//! the factor in the form our solves read; [`rhs`] builds a frame's right-hand side
//! from its target gradients; [`substitute`] runs the two triangular solves (with
//! their AVX dispatch; [`lanes3`] a lone frame's kernels as AVX2 lanes), and [`tree`]
//! a lone frame's on two threads; [`batch`] does
//! the same for up to [`BATCH_FRAMES`] frames at once, their columns as SIMD lanes.

mod assembly;
mod batch;
mod error;
mod factor;
mod lanes3;
mod rhs;
mod substitute;
#[cfg(test)]
mod tests;
mod tree;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::cholesky::LltRef;
use faer::sparse::linalg::SupernodalThreshold;
use faer::{Conj, Mat, Par};

use crate::math::{Matrix3, Point, Vector};
use crate::mesh::Topology;

pub(super) use assembly::lower_csc;
pub use assembly::pose_gradients;
use assembly::{assemble, pins_of_pieces, triangle_geometry, Numbering};
pub use batch::{BatchScratch, BATCH_FRAMES};
pub use error::PoissonError;
use factor::{factorize, Factor, Own};
use rhs::{Rhs, SPLIT_TERMS};
use tree::TreeSplit;

/// Factor entries from which a lone frame's substitution runs on two threads by the
/// tree ([`tree`]); below, the threads' joins cost more than they save.
const TREE_ENTRIES: usize = 1 << 18;

/// The factored system of a reference pose; `Send + Sync`, shared by all frames.
pub struct PoissonSystem {
    vertex_count: usize,
    /// The right-hand side's terms and the pins' coupling.
    rhs: Rhs,
    /// Row of each free vertex in the reduced system, `None` if pinned or unused.
    row: Vec<Option<u32>>,
    /// One pinned vertex per connected piece (of the non-degenerate triangles).
    pins: Vec<u32>,
    /// Vertices no non-degenerate triangle uses: their position comes from the caller.
    floating: Vec<u32>,
    free_count: usize,
    factor: Factor,
    /// A supernodal factor's two-thread shares of a lone frame's substitution, where
    /// its tree has them.
    tree: Option<TreeSplit>,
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
        let rhs = Rhs::new(&triangles, &rows.row, coupling);
        let tree = match &factor {
            Factor::Own(Own::Supernodes(sn)) => TreeSplit::plan(sn),
            _ => None,
        };
        Ok(PoissonSystem {
            vertex_count: nv,
            rhs,
            row: rows.row,
            pins,
            floating,
            free_count: n,
            factor,
            tree,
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
        self.rhs.heap_bytes()
            + self.row.capacity() * size_of::<Option<u32>>()
            + (self.pins.capacity() + self.floating.capacity()) * 4
            + self.tree.as_ref().map_or(0, TreeSplit::heap_bytes)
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
            Factor::Own(Own::Columns { values, .. }) => values.len(),
            Factor::Own(Own::Supernodes(sn)) => sn.values.len(),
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
        let split = self.rhs.terms.len() >= SPLIT_TERMS;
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
                self.rhs.term_grads[term].map(|g| m * g)
            },
            pinned,
            floating,
            scratch,
            out,
        )
    }

    /// K⁻¹ applied in place to the reduced right-hand side in `scratch.x`.
    fn solve_in_place(&self, scratch: &mut PoissonScratch) {
        let threads = rayon::current_num_threads();
        match (&self.factor, &self.tree) {
            // Two threads on two halves of the tree, each reading about half the factor.
            (Factor::Own(Own::Supernodes(sn)), Some(tree))
                if threads > 1 && sn.values.len() >= TREE_ENTRIES =>
            {
                tree.substitute(sn, &mut scratch.x)
            }
            (Factor::Own(own), _) if self.rhs.terms.len() >= SPLIT_TERMS && threads > 1 => {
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
            (Factor::Own(own), _) => own.substitute(&mut scratch.x),
            (
                Factor::Faer {
                    symbolic, values, ..
                },
                _,
            ) if !scratch.x.is_empty() => {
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
            (Factor::Faer { .. }, _) => {}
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
                let g = &self.rhs.term_gram[term];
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
            .rhs
            .terms
            .iter()
            .map(|t| t.triangle as usize + 1)
            .max()
            .unwrap_or(0);
        let mut out = vec![None; n];
        for (term, g) in self.rhs.terms.iter().zip(&self.rhs.term_grads) {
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
        self.rhs
            .rhs_into(&products, pinned, &mut scratch.x, &mut scratch.half);
        self.solve_in_place(scratch);
        self.positions(|r| scratch.x[r], pinned, floating, out);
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
