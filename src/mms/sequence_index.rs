//! Range queries over rotation sequences in L1 (the inner loop of mean shift).
//!
//! Every point is projected on the sign vectors s ∈ {±1}^d of the principal directions
//! of the data: |⟨Δ, s⟩| ≤ ‖Δ‖₁, nearly tight for Δ along the direction, so a point
//! within L1 radius r of a query lies within r of it in every projection. A kd-tree
//! over those projections (each node keeping its bounding box) yields exactly the
//! points whose projections all lie within r; the full L1 distance then decides.
//! Points are stored in tree order, so a leaf's candidates are contiguous in memory.

use rayon::prelude::*;

use super::rotation_sequence::{l1_within, RotationSequences};

/// Principal directions the points are projected on.
pub(crate) const PRUNE_DIMS: usize = 12;

/// Points per leaf.
const LEAF: usize = 8;

/// Projections of one point, on the stack.
pub(crate) type Projection = [f32; PRUNE_DIMS];

struct Node {
    /// Slots `start..end` in tree order.
    start: u32,
    end: u32,
    /// Children (node indices), none for a leaf.
    children: Option<(u32, u32)>,
}

pub(crate) struct SequenceIndex {
    pub dim: usize,
    mean: Vec<f32>,
    /// Sign vectors (±1) of the principal directions, `k × dim` (k ≤ PRUNE_DIMS).
    axes: Vec<Vec<f32>>,
    /// `order[j]`: the point at slot j (tree order).
    order: Vec<u32>,
    /// `slot[i]`: where point i sits.
    slot: Vec<u32>,
    /// Projections (`n × k`) and sequences (`n × dim`) in slot order.
    proj: Vec<f32>,
    data: Vec<f32>,
    nodes: Vec<Node>,
    /// Per node: the lower then upper corner of its projections' box (`2k` each).
    boxes: Vec<f32>,
}

impl SequenceIndex {
    /// Indexes `points` along the sign vectors of their principal directions.
    pub fn new(points: &RotationSequences) -> SequenceIndex {
        let (mean, axes) = principal_sign_vectors(points);
        SequenceIndex::with_axes(points, mean, axes)
    }

    /// Indexes `points` along another index's axes (points of the same space).
    pub fn like(other: &SequenceIndex, points: &RotationSequences) -> SequenceIndex {
        SequenceIndex::with_axes(points, other.mean.clone(), other.axes.clone())
    }

    fn with_axes(points: &RotationSequences, mean: Vec<f32>, axes: Vec<Vec<f32>>) -> Self {
        let n = points.len();
        let k = axes.len().max(1);
        let dim = points.dim;
        let mut by_point = vec![0f32; n * k];
        by_point
            .par_chunks_mut(k)
            .enumerate()
            .for_each(|(i, out)| project_into(points.get(i), &mean, &axes, out));
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::with_capacity(2 * n / LEAF + 1);
        build(&mut nodes, &mut order, &by_point, k, 0, n);
        let mut slot = vec![0u32; n];
        let mut proj = Vec::with_capacity(n * k);
        let mut data = Vec::with_capacity(n * dim);
        for (j, &i) in order.iter().enumerate() {
            let i = i as usize;
            slot[i] = j as u32;
            proj.extend_from_slice(&by_point[i * k..(i + 1) * k]);
            data.extend_from_slice(points.get(i));
        }
        let mut boxes = vec![0f32; nodes.len() * 2 * k];
        for (b, node) in boxes.chunks_exact_mut(2 * k).zip(&nodes) {
            let (lo, hi) = b.split_at_mut(k);
            lo.fill(f32::INFINITY);
            hi.fill(f32::NEG_INFINITY);
            for p in proj[node.start as usize * k..node.end as usize * k].chunks_exact(k) {
                for d in 0..k {
                    lo[d] = lo[d].min(p[d]);
                    hi[d] = hi[d].max(p[d]);
                }
            }
        }
        SequenceIndex {
            dim,
            mean,
            axes,
            order,
            slot,
            proj,
            data,
            nodes,
            boxes,
        }
    }

