//! Mean shift with a flat kernel of L1 radius h over rotation sequences (paper §4.1,
//! DESIGN "Rotation sequence").
//!
//! Fast without changing the answer much: range queries go through a kd-tree over the
//! projections on the sign vectors of the principal directions (an L1 ball of radius
//! h lies within h of its centre along any sign vector, so the tree misses no
//! neighbour; `sequence_index`). A seed claims the unclaimed points within h/2 of its
//! converged mode and of its own start (their windows are nearly the seed's first
//! one, so they would climb to the same mode), which then need no run of their own;
//! the start claim keeps a dense near-rigid part from seeding hundreds of runs that
//! all reach one mode. Seeds run speculatively in parallel batches and claims are
//! applied in seed order, a seed claimed earlier in its batch dropped, so the result
//! is that of a sequential run whatever the thread count or batch size.

use rayon::prelude::*;

use super::error::ExtractError;
use super::rotation_sequence::{l1_within, RotationSequences};
use super::sequence_index::SequenceIndex;
use super::stop::Stop;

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

/// Seeds shifted together (in parallel) before their claims are applied.
const MIN_BATCH: usize = 32;
const MAX_BATCH: usize = 512;

/// A converged seed claims the unclaimed points within this × h of its mode, and
/// converged points this close are one mode.
const CLAIM: f32 = 0.5;
/// A climb's steps are short: one range query of radius h + MARGIN × h around an
/// anchor holds every window whose centre lies within MARGIN × h of the anchor, and
/// those windows are read from its list without the tree.
const MARGIN: f32 = 0.25;

/// Sequences of at most this many numbers (3 poses) climb from anchor lists. Longer
/// ones query at every step: at 10 poses most climbs end in one window, and the lists
/// cost more than they saved (docs/scale.md).
const LISTED_DIM: usize = 27;

/// Runs seed `s` to convergence; returns the converged point and the points within
/// `CLAIM × h` of it or of the seed's start. After its first window a climb reads its
/// windows from an anchor's list of the points within h + `margin` (none when 0).
///
/// Every window is the exact set of points within h of the centre, met in slot order
/// (a tree query and a scan of the anchor's list both give that order), so the means
/// are those of a query per step, and two windows are equal when their lists are.
fn shift(
    index: &SequenceIndex,
    weights: &[f64],
    s: u32,
    h: f32,
    max_iter: usize,
    margin: f32,
) -> (Vec<f32>, Vec<u32>) {
    let dim = index.dim;
    let start = index.sequence(s);
    let mut y = start.to_vec();
    let mut centre = y.clone();
    let mut acc = vec![0f64; dim];
    let mut members: Vec<u32> = Vec::new();
    let mut prev: Vec<u32> = Vec::new();
    // The anchor's list: slots within `reach` of it (the margin of rounding keeps it
    // a superset of every window it serves).
    let reach = (h + margin) * (1.0 + 1e-4);
    let mut anchor = y.clone();
    let mut listed: Vec<u32> = Vec::new();
    let mut anchored = false;
    // Whether `members` holds the window around `centre` (not so after the last
    // iteration's swap when the cap ends the loop).
    let mut window_kept = false;
    let mut near_start: Vec<u32> = Vec::new();
    for it in 0..max_iter {
        let py = if it == 0 {
            index.projection_of(s)
        } else {
            index.project(&y)
        };
        // Most climbs end in their first window: it is a plain query. A climb that
        // goes on lists the points around an anchor once it moves from the last.
        if margin > 0.0 && it > 0 && (!anchored || l1_within(&y, &anchor, margin).is_none()) {
            anchor.copy_from_slice(&y);
            listed.clear();
            index.slots_within(&y, &py, reach, &mut listed);
            anchored = true;
        }
        centre.copy_from_slice(&y);
        acc.iter_mut().for_each(|a| *a = 0.0);
        members.clear();
        let mut wsum = 0.0;
        let mut take = |i: u32, d: f32, x: &[f32]| {
            if it == 0 && d <= h * CLAIM {
                near_start.push(i);
            }
            let w = weights[i as usize];
            wsum += w;
            members.push(i);
            for (a, x) in acc.iter_mut().zip(x) {
                *a += w * *x as f64;
            }
        };
        if anchored {
            index.for_each_listed_within(&listed, &y, &py, h, &mut take);
        } else {
            index.for_each_within(&y, &py, h, &mut take);
        }
        window_kept = true;
        if wsum <= 0.0 {
            break;
        }
        for (yj, a) in y.iter_mut().zip(&acc) {
            *yj = (a / wsum) as f32;
        }
        // A flat kernel has converged once its window stops changing (a window of one
        // point is its own mean at once).
        if members == prev || (members.len() == 1 && prev.is_empty() && y == start) {
            break;
        }
        std::mem::swap(&mut members, &mut prev);
        window_kept = false;
    }
    let claim = h * CLAIM;
    let mut near = near_start;
    // The last window holds every point within h − ‖y − centre‖ of y, so when y
    // moved little in the last step the claim needs no query of its own; nor when y
    // is still near the anchor, whose list holds every point within h of it.
    let moved = l1_within(&y, &centre, 0.4 * h);
    if window_kept && moved.is_some() {
        for &i in &members {
            if l1_within(index.sequence(i), &y, claim).is_some() {
                near.push(i);
            }
        }
    } else if anchored && l1_within(&y, &anchor, margin).is_some() {
        index.for_each_listed_within(&listed, &y, &index.project(&y), claim, |i, _, _| {
            near.push(i)
        });
    } else {
        index.for_each_within(&y, &index.project(&y), claim, |i, _, _| near.push(i));
    }
    (y, near)
}

