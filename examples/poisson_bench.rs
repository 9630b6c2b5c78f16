//! Factor and solve times of the cat's Poisson system: `cargo run --release --example poisson_bench`.
use shapeshift::interp::{pose_gradients, PoissonSystem};
use shapeshift::mesh::import::{import_files, ImportOptions};
fn main() {
    let d = std::env::var("SHAPESHIFT_DATA").unwrap_or_else(|_| "../shared/data".into());
    let files = [
        format!("{d}/cat-poses/cat-reference.obj"),
        format!("{d}/cat-poses/cat-01.obj"),
    ];
    let set = import_files(&files, &ImportOptions::default()).expect("the cat poses");
    let mut factor: Vec<f64> = (0..20)
        .map(|_| {
            let t = std::time::Instant::now();
            std::hint::black_box(PoissonSystem::new(set.topology(), set.pose(0), &[]).unwrap());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    factor.sort_by(f64::total_cmp);
    let sys = PoissonSystem::new(set.topology(), set.pose(0), &[]).unwrap();
    let g = pose_gradients(set.topology(), set.pose(0), set.pose(1));
    let pinned: Vec<_> = sys
        .pins()
        .iter()
        .map(|&p| set.pose(1)[p as usize])
        .collect();
    let mut scratch = sys.scratch();
    let mut out = Vec::new();
    let mut solve: Vec<f64> = (0..200)
        .map(|_| {
            let t = std::time::Instant::now();
            sys.solve(
                |t| g[t],
                &pinned,
                |v| set.pose(1)[v as usize],
                &mut scratch,
                &mut out,
            );
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    solve.sort_by(f64::total_cmp);
    let err = out
        .iter()
        .zip(set.pose(1))
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    println!("cat Poisson ({} vertices): factor median {:.2} ms; right-hand side + 3-column solve median {:.3} ms; max error vs pose {:.1e}", set.topology().vertex_count(), factor[10], solve[100], err);
}