    /// Projections of `y` on the axes.
    pub fn project(&self, y: &[f32]) -> Projection {
        let mut out = [0f32; PRUNE_DIMS];
        let k = self.axes.len().max(1);
        project_into(y, &self.mean, &self.axes, &mut out[..k]);
        out
    }

    /// The stored projections of point i.
    pub fn projection_of(&self, i: u32) -> Projection {
        let k = self.axes.len().max(1);
        let j = self.slot[i as usize] as usize;
        let mut out = [0f32; PRUNE_DIMS];
        out[..k].copy_from_slice(&self.proj[j * k..(j + 1) * k]);
        out
    }

    /// The sequence of point i (the index's own copy).
    pub fn sequence(&self, i: u32) -> &[f32] {
        let j = self.slot[i as usize] as usize;
        &self.data[j * self.dim..(j + 1) * self.dim]
    }

    /// Calls `f(i, distance, sequence)` for every point within L1 `radius` of `y`,
    /// whose projections are `py`, in a fixed (tree) order.
    pub fn for_each_within(
        &self,
        y: &[f32],
        py: &Projection,
        radius: f32,
        mut f: impl FnMut(u32, f32, &[f32]),
    ) {
        self.for_each_slot_within(y, py, radius, |j, d| {
            let (i, x) = self.at_slot(j);
            f(i, d, x)
        });
    }

    /// Appends to `out` the slots of the points within L1 `radius` of `y` (whose
    /// projections are `py`), in tree order.
    pub fn slots_within(&self, y: &[f32], py: &Projection, radius: f32, out: &mut Vec<u32>) {
        self.for_each_slot_within(y, py, radius, |j, _| out.push(j));
    }

    /// [`for_each_within`](Self::for_each_within) over the points of `slots` only (a
    /// list from [`slots_within`](Self::slots_within)), in its order.
    pub fn for_each_listed_within(
        &self,
        slots: &[u32],
        y: &[f32],
        py: &Projection,
        radius: f32,
        mut f: impl FnMut(u32, f32, &[f32]),
    ) {
        for &j in slots {
            if let Some(d) = self.distance_at(j as usize, y, py, radius) {
                let (i, x) = self.at_slot(j);
                f(i, d, x);
            }
        }
    }

    /// The L1 distance of the point at slot `j` from `y` when within `radius`: its
    /// projections first (cheap, most candidates fail there), then the sequence.
    #[inline(always)]
    fn distance_at(&self, j: usize, y: &[f32], py: &Projection, radius: f32) -> Option<f32> {
        let k = self.axes.len().max(1);
        if projection_outside(&self.proj[j * k..(j + 1) * k], py, radius) {
            return None;
        }
        l1_within(&self.data[j * self.dim..(j + 1) * self.dim], y, radius)
    }

    /// The point at slot `j` (tree order): its index and sequence.
    #[inline]
    fn at_slot(&self, j: u32) -> (u32, &[f32]) {
        let j = j as usize;
        (self.order[j], &self.data[j * self.dim..(j + 1) * self.dim])
    }

    /// Calls `f(slot, distance)` for every point within L1 `radius` of `y`, in
    /// increasing slot order (the left subtree holds the lower slots).
    fn for_each_slot_within(
        &self,
        y: &[f32],
        py: &Projection,
        radius: f32,
        mut f: impl FnMut(u32, f32),
    ) {
        debug_assert_eq!(y.len(), self.dim);
        if self.nodes.is_empty() {
            return;
        }
        let k = self.axes.len().max(1);
        let (lo_q, hi_q): (Projection, Projection) = (
            std::array::from_fn(|d| py[d] - radius),
            std::array::from_fn(|d| py[d] + radius),
        );
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let id = stack[top] as usize;
            if box_outside(&self.boxes[id * 2 * k..(id + 1) * 2 * k], &lo_q, &hi_q) {
                continue;
            }
            let node = &self.nodes[id];
            match node.children {
                Some((l, r)) if top + 2 <= stack.len() => {
                    // Right first, so the left is visited first.
                    stack[top] = r;
                    stack[top + 1] = l;
                    top += 2;
                }
                _ => {
                    for j in node.start as usize..node.end as usize {
                        if let Some(d) = self.distance_at(j, y, py, radius) {
                            f(j as u32, d);
                        }
                    }
                }
            }
        }
    }
}

