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