/// Mean shift over `points` with per-point kernel `weights` (areas) and `counts`
/// (triangles represented, for the significance test); coinciding points are shifted
/// once, as one (`mms::bins`).
/// Gives up when `stop` says so (checked between batches of seeds).
pub fn mean_shift(
    points: &RotationSequences,
    weights: &[f64],
    counts: &[f64],
    params: &MeanShiftParams,
    stop: &Stop,
) -> Result<MeanShiftResult, ExtractError> {
    mean_shift_seeded(points, weights, counts, None, params, stop)
}

/// [`mean_shift`] where only the points `seeds` marks start climbs of their own (all
/// when `None`); the others still weigh in every window and join the mode of a seed
/// that claims them, else they stay unassigned (flexible).
pub fn mean_shift_seeded(
    points: &RotationSequences,
    weights: &[f64],
    counts: &[f64],
    seeds: Option<&[bool]>,
    params: &MeanShiftParams,
    stop: &Stop,
) -> Result<MeanShiftResult, ExtractError> {
    let Some(b) = super::bins::bin(points, weights, counts) else {
        return mean_shift_points(points, weights, counts, seeds, params, stop);
    };
    // A bin seeds when any of its points would.
    let bin_seeds = seeds.map(|s| {
        let mut out = vec![false; b.weights.len()];
        for (i, &k) in b.bin_of.iter().enumerate() {
            out[k as usize] |= s[i];
        }
        out
    });
    let r = mean_shift_points(
        &b.points,
        &b.weights,
        &b.counts,
        bin_seeds.as_deref(),
        params,
        stop,
    )?;
    Ok(MeanShiftResult {
        assignment: b.bin_of.iter().map(|&k| r.assignment[k as usize]).collect(),
        ..r
    })
}

