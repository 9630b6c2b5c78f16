//! The layout of a session in the store (the source of truth for sessions):
//!
//! ```text
//! sessions/{id}/meta.json        status, options, stats, timings (whole rewrites)
//! sessions/{id}/inputs/…         the uploaded files: pose-000.obj …, glTF buffers by URI
//! sessions/{id}/extraction.json  the claim on its extraction (a lease)
//! sessions/{id}/config.json      the pose configuration, once extracted
//! ```
//! A new session is written as one group ([`Backend::put_all`]): in a directory its
//! folder appears by one rename; in object storage `meta.json` comes last, so a session
//! without one is a half-accepted upload, never listed. From object storage the inputs
//! the importer reads are fetched into `--data-dir`'s `cache/`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::super::id::Id;
use super::{ids_in, leftovers, to_json, Backend, Lease, StoreError};
use crate::mesh::export::AtomicFile;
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

impl Status {
    pub const ALL: [Status; 4] = [
        Status::Queued,
        Status::Extracting,
        Status::Ready,
        Status::Failed,
    ];

    /// The name clients and metrics see (as serialized).
    pub fn name(self) -> &'static str {
        match self {
            Status::Queued => "queued",
            Status::Extracting => "extracting",
            Status::Ready => "ready",
            Status::Failed => "failed",
        }
    }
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
    /// What the upload holds that a client may not have meant (a pose repeating another).
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// Who runs (or queued) a session's extraction, renewed while it does: replicas on one
/// store leave a session with a fresh claim to its owner and take over a stale one.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExtractionClaim {
    pub host: String,
    pub pid: u32,
    pub at_ms: u64,
}

/// A stored session's id and its meta (or why it cannot be read).
pub type StoredSession = (Id, Result<SessionMeta, StoreError>);

/// The sessions of a store.
#[derive(Clone, Debug)]
pub struct SessionStore {
    backend: Arc<dyn Backend>,
    /// Local copies of inputs from object storage.
    cache: PathBuf,
}

fn key(id: Id, file: &str) -> String {
    format!("sessions/{id}/{file}")
}

impl SessionStore {
    /// The sessions in `backend`, caching inputs under `cache` when the backend is not a
    /// directory; removes half-accepted sessions of a crash.
    pub fn open(backend: Arc<dyn Backend>, cache: PathBuf) -> Result<SessionStore, StoreError> {
        if let Some(dir) = backend.local_path("sessions") {
            std::fs::create_dir_all(&dir).map_err(|source| StoreError::Io {
                path: dir.clone(),
                source,
            })?;
            leftovers::remove(&dir, &["inputs"]).map_err(|source| StoreError::Io {
                path: dir.clone(),
                source,
            })?;
        }
        Ok(SessionStore { backend, cache })
    }

    /// Where the store is, for messages: the directory or the object store's URL.
    pub fn location(&self) -> String {
        self.backend.location()
    }

    /// Local paths of the session's pose inputs, in order (from object storage they
    /// are fetched into the cache first, with the glTF buffers beside them).
    pub fn input_paths(&self, id: Id, meta: &SessionMeta) -> Result<Vec<PathBuf>, StoreError> {
        let input = |file: &str| key(id, &format!("inputs/{file}"));
        if self.backend.local_path("").is_some() {
            return Ok(meta
                .inputs
                .iter()
                .filter_map(|i| self.backend.local_path(&input(&i.file)))
                .collect());
        }
        let dir = self.cache.join(id.to_string()).join("inputs");
        std::fs::create_dir_all(&dir).map_err(|source| StoreError::Io {
            path: dir.clone(),
            source,
        })?;
        for file in meta.inputs.iter().map(|i| &i.file).chain(&meta.buffers) {
            let local = dir.join(file);
            if local.exists() {
                continue;
            }
            let mut f = AtomicFile::create(&local)?;
            if !self.backend.get_into(&input(file), &mut f)? {
                return Err(StoreError::Missing {
                    location: format!("{}/{}", self.location(), input(file)),
                });
            }
            f.commit()?;
        }
        Ok(meta.inputs.iter().map(|i| dir.join(&i.file)).collect())
    }

