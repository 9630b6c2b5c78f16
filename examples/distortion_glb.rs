//! A cat pose pair at δ = 0.5 with and without refinement, coloured by edge-length
//! distortion: `cargo run --release --example distortion_glb -- [DATA] [POSE] [ITERATIONS]`
//! writes target/pictures/cat-0-POSE-{mms,refined}.glb. Each triangle's colour is the
//! mean over its edges of |l − l*| / l* (l* the δ-blend of the end poses' lengths):
//! white at 0, through yellow to red at 2 % and beyond.

#[path = "common/cat.rs"]
mod cat;

use std::path::Path;

use shapeshift::interp::{InterpMethod, Interpolation, Interpolator};
use shapeshift::math::Point;
use shapeshift::mesh::export::{glb_triangle_colors, write_atomic};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{extract, ExtractParams};

/// Distortion drawn fully red.
const RED: f64 = 0.02;

fn main() {
    let mut args = std::env::args().skip(1);
    let data = cat::data_dir(args.next());
    let pose: usize = args.next().map_or(3, |s| s.parse().expect("pose"));
    let iterations: usize = args.next().map_or(8, |s| s.parse().expect("iterations"));
    let set =
        import_files(&cat::cat_files(&data), &ImportOptions::default()).expect("the cat's poses");
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).expect("extraction");
    let interp = Interpolator::new(&set, &cfg).expect("interpolator");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pictures");
    std::fs::create_dir_all(&dir).expect("target/pictures");
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let (a, b) = (set.pose(0), set.pose(pose));
    for (name, refine) in [("mms", 0), ("refined", iterations)] {
        let how = Interpolation::new(Some(InterpMethod::Mms), Some(refine)).expect("refine");
        interp
            .frame_refined(0, pose, 0.5, how, &mut scratch, &mut out)
            .expect("frame");
        let tris = set.topology().triangles();
        let mean: f64 =
            tris.iter().map(|t| distortion(t, a, b, &out)).sum::<f64>() / tris.len() as f64;
        let colors: Vec<[f32; 3]> = tris
            .iter()
            .map(|t| heat(distortion(t, a, b, &out) / RED))
            .collect();
        let path = dir.join(format!("cat-0-{pose}-{name}.glb"));
        let glb = glb_triangle_colors(set.layout(), &set.uploaded_positions(&out), &colors, name);
        write_atomic(&path, &glb).expect("write");
        println!(
            "{}: mean per-triangle edge distortion {:.3} %",
            path.display(),
            mean * 100.0
        );
    }
}

/// Mean over the triangle's edges of |l − l*| / l*, l* = ½ (l_a + l_b).
fn distortion(t: &[u32; 3], a: &[Point], b: &[Point], x: &[Point]) -> f64 {
    let len = |p: &[Point], i: usize| (p[t[(i + 1) % 3] as usize] - p[t[i] as usize]).norm();
    (0..3)
        .map(|i| {
            let target = 0.5 * (len(a, i) + len(b, i));
            if target > 0.0 {
                (len(x, i) - target).abs() / target
            } else {
                0.0
            }
        })
        .sum::<f64>()
        / 3.0
}

/// White (0) → yellow (½) → red (1 and beyond).
fn heat(s: f64) -> [f32; 3] {
    let s = s.clamp(0.0, 1.0) as f32;
    if s < 0.5 {
        [1.0, 1.0, 1.0 - 2.0 * s]
    } else {
        [1.0, 2.0 - 2.0 * s, 0.0]
    }
}
