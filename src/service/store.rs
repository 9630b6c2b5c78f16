//! The disk store under `--data-dir`: the source of truth for sessions.
//!
//! ```text
//! sessions/{id}/meta.json     status, options, stats, timings (atomic rewrites)
//! sessions/{id}/inputs/…      the uploaded files: pose-000.obj …, glTF buffers by URI
//! sessions/{id}/config.json   the pose configuration, once extracted
//! sessions/.incoming-{id}/    a session being accepted (renamed into place when whole)
//! ```
//! A session directory appears by one rename after its inputs and meta are synced, so
//! a crash leaves either a whole session or an `.incoming-` leftover, removed at start.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::id::Id;
use crate::mesh::export::write_atomic;
use crate::mesh::import::ImportOptions;
use crate::mms::ExtractParams;

/// Where a session is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Queued,
    Extracting,
    Ready,
    Failed,
}

/// Counts of a session's inputs.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SessionStats {
    pub poses: usize,
    /// Welded vertices and triangles (the ones extraction works on).
    pub vertices: usize,
    pub triangles: usize,
    /// Vertices of the uploaded layout (the frames' vertex count).
    pub uploaded_vertices: usize,
    pub components: Option<usize>,
}

/// One stored input file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StoredInput {
    /// File name under `inputs/` (chosen by the server).
    pub file: String,
    /// The client's file name (for messages only; never used as a path).
    pub name: String,
}

/// Everything persisted about a session but its files and configuration.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SessionMeta {
    pub status: Status,
    pub error: Option<String>,
    pub created_ms: u64,
    pub last_used_ms: u64,
    pub inputs: Vec<StoredInput>,
    /// External glTF buffers, stored under their URI (a checked plain file name).
    pub buffers: Vec<String>,
    pub import: ImportOptions,
    pub extract: ExtractParams,
    pub stats: SessionStats,
    pub timings_ms: BTreeMap<String, f64>,
    /// Times extraction was re-queued after a restart.
    #[serde(default)]
    pub requeued: u32,
}

/// A store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] crate::mesh::export::WriteError),
    #[error("{path}: corrupt: {message}")]
    Corrupt { path: PathBuf, message: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A stored session's id and its meta (or why it cannot be read).
pub type StoredSession = (Id, Result<SessionMeta, StoreError>);

/// The local-directory store.
#[derive(Clone, Debug)]
pub struct Store {
    root: PathBuf,
}

impl Store {
    /// Opens (creating) the store and removes half-accepted sessions of a crash.
    pub fn open(root: &Path) -> Result<Store, StoreError> {
        let sessions = root.join("sessions");
        std::fs::create_dir_all(&sessions).map_err(io(&sessions))?;
        for e in std::fs::read_dir(&sessions).map_err(io(&sessions))? {
            let e = e.map_err(io(&sessions))?;
            if e.file_name().to_string_lossy().starts_with(".incoming-") {
                let _ = std::fs::remove_dir_all(e.path());
            } else if e.path().is_dir() {
                // Temporary files of atomic writes a crash interrupted.
                remove_temps(&e.path());
                remove_temps(&e.path().join("inputs"));
            }
        }
        Ok(Store {
            root: root.to_path_buf(),
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    fn dir(&self, id: Id) -> PathBuf {
        self.root.join("sessions").join(id.to_string())
    }

    /// Paths of the session's pose inputs, in order.
    pub fn input_paths(&self, id: Id, meta: &SessionMeta) -> Vec<PathBuf> {
        let dir = self.dir(id).join("inputs");
        meta.inputs.iter().map(|i| dir.join(&i.file)).collect()
    }

    /// Writes a new session whole: `files` (name under `inputs/`, bytes) and its meta.
    pub fn create(
        &self,
        id: Id,
        files: &[(String, &[u8])],
        meta: &SessionMeta,
    ) -> Result<(), StoreError> {
        let sessions = self.root.join("sessions");
        let tmp = sessions.join(format!(".incoming-{id}"));
        let inputs = tmp.join("inputs");
        let result = (|| {
            std::fs::create_dir_all(&inputs).map_err(io(&inputs))?;
            for (name, bytes) in files {
                write_atomic(&inputs.join(name), bytes)?;
            }
            write_json(&tmp.join("meta.json"), meta)?;
            let dest = self.dir(id);
            std::fs::rename(&tmp, &dest).map_err(io(&dest))?;
            if let Ok(d) = std::fs::File::open(&sessions) {
                let _ = d.sync_all();
            }
            Ok(())
        })();
        if result.is_err() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
        result
    }

    /// The stored meta of one session, `None` if there is no such session.
    pub fn read_meta(&self, id: Id) -> Option<SessionMeta> {
        let p = self.dir(id).join("meta.json");
        std::fs::read(&p)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
    }

    pub fn write_meta(&self, id: Id, meta: &SessionMeta) -> Result<(), StoreError> {
        write_json(&self.dir(id).join("meta.json"), meta)
    }

    pub fn write_config(&self, id: Id, bytes: &[u8]) -> Result<(), StoreError> {
        Ok(write_atomic(&self.dir(id).join("config.json"), bytes)?)
    }

    pub fn read_config(&self, id: Id) -> Result<Vec<u8>, StoreError> {
        let p = self.dir(id).join("config.json");
        std::fs::read(&p).map_err(io(&p))
    }

    /// Every stored session: its meta, or why it cannot be read.
    pub fn list(&self) -> Result<Vec<StoredSession>, StoreError> {
        let sessions = self.root.join("sessions");
        let mut out = Vec::new();
        for e in std::fs::read_dir(&sessions).map_err(io(&sessions))? {
            let e = e.map_err(io(&sessions))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let Ok(id) = Id::parse(&name) else { continue };
            let p = e.path().join("meta.json");
            let meta = std::fs::read(&p).map_err(io(&p)).and_then(|b| {
                serde_json::from_slice(&b).map_err(|err| StoreError::Corrupt {
                    path: p.clone(),
                    message: err.to_string(),
                })
            });
            out.push((id, meta));
        }
        out.sort_by_key(|(id, _)| *id);
        Ok(out)
    }

    /// Removes the session from disk.
    pub fn delete(&self, id: Id) -> Result<(), StoreError> {
        let d = self.dir(id);
        match std::fs::remove_dir_all(&d) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(io(&d)(e)),
        }
    }

    /// Whether the store accepts writes (for `/readyz`).
    pub fn writable(&self) -> bool {
        let p = self.root.join(".readyz");
        let ok = std::fs::write(&p, b"ok").is_ok();
        let _ = std::fs::remove_file(&p);
        ok
    }
}

/// Removes `.NAME.tmpPID-SEQ` files (see `write_atomic`) from `dir`.
fn remove_temps(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with('.') && n.contains(".tmp") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), StoreError> {
    let bytes = serde_json::to_vec_pretty(value).expect("store records serialize");
    Ok(write_atomic(path, &bytes)?)
}
