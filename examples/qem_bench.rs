//! Times the multi-pose QEM hierarchy of the cat (10 poses): `cargo run --release --example qem_bench`.
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{level_targets, simplify};
fn main() {
    let d = std::env::var("SHAPESHIFT_DATA").unwrap_or_else(|_| "../shared/data".into());
    let mut files = vec![format!("{d}/cat-poses/cat-reference.obj")];
    files.extend((1..=9).map(|i| format!("{d}/cat-poses/cat-{i:02}.obj")));
    let set = import_files(&files, &ImportOptions::default()).expect("the cat poses");
    let targets = level_targets(set.topology().triangles().len(), 5, 3000);
    let mut times: Vec<f64> = (0..15)
        .map(|_| {
            let t0 = std::time::Instant::now();
            let h = simplify(
                set.topology(),
                set.poses(),
                &targets,
                &shapeshift::mms::Stop::never(),
            )
            .expect("never stopped");
            std::hint::black_box(&h);
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    println!(
        "multi-pose QEM, cat 10 poses, levels {targets:?}: median {:.1} ms, min {:.1} ms",
        times[7], times[0]
    );
}
