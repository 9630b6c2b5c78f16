//! Mean shift with a flat kernel of L1 radius h over rotation sequences (paper §4.1,
//! DESIGN "Rotation sequence").
//!
//! Fast without changing the answer much: range queries go through a grid over the
//! three principal directions of the points (an L1 ball of radius h lies within h of
//! its centre along any unit direction, so the grid misses no neighbour); a seed's
//! converged mode claims the unclaimed points within h/2 of it, which then need no
//! run of their own. Seeds run in parallel in fixed batches and claims are applied in
//! seed order, so the result does not depend on the thread count.

use std::collections::HashMap;

use rayon::prelude::*;

use super::rotation_sequence::{l1_within, RotationSequences};

/// Knobs of [`mean_shift`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanShiftParams {
    /// Kernel radius h (L1).
    pub bandwidth: f64,
    /// A mode is significant when the core of its basin holds at least this many
    /// triangles (a virtual flexible triangle counts as the triangles of its cluster).
    pub min_mode_count: f64,
    /// The core of a basin: its points whose own sequence lies within
    /// `core_radius × h` of the mode. A near-rigid part is a spike (its triangles
    /// all rotate alike); the smear of a joint band, whose rotations vary
    /// continuously, also has modes, but few of its points are near them.
    pub core_radius: f64,
    /// Iteration cap per seed.
    pub max_iterations: usize,
}

/// What mean shift found.
#[derive(Clone, Debug)]
pub struct MeanShiftResult {
    /// Significant modes, largest basin first.
    pub modes: Vec<Vec<f32>>,
    /// Per point: the significant mode it joins (its shifted point lies within h of
    /// the closest one), or `None` (flexible).
    pub assignment: Vec<Option<u32>>,
    /// Modes found before the significance test.
    pub all_modes: usize,
}

const SEED_BATCH: usize = 32;

/// A converged seed claims the unclaimed points within this × h of its mode, and
/// converged points this close are one mode.
const CLAIM: f32 = 0.5;
const GRID_DIMS: usize = 3;

/// Principal directions used to prune range queries.
const PRUNE_DIMS: usize = 16;

struct Index {
    dim: usize,
    mean: Vec<f32>,
    /// Sign vectors (±1) of the principal directions, `k × dim` (k ≤ PRUNE_DIMS); the
    /// first GRID_DIMS span the grid.
    axes: Vec<Vec<f32>>,
    /// Projections of every point on `axes`, `n × k`.
    proj: Vec<f32>,
    cell: f32,
    cells: HashMap<[i32; GRID_DIMS], Vec<u32>>,
}

