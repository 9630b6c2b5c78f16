//! Where a surface passes through itself: the pairs of its triangles that cross, found
//! over a uniform grid of the triangles' bounding boxes (`eval`'s intersecting pairs).

use crate::math::{Point, Vector};

/// A cell's key: its three 21-bit coordinates.
fn key(c: [i64; 3]) -> u64 {
    let m = (1u64 << 21) - 1;
    (c[0] as u64 & m) | ((c[1] as u64 & m) << 21) | ((c[2] as u64 & m) << 42)
}

/// The cell holding `p` (cells 1 / `inv` wide): ⌊p / cell⌋ without libm's floor.
#[inline]
fn cell_index(p: &Point, inv: f64) -> [i64; 3] {
    [p.x, p.y, p.z].map(|v| {
        let v = v * inv;
        let i = v as i64;
        i - ((i as f64) > v) as i64
    })
}

/// The bounding box of triangle `t` at `x`.
fn triangle_box(x: &[Point], t: &[u32; 3]) -> (Point, Point) {
    let [a, b, c] = t.map(|v| x[v as usize]);
    (a.inf(&b).inf(&c), a.sup(&b).sup(&c))
}

/// Calls `f` with the key of every cell (`cell` wide) the box `lo`–`hi` overlaps (a box
/// spanning more than 64 cells a side, from a huge or non-finite triangle, is skipped:
/// its crossings are not counted).
fn cells(cell: f64, lo: &Point, hi: &Point, mut f: impl FnMut(u64)) {
    let (a, b) = (cell_index(lo, 1.0 / cell), cell_index(hi, 1.0 / cell));
    let finite = lo
        .coords
        .iter()
        .chain(hi.coords.iter())
        .all(|v| v.is_finite());
    if !finite || !(0..3).all(|k| b[k] - a[k] < 64) {
        return;
    }
    for i in a[0]..=b[0] {
        for j in a[1]..=b[1] {
            for k in a[2]..=b[2] {
                f(key([i, j, k]));
            }
        }
    }
}

/// Whether the segment p–q crosses triangle (a, b, c) (Möller–Trumbore; touching
/// within rounding either way).
fn segment_crosses(p: &Point, q: &Point, a: &Point, b: &Point, c: &Point) -> bool {
    let d = q - p;
    let (e1, e2) = (b - a, c - a);
    let h = d.cross(&e2);
    let det = e1.dot(&h);
    if det.abs() < 1e-300 {
        return false;
    }
    let s = p - a;
    let u = s.dot(&h) / det;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let r = s.cross(&e1);
    let v = d.dot(&r) / det;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = e2.dot(&r) / det;
    (0.0..=1.0).contains(&t)
}

/// Whether triangles `s` and `t` at `x` cross: an edge of one passes through the other
/// (coplanar overlaps, of measure zero in a deformed mesh, are not counted).
pub fn triangles_cross(x: &[Point], s: &[u32; 3], t: &[u32; 3]) -> bool {
    let [a, b, c] = s.map(|v| x[v as usize]);
    let [p, q, r] = t.map(|v| x[v as usize]);
    // Möller's early out: all of one triangle's corners strictly on one side of the
    // other's plane (most pairs whose boxes overlap).
    let apart = |o: &Point, u: &Point, w: &Point, k: [&Point; 3]| {
        let n = (u - o).cross(&(w - o));
        let d = k.map(|y| n.dot(&(y - o)));
        d.iter().all(|&v| v > 0.0) || d.iter().all(|&v| v < 0.0)
    };
    if apart(&a, &b, &c, [&p, &q, &r]) || apart(&p, &q, &r, [&a, &b, &c]) {
        return false;
    }
    edges_cross(&[a, b, c], &[p, q, r])
}

/// Whether an edge of one triangle passes through the other.
fn edges_cross([a, b, c]: &[Point; 3], [p, q, r]: &[Point; 3]) -> bool {
    [(p, q), (q, r), (r, p)]
        .iter()
        .any(|(u, v)| segment_crosses(u, v, a, b, c))
        || [(a, b), (b, c), (c, a)]
            .iter()
            .any(|(u, v)| segment_crosses(u, v, p, q, r))
}

