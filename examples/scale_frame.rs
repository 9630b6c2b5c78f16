//! One frame of the cat subdivided K times (×4ᴷ triangles): `cargo run --release
//! --example scale_frame -- [K] [FRAMES]` (default 2, 200): extraction, precompute and
//! the minimum and median time of a frame between poses 1 and 9 (run it with
//! RAYON_NUM_THREADS=1 for one thread's). INHERIT=1 skips the fine mesh's extraction:
//! each fine triangle takes the label of the coarse triangle it was split from.
//! REFINE=N refines each frame with N iterations (`Interpolation::refine`): the frames
//! sweep δ from 0 to 1, so the mean counts building the refinement's grid nodes and
//! the median is a frame's once they are built.
#[path = "common/cat.rs"]
mod cat;

use shapeshift::interp::{InterpMethod, Interpolation, Interpolator};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{extract, ExtractParams};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let k: usize = args.next().map_or(2, |s| s.parse().expect("K"));
    let frames: usize = args.next().map_or(200, |s| s.parse().expect("FRAMES"));
    let data = cat::data_dir(std::env::var("SHAPESHIFT_DATA").ok());
    let set =
        import_files(&cat::cat_files(&data), &ImportOptions::default()).expect("the cat poses");
    let coarse = set;
    let set = shapeshift::mesh::subdivide(&coarse, k).expect("subdivision");
    let t = Instant::now();
    // INHERIT=1: the coarse cat's configuration, each fine triangle labelled as the
    // triangle it was split from (children are consecutive), for quick frame profiles.
    let cfg = if std::env::var_os("INHERIT").is_some() {
        let mut c = extract(&coarse, &ExtractParams::default(), &|_, _| {}).expect("extraction");
        let split = 1usize << (2 * k);
        c.labels = (0..c.labels.len() * split)
            .map(|f| c.labels[f / split])
            .collect();
        c.triangles = set.topology().triangles().len();
        c.vertices = set.topology().vertex_count();
        c
    } else {
        extract(&set, &ExtractParams::default(), &|_, _| {}).expect("extraction")
    };
    let extract_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let interp = Interpolator::new(&set, &cfg).expect("interpolator");
    let prepare_s = t.elapsed().as_secs_f64();
    let refine = std::env::var("REFINE")
        .ok()
        .map(|n| n.parse().expect("REFINE"));
    let how = Interpolation::new(Some(InterpMethod::Mms), refine).expect("REFINE at most 64");
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let mut ms: Vec<f64> = (0..frames)
        .map(|f| {
            let t = Instant::now();
            let delta = f as f64 / (frames - 1).max(1) as f64;
            interp
                .frame_refined(1, 9, delta, how, &mut scratch, &mut out)
                .expect("frame");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let mean = ms.iter().sum::<f64>() / ms.len().max(1) as f64;
    ms.sort_by(f64::total_cmp);
    println!(
        "{}",
        serde_json::json!({
            "triangles": set.topology().triangles().len(), "extract_s": extract_s,
            "components": cfg.components, "refine": how.refine,
            "prepare_s": prepare_s, "frame_ms_min": ms[0], "frame_ms_median": ms[ms.len() / 2],
            "frame_ms_mean": mean, "frame_ms_max": ms[ms.len() - 1],
        })
    );
}
