//! Writing frames: glb (one frame, an animation, a component colouring, a rig) and
//! OBJ, always in the uploaded vertex order and count; files are written atomically.

mod frames;
mod glb_writer;
mod normals;
mod obj_round_trip;
mod rig_round_trip;
mod round_trip;
mod skinned;
mod tangents;

use std::io::Write;
use std::path::{Path, PathBuf};

pub use frames::{
    glb_animation, glb_frame, glb_labels, glb_triangle_colors, label_color, obj_frame,
};
pub(crate) use glb_writer::{GlbBuilder, ARRAY_BUFFER};
pub use normals::vertex_normals;
pub use round_trip::{Output, WeldedRig};
pub use skinned::{glb_skinned, Correctives, Rig, RigJoint, RigKey};
pub(crate) use tangents::tangents;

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
    let mut w = AtomicFile::create(path)?;
    w.write_all(bytes).map_err(|e| w.error(e))?;
    w.commit()
}

/// A file written as a stream and published whole: a temporary file beside `path`
/// until [`AtomicFile::commit`] (fsync, rename); dropped uncommitted, it is removed.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<AtomicFile, WriteError> {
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
        let file = std::fs::File::create_new(&tmp).map_err(|source| WriteError {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::with_capacity(1 << 16, file)),
        })
    }

    /// The error of writing this file.
    pub fn error(&self, source: std::io::Error) -> WriteError {
        WriteError {
            path: self.path.clone(),
            source,
        }
    }

    /// Syncs and renames the file into place.
    pub fn commit(mut self) -> Result<(), WriteError> {
        let file = self.file.take().expect("committed once");
        let done = (|| {
            let f = file.into_inner().map_err(|e| e.into_error())?;
            f.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        if let Err(e) = done {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(self.error(e));
        }
        // The rename itself is durable once the directory is synced (best effort: not
        // every filesystem lets a directory be opened for sync).
        if let Some(d) = self.path.parent().and_then(|d| std::fs::File::open(d).ok()) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.file.as_mut().expect("not committed").write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.as_mut().expect("not committed").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
