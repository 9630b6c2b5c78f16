//! Plain mean shift (`--method ms`), the comparison of the paper's Table 3: mean
//! shift on all triangles of the input mesh, repeated on the flexible ones for a
//! few rounds, every connected sub-cluster kept as a rigid cluster.

use std::time::Instant;

use super::clusters::connected_subsets;
use super::error::ExtractError;
use super::meanshift::{mean_shift, MeanShiftParams};
use super::params::ExtractParams;
use super::rotation_sequence::{RotationSequences, TriangleDeformation};
use super::stats::LevelStats;
use super::stop::Stop;
use crate::mesh::Topology;

/// Labels (`None` = flexible) and per-round statistics.
pub(crate) fn plain_mean_shift(
    topo: &Topology,
    deform: &TriangleDeformation,
    params: &ExtractParams,
    poses: usize,
    stop: &Stop,
) -> Result<(Vec<Option<u32>>, Vec<LevelStats>), ExtractError> {
    let nt = topo.triangles().len();
    let mut labels: Vec<Option<u32>> = vec![None; nt];
    let mut next = 0u32;
    let mut stats = Vec::new();
    let mut mark = vec![0u32; nt];
    let mut stamp = 1u32;
    for round in 0..params.ms_rounds {
        let flexible: Vec<u32> = (0..nt as u32)
            .filter(|&t| labels[t as usize].is_none())
            .collect();
        if flexible.is_empty() {
            break;
        }
        let t0 = Instant::now();
        let dim = deform.sequences.dim;
        let mut points = RotationSequences {
            dim,
            data: Vec::with_capacity(flexible.len() * dim),
        };
        for &t in &flexible {
            points
                .data
                .extend_from_slice(deform.sequences.get(t as usize));
        }
        let weights: Vec<f64> = flexible.iter().map(|&t| deform.areas[t as usize]).collect();
        let counts = vec![1.0; flexible.len()];
        let ms = mean_shift(
            &points,
            &weights,
            &counts,
            &MeanShiftParams {
                bandwidth: params.bandwidth(poses),
                min_mode_count: params.min_mode_count(nt),
                core_radius: params.core_radius,
                max_iterations: params.max_iterations,
            },
            stop,
        )?;
        let mut members: Vec<Vec<u32>> = vec![Vec::new(); ms.modes.len()];
        for (i, a) in ms.assignment.iter().enumerate() {
            if let Some(m) = a {
                members[*m as usize].push(flexible[i]);
            }
        }
        let mut found = 0;
        for m in members.iter().filter(|m| !m.is_empty()) {
            for sub in connected_subsets(topo, m, &mut mark, stamp) {
                for &t in &sub {
                    labels[t as usize] = Some(next);
                }
                next += 1;
                found += 1;
            }
            stamp += 2;
        }
        stats.push(LevelStats {
            level: round + 1,
            triangles: nt,
            ms_points: flexible.len(),
            modes: ms.all_modes,
            significant_modes: ms.modes.len(),
            rigid_clusters: found,
            flexible_triangles: labels.iter().filter(|l| l.is_none()).count(),
            mean_shift_ms: t0.elapsed().as_secs_f64() * 1e3,
            split_ms: 0.0,
        });
        if found == 0 {
            break;
        }
    }
    Ok((labels, stats))
}
