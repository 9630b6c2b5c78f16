//! Interpolation timings on the cat (10 poses): `cargo run --release --example interp_bench`.
//! Precompute (Interpolator::new: gradients, detail, factorization), one frame
//! (gradient interpolation + right-hand side + back-substitution, one thread), and a
//! 100-frame keyframe animation over 4 keys.
use shapeshift::interp::{InterpMethod, Interpolator};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{extract, ExtractParams};
use std::time::Instant;
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
fn main() {
    let d = std::env::var("SHAPESHIFT_DATA").unwrap_or_else(|_| "../shared/data".into());
    let mut files = vec![format!("{d}/cat-poses/cat-reference.obj")];
    files.extend((1..=9).map(|i| format!("{d}/cat-poses/cat-{i:02}.obj")));
    let set = import_files(&files, &ImportOptions::default()).expect("the cat poses");
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let prep = median(
        (0..5)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(Interpolator::new(&set, &cfg).unwrap());
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    let interp = Interpolator::new(&set, &cfg).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    // Pair 1 → 4 (its data stays in cache), then random pairs as a service sees them;
    // the minimum beside the median, as this machine's timings are noisy.
    for m in [InterpMethod::Mms, InterpMethod::Gradient] {
        for random in [false, true] {
            let mut times: Vec<f64> = pool.install(|| {
                (0..400)
                    .map(|k| {
                        let (from, to) = if random {
                            (k % 10, (k * 7 + 3) % 10)
                        } else {
                            (1, 4)
                        };
                        let t = Instant::now();
                        interp
                            .frame(from, to, (k % 10) as f64 / 10.0, m, &mut scratch, &mut out)
                            .unwrap();
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .collect()
            });
            let min = times.iter().copied().fold(f64::INFINITY, f64::min);
            let pairs = if random {
                "random pairs"
            } else {
                "pair 1 → 4"
            };
            println!(
                "{m:?}: one frame (interpolate + solve, 1 thread, {pairs}) median {:.3} ms, min {min:.3} ms",
                median(std::mem::take(&mut times))
            );
        }
    }
    let anim = median(
        (0..5)
            .map(|_| {
                let t = Instant::now();
                for f in 0..100 {
                    interp
                        .keyframe(
                            &[1, 4, 7, 2],
                            f as f64 / 99.0,
                            InterpMethod::Mms,
                            &mut scratch,
                            &mut out,
                        )
                        .unwrap();
                }
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    println!("cat 14,410 triangles: precompute {prep:.1} ms; 100-frame keyframe animation over 4 keys {anim:.1} ms");
}
