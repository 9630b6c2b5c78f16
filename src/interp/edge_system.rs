//! The refinement's preconditioner: the graph Laplacian of the mesh's edges with one
//! weight per edge, over the vertices a step may move (not the pins, not the floating
//! vertices). Its pattern and symbolic factorization are a session's; its weights are
//! a frame's, so each refined frame factors it once (numerically) and each L-BFGS
//! iteration solves with it (three columns).

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Mat, Par, Side};

use super::poisson::lower_csc;
use crate::math::Vector;

/// The session's part: rows, pattern, each edge's slots in it, the symbolic factor.
pub(super) struct EdgeSystem {
    /// Row of each movable vertex (`None`: pinned, floating or on no edge).
    row: Vec<Option<u32>>,
    rows: usize,
    /// The lower triangle's pattern in compressed columns.
    pattern: SymbolicSparseColMat<usize>,
    /// Per edge, the value slots of (i, i), (j, j) and the off-diagonal entry
    /// ([`NONE`] where an end does not move).
    slots: Vec<[u32; 3]>,
    symbolic: SymbolicCholesky<usize>,
    /// faer's workspace for a numeric factorization and a 3-column solve.
    work: StackReq,
}

const NONE: u32 = u32::MAX;

/// A thread's part: the frame's matrix and factor values and faer's workspaces.
pub(super) struct EdgeFactor {
    matrix: Vec<f64>,
    factor: Vec<f64>,
    /// faer's workspace and the size it was made for (a scratch may move between
    /// sessions).
    work: Option<(StackReq, MemBuffer)>,
    rhs: Mat<f64>,
    /// Whether `factor` holds a factorization of the current weights.
    ready: bool,
}

impl Default for EdgeFactor {
    fn default() -> EdgeFactor {
        EdgeFactor {
            matrix: Vec::new(),
            factor: Vec::new(),
            work: None,
            rhs: Mat::zeros(0, 3),
            ready: false,
        }
    }
}