impl Index {
    /// Indexes `points` along the sign vectors of their principal directions.
    fn new(points: &RotationSequences, cell: f32) -> Index {
        let dim = points.dim;
        let n = points.len();
        let mut mean = vec![0f32; dim];
        for i in 0..n {
            for (m, x) in mean.iter_mut().zip(points.get(i)) {
                *m += x;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n.max(1) as f32);
        // Covariance of a deterministic subsample, then power iteration with deflation
        // on it (dim² per step instead of a pass over the samples).
        let step = (n / 600).max(1);
        let mut cov = vec![0f64; dim * dim];
        let mut centred = vec![0f64; dim];
        for i in (0..n).step_by(step) {
            for (c, (x, m)) in centred.iter_mut().zip(points.get(i).iter().zip(&mean)) {
                *c = (x - m) as f64;
            }
            for r in 0..dim {
                let cr = centred[r];
                if cr == 0.0 {
                    continue;
                }
                let row = &mut cov[r * dim..(r + 1) * dim];
                for (o, &cc) in row.iter_mut().zip(&centred) {
                    *o += cr * cc;
                }
            }
        }
        let k_dims = PRUNE_DIMS.min(dim);
        let mut unit: Vec<Vec<f64>> = Vec::with_capacity(k_dims);
        for k in 0..k_dims {
            let mut v: Vec<f64> = (0..dim)
                .map(|j| (((j * 7 + k * 13) % 11) as f64 - 5.0) + 0.5)
                .collect();
            for _ in 0..25 {
                let mut w: Vec<f64> = (0..dim)
                    .map(|r| {
                        cov[r * dim..(r + 1) * dim]
                            .iter()
                            .zip(&v)
                            .map(|(a, b)| a * b)
                            .sum()
                    })
                    .collect();
                orthogonalize(&mut w, &unit);
                let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
                if norm <= 1e-20 {
                    break;
                }
                v = w.into_iter().map(|x| x / norm).collect();
            }
            orthogonalize(&mut v, &unit);
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm <= 1e-6 {
                break; // the data spans fewer directions
            }
            unit.push(v.into_iter().map(|x| x / norm).collect());
        }
        // Project on the sign vectors of the principal directions: for s ∈ {±1}^d,
        // |⟨Δ, s⟩| ≤ ‖Δ‖₁, nearly tight for Δ along the direction, so both the grid
        // (cells of h) and the pruning are exact for L1 balls and far tighter than
        // unit-vector projections in many dimensions.
        let mut axes: Vec<Vec<f32>> = unit
            .iter()
            .map(|a| {
                a.iter()
                    .map(|&x| if x < 0.0 { -1.0 } else { 1.0 })
                    .collect()
            })
            .collect();
        while axes.len() < GRID_DIMS.max(1) {
            axes.push(vec![0.0; dim]); // degenerate data: extra grid axes are constant
        }
        Index::with_axes(points, cell, mean, axes)
    }

    /// Indexes `points` along given axes (another index's, for points of the same space).
    fn with_axes(
        points: &RotationSequences,
        cell: f32,
        mean: Vec<f32>,
        axes: Vec<Vec<f32>>,
    ) -> Index {
        let n = points.len();
        let k = axes.len();
        let proj: Vec<f32> = (0..n)
            .into_par_iter()
            .flat_map_iter(|i| {
                let p = points.get(i);
                axes.iter()
                    .map(|a| {
                        p.iter()
                            .zip(&mean)
                            .zip(a)
                            .map(|((x, m), d)| (x - m) * d)
                            .sum::<f32>()
                    })
                    .collect::<Vec<f32>>()
            })
            .collect();
        let mut index = Index {
            dim: points.dim,
            mean,
            axes,
            proj,
            cell,
            cells: HashMap::new(),
        };
        for i in 0..n {
            let key = index.key_of(&index.proj[i * k..i * k + GRID_DIMS]);
            index.cells.entry(key).or_default().push(i as u32);
        }
        index
    }

    /// Projections of `y` on the axes, on the stack (no allocation per query).
    fn project(&self, y: &[f32]) -> [f32; PRUNE_DIMS] {
        let mut out = [0f32; PRUNE_DIMS];
        for (o, a) in out.iter_mut().zip(&self.axes) {
            *o = y
                .iter()
                .zip(&self.mean)
                .zip(a)
                .map(|((x, m), d)| (x - m) * d)
                .sum();
        }
        out
    }

    fn key_of(&self, p: &[f32]) -> [i32; GRID_DIMS] {
        std::array::from_fn(|k| (p[k] / self.cell).floor() as i32)
    }

    /// Calls `f(i, distance)` for every point within L1 `radius` (≤ cell) of `y`.
    /// Candidates come from the grid cells around `y`; any projection differing by more
    /// than `radius` (a lower bound of the L1 distance) discards them before the full L1.
    fn for_each_within(
        &self,
        points: &RotationSequences,
        y: &[f32],
        radius: f32,
        mut f: impl FnMut(u32, f32),
    ) {
        debug_assert!(radius <= self.cell * 1.0001 && y.len() == self.dim);
        let py = self.project(y);
        let k = self.axes.len();
        let key = self.key_of(&py[..GRID_DIMS]);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(c) = self.cells.get(&[key[0] + dx, key[1] + dy, key[2] + dz]) else {
                        continue;
                    };
                    for &i in c {
                        let pi = &self.proj[i as usize * k..(i as usize + 1) * k];
                        if pi.iter().zip(&py[..k]).any(|(a, b)| (a - b).abs() > radius) {
                            continue;
                        }
                        if let Some(d) = l1_within(points.get(i as usize), y, radius) {
                            f(i, d);
                        }
                    }
                }
            }
        }
    }
}

