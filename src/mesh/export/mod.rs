//! Writing frames: glb (one frame, an animation, a component colouring, a rig) and
//! OBJ, always in the uploaded vertex order and count; files are written atomically.

mod frames;
mod glb_writer;
mod normals;
mod skinned;

use std::io::Write;
use std::path::{Path, PathBuf};

pub use frames::{glb_animation, glb_frame, glb_labels, label_color, obj_frame};
pub use normals::vertex_normals;
pub use skinned::{glb_skinned, Rig, RigJoint, RigKey};

/// A file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write: {source}")]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory,
/// fsync, rename. A reader never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Unique per host, process and call: concurrent writers of one path never share a
    // temp, also replicas on one volume (in containers, every one is pid 1); the tag
    // tells a dead writer's leftover from a live one's (`process::left_behind`).
    static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let seq = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp{}~{seq}", crate::process::writer_tag()));
    let result = (|| {
        let mut f = std::fs::File::create_new(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable once the directory is synced (best effort:
        // not every filesystem lets a directory be opened for sync).
        if let Ok(d) = std::fs::File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}
