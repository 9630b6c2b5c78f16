//! One substitution on two threads by the supernodal elimination tree: disjoint
//! subtrees depend on each other only through their common ancestors (the *cap*), so
//! each thread takes a set of subtrees; the cap and the subtrees' updates of its rows
//! run after them, in the factor's order. Every row then sees the same operations in
//! the same order as in one pass: the same bits, with each thread reading about half
//! the factor (two threads each solving some of the columns both read all of it).

use std::cell::Cell;
use std::ops::Range;

use super::factor::Supernodes;
use super::substitute::{backward_block, forward_below, forward_block, forward_diagonal};

/// Subtrees expanded into the cap at most, looking for a balanced split.
const MAX_EXPANSIONS: usize = 64;

/// A split is kept when the longer thread's path (cap, replayed updates and the
/// heavier share) is at most this share of one pass.
const KEEP_BELOW: f64 = 0.8;

/// The two threads' shares of a supernodal substitution.
pub(super) struct TreeSplit {
    /// Each thread's subtrees, as supernode ranges (the factor is postordered: a
    /// subtree's supernodes are consecutive and end with its root).
    pub(super) shares: [Vec<Range<u32>>; 2],
    /// Per supernode of a subtree: how many of its rows below lie in the subtree (the
    /// rest are the cap's, updated after the threads join).
    inner: Vec<u32>,
    /// After the threads, in the factor's order: the cap's supernodes (`true`: whole)
    /// and the subtrees' supernodes with rows in the cap (`false`: those rows).
    after: Vec<(u32, bool)>,
}

/// A subtree hanging from the cap: its root, its weight within itself and the weight
/// of its updates of the cap's rows.
struct Subtree {
    root: usize,
    inner: f64,
    outer: f64,
}

/// The supernodal elimination tree, postordered: each supernode's parent (the
/// supernode of its first row below), children, weight (its share of a pass) and the
/// first supernode of its subtree.
struct Tree {
    parent: Vec<usize>,
    children: Vec<Vec<usize>>,
    weight: Vec<f64>,
    first: Vec<usize>,
}

/// The best split found: its longer path, the frontier's roots and their two shares
/// (indices into the roots).
type Frontier = (f64, Vec<usize>, [Vec<usize>; 2]);

impl Tree {
    /// `sn`'s tree, or `None` when it is not postordered (a parent before its child, or
    /// a subtree that is not a range of supernodes: the shares must be ranges).
    fn of(sn: &Supernodes) -> Option<Tree> {
        let ns = sn.count();
        let n = *sn.start.last()? as usize;
        let mut owner = vec![0u32; n];
        for s in 0..ns {
            owner[sn.start[s] as usize..sn.start[s + 1] as usize].fill(s as u32);
        }
        let mut parent = vec![usize::MAX; ns];
        let mut weight = vec![0.0; ns];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); ns];
        for s in 0..ns {
            let b = sn.block(s);
            weight[s] = (b.nc * (b.nc + 1) / 2 + b.rows.len() * b.nc + b.nc + b.rows.len()) as f64;
            if let Some(&r) = b.rows.first() {
                let p = owner[r as usize] as usize;
                if p <= s {
                    return None;
                }
                parent[s] = p;
                children[p].push(s);
            }
        }
        let mut first = (0..ns).collect::<Vec<_>>();
        let mut size = vec![1usize; ns];
        for s in 0..ns {
            if parent[s] != usize::MAX {
                first[parent[s]] = first[parent[s]].min(first[s]);
                size[parent[s]] += size[s];
            }
        }
        if (0..ns).any(|s| s + 1 - first[s] != size[s]) {
            return None;
        }
        Some(Tree {
            parent,
            children,
            weight,
            first,
        })
    }

    /// The subtree under `root`: its weight within itself and that of its updates of
    /// rows beyond it (the cap's).
    fn subtree(&self, sn: &Supernodes, root: usize) -> Subtree {
        let end = sn.start[root + 1];
        let (mut inner, mut outer) = (0.0, 0.0);
        for (s, w) in self
            .weight
            .iter()
            .enumerate()
            .take(root + 1)
            .skip(self.first[root])
        {
            let b = sn.block(s);
            let k = b.rows.partition_point(|&r| r < end);
            let out = ((b.rows.len() - k) * (b.nc + 1)) as f64;
            inner += w - out;
            outer += out;
        }
        Subtree { root, inner, outer }
    }

    /// From the roots down, the heaviest subtree's root moved into the cap up to
    /// [`MAX_EXPANSIONS`] times: the frontier whose shares leave the shortest longer
    /// path (cap, the subtrees' updates of it, the heavier share).
    fn best_frontier(&self, sn: &Supernodes) -> Option<Frontier> {
        let mut frontier: Vec<Subtree> = (0..self.parent.len())
            .filter(|&s| self.parent[s] == usize::MAX)
            .map(|s| self.subtree(sn, s))
            .collect();
        let mut cap_weight = 0.0;
        let mut best: Option<Frontier> = None;
        for _ in 0..MAX_EXPANSIONS {
            if frontier.len() >= 2 {
                let shares = shares(&frontier);
                let heavier = shares
                    .iter()
                    .map(|share| share.iter().map(|&i| frontier[i].inner).sum::<f64>())
                    .fold(0.0, f64::max);
                let path = cap_weight + frontier.iter().map(|t| t.outer).sum::<f64>() + heavier;
                if best.as_ref().is_none_or(|(p, ..)| path < *p) {
                    let roots = frontier.iter().map(|t| t.root).collect();
                    best = Some((path, roots, shares));
                }
            }
            let Some(h) = (0..frontier.len())
                .filter(|&i| !self.children[frontier[i].root].is_empty())
                .max_by(|&i, &j| {
                    let w = |t: &Subtree| t.inner + t.outer;
                    w(&frontier[i]).total_cmp(&w(&frontier[j]))
                })
            else {
                break;
            };
            let t = frontier.swap_remove(h);
            cap_weight += self.weight[t.root];
            frontier.extend(self.children[t.root].iter().map(|&c| self.subtree(sn, c)));
        }
        best
    }
}

