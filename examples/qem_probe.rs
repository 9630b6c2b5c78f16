use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{level_targets, simplify};
fn main() {
    let d = "../shared/data/cat-poses";
    let mut files = vec![format!("{d}/cat-reference.obj")];
    files.extend((1..=9).map(|i| format!("{d}/cat-{i:02}.obj")));
    let set = import_files(&files, &ImportOptions::default()).unwrap();
    let targets = level_targets(set.topology().triangles().len(), 5, 3000);
    for _ in 0..3 {
        let t0 = std::time::Instant::now();
        let h = simplify(set.topology(), set.poses(), &targets);
        println!(
            "{:.1} ms levels {:?}",
            t0.elapsed().as_secs_f64() * 1e3,
            h.levels
                .iter()
                .map(|l| l.triangles.len())
                .collect::<Vec<_>>()
        );
    }
}
