//! K from the reference pose: each triangle's area and hat-function gradients, one
//! pinned vertex per connected piece, the numbering of the free vertices, and the
//! lower triangle of K with the coupling of free rows to pins.

use faer::sparse::{SparseColMat, SymbolicSparseColMat};

use crate::math::{Matrix3, Point, Vector};
use crate::mesh::Topology;

/// Hat-function gradients and area of one reference triangle.
#[derive(Clone, Copy, Debug)]
pub(super) struct TriangleGeometry {
    pub(super) corners: [u32; 3],
    pub(super) area: f64,
    pub(super) grad: [Vector; 3],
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
pub(super) fn triangle_geometry(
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
pub(super) fn pins_of_pieces(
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
pub(super) struct Numbering {
    pub(super) row: Vec<Option<u32>>,
    pub(super) is_pin: Vec<bool>,
    pub(super) pin_slot: Vec<u32>,
    pub(super) free: u32,
}

impl Numbering {
    pub(super) fn new(used: &[bool], pins: &[u32]) -> Numbering {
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
pub(super) fn assemble(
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

/// The lower triangle of K in compressed columns from (row, column, value) entries,
/// duplicates summed: a counting sort by column, then each short column sorted and
/// merged (faster than faer's general triplet constructor, which sorts globally).
pub(in crate::interp) fn lower_csc(
    n: usize,
    entries: &[(u32, u32, f64)],
) -> SparseColMat<usize, f64> {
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