fn orthogonalize(w: &mut [f64], axes: &[Vec<f64>]) {
    for prev in axes {
        let d: f64 = w.iter().zip(prev).map(|(a, b)| a * b).sum();
        for (wj, pj) in w.iter_mut().zip(prev) {
            *wj -= d * pj;
        }
    }
}

/// Runs one seed to convergence; returns the converged point.
fn shift(
    index: &Index,
    points: &RotationSequences,
    weights: &[f64],
    start: &[f32],
    h: f32,
    max_iter: usize,
) -> Vec<f32> {
    let dim = points.dim;
    let mut y = start.to_vec();
    let mut acc = vec![0f64; dim];
    let mut members: Vec<u32> = Vec::new();
    let mut prev: Vec<u32> = Vec::new();
    for _ in 0..max_iter {
        acc.iter_mut().for_each(|a| *a = 0.0);
        members.clear();
        let mut wsum = 0.0;
        index.for_each_within(points, &y, h, |i, _| {
            let w = weights[i as usize];
            wsum += w;
            members.push(i);
            for (a, x) in acc.iter_mut().zip(points.get(i as usize)) {
                *a += w * *x as f64;
            }
        });
        if wsum <= 0.0 {
            break;
        }
        for (yj, a) in y.iter_mut().zip(&acc) {
            *yj = (a / wsum) as f32;
        }
        // A flat kernel has converged once its window stops changing (a window of one
        // point is its own mean at once).
        members.sort_unstable();
        if members == prev || (members.len() == 1 && prev.is_empty() && y == start) {
            break;
        }
        std::mem::swap(&mut members, &mut prev);
    }
    y
}

