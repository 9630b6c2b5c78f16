//! Flexible triangle erosion (paper §4.3, eq. 3).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::math::Matrix3;
use crate::mesh::Topology;

/// Paper eq. (3): rigidity of the edge between triangles i and j,
/// max over poses of ‖G_i − G_j‖²_F (smaller = more rigid).
pub fn edge_rigidity(gradients: &[Matrix3], poses: usize, i: usize, j: usize) -> f64 {
    (0..poses)
        .map(|a| (gradients[i * poses + a] - gradients[j * poses + a]).norm_squared())
        .fold(0.0, f64::max)
}

/// What erosion did.
#[derive(Clone, Debug, PartialEq)]
pub struct Erosion {
    /// Component of every triangle.
    pub labels: Vec<u32>,
    /// Edge-connected flexible clusters before erosion.
    pub flexible_clusters: usize,
    /// Flexible clusters with no rigid neighbour, which became components.
    pub isolated_flexible_clusters: usize,
}

/// Erodes the flexible triangles (`None`) into neighbouring rigid clusters, most rigid
/// edge first (eq. 3); a flexible cluster with no rigid neighbour becomes a component of its
/// own. `labels` are rigid clusters `0..k`.
pub fn erode(
    topo: &Topology,
    labels: &[Option<u32>],
    gradients: &[Matrix3],
    poses: usize,
) -> Erosion {
    erode_by(topo, labels, |t, _l, f| {
        edge_rigidity(gradients, poses, t, f)
    })
}

/// Erosion with priority `cost(assigned triangle, its label, flexible neighbour)`.
pub fn erode_by(
    topo: &Topology,
    labels: &[Option<u32>],
    cost: impl Fn(usize, u32, usize) -> f64,
) -> Erosion {
    let nt = labels.len();
    let mut out: Vec<Option<u32>> = labels.to_vec();
    let mut next_label = labels.iter().flatten().map(|&l| l + 1).max().unwrap_or(0);

    // Count flexible clusters (edge-connected components of flexible triangles).
    let mut seen = vec![false; nt];
    let mut flexible_clusters = 0;
    for s in 0..nt {
        if labels[s].is_some() || seen[s] {
            continue;
        }
        flexible_clusters += 1;
        let mut stack = vec![s];
        seen[s] = true;
        while let Some(t) = stack.pop() {
            for nb in topo.triangle_neighbors(t) {
                let nb = nb as usize;
                if labels[nb].is_none() && !seen[nb] {
                    seen[nb] = true;
                    stack.push(nb);
                }
            }
        }
    }

    // Heap of (rigidity, flexible triangle, label offering it); ties by ids.
    let mut heap: BinaryHeap<Reverse<(u64, u32, u32)>> = BinaryHeap::new();
    let key = |r: f64| r.max(0.0).to_bits(); // non-negative floats order like their bits
    for t in 0..nt {
        if let Some(l) = out[t] {
            for nb in topo.triangle_neighbors(t) {
                if out[nb as usize].is_none() {
                    heap.push(Reverse((key(cost(t, l, nb as usize)), nb, l)));
                }
            }
        }
    }
    while let Some(Reverse((_, f, l))) = heap.pop() {
        if out[f as usize].is_some() {
            continue;
        }
        out[f as usize] = Some(l);
        for nb in topo.triangle_neighbors(f as usize) {
            if out[nb as usize].is_none() {
                heap.push(Reverse((key(cost(f as usize, l, nb as usize)), nb, l)));
            }
        }
    }

    // What is left has no rigid neighbour: each flexible cluster becomes a component.
    let mut isolated = 0;
    for s in 0..nt {
        if out[s].is_some() {
            continue;
        }
        isolated += 1;
        let l = next_label;
        next_label += 1;
        let mut stack = vec![s];
        out[s] = Some(l);
        while let Some(t) = stack.pop() {
            for nb in topo.triangle_neighbors(t) {
                if out[nb as usize].is_none() {
                    out[nb as usize] = Some(l);
                    stack.push(nb as usize);
                }
            }
        }
    }
    Erosion {
        labels: out.into_iter().map(|l| l.unwrap_or(0)).collect(),
        flexible_clusters,
        isolated_flexible_clusters: isolated,
    }
}
