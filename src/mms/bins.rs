//! Coinciding rotation sequences as one weighted point. A mesh finer than its motion
//! (a subdivided or densely tessellated part) has many triangles that rotate alike to
//! the last bits: each mean-shift window would visit every copy. Points whose
//! sequences agree to within [`BIN`] in every entry are one point with their summed
//! weight and count (a flat kernel's sums are unchanged up to that tolerance), and each
//! copy takes its bin's assignment.

use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

use super::rotation_sequence::RotationSequences;

/// Entries (rotation matrix entries, in [−1, 1]) closer than this fall in one bin:
/// far below the kernel radius h = 9nε/4 (an L1 distance over 9n entries), far above
/// the rounding of f32 sequences computed from coinciding deformations.
pub const BIN: f32 = 1e-5;

/// The points merged into bins.
pub struct Bins {
    /// One point per bin: its first member's sequence.
    pub points: RotationSequences,
    pub weights: Vec<f64>,
    pub counts: Vec<f64>,
    /// Per input point: its bin.
    pub bin_of: Vec<u32>,
}

/// No further bin of a key.
const NO_BIN: u32 = u32::MAX;

fn cell(x: f32) -> i32 {
    (x / BIN).round() as i32
}

fn key(seq: &[f32]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = rustc_hash::FxHasher::default();
    for &x in seq {
        cell(x).hash(&mut h);
    }
    h.finish()
}

fn same_cells(a: &[f32], b: &[f32]) -> bool {
    a.iter().zip(b).all(|(&x, &y)| cell(x) == cell(y))
}

/// The points in bins, in order of first appearance (deterministic); `None` when no
/// two points share a bin.
pub fn bin(points: &RotationSequences, weights: &[f64], counts: &[f64]) -> Option<Bins> {
    let n = points.len();
    // Each key's first bin; a collision of keys (told apart by the cells themselves)
    // chains to the key's next bin.
    let mut by_key: HashMap<u64, u32> = HashMap::default();
    let mut next_of_key: Vec<u32> = Vec::new();
    let mut first: Vec<u32> = Vec::new();
    let mut bin_of = Vec::with_capacity(n);
    let keys: Vec<u64> = (0..n).into_par_iter().map(|i| key(points.get(i))).collect();
    for (i, &k) in keys.iter().enumerate() {
        let seq = points.get(i);
        let new = first.len() as u32;
        let mut b = *by_key.entry(k).or_insert(new);
        if b != new {
            // Walk the key's bins; append a new one if none has these cells.
            loop {
                if same_cells(points.get(first[b as usize] as usize), seq) {
                    break;
                }
                if next_of_key[b as usize] == NO_BIN {
                    next_of_key[b as usize] = new;
                    b = new;
                    break;
                }
                b = next_of_key[b as usize];
            }
        }
        if b == new {
            first.push(i as u32);
            next_of_key.push(NO_BIN);
        }
        bin_of.push(b);
    }
    if first.len() == n {
        return None;
    }
    let mut out = Bins {
        points: RotationSequences {
            dim: points.dim,
            data: Vec::with_capacity(first.len() * points.dim),
        },
        weights: vec![0.0; first.len()],
        counts: vec![0.0; first.len()],
        bin_of,
    };
    for &f in &first {
        out.points.data.extend_from_slice(points.get(f as usize));
    }
    for (i, &b) in out.bin_of.iter().enumerate() {
        out.weights[b as usize] += weights[i];
        out.counts[b as usize] += counts[i];
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coinciding_points_are_one_with_their_weights_summed() {
        let seqs = [
            [0.5f32, -0.25],
            [0.1, 0.2],
            [0.5 + 2e-7, -0.25],
            [0.1, 0.2 + 1e-3],
        ];
        let points = RotationSequences {
            dim: 2,
            data: seqs.concat(),
        };
        let b = bin(&points, &[1.0, 2.0, 3.0, 4.0], &[1.0; 4]).expect("two coincide");
        assert_eq!(b.bin_of, [0, 1, 0, 2]);
        assert_eq!(b.weights, [4.0, 2.0, 4.0]);
        assert_eq!(b.counts, [2.0, 1.0, 1.0]);
        assert_eq!(b.points.get(0), &seqs[0]);
        // Nothing coincides: no copy.
        let apart = RotationSequences {
            dim: 2,
            data: vec![0.0, 0.0, 1.0, 1.0],
        };
        assert!(bin(&apart, &[1.0; 2], &[1.0; 2]).is_none());
    }
}
