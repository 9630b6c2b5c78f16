//! The shared cat, for the examples that measure on it (`#[path]`-included: a folder
//! under examples/ is not an example of its own).

use std::path::{Path, PathBuf};

/// `given`, else `../shared/data` beside the project.
pub fn data_dir(given: Option<String>) -> PathBuf {
    given
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

/// The cat's reference pose and its nine poses, in that order.
pub fn cat_files(data: &Path) -> Vec<PathBuf> {
    let cat = data.join("cat-poses");
    let mut files = vec![cat.join("cat-reference.obj")];
    files.extend((1..=9).map(|i| cat.join(format!("cat-{i:02}.obj"))));
    files
}

/// The cat subdivided `k` times (×4ᵏ triangles) and a configuration whose every fine
/// triangle is labelled as the coarse triangle it was split from (children are
/// consecutive): frame profiles at scale without extracting the fine mesh.
#[allow(dead_code)] // not every example that includes this file measures at scale
pub fn subdivided_with_coarse_parts(
    data: &Path,
    k: usize,
) -> (
    shapeshift::mesh::PoseSet,
    shapeshift::mms::PoseConfiguration,
) {
    use shapeshift::mesh::import::{import_files, ImportOptions};
    use shapeshift::mms::{extract, ExtractParams};
    let coarse = import_files(&cat_files(data), &ImportOptions::default()).expect("the cat poses");
    let set = shapeshift::mesh::subdivide(&coarse, k).expect("subdivision");
    let mut cfg = extract(&coarse, &ExtractParams::default(), &|_, _| {}).expect("extraction");
    let split = 1usize << (2 * k);
    cfg.labels = (0..cfg.labels.len() * split)
        .map(|f| cfg.labels[f / split])
        .collect();
    cfg.triangles = set.topology().triangles().len();
    cfg.vertices = set.topology().vertex_count();
    (set, cfg)
}
