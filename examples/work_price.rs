//! Calibrates the service's work prices (`service::work`): on the cat subdivided K times
//! (`cargo run --release --example work_price -- [K]`, default 2 = ×16; run it with
//! RAYON_NUM_THREADS=1), the time of a frame alone, of a refinement of 4, 16 and 64
//! steps (frames at δ = 1.5, refined on their own), and of a rig's skin fit, each in
//! solves of the frame (vertex-solves / V), beside what the prices say.
#[path = "common/cat.rs"]
mod cat;

use std::time::Instant;

use shapeshift::interp::{Cancel, InterpMethod, Interpolation, Interpolator, Skin};
use shapeshift::service::work;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let k: usize = std::env::args().nth(1).map_or(2, |s| s.parse().expect("K"));
    let data = cat::data_dir(std::env::var("SHAPESHIFT_DATA").ok());
    let (set, cfg) = cat::subdivided_with_coarse_parts(&data, k);
    let interp = Interpolator::new(&set, &cfg).expect("interpolator");
    let v = interp.vertex_count();
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let plain = Interpolation::new(Some(InterpMethod::Mms), Some(0)).unwrap();
    let solve = median(
        (0..9)
            .map(|i| {
                let t = Instant::now();
                let d = 0.1 + 0.1 * i as f64;
                interp
                    .frame_refined(1, 9, d, plain, &mut scratch, &mut out)
                    .unwrap();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    );
    println!(
        "cat x{}: {v} vertices; a frame alone {:.1} ms = {:.3} µs a vertex-solve",
        1 << (2 * k),
        solve * 1e3,
        solve / v as f64 * 1e6
    );
    for steps in [4, 16, 64] {
        let how = Interpolation::new(Some(InterpMethod::Mms), Some(steps)).unwrap();
        let t = Instant::now();
        interp
            .frame_refined(1, 9, 1.5, how, &mut scratch, &mut out)
            .unwrap();
        let s = t.elapsed().as_secs_f64();
        let priced = work::units(v, 1, 1, how) as f64 / v as f64;
        println!(
            "refine {steps:>2}: {:.0} ms = {:.1} solves (priced {priced:.0})",
            s * 1e3,
            s / solve
        );
    }
    let t = Instant::now();
    Skin::fit(&interp, &set, &cfg, &Cancel::never()).expect("skin");
    let s = t.elapsed().as_secs_f64();
    let priced = work::rig_work(v, set.pose_count()) as f64 / v as f64;
    println!(
        "rig fit: {:.0} ms = {:.1} solves (priced {priced:.0})",
        s * 1e3,
        s / solve
    );
}
