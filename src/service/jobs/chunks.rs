//! A job cut into chunks, each leased on its own so that every replica on the store
//! works on one big job: a frames request in runs of frames (each run's bytes in its
//! own part file, concatenated in order when the result is packed), an animation or a
//! rig whole.
//!
//! ```text
//! jobs/{id}/parts/NAME.START-END   frames START..END of output NAME (atomic)
//! jobs/{id}/leases/K-START         who solves that chunk, until when
//! ```
//! The chunking depends on the spec only, so every replica and every attempt cuts a job
//! the same way; a part's name carries its range, so a part cut otherwise (by another
//! version) is never taken for one of these.

use std::ops::Range;

use super::spec::Planned;

/// Chunks a frames request is cut into, at most (fewer when that would make them
/// shorter than [`MIN_CHUNK_FRAMES`]): enough for a few replicas to share the work
/// evenly, few enough that a chunk's lease and file cost nothing beside its frames.
pub const CHUNKS_PER_REQUEST: usize = 32;

/// The shortest chunk of a frames request (a shorter request is one chunk).
pub const MIN_CHUNK_FRAMES: usize = 16;

/// One piece of a job's work.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Chunk {
    /// The request it belongs to.
    pub request: usize,
    /// Its frames (an animation or a rig: all of them, as one chunk).
    pub frames: Range<usize>,
    /// Where its bytes go, in the job's folder.
    pub file: String,
    /// Its lease record, in the job's folder.
    pub lease: String,
}

/// One output of the job: its name in the result, and the files that make it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Output {
    pub name: String,
    /// Its chunks, as indices into [`Work::chunks`], in order.
    pub chunks: Range<usize>,
}

/// A job's requests as chunks.
#[derive(Debug)]
pub(super) struct Work {
    pub chunks: Vec<Chunk>,
    pub outputs: Vec<Output>,
}

/// The frames of each chunk of an `n`-frame request.
fn chunk_len(n: usize) -> usize {
    n.div_ceil(CHUNKS_PER_REQUEST).max(MIN_CHUNK_FRAMES)
}

impl Work {
    /// Cuts planned requests into chunks.
    pub fn of(planned: &[Planned]) -> Work {
        let mut chunks = Vec::new();
        let mut outputs = Vec::with_capacity(planned.len());
        for (k, p) in planned.iter().enumerate() {
            let name = p.file_name(k);
            let first = chunks.len();
            let n = p.frames();
            if let Planned::Frames(..) = p {
                let len = chunk_len(n);
                for start in (0..n).step_by(len) {
                    let end = (start + len).min(n);
                    chunks.push(Chunk {
                        request: k,
                        frames: start..end,
                        file: format!("parts/{name}.{start:06}-{end:06}"),
                        lease: format!("leases/{k:03}-{start:06}"),
                    });
                }
            } else {
                chunks.push(Chunk {
                    request: k,
                    frames: 0..n,
                    file: format!("outputs/{name}"),
                    lease: format!("leases/{k:03}-{:06}", 0),
                });
            }
            outputs.push(Output {
                name,
                chunks: first..chunks.len(),
            });
        }
        Work { chunks, outputs }
    }

    /// The files of output `o`, in order.
    pub fn files(&self, o: &Output) -> impl Iterator<Item = &str> {
        self.chunks[o.chunks.clone()]
            .iter()
            .map(|c| c.file.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::frames::{FrameFormat, FramePlan};

    fn frames(n: usize) -> Planned {
        Planned::Frames(
            FramePlan::Pair {
                from: 0,
                to: 1,
                deltas: (0..n).map(|k| k as f64 / n as f64).collect(),
            },
            crate::interp::InterpMethod::Mms.into(),
            FrameFormat::F32,
        )
    }

    /// Every frame in exactly one chunk, in order; no chunk empty or over the length.
    #[test]
    fn chunks_tile_each_request_in_order() {
        for n in [1, 15, 16, 17, 100, 511, 512, 513, 2000, 100_000] {
            let w = Work::of(&[frames(3), frames(n)]);
            assert_eq!(w.outputs.len(), 2);
            let o = &w.outputs[1];
            let mut next = 0;
            for c in &w.chunks[o.chunks.clone()] {
                assert_eq!(c.request, 1);
                assert_eq!(c.frames.start, next, "n = {n}");
                assert!(!c.frames.is_empty() && c.frames.len() <= chunk_len(n));
                next = c.frames.end;
            }
            assert_eq!(next, n);
            assert!(o.chunks.len() <= CHUNKS_PER_REQUEST, "n = {n}");
            let names: std::collections::HashSet<_> = w.chunks.iter().map(|c| &c.lease).collect();
            assert_eq!(names.len(), w.chunks.len(), "leases are distinct");
        }
        // A short request is one chunk; a long one has 32.
        assert_eq!(Work::of(&[frames(16)]).chunks.len(), 1);
        assert_eq!(Work::of(&[frames(2000)]).chunks.len(), 32);
        assert_eq!(
            Work::of(&[frames(2000)]).chunks[0].file,
            "parts/000-frames.f32.000000-000063"
        );
    }
}
