//! Up to [`BATCH_FRAMES`] frames of one system at once: their right-hand sides built
//! in one pass over the triangles with the frames as SIMD lanes, one substitution
//! over the factor for all their columns, and their positions.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::cholesky::LltRef;
use faer::{Conj, Mat, Par};

use crate::math::Point;

use super::factor::Factor;
use super::rhs::{RhsTerm, SPLIT_TERMS};
use super::PoissonSystem;

/// Frames a batch holds (its lanes; 3 columns each in the substitution), and so the
/// batch callers use: eight f64 lanes fill an AVX-512 register, two AVX2 ones.
pub const BATCH_FRAMES: usize = 8;

/// Per-thread workspace of [`PoissonSystem::solve_columns`]: the batch's rows with
/// its frames' columns interleaved, their pins, and faer's many-column layout and
/// workspace.
pub struct BatchScratch {
    frames: usize,
    /// Frames in the batch now ([`PoissonSystem::batch_rhs`]).
    count: usize,
    wide: Vec<[f64; WIDE]>,
    /// The second half's right-hand sides, on large systems ([`SPLIT_TERMS`]).
    half: Vec<[f64; WIDE]>,
    /// A lone frame's rows, substituted three columns wide.
    lone: Vec<[f64; 3]>,
    pinned: Vec<Vec<Point>>,
    mat: Mat<f64>,
    stack: MemBuffer,
}

impl BatchScratch {
    /// How many frames one batch takes.
    pub fn frames(&self) -> usize {
        self.frames
    }
}

/// A batch's row: [`BATCH_FRAMES`] frames' x, then their y, then their z.
const WIDE: usize = 3 * BATCH_FRAMES;

/// Frame `k`'s x, y, z in a batch's row.
pub(super) fn lane(row: &[f64; WIDE], k: usize) -> [f64; 3] {
    [row[k], row[BATCH_FRAMES + k], row[2 * BATCH_FRAMES + k]]
}

/// [`accumulate`](super::rhs::accumulate) for a batch's frames at once (lanes of `products`) into its rows:
/// one pass over the triangles, each frame's sums in the same order as alone.
fn accumulate_wide(
    terms: &[RhsTerm],
    first: usize,
    products: &(impl Fn(usize, usize, &mut [[[f64; BATCH_FRAMES]; 3]; 2]) + Sync),
    x: &mut [[f64; WIDE]],
) {
    let mut buf = [[[[0.0; BATCH_FRAMES]; 3]; 2]; WIDE_BLOCK];
    for (b, block) in terms.chunks(WIDE_BLOCK).enumerate() {
        for (j, term) in block.iter().enumerate() {
            for &r in &term.rows {
                super::rhs::prefetch_row(x, r);
            }
            products(
                first + b * WIDE_BLOCK + j,
                term.triangle as usize,
                &mut buf[j],
            );
        }
        for (j, term) in block.iter().enumerate() {
            let [b0, b1] = &buf[j];
            let mut b2 = [[0.0; BATCH_FRAMES]; 3];
            for c in 0..3 {
                for l in 0..BATCH_FRAMES {
                    b2[c][l] = -(b0[c][l] + b1[c][l]);
                }
            }
            for (r, b) in term.rows.iter().zip([b0, b1, &b2]) {
                if *r != u32::MAX {
                    let xr = &mut x[*r as usize];
                    for c in 0..3 {
                        for l in 0..BATCH_FRAMES {
                            xr[c * BATCH_FRAMES + l] += b[c][l];
                        }
                    }
                }
            }
        }
    }
}

/// [`RHS_BLOCK`](super::rhs::RHS_BLOCK) for a batch: its buffer holds every frame's products (6 KB).
const WIDE_BLOCK: usize = 16;

impl PoissonSystem {
    /// Whether [`Self::solve_columns`] of several frames is faster per frame than one
    /// at a time: whenever there is a row to solve. A batch's right-hand sides are
    /// built with its frames as SIMD lanes and its substitution reads the factor once
    /// for eight frames (the cat: 0.42 ms a frame in eights against 1.1 alone; measured
    /// in docs/decisions.md, "Frames in batches").
    pub fn batches(&self) -> bool {
        self.free_count > 0
    }

    /// A workspace for [`Self::solve_columns`] of up to `frames` (at most
    /// [`BATCH_FRAMES`]) frames.
    pub fn batch_scratch(&self, frames: usize) -> BatchScratch {
        let frames = frames.clamp(1, BATCH_FRAMES);
        // faer's many-column layout only where faer solves.
        let (mat, solve) = match &self.factor {
            Factor::Faer { symbolic, .. } => (
                Mat::zeros(self.free_count, 3 * frames),
                symbolic.solve_in_place_scratch::<f64>(3 * frames, Par::Seq),
            ),
            Factor::Own(_) => (Mat::zeros(0, 0), StackReq::EMPTY),
        };
        let split = self.rhs.terms.len() >= SPLIT_TERMS;
        BatchScratch {
            frames,
            count: 0,
            wide: vec![[0.0; WIDE]; self.free_count],
            half: vec![[0.0; WIDE]; if split { self.free_count } else { 0 }],
            lone: Vec::new(),
            pinned: vec![Vec::new(); frames],
            mat,
            stack: MemBuffer::new(solve),
        }
    }

