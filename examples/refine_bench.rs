//! Near-isometric refinement on the shared cat: `cargo run --release --example
//! refine_bench -- [DATA]`. For reference → each pose at δ = 0.5: mean edge-length
//! distortion (against the δ-blend of the end poses' lengths) of mms and of mms with
//! 1, 2, 4, 8, 16, 32 refinement iterations, the time per frame on one thread (run it
//! with RAYON_NUM_THREADS=1), and each pose's signed volume change against the blend of
//! the end volumes.

use std::path::{Path, PathBuf};
use std::time::Instant;

use shapeshift::eval::{bending_deviation, edge_length_distortion, volume};
use shapeshift::interp::{InterpMethod, Interpolator};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{extract, ExtractParams};

fn main() {
    let data = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let cat = data.join("cat-poses");
    let mut files = vec![cat.join("cat-reference.obj")];
    files.extend((1..=9).map(|i| cat.join(format!("cat-{i:02}.obj"))));
    let set = import_files(&files, &ImportOptions::default()).expect("the cat's poses");
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).expect("extraction");
    let interp = Interpolator::new(&set, &cfg).expect("interpolator");
    let topo = set.topology();
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    for iterations in [0usize, 1, 2, 4, 8, 16, 32] {
        let mut edges = Vec::new();
        let mut vols: Vec<f64> = Vec::new();
        let mut bends: Vec<f64> = Vec::new();
        let mut seconds = 0.0;
        let mut frames = 0;
        for _ in 0..5 {
            edges.clear();
            vols.clear();
            bends.clear();
            for p in 1..set.pose_count() {
                let t = Instant::now();
                interp
                    .frame_refined(
                        0,
                        p,
                        0.5,
                        InterpMethod::Mms,
                        iterations,
                        &mut scratch,
                        &mut out,
                    )
                    .expect("frame");
                seconds += t.elapsed().as_secs_f64();
                frames += 1;
                bends.push(bending_deviation(topo, set.pose(0), set.pose(p), &out, 0.5));
                let target = 0.5 * (volume(topo, set.pose(0)) + volume(topo, set.pose(p)));
                vols.push((volume(topo, &out) - target) / target);
                edges.push(edge_length_distortion(
                    topo,
                    set.pose(0),
                    set.pose(p),
                    &out,
                    0.5,
                ));
            }
        }
        let ms = seconds * 1e3 / frames as f64;
        let bending = bends.iter().sum::<f64>() / bends.len() as f64;
        let mean = edges.iter().sum::<f64>() / edges.len() as f64;
        let worst = edges.iter().copied().fold(0.0, f64::max);
        let signed: Vec<String> = vols
            .iter()
            .take(9)
            .map(|v| format!("{:+.2}", v * 100.0))
            .collect();
        println!("signed volume change % per pose: {}", signed.join(" "));
        println!(
            "{}",
            serde_json::json!({"iterations": iterations, "mean_edge_pct": mean * 100.0, "worst_edge_pct": worst * 100.0, "bending_rad": bending, "ms_per_frame": ms})
        );
    }
}
