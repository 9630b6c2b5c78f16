//! The Cholesky factor of the reduced system: faer's symbolic and numeric
//! factorization, then the factor copied into the form our substitution reads
//! (renumbered rows, 32-bit indices, reciprocal diagonal, supernodes row-major).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::SparseColMat;
use faer::{Par, Side};

use super::assembly::lower_csc;
use super::error::PoissonError;

/// The Cholesky factor of the reduced system.
pub(super) enum Factor {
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
pub(super) enum Own {
    /// A simplicial factor by columns (strictly lower part).
    Columns {
        col_ptr: Vec<u32>,
        row_idx: Vec<u32>,
        values: Vec<f64>,
        diag_inv: Vec<f64>,
    },
    /// A supernodal factor ([`Supernodes`]).
    Supernodes(Supernodes),
}

/// A supernodal factor: per supernode (columns `start[s]..start[s + 1]`), its
/// diagonal block (dense, row-major, strictly lower part used) and the rows below it
/// (`pattern`, each row's entries for the supernode's columns contiguous), so each
/// such row of x is read and written once per supernode.
pub(super) struct Supernodes {
    pub(super) start: Vec<u32>,
    pub(super) pattern_ptr: Vec<u32>,
    pub(super) pattern: Vec<u32>,
    /// Offsets of each supernode's diagonal block, then its rows below.
    pub(super) val_ptr: Vec<usize>,
    pub(super) values: Vec<f64>,
    pub(super) diag_inv: Vec<f64>,
}

/// The symbolic and numeric Cholesky factorization of the `n × n` system (an empty
/// one when every vertex is pinned).
pub(super) fn factorize(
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
    pub(super) fn new(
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

    pub(super) fn faer(symbolic: SymbolicCholesky<usize>, values: Vec<f64>) -> Factor {
        Factor::Faer {
            solve_scratch: symbolic.solve_in_place_scratch::<f64>(3, Par::Seq),
            symbolic: Box::new(symbolic),
            values,
        }
    }
}

/// Renumbers rows to the factor's order: faer solves P K Pᵀ with (P b)_i = b_fwd(i),
/// so original row r sits at inv(r).
pub(super) fn renumber(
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
pub(super) fn supernode_blocks(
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
    Own::Supernodes(Supernodes {
        start,
        pattern_ptr,
        pattern,
        val_ptr,
        values: out,
        diag_inv,
    })
}

impl Own {
    pub(super) fn heap_bytes(&self) -> usize {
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
            Own::Supernodes(sn) => {
                (sn.start.capacity() + sn.pattern_ptr.capacity() + sn.pattern.capacity()) * 4
                    + sn.val_ptr.capacity() * std::mem::size_of::<usize>()
                    + (sn.values.capacity() + sn.diag_inv.capacity()) * 8
            }
        }
    }
}