    /// Writes a new session whole: `files` (name under `inputs/`, bytes), the claim on
    /// its extraction, and its meta.
    pub fn create(
        &self,
        id: Id,
        files: &[(String, &[u8])],
        claim: &ExtractionClaim,
        meta: &SessionMeta,
    ) -> Result<(), StoreError> {
        let (claim, meta) = (to_json(claim), to_json(meta));
        let mut group: Vec<(String, &[u8])> = files
            .iter()
            .map(|(name, bytes)| (format!("inputs/{name}"), *bytes))
            .collect();
        group.push(("extraction.json".into(), &claim));
        group.push(("meta.json".into(), &meta));
        self.backend.put_all(&format!("sessions/{id}"), &group)
    }

    /// The stored meta of one session, `None` if there is no such session (or it
    /// cannot be read).
    pub fn read_meta(&self, id: Id) -> Option<SessionMeta> {
        let bytes = self.backend.get(&key(id, "meta.json")).ok().flatten()?;
        serde_json::from_slice(&bytes).ok()
    }

    pub fn write_meta(&self, id: Id, meta: &SessionMeta) -> Result<(), StoreError> {
        self.backend.put(&key(id, "meta.json"), &to_json(meta))
    }

    pub fn write_config(&self, id: Id, bytes: &[u8]) -> Result<(), StoreError> {
        self.backend.put(&key(id, "config.json"), bytes)
    }

    pub fn read_config(&self, id: Id) -> Result<Vec<u8>, StoreError> {
        let k = key(id, "config.json");
        self.backend.get(&k)?.ok_or_else(|| StoreError::Missing {
            location: format!("{}/{k}", self.location()),
        })
    }

    /// The session's extraction claim, as a lease replicas race for.
    fn claim(&self, id: Id) -> Lease<'_> {
        Lease::new(&*self.backend, key(id, "extraction.json"))
    }

    /// Takes the extraction over when `takeable` says the current claim may be (none,
    /// or unreadable, is passed as `None`): of two replicas racing, one wins.
    pub fn take_claim(
        &self,
        id: Id,
        claim: &ExtractionClaim,
        takeable: impl Fn(Option<&ExtractionClaim>) -> bool,
    ) -> bool {
        self.claim(id).take(&to_json(claim), |current| {
            takeable(serde_json::from_slice(current).ok().as_ref())
        })
    }

    /// Renews this process's claim; false if it is not this process's any more.
    pub fn renew_claim(&self, id: Id, claim: &ExtractionClaim) -> bool {
        self.claim(id).renew(&to_json(claim), |current| {
            serde_json::from_slice::<ExtractionClaim>(current)
                .is_ok_and(|c| (&c.host, c.pid) == (&claim.host, claim.pid))
        })
    }

    /// The ids of the stored sessions (without reading them).
    pub fn ids(&self) -> Result<Vec<Id>, StoreError> {
        Ok(ids_in(self.backend.children("sessions")?))
    }

    /// Every stored session with a meta: the meta, or why it cannot be read. (One
    /// without is being accepted or removed.)
    pub fn list(&self) -> Result<Vec<StoredSession>, StoreError> {
        let mut out = Vec::new();
        for id in self.ids()? {
            let k = key(id, "meta.json");
            let Some(bytes) = self.backend.get(&k)? else {
                continue;
            };
            let meta = serde_json::from_slice(&bytes).map_err(|err| StoreError::Corrupt {
                location: format!("{}/{k}", self.location()),
                message: err.to_string(),
            });
            out.push((id, meta));
        }
        Ok(out)
    }

    /// Removes the session from the store (and its cached inputs).
    pub fn delete(&self, id: Id) -> Result<(), StoreError> {
        let _ = std::fs::remove_dir_all(self.cache.join(id.to_string()));
        // meta.json first: without it the session does not exist for any replica, so a
        // removal cut short leaves no half a session that could be loaded.
        self.backend.delete(&key(id, "meta.json"))?;
        self.backend.delete_all(&format!("sessions/{id}"))
    }

    /// Whether the store accepts writes (for `/readyz`).
    pub fn writable(&self) -> bool {
        self.backend.writable()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_names_are_their_serialized_form() {
        for st in Status::ALL {
            assert_eq!(serde_json::to_value(st).unwrap(), st.name());
        }
    }
}