/// The pairs (s, t), s < t, of `triangles` that share no vertex and cross at `x`, in
/// order; `cell` the grid's (about twice the mean edge length). Each cell's triangles
/// are tested against each other, and a pair is counted in one cell only: the one
/// holding the lower corner of where their boxes overlap.
pub fn crossing_pairs(triangles: &[[u32; 3]], x: &[Point], cell: f64) -> Vec<(u32, u32)> {
    use rayon::prelude::*;
    let cell = if cell.is_finite() && cell > 0.0 {
        cell
    } else {
        1.0
    };
    let boxes: Vec<(Point, Point)> = triangles.iter().map(|t| triangle_box(x, t)).collect();
    // Each triangle's plane n·y = d, for the early out without a cross product a pair.
    let planes: Vec<(Vector, f64)> = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            let n = (b - a).cross(&(c - a));
            (n, n.dot(&a.coords))
        })
        .collect();
    let apart = |s: usize, t: &[u32; 3]| {
        let (n, d) = planes[s];
        let side = t.map(|v| n.dot(&x[v as usize].coords) - d);
        side.iter().all(|&v| v > 0.0) || side.iter().all(|&v| v < 0.0)
    };
    let mut entries = Vec::with_capacity(triangles.len() * 4);
    for (t, (lo, hi)) in boxes.iter().enumerate() {
        cells(cell, lo, hi, |k| entries.push((k, t as u32)));
    }
    entries.par_sort_unstable();
    let mut runs = Vec::new();
    let mut start = 0;
    for k in 1..=entries.len() {
        if k == entries.len() || entries[k].0 != entries[start].0 {
            runs.push((start, k));
            start = k;
        }
    }
    let cell_of = |p: &Point| key(cell_index(p, 1.0 / cell));
    let mut pairs: Vec<(u32, u32)> = runs
        .par_iter()
        .flat_map_iter(|&(a, b)| {
            let here = entries[a].0;
            // The cell's triangles by their boxes' lowest x, swept: a dense cell (a
            // finely meshed ear) is not tested pair by pair.
            let mut run: Vec<u32> = entries[a..b].iter().map(|&(_, t)| t).collect();
            run.sort_unstable_by(|&s, &t| boxes[s as usize].0.x.total_cmp(&boxes[t as usize].0.x));
            let mut found = Vec::new();
            for (m, &s) in run.iter().enumerate() {
                let reach = boxes[s as usize].1.x;
                for &t in run[m + 1..]
                    .iter()
                    .take_while(|&&t| boxes[t as usize].0.x <= reach)
                {
                    let (s, t) = (s.min(t), s.max(t));
                    let (bs, bt) = (&boxes[s as usize], &boxes[t as usize]);
                    if !(0..3).all(|k| bs.0[k] <= bt.1[k] && bt.0[k] <= bs.1[k]) {
                        continue;
                    }
                    let (ts, tt) = (&triangles[s as usize], &triangles[t as usize]);
                    if tt.iter().any(|v| ts.contains(v)) || cell_of(&bs.0.sup(&bt.0)) != here {
                        continue;
                    }
                    if apart(s as usize, tt) || apart(t as usize, ts) {
                        continue;
                    }
                    if edges_cross(&ts.map(|v| x[v as usize]), &tt.map(|v| x[v as usize])) {
                        found.push((s, t));
                    }
                }
            }
            found
        })
        .collect();
    pairs.par_sort_unstable();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_triangles_are_found_and_apart_ones_are_not() {
        let x = vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(1.0, 0.0, 0.0),
            Point::new(0.0, 1.0, 0.0),
            // A triangle piercing the first, then the same lifted clear of it.
            Point::new(0.2, 0.2, -0.5),
            Point::new(0.2, 0.2, 0.5),
            Point::new(0.9, 0.9, 0.5),
            Point::new(0.2, 0.2, 0.6),
            Point::new(0.2, 0.2, 1.5),
            Point::new(0.9, 0.9, 1.5),
        ];
        assert!(triangles_cross(&x, &[0, 1, 2], &[3, 4, 5]));
        assert!(!triangles_cross(&x, &[0, 1, 2], &[6, 7, 8]));
        // Whatever the cell, each crossing pair once: the piercing one, not the lifted.
        let tris = [[0, 1, 2], [3, 4, 5], [6, 7, 8]];
        for cell in [0.05, 0.25, 1.0, 10.0] {
            assert_eq!(crossing_pairs(&tris, &x, cell), [(0, 1)], "cell {cell}");
        }
        // A vertex shared is a touch, not a crossing.
        let fan = [[0, 1, 2], [0, 4, 5]];
        assert!(crossing_pairs(&fan, &x, 0.25).is_empty());
    }
}