/// Mean shift over `points` with per-point kernel `weights` (areas) and `counts`
/// (triangles represented, for the significance test).
pub fn mean_shift(
    points: &RotationSequences,
    weights: &[f64],
    counts: &[f64],
    params: &MeanShiftParams,
) -> MeanShiftResult {
    let n = points.len();
    if n == 0 {
        return MeanShiftResult {
            modes: Vec::new(),
            assignment: Vec::new(),
            all_modes: 0,
        };
    }
    let h = params.bandwidth as f32;
    let index = Index::new(points, h);
    // Heaviest first: large clusters converge first and claim their neighbourhoods.
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by(|&a, &b| {
        weights[b as usize]
            .total_cmp(&weights[a as usize])
            .then(a.cmp(&b))
    });

    // shifted[i] = index into `converged` of the point i's shift ended at.
    let mut shifted: Vec<Option<u32>> = vec![None; n];
    let mut converged: Vec<Vec<f32>> = Vec::new();
    let mut cursor = 0;
    while cursor < n {
        let mut batch = Vec::with_capacity(SEED_BATCH);
        while cursor < n && batch.len() < SEED_BATCH {
            let s = order[cursor];
            if shifted[s as usize].is_none() {
                batch.push(s);
            }
            cursor += 1;
        }
        // Shift and gather each seed's claim candidates in parallel; apply the claims in
        // seed order so the outcome does not depend on the thread count.
        let results: Vec<(Vec<f32>, Vec<u32>)> = batch
            .par_iter()
            .map(|&s| {
                let y = shift(
                    &index,
                    points,
                    weights,
                    points.get(s as usize),
                    h,
                    params.max_iterations,
                );
                let mut near = Vec::new();
                index.for_each_within(points, &y, h * CLAIM, |i, _| near.push(i));
                (y, near)
            })
            .collect();
        for (&s, (y, near)) in batch.iter().zip(results) {
            let id = converged.len() as u32;
            shifted[s as usize] = Some(id);
            for i in near {
                if shifted[i as usize].is_none() {
                    shifted[i as usize] = Some(id);
                }
            }
            converged.push(y);
        }
    }

    // Merge converged points into modes: by basin size, each mode absorbs the converged
    // points within h/2 of it.
    let mut basin = vec![0f64; converged.len()];
    for (i, s) in shifted.iter().enumerate() {
        if let Some(s) = s {
            basin[*s as usize] += counts[i];
        }
    }
    let mut by_size: Vec<usize> = (0..converged.len()).collect();
    by_size.sort_by(|&a, &b| basin[b].total_cmp(&basin[a]).then(a.cmp(&b)));
    let mut mode_of: Vec<Option<usize>> = vec![None; converged.len()];
    let mut mode_points: Vec<usize> = Vec::new();
    let conv = RotationSequences {
        dim: points.dim,
        data: converged.concat(),
    };
    let conv_index = Index::with_axes(&conv, h, index.mean.clone(), index.axes.clone());
    for &c in &by_size {
        if mode_of[c].is_some() {
            continue;
        }
        let m = mode_points.len();
        mode_points.push(c);
        mode_of[c] = Some(m);
        conv_index.for_each_within(&conv, &converged[c], h * CLAIM, |o, _| {
            if mode_of[o as usize].is_none() {
                mode_of[o as usize] = Some(m);
            }
        });
    }
    let mut mode_count = vec![0f64; mode_points.len()];
    for (c, m) in mode_of.iter().enumerate() {
        if let Some(m) = m {
            mode_count[*m] += basin[c];
        }
    }
    // Core of each basin: members whose own point is near the mode.
    let core_h = (params.core_radius as f32) * h;
    let mut core = vec![0f64; mode_points.len()];
    for (i, s) in shifted.iter().enumerate() {
        if let Some(m) = s.and_then(|s| mode_of[s as usize]) {
            if l1_within(points.get(i), &converged[mode_points[m]], core_h).is_some() {
                core[m] += counts[i];
            }
        }
    }
    let mut significant: Vec<usize> = (0..mode_points.len())
        // Significant: enough triangles in the core, and most of the basin there (a spike,
        // not a smear).
        .filter(|&m| core[m] >= params.min_mode_count && core[m] >= 0.5 * mode_count[m])
        .collect();
    significant.sort_by(|&a, &b| mode_count[b].total_cmp(&mode_count[a]).then(a.cmp(&b)));
    let modes: Vec<Vec<f32>> = significant
        .iter()
        .map(|&m| converged[mode_points[m]].clone())
        .collect();

    // A point joins the closest significant mode within h of its shifted point.
    let assignment = shifted
        .par_iter()
        .map(|s| {
            let y = &converged[(*s)? as usize];
            let mut best: Option<(u32, f32)> = None;
            for (k, m) in modes.iter().enumerate() {
                if let Some(d) = l1_within(y, m, h) {
                    if best.is_none_or(|(_, bd)| d < bd) {
                        best = Some((k as u32, d));
                    }
                }
            }
            best.map(|b| b.0)
        })
        .collect();
    MeanShiftResult {
        modes,
        assignment,
        all_modes: mode_points.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(groups: &[(f32, usize)], dim: usize) -> RotationSequences {
        let mut data = Vec::new();
        for &(centre, count) in groups {
            for i in 0..count {
                for j in 0..dim {
                    data.push(centre + ((i * 31 + j * 17) % 7) as f32 * 0.001);
                }
            }
        }
        RotationSequences { dim, data }
    }

    #[test]
    fn separates_groups_and_leaves_small_ones_flexible() {
        let p = points(&[(0.0, 50), (1.0, 30), (3.0, 2)], 18);
        let w = vec![1.0; p.len()];
        let r = mean_shift(
            &p,
            &w,
            &w,
            &MeanShiftParams {
                bandwidth: 0.5,
                min_mode_count: 5.0,
                core_radius: 0.5,
                max_iterations: 50,
            },
        );
        assert_eq!(r.modes.len(), 2);
        assert_eq!(r.all_modes, 3);
        assert!(r.assignment[..50].iter().all(|a| *a == Some(0)));
        assert!(r.assignment[50..80].iter().all(|a| *a == Some(1)));
        assert!(r.assignment[80..].iter().all(|a| a.is_none()));
    }
}