/// Whether a node's box (`b`: its `k` lower corners, then its `k` upper ones) misses the
/// query box `lo_q..hi_q`. With all `PRUNE_DIMS` axes, every comparison is made and
/// or-ed (the same answer as stopping at the first, without a branch per axis, so the
/// compiler can use vector compares).
#[inline(always)]
fn box_outside(b: &[f32], lo_q: &Projection, hi_q: &Projection) -> bool {
    let k = b.len() / 2;
    if let (Ok(lo), Ok(hi)) = (
        <&[f32; PRUNE_DIMS]>::try_from(&b[..k]),
        <&[f32; PRUNE_DIMS]>::try_from(&b[k..]),
    ) {
        // The first axis (the widest spread) rejects most nodes alone.
        if lo[0] > hi_q[0] || hi[0] < lo_q[0] {
            return true;
        }
        let mut out = false;
        for d in 1..PRUNE_DIMS {
            out |= (lo[d] > hi_q[d]) | (hi[d] < lo_q[d]);
        }
        return out;
    }
    let (lo, hi) = b.split_at(k);
    (0..k).any(|d| lo[d] > hi_q[d] || hi[d] < lo_q[d])
}

/// Whether a point's projections `pj` lie farther than `radius` from the query's `py`
/// on some axis (branch-free over all `PRUNE_DIMS` axes, as [`box_outside`]).
#[inline(always)]
fn projection_outside(pj: &[f32], py: &Projection, radius: f32) -> bool {
    if let Ok(p) = <&[f32; PRUNE_DIMS]>::try_from(pj) {
        if (p[0] - py[0]).abs() > radius {
            return true;
        }
        let mut out = false;
        for d in 1..PRUNE_DIMS {
            out |= (p[d] - py[d]).abs() > radius;
        }
        return out;
    }
    pj.iter().zip(py).any(|(a, b)| (a - b).abs() > radius)
}

/// Splits `order[start..end]` at the median of its widest projection, recursively;
/// returns the node's index.
fn build(
    nodes: &mut Vec<Node>,
    order: &mut [u32],
    proj: &[f32],
    k: usize,
    start: usize,
    end: usize,
) -> u32 {
    let id = nodes.len() as u32;
    nodes.push(Node {
        start: start as u32,
        end: end as u32,
        children: None,
    });
    if end - start <= LEAF {
        return id;
    }
    let part = &mut order[start..end];
    let widest = (0..k)
        .map(|d| {
            let (lo, hi) = part
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &i| {
                    let v = proj[i as usize * k + d];
                    (lo.min(v), hi.max(v))
                });
            (d, hi - lo)
        })
        .fold((0, -1.0f32), |best, c| if c.1 > best.1 { c } else { best });
    if widest.1 <= 0.0 {
        return id; // all points project alike: one leaf
    }
    let d = widest.0;
    let mid = part.len() / 2;
    part.select_nth_unstable_by(mid, |&a, &b| {
        proj[a as usize * k + d]
            .total_cmp(&proj[b as usize * k + d])
            .then(a.cmp(&b))
    });
    let l = build(nodes, order, proj, k, start, start + mid);
    let r = build(nodes, order, proj, k, start + mid, end);
    nodes[id as usize].children = Some((l, r));
    id
}

