//! Refined pair frames at a slider's pace (beyond the paper). A pair's refinement is
//! computed at the nodes of a grid in δ, δ = k/6, and kept as a correction: the
//! refined frame minus the solved one. A frame between two nodes is solved, then moved
//! by its two nodes' corrections blended linearly in δ (then its volume is held). The
//! corrections change slowly along δ (they vanish at both ends), so the blend is
//! about as near-isometric as refining the frame itself, at the cost of two vector
//! blends once the nodes are built.
//!
//! A session keeps the most recently used nodes up to a fixed count. Which nodes are
//! kept never changes a frame: a node is a function of its pair, method, iteration
//! count and δ alone, and is rebuilt the same when it was dropped.

use std::sync::{Arc, Mutex};

use super::{InterpMethod, Interpolation};
use crate::math::{Point, Vector};

/// Cells of the δ grid: the nodes are δ = k / CELLS.
pub(super) const CELLS: usize = 6;

/// Nodes a session keeps (six pairs' interior nodes and two).
pub(super) const CAPACITY: usize = 32;

/// Which refined frame a node is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct NodeKey {
    pub from: usize,
    pub to: usize,
    pub method: InterpMethod,
    pub refine: usize,
    /// k of δ = k / CELLS, in 1..CELLS.
    pub node: usize,
}

impl NodeKey {
    fn new(from: usize, to: usize, how: Interpolation, node: usize) -> NodeKey {
        NodeKey {
            from,
            to,
            method: how.method,
            refine: how.refine,
            node,
        }
    }

    /// The keys of a [`stencil`]'s nodes. A pair and its reverse share their nodes (the
    /// frame from a to b at δ is the frame from b to a at 1 − δ): the keys name the
    /// pair from its lower pose, so a node is built in that direction whichever asks.
    pub fn of(
        from: usize,
        to: usize,
        how: Interpolation,
        stencil: &[(usize, f64)],
    ) -> Vec<NodeKey> {
        stencil
            .iter()
            .map(|&(node, _)| {
                if from <= to {
                    NodeKey::new(from, to, how, node)
                } else {
                    NodeKey::new(to, from, how, CELLS - node)
                }
            })
            .collect()
    }

    pub fn delta(&self) -> f64 {
        self.node as f64 / CELLS as f64
    }
}

/// A node's correction per vertex, in single precision (it is a small displacement).
pub(super) type Correction = Arc<[[f32; 3]]>;

/// The correction of `refined` over `solved`.
pub(super) fn correction(refined: &[Point], solved: &[Point]) -> Correction {
    refined
        .iter()
        .zip(solved)
        .map(|(r, s)| {
            let d = r - s;
            [d.x as f32, d.y as f32, d.z as f32]
        })
        .collect()
}

/// `out` += w · c.
pub(super) fn apply(c: &[[f32; 3]], w: f64, out: &mut [Point]) {
    for (p, d) in out.iter_mut().zip(c) {
        *p += Vector::new(d[0] as f64, d[1] as f64, d[2] as f64) * w;
    }
}

/// The nodes a frame at `delta` blends and their weights, the end nodes (whose
/// correction is 0) and zero weights left out; `None` outside 0 < δ < 1, where a frame
/// is refined on its own.
pub(super) fn stencil(delta: f64) -> Option<Vec<(usize, f64)>> {
    if !(delta > 0.0 && delta < 1.0) {
        return None;
    }
    let x = delta * CELLS as f64;
    let k = (x.floor() as usize).min(CELLS - 1);
    let t = x - k as f64;
    Some(
        [(k, 1.0 - t), (k + 1, t)]
            .into_iter()
            .filter(|&(n, w)| w != 0.0 && n != 0 && n != CELLS)
            .collect(),
    )
}

/// A session's nodes, the least recently used dropped beyond [`CAPACITY`].
#[derive(Default)]
pub struct Corrections {
    store: Mutex<Store>,
}

#[derive(Default)]
struct Store {
    clock: u64,
    /// (key, correction, last use).
    nodes: Vec<(NodeKey, Correction, u64)>,
}

