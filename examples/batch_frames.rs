//! Frames one at a time against frames in batches, on the cat subdivided K times:
//! `cargo run --release --example batch_frames -- [K] [FRAMES] [BATCH,…]` (default 2,
//! 64, 4,8; at most 8 a batch; RAYON_NUM_THREADS=1 for one thread's times). Each fine
//! triangle takes the label of the coarse triangle it was split from (as `scale_frame`
//! with INHERIT=1): the frames, not the extraction, are measured. Prints the time per
//! frame of each and the largest difference from the one-at-a-time frames (relative to
//! the bounding-box diagonal), then the time per frame of the last batch size with one
//! batch on each thread at once.
#[path = "common/cat.rs"]
mod cat;

use rayon::prelude::*;
use shapeshift::interp::{InterpMethod, Interpolation, Interpolator};
use shapeshift::math::Aabb;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let k: usize = args.next().map_or(2, |s| s.parse().expect("K"));
    let frames: usize = args.next().map_or(64, |s| s.parse().expect("FRAMES"));
    let batches: Vec<usize> = args.next().map_or(vec![4, 8], |s| {
        s.split(',').map(|b| b.parse().expect("BATCH")).collect()
    });
    let data = cat::data_dir(std::env::var("SHAPESHIFT_DATA").ok());
    let (set, cfg) = cat::subdivided_with_coarse_parts(&data, k);
    let interp = Interpolator::new(&set, &cfg).expect("interpolator");
    let diag = Aabb::of(set.pose(0)).expect("a pose").diagonal();
    let how = Interpolation::from(InterpMethod::Mms);
    let deltas: Vec<f64> = (0..frames)
        .map(|f| (f as f64 + 0.5) / frames as f64)
        .collect();
    let mut scratch = interp.scratch();
    let mut single = vec![Vec::new(); frames];
    let t = Instant::now();
    for (d, o) in deltas.iter().zip(single.iter_mut()) {
        interp
            .frame_refined(1, 9, *d, how, &mut scratch, o)
            .expect("frame");
    }
    let one_ms = t.elapsed().as_secs_f64() * 1e3 / frames as f64;
    let mut rows = vec![serde_json::json!({"batch": 1, "ms_per_frame": one_ms})];
    for &b in &batches {
        let (mut batch, pays) = (interp.batch_scratch(b), interp.batches());
        let mut outs = vec![Vec::new(); b];
        let mut worst = 0.0f64;
        let t = Instant::now();
        for (c, chunk) in deltas.chunks(b).enumerate() {
            interp
                .frames_batch(1, 9, chunk, how, &mut batch, &mut scratch, &mut outs)
                .expect("frames");
            for (j, o) in outs[..chunk.len()].iter().enumerate() {
                let s = &single[c * b + j];
                for (p, q) in o.iter().zip(s) {
                    worst = worst.max((p - q).norm() / diag);
                }
            }
        }
        let ms = t.elapsed().as_secs_f64() * 1e3 / frames as f64;
        rows.push(serde_json::json!({"batch": b, "ms_per_frame": ms, "max_difference": worst, "batching_pays": pays}));
    }
    // The batches of the largest size on every thread at once (as a job's chunks run
    // on the solver pool): throughput per frame.
    let b = *batches.last().unwrap_or(&8);
    let t = Instant::now();
    deltas.par_chunks(b).for_each_init(
        || {
            (
                interp.batch_scratch(b),
                interp.scratch(),
                vec![Vec::new(); b],
            )
        },
        |(batch, scratch, outs), chunk| {
            interp
                .frames_batch(1, 9, chunk, how, batch, scratch, outs)
                .expect("frames");
        },
    );
    let all_ms = t.elapsed().as_secs_f64() * 1e3 / frames as f64;
    println!(
        "{}",
        serde_json::json!({"triangles": set.topology().triangles().len(), "frames": frames, "runs": rows,
            "threads": rayon::current_num_threads(), "batch_all_threads": b, "ms_per_frame_all_threads": all_ms})
    );
}