/// The mean of `points` and the sign vectors of their first principal directions
/// (power iteration with deflation on the covariance of a fixed subsample).
fn principal_sign_vectors(points: &RotationSequences) -> (Vec<f32>, Vec<Vec<f32>>) {
    let dim = points.dim;
    let n = points.len();
    let mut mean = vec![0f32; dim];
    for i in 0..n {
        for (m, x) in mean.iter_mut().zip(points.get(i)) {
            *m += x;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n.max(1) as f32);
    let step = (n / 600).max(1);
    let samples: Vec<Vec<f64>> = (0..n)
        .step_by(step)
        .map(|i| {
            points
                .get(i)
                .iter()
                .zip(&mean)
                .map(|(x, m)| (x - m) as f64)
                .collect()
        })
        .collect();
    let cov: Vec<f64> = (0..dim)
        .into_par_iter()
        .flat_map_iter(|r| {
            let mut row = vec![0f64; dim];
            for c in &samples {
                let cr = c[r];
                if cr != 0.0 {
                    for (o, &cc) in row.iter_mut().zip(c) {
                        *o += cr * cc;
                    }
                }
            }
            row
        })
        .collect();
    let k_dims = PRUNE_DIMS.min(dim);
    let mut unit: Vec<Vec<f64>> = Vec::with_capacity(k_dims);
    let mut w = vec![0f64; dim];
    for k in 0..k_dims {
        let mut v: Vec<f64> = (0..dim)
            .map(|j| (((j * 7 + k * 13) % 11) as f64 - 5.0) + 0.5)
            .collect();
        for _ in 0..25 {
            for (r, o) in w.iter_mut().enumerate() {
                *o = cov[r * dim..(r + 1) * dim]
                    .iter()
                    .zip(&v)
                    .map(|(a, b)| a * b)
                    .sum();
            }
            orthogonalize(&mut w, &unit);
            let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm <= 1e-20 {
                break;
            }
            v.iter_mut().zip(&w).for_each(|(vj, wj)| *vj = wj / norm);
        }
        orthogonalize(&mut v, &unit);
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm <= 1e-6 {
            break; // the data spans fewer directions
        }
        unit.push(v.into_iter().map(|x| x / norm).collect());
    }
    let axes = unit
        .iter()
        .map(|a| {
            a.iter()
                .map(|&x| if x < 0.0 { -1.0 } else { 1.0 })
                .collect()
        })
        .collect();
    (mean, axes)
}

fn orthogonalize(w: &mut [f64], axes: &[Vec<f64>]) {
    for prev in axes {
        let d: f64 = w.iter().zip(prev).map(|(a, b)| a * b).sum();
        for (wj, pj) in w.iter_mut().zip(prev) {
            *wj -= d * pj;
        }
    }
}

/// `out[k] = ⟨p − mean, axes[k]⟩`, summed in eight lanes so it vectorizes. With no
/// axes (data without spread) the one projection is 0.
fn project_into(p: &[f32], mean: &[f32], axes: &[Vec<f32>], out: &mut [f32]) {
    const LANES: usize = 8;
    out.fill(0.0);
    for (o, a) in out.iter_mut().zip(axes) {
        let mut acc = [0f32; LANES];
        let (mut cp, mut cm, mut ca) = (
            p.chunks_exact(LANES),
            mean.chunks_exact(LANES),
            a.chunks_exact(LANES),
        );
        for ((x, m), d) in (&mut cp).zip(&mut cm).zip(&mut ca) {
            for k in 0..LANES {
                acc[k] += (x[k] - m[k]) * d[k];
            }
        }
        let tail: f32 = cp
            .remainder()
            .iter()
            .zip(cm.remainder())
            .zip(ca.remainder())
            .map(|((x, m), d)| (x - m) * d)
            .sum();
        *o = acc.iter().sum::<f32>() + tail;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The index finds exactly the points a full scan finds.
    #[test]
    fn range_queries_equal_a_full_scan() {
        let dim = 27;
        let n = 700;
        let mut data = Vec::with_capacity(n * dim);
        let mut state = 12345u64;
        for i in 0..n {
            let centre = (i % 5) as f32 * 0.4;
            for _ in 0..dim {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                data.push(centre + ((state >> 40) as f32 / (1u64 << 24) as f32) * 0.3);
            }
        }
        let points = RotationSequences { dim, data };
        let index = SequenceIndex::new(&points);
        for q in (0..n).step_by(37) {
            let y = points.get(q);
            for radius in [0.5f32, 2.0, 4.0] {
                let mut found = Vec::new();
                index.for_each_within(y, &index.project(y), radius, |i, _, _| found.push(i));
                found.sort_unstable();
                let scan: Vec<u32> = (0..n as u32)
                    .filter(|&i| l1_within(points.get(i as usize), y, radius).is_some())
                    .collect();
                assert_eq!(found, scan, "query {q}, radius {radius}");
            }
        }
    }
}