impl Corrections {
    /// Heap bytes the nodes of a mesh of `vertices` take when the store is full.
    pub fn heap_bytes(vertices: usize) -> usize {
        CAPACITY * (vertices * 12 + std::mem::size_of::<(NodeKey, Correction, u64)>())
    }

    pub(super) fn get(&self, key: &NodeKey) -> Option<Correction> {
        let mut s = self.lock();
        s.clock += 1;
        let now = s.clock;
        let (_, c, used) = s.nodes.iter_mut().find(|(k, ..)| k == key)?;
        *used = now;
        Some(c.clone())
    }

    /// Whether `key`'s node is kept (without counting as a use).
    pub(super) fn contains(&self, key: &NodeKey) -> bool {
        self.lock().nodes.iter().any(|(k, ..)| k == key)
    }

    /// Keeps `c` as `key`'s node (a node another thread kept first stays: it is the
    /// same), dropping the least recently used beyond the capacity.
    pub(super) fn insert(&self, key: NodeKey, c: Correction) {
        let mut s = self.lock();
        s.clock += 1;
        let now = s.clock;
        if s.nodes.iter().any(|(k, ..)| *k == key) {
            return;
        }
        if s.nodes.len() >= CAPACITY {
            if let Some(oldest) = (0..s.nodes.len()).min_by_key(|&i| s.nodes[i].2) {
                s.nodes.swap_remove(oldest);
            }
        }
        s.nodes.push((key, c, now));
    }

    #[cfg(test)]
    pub(super) fn len(&self) -> usize {
        self.lock().nodes.len()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Store> {
        // A panic elsewhere cannot leave the store half-changed: keep using it.
        self.store.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(node: usize) -> NodeKey {
        let how = Interpolation::new(Some(InterpMethod::Mms), Some(16)).unwrap();
        NodeKey::new(0, 1, how, node)
    }

    #[test]
    fn a_frame_blends_the_two_nodes_of_its_cell_and_the_ends_are_left_out() {
        assert_eq!(stencil(0.5), Some(vec![(3, 1.0)]));
        assert_eq!(stencil(5.0 / 12.0), Some(vec![(2, 0.5), (3, 0.5)]));
        assert_eq!(stencil(1.0 / 24.0), Some(vec![(1, 0.25)]));
        assert_eq!(stencil(23.0 / 24.0), Some(vec![(5, 0.25)]));
        for outside in [0.0, 1.0, -0.5, 1.5, f64::NAN] {
            assert_eq!(stencil(outside), None, "{outside}");
        }
        let weights: f64 = stencil(0.3).unwrap().iter().map(|&(_, w)| w).sum();
        assert!((weights - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_store_keeps_the_most_recently_used_nodes() {
        let store = Corrections::default();
        let c: Correction = vec![[1.0, 2.0, 3.0]].into();
        for k in 0..CAPACITY {
            store.insert(key(k), c.clone());
        }
        assert!(store.get(&key(0)).is_some(), "node 0 used again");
        store.insert(key(CAPACITY), c.clone());
        assert_eq!(store.len(), CAPACITY);
        assert!(store.get(&key(0)).is_some(), "recently used, kept");
        assert!(store.get(&key(1)).is_none(), "least recently used, dropped");
        store.insert(key(0), vec![[0.0; 3]].into());
        assert_eq!(
            store.get(&key(0)).unwrap()[0],
            [1.0, 2.0, 3.0],
            "first kept"
        );
    }

    #[test]
    fn a_correction_moves_the_solved_frame_onto_the_refined() {
        let solved = vec![Point::new(0.0, 0.0, 0.0), Point::new(1.0, 0.0, 0.0)];
        let refined = vec![Point::new(0.0, 0.25, 0.0), Point::new(1.0, 0.0, -0.5)];
        let c = correction(&refined, &solved);
        let mut x = solved.clone();
        apply(&c, 1.0, &mut x);
        assert_eq!(x, refined);
        let mut half = solved;
        apply(&c, 0.5, &mut half);
        assert_eq!(half[1], Point::new(1.0, 0.0, -0.25));
    }
}
