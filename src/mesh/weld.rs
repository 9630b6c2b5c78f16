//! Welding of split vertices (DESIGN "Welding").
//!
//! glTF exporters split a vertex wherever a UV or normal seam runs through it. Two
//! uploaded vertices are one vertex when their positions agree within
//! `relative_tolerance × bbox diagonal` in *every* pose; a vertex that coincides with
//! another only in some poses (lips, eyelids) stays apart.

use rustc_hash::FxHashMap as HashMap;

use crate::math::{Aabb, Point};

/// Knobs of [`weld`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldParams {
    /// Distance below which two positions are the same, as a fraction of each pose's
    /// bounding-box diagonal. Default 1e-7 (DESIGN).
    pub relative_tolerance: f64,
}

impl Default for WeldParams {
    fn default() -> Self {
        WeldParams {
            relative_tolerance: 1e-7,
        }
    }
}

/// The map between the uploaded vertex layout and the welded one.
#[derive(Clone, Debug, PartialEq)]
pub struct WeldMap {
    /// Welded vertex of each uploaded vertex.
    pub welded_of_uploaded: Vec<u32>,
    /// For each welded vertex, the first uploaded vertex that maps to it.
    pub representative: Vec<u32>,
}

impl WeldMap {
    pub fn welded_count(&self) -> usize {
        self.representative.len()
    }
    pub fn uploaded_count(&self) -> usize {
        self.welded_of_uploaded.len()
    }
}

/// Welds the uploaded vertices of `poses` (each `poses[p][v]`, all the same length).
/// Deterministic: welded vertices are numbered in order of first appearance and each
/// uploaded vertex joins the lowest-numbered match.
pub fn weld(poses: &[Vec<Point>], params: &WeldParams) -> WeldMap {
    let Some(first) = poses.first() else {
        return WeldMap {
            welded_of_uploaded: Vec::new(),
            representative: Vec::new(),
        };
    };
    let n = first.len();
    let tol: Vec<f64> = poses
        .iter()
        .map(|p| Aabb::of(p).map_or(0.0, |b| b.diagonal()) * params.relative_tolerance)
        .collect();
    let cell = if tol[0] > 0.0 { tol[0] } else { 1.0 };
    let key = |p: &Point| -> [i64; 3] {
        [
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        ]
    };
    let same = |a: usize, b: usize| {
        poses
            .iter()
            .zip(&tol)
            .all(|(pose, &t)| (pose[a] - pose[b]).norm() <= t)
    };

    let mut grid: HashMap<[i64; 3], Vec<u32>> =
        HashMap::with_capacity_and_hasher(n, Default::default());
    let mut welded_of_uploaded = Vec::with_capacity(n);
    let mut representative: Vec<u32> = Vec::new();
    for (v, p) in first.iter().enumerate() {
        let k = key(p);
        let mut found: Option<u32> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cands) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                        continue;
                    };
                    for &w in cands {
                        if found.is_none_or(|f| w < f)
                            && same(v, representative[w as usize] as usize)
                        {
                            found = Some(w);
                        }
                    }
                }
            }
        }
        let w = match found {
            Some(w) => w,
            None => {
                let w = representative.len() as u32;
                representative.push(v as u32);
                grid.entry(k).or_default().push(w);
                w
            }
        };
        welded_of_uploaded.push(w);
    }
    WeldMap {
        welded_of_uploaded,
        representative,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> Point {
        Point::new(x, y, z)
    }

    #[test]
    fn welds_only_vertices_that_coincide_in_every_pose() {
        let a = vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0., 1., 0.),
        ];
        // In pose b, vertex 3 leaves vertex 1: they stay apart; 0 and 2 still coincide.
        let b = vec![
            p(0., 0., 1.),
            p(1., 0., 1.),
            p(0., 0., 1.),
            p(1., 5., 1.),
            p(0., 1., 1.),
        ];
        let m = weld(&[a, b], &WeldParams::default());
        assert_eq!(m.welded_of_uploaded, vec![0, 1, 0, 2, 3]);
        assert_eq!(m.representative, vec![0, 1, 3, 4]);
    }

    #[test]
    fn welds_within_relative_tolerance_but_not_beyond() {
        let near = 1e-9; // diagonal ~1.41, tolerance ~1.4e-7
        let far = 1e-5;
        let a = vec![
            p(0., 0., 0.),
            p(1., 1., 0.),
            p(near, 0., 0.),
            p(far, 0., 0.),
        ];
        let m = weld(&[a], &WeldParams::default());
        assert_eq!(m.welded_of_uploaded, vec![0, 1, 0, 2]);
    }
}