impl TreeSplit {
    /// The split of `sn`'s tree with the shortest longer path, when it saves enough
    /// (at least two subtrees, longer path ≤ [`KEEP_BELOW`] of a pass).
    pub(super) fn plan(sn: &Supernodes) -> Option<TreeSplit> {
        let tree = Tree::of(sn)?;
        let (path, roots, shares) = tree.best_frontier(sn)?;
        if path > KEEP_BELOW * tree.weight.iter().sum::<f64>() {
            return None;
        }
        // The cap of the best split: every supernode in no chosen subtree.
        let ns = sn.count();
        let mut in_subtree = vec![false; ns];
        let mut inner: Vec<u32> = (0..ns).map(|s| sn.block(s).rows.len() as u32).collect();
        for &root in &roots {
            let end = sn.start[root + 1];
            for s in tree.first[root]..=root {
                in_subtree[s] = true;
                inner[s] = sn.block(s).rows.partition_point(|&r| r < end) as u32;
            }
        }
        let after = (0..ns)
            .filter(|&s| !in_subtree[s] || (inner[s] as usize) < sn.block(s).rows.len())
            .map(|s| (s as u32, !in_subtree[s]))
            .collect();
        let shares = shares.map(|share| {
            let mut ranges: Vec<Range<u32>> = share
                .iter()
                .map(|&i| tree.first[roots[i]] as u32..roots[i] as u32 + 1)
                .collect();
            ranges.sort_by_key(|r| r.start);
            ranges
        });
        Some(TreeSplit {
            shares,
            inner,
            after,
        })
    }

    pub(super) fn heap_bytes(&self) -> usize {
        let shares: usize = self.shares.iter().map(Vec::capacity).sum();
        shares * std::mem::size_of::<Range<u32>>()
            + self.inner.capacity() * 4
            + self.after.capacity() * std::mem::size_of::<(u32, bool)>()
    }

    /// L Lᵀ x = b in place on two threads (the same bits as [`Supernodes`]' one pass).
    pub(super) fn substitute<const W: usize>(&self, sn: &Supernodes, x: &mut [[f64; W]]) {
        let x = Rows(Cell::from_mut(x).as_slice_of_cells());
        let forward = |share: &[Range<u32>]| {
            for s in share.iter().flat_map(|r| r.start as usize..r.end as usize) {
                let b = sn.block(s);
                forward_diagonal(&b, x.cells());
                forward_below(&b, 0..self.inner[s] as usize, x.cells());
            }
        };
        rayon::join(|| forward(&self.shares[0]), || forward(&self.shares[1]));
        for &(s, whole) in &self.after {
            let b = sn.block(s as usize);
            if whole {
                forward_block(&b, x.cells());
            } else {
                forward_below(&b, self.inner[s as usize] as usize..b.rows.len(), x.cells());
            }
        }
        for &(s, whole) in self.after.iter().rev() {
            if whole {
                if s > 0 {
                    sn.prefetch_block(s as usize - 1);
                }
                backward_block(&sn.block(s as usize), x.cells());
            }
        }
        let backward = |share: &[Range<u32>]| {
            for s in share
                .iter()
                .rev()
                .flat_map(|r| (r.start as usize..r.end as usize).rev())
            {
                if s > 0 {
                    sn.prefetch_block(s - 1);
                }
                backward_block(&sn.block(s), x.cells());
            }
        };
        rayon::join(|| backward(&self.shares[0]), || backward(&self.shares[1]));
    }
}

/// The frontier's subtrees in two shares of about equal weight: heaviest first, each
/// to the lighter share.
fn shares(frontier: &[Subtree]) -> [Vec<usize>; 2] {
    let mut order: Vec<usize> = (0..frontier.len()).collect();
    order.sort_by(|&i, &j| frontier[j].inner.total_cmp(&frontier[i].inner));
    let mut out = [Vec::new(), Vec::new()];
    let mut sum = [0.0; 2];
    for i in order {
        let k = usize::from(sum[1] < sum[0]);
        sum[k] += frontier[i].inner;
        out[k].push(i);
    }
    out
}

/// The rows of x, shared by the two threads of [`TreeSplit::substitute`].
struct Rows<'a, const W: usize>(&'a [Cell<[f64; W]>]);

// SAFETY: while both threads run, each writes only the rows of its own subtrees
// (their supernodes' columns and the rows below inside the subtree) and reads those
// and the cap's rows, which neither writes until both have joined.
unsafe impl<const W: usize> Sync for Rows<'_, W> {}

impl<'a, const W: usize> Rows<'a, W> {
    /// The cells (a method, so closures capture the `Sync` wrapper, not the field).
    fn cells(&self) -> &'a [Cell<[f64; W]>] {
        self.0
    }
}