impl EdgeSystem {
    /// The system of `edges` over the movable vertices, numbered by `row` (the
    /// Poisson system's reduced rows, 0..`rows`; `None`: pinned or floating).
    /// `None` when faer cannot analyse the pattern (beyond its index range).
    pub(super) fn new(row: &[Option<u32>], rows: usize, edges: &[[u32; 2]]) -> Option<EdgeSystem> {
        let row = row.to_vec();
        let mut entries = Vec::with_capacity(rows + edges.len());
        entries.extend((0..rows as u32).map(|r| (r, r, 0.0)));
        for &[i, j] in edges {
            if let (Some(a), Some(b)) = (row[i as usize], row[j as usize]) {
                entries.push((a.max(b), a.min(b), 0.0));
            }
        }
        let pattern = lower_csc(rows, &entries).symbolic().to_owned().ok()?;
        let slot = |r: Option<u32>, c: Option<u32>| -> u32 {
            let (Some(r), Some(c)) = (r, c) else {
                return NONE;
            };
            let (r, c) = (r.max(c) as usize, r.min(c) as usize);
            let start = pattern.col_ptr()[c];
            let column = &pattern.row_idx()[start..pattern.col_ptr()[c + 1]];
            column
                .binary_search(&r)
                .map_or(NONE, |k| (start + k) as u32)
        };
        let slots = edges
            .iter()
            .map(|&[i, j]| {
                let (a, b) = (row[i as usize], row[j as usize]);
                [slot(a, a), slot(b, b), slot(a, b)]
            })
            .collect();
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            Default::default(),
            CholeskySymbolicParams::default(),
        )
        .ok()?;
        let work = symbolic
            .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(3, Par::Seq));
        Some(EdgeSystem {
            row,
            rows,
            pattern,
            slots,
            symbolic,
            work,
        })
    }

    /// Heap bytes of the session's part (the symbolic factor at its simplicial
    /// size, one index per entry: an upper bound); sessions count it by estimate
    /// (`Shell::heap_bytes`) before it is built.
    #[cfg(test)]
    pub(super) fn heap_bytes(&self) -> usize {
        self.row.capacity() * 8
            + (self.pattern.col_ptr().len() + self.pattern.row_idx().len()) * 8
            + self.slots.capacity() * 12
            + self.symbolic.len_val() * 8
    }

    /// Factors the Laplacian Σ_e w_e (x_i − x_j)² with `weights` (one per edge, > 0)
    /// into `f`; false when the factorization fails (then `f` is not used).
    pub(super) fn factor(&self, weights: &[f64], f: &mut EdgeFactor) -> bool {
        f.ready = false;
        f.matrix.clear();
        f.matrix.resize(self.pattern.row_idx().len(), 0.0);
        for (&[ii, jj, ij], &w) in self.slots.iter().zip(weights) {
            for (s, v) in [(ii, w), (jj, w), (ij, -w)] {
                if s != NONE {
                    f.matrix[s as usize] += v;
                }
            }
        }
        f.factor.clear();
        f.factor.resize(self.symbolic.len_val(), 0.0);
        if f.work.as_ref().is_none_or(|(r, _)| *r != self.work) {
            f.work = Some((self.work, MemBuffer::new(self.work)));
        }
        let work = &mut f.work.as_mut().expect("made above").1;
        let a = SparseColMatRef::new(self.pattern.as_ref(), &f.matrix);
        f.ready = self
            .symbolic
            .factorize_numeric_llt(
                &mut f.factor,
                a,
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(work),
                Default::default(),
            )
            .is_ok();
        f.ready
    }

    /// g ← L⁻¹ g per coordinate with the factor in `f` (0 at the vertices that do not
    /// move).
    pub(super) fn solve(&self, f: &mut EdgeFactor, g: &mut [Vector]) {
        debug_assert!(f.ready);
        if f.rhs.nrows() != self.rows {
            f.rhs = Mat::zeros(self.rows, 3);
        }
        for (v, r) in self.row.iter().enumerate() {
            if let Some(r) = r {
                for (c, &value) in g[v].iter().enumerate() {
                    f.rhs[(*r as usize, c)] = value;
                }
            }
        }
        let work = &mut f.work.as_mut().expect("factored").1;
        LltRef::<'_, usize, f64>::new(&self.symbolic, &f.factor).solve_in_place_with_conj(
            Conj::No,
            f.rhs.as_mut(),
            Par::Seq,
            MemStack::new(work),
        );
        for (v, r) in self.row.iter().enumerate() {
            g[v] = match r {
                Some(r) => {
                    let r = *r as usize;
                    Vector::new(f.rhs[(r, 0)], f.rhs[(r, 1)], f.rhs[(r, 2)])
                }
                None => Vector::zeros(),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fan of four triangles around vertex 0 (edges 0–1 … 0–5, rim 1–2 … 4–5).
    fn fan() -> Vec<[u32; 2]> {
        vec![
            [0, 1],
            [0, 2],
            [0, 3],
            [0, 4],
            [0, 5],
            [1, 2],
            [2, 3],
            [3, 4],
            [4, 5],
        ]
    }

    /// Reduced rows of `n` vertices without `fixed` and those on no edge.
    fn rows(n: usize, edges: &[[u32; 2]], fixed: &[u32]) -> (Vec<Option<u32>>, usize) {
        let mut next = 0;
        let row = (0..n as u32)
            .map(|v| {
                let on_edge = edges.iter().any(|e| e.contains(&v));
                (on_edge && !fixed.contains(&v)).then(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect();
        (row, next as usize)
    }

    #[test]
    fn a_solve_inverts_the_weighted_laplacian_and_leaves_fixed_vertices_still() {
        let edges = fan();
        let (row, n) = rows(7, &edges, &[3]);
        let system = EdgeSystem::new(&row, n, &edges).expect("pattern");
        let weights: Vec<f64> = (0..edges.len()).map(|e| 0.5 + e as f64 * 0.7).collect();
        let mut f = EdgeFactor::default();
        assert!(system.factor(&weights, &mut f));
        let g: Vec<Vector> = (0..7)
            .map(|v| Vector::new(v as f64, 1.0 - v as f64 * 0.3, (v * v) as f64 * 0.1))
            .collect();
        let mut u = g.clone();
        system.solve(&mut f, &mut u);
        // Vertex 3 is fixed and vertex 6 is on no edge: neither moves.
        assert_eq!(u[3], Vector::zeros());
        assert_eq!(u[6], Vector::zeros());
        // K_w u = g at every vertex that moves.
        let mut ku = [Vector::zeros(); 7];
        for (&[i, j], &w) in edges.iter().zip(&weights) {
            let d = (u[i as usize] - u[j as usize]) * w;
            ku[i as usize] += d;
            ku[j as usize] -= d;
        }
        for v in [0, 1, 2, 4, 5] {
            assert!(
                (ku[v] - g[v]).norm() < 1e-9,
                "vertex {v}: {:?} against {:?}",
                ku[v],
                g[v]
            );
        }
    }

    #[test]
    fn new_weights_refactor_the_same_pattern() {
        let edges = fan();
        let (row, n) = rows(6, &edges, &[0]);
        let system = EdgeSystem::new(&row, n, &edges).expect("pattern");
        let mut f = EdgeFactor::default();
        let g = vec![Vector::new(1.0, 2.0, 3.0); 6];
        let mut solved = Vec::new();
        for scale in [1.0, 4.0] {
            assert!(system.factor(&vec![scale; edges.len()], &mut f));
            let mut u = g.clone();
            system.solve(&mut f, &mut u);
            solved.push(u);
        }
        // Four times the weights: a quarter of the solution.
        for (a, b) in solved[0].iter().zip(&solved[1]) {
            assert!((a - b * 4.0).norm() < 1e-9);
        }
    }
}