fn mean_shift_points(
    points: &RotationSequences,
    weights: &[f64],
    counts: &[f64],
    seeds: Option<&[bool]>,
    params: &MeanShiftParams,
    stop: &Stop,
) -> Result<MeanShiftResult, ExtractError> {
    if points.is_empty() {
        return Ok(MeanShiftResult {
            modes: Vec::new(),
            assignment: Vec::new(),
            all_modes: 0,
        });
    }
    let h = params.bandwidth as f32;
    let index = SequenceIndex::new(points);
    let (shifted, converged) = shift_all(&index, weights, seeds, params, stop)?;
    let basin = {
        let mut basin = vec![0f64; converged.len()];
        for (i, s) in shifted.iter().enumerate() {
            if let Some(s) = s {
                basin[*s as usize] += counts[i];
            }
        }
        basin
    };
    let (mode_of, mode_points) = merge_into_modes(&index, &converged, &basin, h);
    let mut mode_count = vec![0f64; mode_points.len()];
    for (c, m) in mode_of.iter().enumerate() {
        if let Some(m) = m {
            mode_count[*m] += basin[c];
        }
    }
    // Core of each basin: members whose own point is near the mode.
    let core_h = (params.core_radius as f32) * h;
    // The distances in parallel, the sums in point order.
    let in_core: Vec<Option<usize>> = shifted
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let m = s.and_then(|s| mode_of[s as usize])?;
            l1_within(points.get(i), &converged[mode_points[m]], core_h).map(|_| m)
        })
        .collect();
    let mut core = vec![0f64; mode_points.len()];
    for (i, m) in in_core.iter().enumerate() {
        if let Some(m) = m {
            core[*m] += counts[i];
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
    Ok(MeanShiftResult {
        assignment: assign(&shifted, &converged, &modes, h),
        modes,
        all_modes: mode_points.len(),
    })
}

/// `shifted[i]`, the index into the converged points of where point i's shift ended,
/// and the converged points.
type Shifted = (Vec<Option<u32>>, Vec<Vec<f32>>);

/// Shifts every point not claimed yet, heaviest first, in speculative parallel
/// batches; a point a shift claims ends where that shift did.
fn shift_all(
    index: &SequenceIndex,
    weights: &[f64],
    seeds: Option<&[bool]>,
    params: &MeanShiftParams,
    stop: &Stop,
) -> Result<Shifted, ExtractError> {
    let n = weights.len();
    let h = params.bandwidth as f32;
    // Heaviest first: large clusters converge first and claim their neighbourhoods.
    let mut order: Vec<u32> = (0..n as u32)
        .filter(|&i| seeds.is_none_or(|s| s[i as usize]))
        .collect();
    order.sort_by(|&a, &b| {
        weights[b as usize]
            .total_cmp(&weights[a as usize])
            .then(a.cmp(&b))
    });
    let mut shifted: Vec<Option<u32>> = vec![None; n];
    let mut converged: Vec<Vec<f32>> = Vec::new();
    let mut cursor = 0;
    let mut batch_len = MIN_BATCH;
    let margin = if index.dim <= LISTED_DIM {
        MARGIN * h
    } else {
        0.0
    };
    while cursor < order.len() {
        stop.check()?;
        let mut batch = Vec::with_capacity(batch_len);
        while cursor < order.len() && batch.len() < batch_len {
            let s = order[cursor];
            if shifted[s as usize].is_none() {
                batch.push(s);
            }
            cursor += 1;
        }
        // Shift and gather each seed's claim candidates in parallel; apply them in seed
        // order, dropping a seed an earlier one of its batch claimed: the outcome is
        // that of running the seeds one by one, whatever the batch or thread count.
        let results: Vec<(Vec<f32>, Vec<u32>)> = batch
            .par_iter()
            .map(|&s| shift(index, weights, s, h, params.max_iterations, margin))
            .collect();
        let mut dropped = 0;
        for (&s, (y, near)) in batch.iter().zip(results) {
            if shifted[s as usize].is_some() {
                dropped += 1;
                continue;
            }
            let id = converged.len() as u32;
            shifted[s as usize] = Some(id);
            for i in near {
                if shifted[i as usize].is_none() {
                    shifted[i as usize] = Some(id);
                }
            }
            converged.push(y);
        }
        // Speculation pays where seeds rarely claim one another (the smear of joints,
        // most points of a level in MMS): larger batches then, smaller when seeds
        // run in vain.
        batch_len = if dropped * 8 > batch.len() {
            (batch_len / 2).max(MIN_BATCH)
        } else {
            (batch_len * 2).min(MAX_BATCH)
        };
    }
    Ok((shifted, converged))
}

/// Merges converged points into modes: by basin size, each mode absorbs the converged
/// points within h/2 of it. Returns each converged point's mode and each mode's point.
fn merge_into_modes(
    index: &SequenceIndex,
    converged: &[Vec<f32>],
    basin: &[f64],
    h: f32,
) -> (Vec<Option<usize>>, Vec<usize>) {
    let mut by_size: Vec<usize> = (0..converged.len()).collect();
    by_size.sort_by(|&a, &b| basin[b].total_cmp(&basin[a]).then(a.cmp(&b)));
    let mut mode_of: Vec<Option<usize>> = vec![None; converged.len()];
    let mut mode_points: Vec<usize> = Vec::new();
    let conv = RotationSequences {
        dim: index.dim,
        data: converged.concat(),
    };
    let conv_index = SequenceIndex::like(index, &conv);
    // The neighbourhoods in parallel (most converged points are lone modes, so few
    // are wasted), the absorption in order.
    let near: Vec<Vec<u32>> = converged
        .par_iter()
        .map(|y| {
            let mut near = Vec::new();
            conv_index
                .for_each_within(y, &conv_index.project(y), h * CLAIM, |o, _, _| near.push(o));
            near
        })
        .collect();
    for &c in &by_size {
        if mode_of[c].is_some() {
            continue;
        }
        let m = mode_points.len();
        mode_points.push(c);
        mode_of[c] = Some(m);
        for &o in &near[c] {
            if mode_of[o as usize].is_none() {
                mode_of[o as usize] = Some(m);
            }
        }
    }
    (mode_of, mode_points)
}

/// A point joins the closest significant mode within h of its shifted point.
fn assign(
    shifted: &[Option<u32>],
    converged: &[Vec<f32>],
    modes: &[Vec<f32>],
    h: f32,
) -> Vec<Option<u32>> {
    shifted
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
        .collect()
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
            &Stop::never(),
        )
        .unwrap();
        assert_eq!(r.modes.len(), 2);
        assert_eq!(r.all_modes, 3);
        assert!(r.assignment[..50].iter().all(|a| *a == Some(0)));
        assert!(r.assignment[50..80].iter().all(|a| *a == Some(1)));
        assert!(r.assignment[80..].iter().all(|a| a.is_none()));
    }

    /// A climb that reads its windows from an anchor's list ends where one that
    /// queries the tree at every step does, bit for bit, and claims the same points.
    #[test]
    fn climbs_from_an_anchor_list_equal_climbs_by_queries() {
        // A smear: points along a curve with noise, so windows hold tens of points
        // and climbs take several steps.
        let dim = 18;
        let mut state = 99u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let n = 1500;
        let mut data = Vec::with_capacity(n * dim);
        for i in 0..n {
            let t = i as f32 / n as f32 * 6.0;
            for j in 0..dim {
                data.push((t * (1.0 + j as f32 * 0.1)).sin() * 0.8 + next() * 0.3);
            }
        }
        let points = RotationSequences { dim, data };
        let weights: Vec<f64> = (0..n).map(|i| 1.0 + (i % 3) as f64).collect();
        let index = SequenceIndex::new(&points);
        let h = 1.5;
        let mut steps = 0;
        for s in (0..n as u32).step_by(7) {
            let plain = shift(&index, &weights, s, h, 100, 0.0);
            let listed = shift(&index, &weights, s, h, 100, MARGIN * h);
            assert_eq!(plain, listed, "seed {s}");
            steps += (l1_within(&plain.0, points.get(s as usize), 0.0).is_none()) as usize;
        }
        assert!(
            steps > 100,
            "only {steps} climbs moved: the test climbs nowhere"
        );
    }

    #[test]
    fn points_that_do_not_seed_still_join_a_seed_that_claims_them() {
        let p = points(&[(0.0, 50), (1.0, 30)], 18);
        let w = vec![1.0; p.len()];
        // Group 0 seeds from its first point only; group 1 never seeds.
        let mut seeds = vec![false; p.len()];
        seeds[0] = true;
        let params = MeanShiftParams {
            bandwidth: 0.5,
            min_mode_count: 5.0,
            core_radius: 0.5,
            max_iterations: 50,
        };
        let r = mean_shift_seeded(&p, &w, &w, Some(&seeds), &params, &Stop::never()).unwrap();
        assert_eq!(r.modes.len(), 1);
        assert!(r.assignment[..50].iter().all(|a| *a == Some(0)));
        assert!(r.assignment[50..].iter().all(|a| a.is_none()));
        // Seeding everywhere is plain mean shift.
        let all = vec![true; p.len()];
        let a = mean_shift_seeded(&p, &w, &w, Some(&all), &params, &Stop::never()).unwrap();
        let b = mean_shift(&p, &w, &w, &params, &Stop::never()).unwrap();
        assert_eq!(a.assignment, b.assignment);
    }
}
