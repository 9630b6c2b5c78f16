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

/// Builds the hierarchy of `components` components from per-triangle `labels`: the
/// spanning forest of longest shared boundaries, rooted at the component nearest each
/// piece's centroid, with a joint centre on each child's boundary with its parent.
pub fn build_hierarchy(
    topo: &Topology,
    reference: &[Point],
    labels: &[u32],
    components: usize,
) -> Hierarchy {
    let boundaries = shared_boundaries(topo, reference, labels);
    let centroids = Centroids::of(topo, reference, labels, components);
    let vertex_links = vertex_links(topo, reference, labels, &boundaries.length);
    let (mut forest, tree) = spanning_forest(components, &boundaries.length, &vertex_links);
    let roots = centroids.roots(&mut forest);
    let parents = parents_from_roots(&roots, &tree);
    let joint_centres = (0..components)
        .map(|c| match parents[c] {
            Some(p) => {
                let key = ((c as u32).min(p), (c as u32).max(p));
                let len = boundaries.length.get(&key).copied().unwrap_or(0.0);
                match (boundaries.midpoint_sum.get(&key), vertex_links.get(&key)) {
                    (Some(m), _) if len > 0.0 => Point::from(m / len),
                    (_, Some((sum, n))) if *n > 0.0 => Point::from(sum / *n),
                    _ => centroids.component(c),
                }
            }
            None => centroids.component(c),
        })
        .collect();
    Hierarchy {
        parents,
        roots,
        joint_centres,
        adjacency: boundaries.length,
    }
}

/// Per adjacent pair of components (a < b): the length of their shared boundary and
/// the length-weighted sum of its edges' midpoints.
struct Boundaries {
    length: BTreeMap<(u32, u32), f64>,
    midpoint_sum: BTreeMap<(u32, u32), Vector>,
}

fn shared_boundaries(topo: &Topology, reference: &[Point], labels: &[u32]) -> Boundaries {
    let mut length: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    let mut midpoint_sum: BTreeMap<(u32, u32), Vector> = BTreeMap::new();
    for (e, &[a, b]) in topo.edges().iter().enumerate() {
        let et = topo.edge_triangles(e);
        let len = (reference[a as usize] - reference[b as usize]).norm();
        let mid = (reference[a as usize].coords + reference[b as usize].coords) * 0.5;
        for i in 0..et.len() {
            for j in i + 1..et.len() {
                let (la, lb) = (labels[et[i] as usize], labels[et[j] as usize]);
                if la != lb {
                    let key = (la.min(lb), la.max(lb));
                    *length.entry(key).or_insert(0.0) += len;
                    *midpoint_sum.entry(key).or_insert_with(Vector::zeros) += mid * len;
                }
            }
        }
    }
    Boundaries {
        length,
        midpoint_sum,
    }
}

/// Area-weighted centroids of the components and of the connected pieces.
struct Centroids {
    component: Vec<(Vector, f64)>,
    piece: Vec<(Vector, f64)>,
    piece_of: Vec<u32>,
}

impl Centroids {
    fn of(topo: &Topology, reference: &[Point], labels: &[u32], components: usize) -> Centroids {
        let mut c = Centroids {
            component: vec![(Vector::zeros(), 0.0); components],
            piece: vec![(Vector::zeros(), 0.0); topo.piece_count()],
            piece_of: vec![0u32; components],
        };
        for (t, tri) in topo.triangles().iter().enumerate() {
            let [p, q, r] = tri.map(|v| reference[v as usize]);
            let area = 0.5 * (q - p).cross(&(r - p)).norm();
            let centre = (p.coords + q.coords + r.coords) / 3.0;
            // A degenerate triangle still places its component.
            let w = area.max(1e-300);
            let l = labels[t] as usize;
            c.component[l].0 += centre * w;
            c.component[l].1 += w;
            let piece = topo.triangle_pieces()[t] as usize;
            c.piece[piece].0 += centre * w;
            c.piece[piece].1 += w;
            c.piece_of[l] = piece as u32;
        }
        c
    }

    fn component(&self, c: usize) -> Point {
        centroid(&self.component[c])
    }

    /// One root per tree of `forest`: the component closest to its piece's centroid
    /// (the first of equals), ascending.
    fn roots(&self, forest: &mut crate::union_find::UnionFind) -> Vec<u32> {
        let mut root_of_tree: BTreeMap<usize, u32> = BTreeMap::new();
        for c in 0..self.component.len() {
            let r = forest.find(c);
            let target = centroid(&self.piece[self.piece_of[c] as usize]);
            let d = (self.component(c) - target).norm();
            match root_of_tree.get(&r) {
                Some(&best) if (self.component(best as usize) - target).norm() <= d => {}
                _ => {
                    root_of_tree.insert(r, c as u32);
                }
            }
        }
        let mut roots: Vec<u32> = root_of_tree.values().copied().collect();
        roots.sort_unstable();
        roots
    }
}

fn centroid((s, w): &(Vector, f64)) -> Point {
    Point::from(if *w > 0.0 { s / *w } else { *s })
}

/// Components that meet only at vertices (a bow-tie) are in one piece too: they are
/// linked after every edge link, through the mean of the vertices they share (sum, n).
fn vertex_links(
    topo: &Topology,
    reference: &[Point],
    labels: &[u32],
    adjacency: &BTreeMap<(u32, u32), f64>,
) -> BTreeMap<(u32, u32), (Vector, f64)> {
    let mut links: BTreeMap<(u32, u32), (Vector, f64)> = BTreeMap::new();
    let mut vertex_labels: Vec<Vec<u32>> = vec![Vec::new(); topo.vertex_count()];
    for (t, c) in topo.triangles().iter().enumerate() {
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
                    let e = links.entry(key).or_insert((Vector::zeros(), 0.0));
                    e.0 += reference[v].coords;
                    e.1 += 1.0;
                }
            }
        }
    }
    links
}

/// Kruskal: the longest shared boundaries first, vertex-only links last. Returns the
/// forest's sets and each component's tree neighbours.
fn spanning_forest(
    components: usize,
    adjacency: &BTreeMap<(u32, u32), f64>,
    vertex_links: &BTreeMap<(u32, u32), (Vector, f64)>,
) -> (crate::union_find::UnionFind, Vec<Vec<u32>>) {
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
    (uf, tree)
}

/// Each component's parent: breadth first from the roots, neighbours in index order.
fn parents_from_roots(roots: &[u32], tree: &[Vec<u32>]) -> Vec<Option<u32>> {
    let mut parents: Vec<Option<u32>> = vec![None; tree.len()];
    let mut visited = vec![false; tree.len()];
    for &r in roots {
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
    parents
}