    /// The right-hand sides of a batch's `pinned.len()` frames in one pass over the
    /// triangles: `products(term, t, out)` gives every frame's (frame k in lane k) as
    /// [`Self::solve_products`] takes one frame's, and each frame's sums are the ones
    /// it gets alone.
    pub fn batch_rhs(
        &self,
        products: impl Fn(usize, usize, &mut [[[f64; BATCH_FRAMES]; 3]; 2]) + Sync,
        pinned: &[Vec<Point>],
        scratch: &mut BatchScratch,
    ) {
        let count = pinned.len();
        assert!(
            count <= scratch.frames,
            "{count} frames in a batch of {}",
            scratch.frames
        );
        let (x, half) = (&mut scratch.wide, &mut scratch.half);
        x.fill([0.0; WIDE]);
        if self.rhs.terms.len() >= SPLIT_TERMS {
            half.fill([0.0; WIDE]);
            let mid = self.rhs.split_point();
            let (first, second) = self.rhs.terms.split_at(mid);
            rayon::join(
                || accumulate_wide(first, 0, &products, x),
                || accumulate_wide(second, mid, &products, half),
            );
            for (a, b) in x.iter_mut().zip(half.iter()) {
                for c in 0..WIDE {
                    a[c] += b[c];
                }
            }
        } else {
            accumulate_wide(&self.rhs.terms, 0, &products, x);
        }
        for &(r, k, w) in &self.rhs.coupling {
            let xr = &mut x[r as usize];
            for (f, pins) in pinned.iter().enumerate() {
                let p = pins[k as usize];
                xr[f] -= w * p.x;
                xr[BATCH_FRAMES + f] -= w * p.y;
                xr[2 * BATCH_FRAMES + f] -= w * p.z;
            }
        }
        for (mine, theirs) in scratch.pinned.iter_mut().zip(pinned) {
            mine.clear();
            mine.extend_from_slice(theirs);
        }
        scratch.count = count;
    }

    /// Solves the batch's frames (from [`Self::batch_rhs`]) in one pass over the
    /// factor, their columns interleaved; a lone frame's three columns alone.
    pub fn solve_columns(&self, scratch: &mut BatchScratch) {
        let count = scratch.count;
        let wide = &mut scratch.wide;
        match &self.factor {
            Factor::Own(own) if count == 1 => {
                let lone = &mut scratch.lone;
                lone.clear();
                lone.extend(wide.iter().map(|w| lane(w, 0)));
                own.substitute(lone);
                for (w, v) in wide.iter_mut().zip(lone.iter()) {
                    for c in 0..3 {
                        w[c * BATCH_FRAMES] = v[c];
                    }
                }
            }
            Factor::Own(own) => own.substitute(wide),
            Factor::Faer {
                symbolic, values, ..
            } if self.free_count > 0 => {
                let mat = &mut scratch.mat;
                for c in 0..3 * count {
                    let mut col = mat.col_mut(c);
                    for (r, v) in wide.iter().enumerate() {
                        col[r] = v[c % 3 * BATCH_FRAMES + c / 3];
                    }
                }
                LltRef::<'_, usize, f64>::new(symbolic, values).solve_in_place_with_conj(
                    Conj::No,
                    mat.as_mut().subcols_mut(0, 3 * count),
                    Par::Seq,
                    MemStack::new(&mut scratch.stack),
                );
                for c in 0..3 * count {
                    let col = mat.col(c);
                    for (r, v) in wide.iter_mut().enumerate() {
                        v[c % 3 * BATCH_FRAMES + c / 3] = col[r];
                    }
                }
            }
            Factor::Faer { .. } => {}
        }
    }

    /// The batch's positions after [`Self::solve_columns`], frame k's into `outs[k]`
    /// (`floating(k, v)`: its floating vertices'), in one pass over the rows.
    pub fn batch_positions(
        &self,
        floating: impl Fn(usize, u32) -> Point,
        scratch: &BatchScratch,
        outs: &mut [Vec<Point>],
    ) {
        let outs = &mut outs[..scratch.count];
        for out in outs.iter_mut() {
            out.clear();
            out.resize(self.vertex_count, Point::origin());
        }
        for (v, r) in self.row.iter().enumerate() {
            if let Some(r) = r {
                let row = &scratch.wide[*r as usize];
                for (k, out) in outs.iter_mut().enumerate() {
                    let [a, b, c] = lane(row, k);
                    out[v] = Point::new(a, b, c);
                }
            }
        }
        for (k, out) in outs.iter_mut().enumerate() {
            for (i, &p) in self.pins.iter().enumerate() {
                out[p as usize] = scratch.pinned[k][i];
            }
            for &v in &self.floating {
                out[v as usize] = floating(k, v);
            }
        }
    }
}
