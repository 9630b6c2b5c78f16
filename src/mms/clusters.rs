//! Rigid clusters and flexible triangles of one level, and the operations the MMS
//! conditions need: connected sub-clusters, growth, merging.

use std::collections::VecDeque;

use super::rotation_sequence::{l1_within, RotationSequences};
use crate::mesh::Topology;

/// Edge-connected components of the triangles in `members` (local indices), each
/// sorted, in order of their smallest triangle.
pub fn connected_subsets(
    topo: &Topology,
    members: &[u32],
    mark: &mut [u32],
    stamp: u32,
) -> Vec<Vec<u32>> {
    for &t in members {
        mark[t as usize] = stamp;
    }
    let mut sorted = members.to_vec();
    sorted.sort_unstable();
    let mut out = Vec::new();
    let done = stamp.wrapping_add(1);
    for &s in &sorted {
        if mark[s as usize] != stamp {
            continue;
        }
        let mut comp = vec![s];
        mark[s as usize] = done;
        let mut k = 0;
        while k < comp.len() {
            let t = comp[k];
            k += 1;
            for nb in topo.triangle_neighbors(t as usize) {
                if mark[nb as usize] == stamp {
                    mark[nb as usize] = done;
                    comp.push(nb);
                }
            }
        }
        comp.sort_unstable();
        out.push(comp);
    }
    out
}

/// Grows each cluster over the edge-connected free triangles (`owner[t] == FREE`)
/// whose rotation sequence (`sequence_of(t)`) lies within L1 `h` of the cluster's
/// (`cluster_seqs`): breadth first from every cluster at once, cluster order breaking
/// ties. Returns how many triangles joined; `owner` is left with the new owners.
///
/// This is the outcome mean shift would reach for them, without its range queries: a
/// free point within h of a virtual flexible triangle has it in its window, and a
/// virtual triangle weighs as the cluster's whole area, so the window's mean lands on
/// it and the point climbs to the cluster's mode (condition #2 then grows the cluster
/// over it). At a fine level most restored triangles of a rigid interior are such
/// points, and each would otherwise climb alone through the part's densest windows.
pub fn absorb_near<'a>(
    topo: &Topology,
    clusters: &mut [Vec<u32>],
    cluster_seqs: &RotationSequences,
    sequence_of: impl Fn(usize) -> &'a [f32],
    h: f32,
    owner: &mut [u32],
) -> usize {
    // A member with no free neighbour would be taken off the queue having done
    // nothing: only the clusters' edges start it (in the same order).
    let free_next = |t: u32| {
        topo.triangle_neighbors(t as usize)
            .any(|nb| owner[nb as usize] == FREE)
    };
    let mut queue: VecDeque<u32> = clusters
        .iter()
        .flatten()
        .copied()
        .filter(|&t| free_next(t))
        .collect();
    let mut joined = 0;
    while let Some(t) = queue.pop_front() {
        let k = owner[t as usize] as usize;
        for nb in topo.triangle_neighbors(t as usize) {
            if owner[nb as usize] == FREE
                && l1_within(sequence_of(nb as usize), cluster_seqs.get(k), h).is_some()
            {
                owner[nb as usize] = k as u32;
                clusters[k].push(nb);
                queue.push_back(nb);
                joined += 1;
            }
        }
    }
    for c in clusters.iter_mut() {
        c.sort_unstable();
    }
    joined
}

/// `owner` of a triangle no cluster holds, in [`absorb_near`].
pub const FREE: u32 = u32::MAX - 1;

/// Paper §4.2 condition #2: grows each seed cluster over the edge-connected
/// triangles of `free` (breadth first, all seeds at once, seed order breaking ties),
/// then merges grown clusters that touch. Returns the merged clusters (members sorted)
/// and the triangles of `free` no cluster reached.
pub fn grow_and_merge(
    topo: &Topology,
    seeds: &[Vec<u32>],
    free: &[u32],
    owner: &mut [u32],
) -> (Vec<Vec<u32>>, Vec<u32>) {
    const NONE: u32 = u32::MAX;
    for &t in free {
        owner[t as usize] = FREE;
    }
    let mut queue = VecDeque::new();
    for (k, s) in seeds.iter().enumerate() {
        for &t in s {
            owner[t as usize] = k as u32;
            queue.push_back(t);
        }
    }
    let mut grown: Vec<Vec<u32>> = seeds.to_vec();
    while let Some(t) = queue.pop_front() {
        let k = owner[t as usize];
        for nb in topo.triangle_neighbors(t as usize) {
            if owner[nb as usize] == FREE {
                owner[nb as usize] = k;
                grown[k as usize].push(nb);
                queue.push_back(nb);
            }
        }
    }
    // Merge grown clusters that share an edge (union–find over seed indices).
    let mut sets = crate::union_find::UnionFind::new(seeds.len());
    for (k, g) in grown.iter().enumerate() {
        for &t in g {
            for nb in topo.triangle_neighbors(t as usize) {
                let o = owner[nb as usize];
                if (o as usize) < seeds.len() && o as usize != k {
                    sets.union(k, o as usize);
                }
            }
        }
    }
    let mut merged: Vec<Vec<u32>> = vec![Vec::new(); seeds.len()];
    for (k, g) in grown.into_iter().enumerate() {
        let r = sets.find(k);
        merged[r].extend(g);
    }
    let mut clusters: Vec<Vec<u32>> = merged.into_iter().filter(|m| !m.is_empty()).collect();
    for c in &mut clusters {
        c.sort_unstable();
    }
    let unreached: Vec<u32> = free
        .iter()
        .copied()
        .filter(|&t| owner[t as usize] == FREE)
        .collect();
    // Leave `owner` clean for the next call.
    for c in &clusters {
        for &t in c {
            owner[t as usize] = NONE;
        }
    }
    for &t in &unreached {
        owner[t as usize] = NONE;
    }
    (clusters, unreached)
}
