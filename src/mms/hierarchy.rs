//! The hierarchy of near-rigid components (paper §4.3): adjacency by shared
//! boundary, minimum spanning tree on inverse boundary length, root closest to the
//! centroid; one tree per connected piece of the mesh.

use std::collections::BTreeMap;

use crate::math::{Point, Vector};
use crate::mesh::Topology;

/// Parent of every component (`None` for roots), the roots, and the joint centres.
#[derive(Clone, Debug, PartialEq)]
pub struct Hierarchy {
    pub parents: Vec<Option<u32>>,
    pub roots: Vec<u32>,
    /// Centroid of the boundary a component shares with its parent (a root: its own
    /// centroid), in the reference pose.
    pub joint_centres: Vec<Point>,
    /// Shared boundary length of each adjacent pair (a < b), reference pose.
    pub adjacency: BTreeMap<(u32, u32), f64>,
}

/// Builds the hierarchy of `components` components from per-triangle `labels`.
pub fn build_hierarchy(
    topo: &Topology,
    reference: &[Point],
    labels: &[u32],
    components: usize,
) -> Hierarchy {
    let tris = topo.triangles();
    // Shared boundary length and its length-weighted midpoint sum, per pair.
    let mut adjacency: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    let mut boundary_mid: BTreeMap<(u32, u32), Vector> = BTreeMap::new();
    for (e, &[a, b]) in topo.edges().iter().enumerate() {
        let et = topo.edge_triangles(e);
        let len = (reference[a as usize] - reference[b as usize]).norm();
        let mid = (reference[a as usize].coords + reference[b as usize].coords) * 0.5;
        for i in 0..et.len() {
            for j in i + 1..et.len() {
                let (la, lb) = (labels[et[i] as usize], labels[et[j] as usize]);
                if la != lb {
                    let key = (la.min(lb), la.max(lb));
                    *adjacency.entry(key).or_insert(0.0) += len;
                    *boundary_mid.entry(key).or_insert_with(Vector::zeros) += mid * len;
                }
            }
        }
    }
    // Area-weighted centroids of components and pieces.
    let pieces = topo.piece_count();
    let mut comp_c = vec![(Vector::zeros(), 0.0); components];
    let mut piece_c = vec![(Vector::zeros(), 0.0); pieces];
    let mut piece_of = vec![0u32; components];
    for (t, c) in tris.iter().enumerate() {
        let [p, q, r] = c.map(|v| reference[v as usize]);
        let area = 0.5 * (q - p).cross(&(r - p)).norm();
        let centre = (p.coords + q.coords + r.coords) / 3.0;
        // A degenerate triangle still places its component.
        let w = area.max(1e-300);
        let l = labels[t] as usize;
        comp_c[l].0 += centre * w;
        comp_c[l].1 += w;
        let piece = topo.triangle_pieces()[t] as usize;
        piece_c[piece].0 += centre * w;
        piece_c[piece].1 += w;
        piece_of[l] = piece as u32;
    }
    let centroid = |(s, w): &(Vector, f64)| Point::from(if *w > 0.0 { s / *w } else { *s });

    // Components that meet only at vertices (a bow-tie) are in one piece too: link them
    // after every edge link, through the mean of the vertices they share.
    let mut vertex_links: BTreeMap<(u32, u32), (Vector, f64)> = BTreeMap::new();
    let mut vertex_labels: Vec<Vec<u32>> = vec![Vec::new(); topo.vertex_count()];
    for (t, c) in tris.iter().enumerate() {
        for &v in c {
            if !vertex_labels[v as usize].contains(&labels[t]) {
                vertex_labels[v as usize].push(labels[t]);
            }
        }
    }
    for (v, ls) in vertex_labels.iter().enumerate() {
        for i in 0..ls.len() {
            for j in i + 1..ls.len() {
                let key = (ls[i].min(ls[j]), ls[i].max(ls[j]));
                if !adjacency.contains_key(&key) {
                    let e = vertex_links.entry(key).or_insert((Vector::zeros(), 0.0));
                    e.0 += reference[v].coords;
                    e.1 += 1.0;
                }
            }
        }
    }

    // Kruskal: heaviest (longest) shared boundaries first = smallest inverse length;
    // vertex-only links last.
    let mut pairs: Vec<((u32, u32), f64)> = adjacency.iter().map(|(k, v)| (*k, *v)).collect();
    pairs.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    pairs.extend(vertex_links.keys().map(|k| (*k, 0.0)));
    let mut uf = crate::union_find::UnionFind::new(components);
    let mut tree: Vec<Vec<u32>> = vec![Vec::new(); components];
    for ((a, b), _) in &pairs {
        if uf.union(*a as usize, *b as usize) {
            tree[*a as usize].push(*b);
            tree[*b as usize].push(*a);
        }
    }
    // One root per tree: the component closest to its piece's centroid.
    let mut root_of_tree: BTreeMap<usize, u32> = BTreeMap::new();
    for c in 0..components {
        let r = uf.find(c);
        let target = centroid(&piece_c[piece_of[c] as usize]);
        let d = (centroid(&comp_c[c]) - target).norm();
        match root_of_tree.get(&r) {
            Some(&best) if (centroid(&comp_c[best as usize]) - target).norm() <= d => {}
            _ => {
                root_of_tree.insert(r, c as u32);
            }
        }
    }
    let mut roots: Vec<u32> = root_of_tree.values().copied().collect();
    roots.sort_unstable();
    let mut parents: Vec<Option<u32>> = vec![None; components];
    let mut visited = vec![false; components];
    for &r in &roots {
        let mut queue = std::collections::VecDeque::from([r]);
        visited[r as usize] = true;
        while let Some(c) = queue.pop_front() {
            let mut next = tree[c as usize].clone();
            next.sort_unstable();
            for n in next {
                if !visited[n as usize] {
                    visited[n as usize] = true;
                    parents[n as usize] = Some(c);
                    queue.push_back(n);
                }
            }
        }
    }
    let joint_centres = (0..components)
        .map(|c| match parents[c] {
            Some(p) => {
                let key = ((c as u32).min(p), (c as u32).max(p));
                let len = adjacency.get(&key).copied().unwrap_or(0.0);
                match (boundary_mid.get(&key), vertex_links.get(&key)) {
                    (Some(m), _) if len > 0.0 => Point::from(m / len),
                    (_, Some((sum, n))) if *n > 0.0 => Point::from(sum / *n),
                    _ => centroid(&comp_c[c]),
                }
            }
            None => centroid(&comp_c[c]),
        })
        .collect();
    Hierarchy {
        parents,
        roots,
        joint_centres,
        adjacency,
    }
}
