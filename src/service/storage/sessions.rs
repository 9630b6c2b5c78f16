//! The disk store under `--data-dir`: the source of truth for sessions.
//!
//! ```text
//! sessions/{id}/meta.json     status, options, stats, timings (atomic rewrites)
//! sessions/{id}/inputs/…      the uploaded files: pose-000.obj …, glTF buffers by URI
//! sessions/{id}/config.json   the pose configuration, once extracted
//! sessions/.incoming-{id}/    a session being accepted (renamed into place when whole)
//! ```
//! A session directory appears by one rename after its inputs and meta are synced, so
//! a crash leaves either a whole session or an `.incoming-` leftover, removed at a later
//! start if its writer is gone (its name carries host and pid: another replica's upload
//! in progress is left alone; see `process::left_behind`).
//!
//! With `--store-url` the same keys live in object storage ([`Objects`]) instead, and
//! `--data-dir` only caches the inputs the importer reads (jobs: `job_store`). Each object is written whole;
//! a session's `meta.json` is written after its inputs, so a session without one is a
//! half-accepted upload, never listed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::id::Id;
use super::objects::Objects;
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
    #[error("{key}: {message}")]
    Object { key: String, message: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A stored session's id and its meta (or why it cannot be read).
pub type StoredSession = (Id, Result<SessionMeta, StoreError>);

/// The session store: a local directory, or object storage with a local cache.
#[derive(Clone, Debug)]
pub struct Store {
    root: PathBuf,
    objects: Option<std::sync::Arc<Objects>>,
}

impl Store {
    /// Opens (creating) the local store and removes half-accepted sessions of a crash.
    pub fn open(root: &Path) -> Result<Store, StoreError> {
        Store::open_with(root, None)
    }

    /// Opens the store in `objects` (if given; `root` then only caches inputs) or in
    /// `root`.
    pub fn open_with(
        root: &Path,
        objects: Option<std::sync::Arc<Objects>>,
    ) -> Result<Store, StoreError> {
        if let Some(objects) = objects {
            std::fs::create_dir_all(root).map_err(io(root))?;
            return Ok(Store {
                root: root.to_path_buf(),
                objects: Some(objects),
            });
        }
        let sessions = root.join("sessions");
        std::fs::create_dir_all(&sessions).map_err(io(&sessions))?;
        remove_leftovers(&sessions, "inputs").map_err(io(&sessions))?;
        Ok(Store {
            root: root.to_path_buf(),
            objects: None,
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where the store is, for messages: the directory or the object store's URL.
    pub fn location(&self) -> String {
        match &self.objects {
            Some(o) => o.url().to_string(),
            None => self.root.display().to_string(),
        }
    }

    fn dir(&self, id: Id) -> PathBuf {
        self.root.join("sessions").join(id.to_string())
    }

    fn key(id: Id, file: &str) -> String {
        format!("sessions/{id}/{file}")
    }

    /// Local paths of the session's pose inputs, in order (from object storage they
    /// are fetched into the cache first, with the glTF buffers beside them).
    pub fn input_paths(&self, id: Id, meta: &SessionMeta) -> Result<Vec<PathBuf>, StoreError> {
        let Some(objects) = &self.objects else {
            let dir = self.dir(id).join("inputs");
            return Ok(meta.inputs.iter().map(|i| dir.join(&i.file)).collect());
        };
        let dir = self.root.join("cache").join(id.to_string()).join("inputs");
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let files = meta.inputs.iter().map(|i| &i.file).chain(&meta.buffers);
        for file in files {
            let local = dir.join(file);
            if local.exists() {
                continue;
            }
            let key = Store::key(id, &format!("inputs/{file}"));
            let bytes = objects.get(&key)?.ok_or_else(|| StoreError::Object {
                key: key.clone(),
                message: "missing from the object store".into(),
            })?;
            write_atomic(&local, &bytes)?;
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
        if let Some(objects) = &self.objects {
            let result = (|| {
                for (name, bytes) in files {
                    objects.put(&Store::key(id, &format!("inputs/{name}")), bytes)?;
                }
                objects.put(&Store::key(id, "extraction.json"), &to_json(claim))?;
                objects.put(&Store::key(id, "meta.json"), &to_json(meta))
            })();
            if result.is_err() {
                let _ = objects.delete_all(&format!("sessions/{id}"));
            }
            return result;
        }
        let sessions = self.root.join("sessions");
        let tmp = sessions.join(format!(".incoming-{id}{}", crate::process::writer_tag()));
        let inputs = tmp.join("inputs");
        let result = (|| {
            std::fs::create_dir_all(&inputs).map_err(io(&inputs))?;
            for (name, bytes) in files {
                write_atomic(&inputs.join(name), bytes)?;
            }
            write_json(&tmp.join("extraction.json"), claim)?;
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
        let bytes = match &self.objects {
            Some(o) => o.get(&Store::key(id, "meta.json")).ok().flatten(),
            None => std::fs::read(self.dir(id).join("meta.json")).ok(),
        };
        bytes.and_then(|b| serde_json::from_slice(&b).ok())
    }

    pub fn write_meta(&self, id: Id, meta: &SessionMeta) -> Result<(), StoreError> {
        match &self.objects {
            Some(o) => o.put(&Store::key(id, "meta.json"), &to_json(meta)),
            None => write_json(&self.dir(id).join("meta.json"), meta),
        }
    }

    pub fn write_config(&self, id: Id, bytes: &[u8]) -> Result<(), StoreError> {
        match &self.objects {
            Some(o) => o.put(&Store::key(id, "config.json"), bytes),
            None => Ok(write_atomic(&self.dir(id).join("config.json"), bytes)?),
        }
    }

    pub fn read_config(&self, id: Id) -> Result<Vec<u8>, StoreError> {
        if let Some(o) = &self.objects {
            let key = Store::key(id, "config.json");
            return o.get(&key)?.ok_or(StoreError::Object {
                key,
                message: "no pose configuration".into(),
            });
        }
        let p = self.dir(id).join("config.json");
        std::fs::read(&p).map_err(io(&p))
    }

    /// The record of the session's extraction claim, as a lease replicas race for.
    fn claim_place(&self, id: Id) -> super::lease::Place<'_> {
        match &self.objects {
            Some(o) => super::lease::Place::Object(o, Store::key(id, "extraction.json")),
            None => super::lease::Place::File(self.dir(id).join("extraction.json")),
        }
    }

    /// Takes the extraction over when `takeable` says the current claim may be (none,
    /// or unreadable, is passed as `None`): of two replicas racing, one wins.
    pub fn take_claim(
        &self,
        id: Id,
        claim: &ExtractionClaim,
        takeable: impl Fn(Option<&ExtractionClaim>) -> bool,
    ) -> bool {
        self.claim_place(id).take(&to_json(claim), |current| {
            takeable(serde_json::from_slice(current).ok().as_ref())
        })
    }

    /// Renews this process's claim; false if it is not this process's any more.
    pub fn renew_claim(&self, id: Id, claim: &ExtractionClaim) -> bool {
        self.claim_place(id).renew(&to_json(claim), |current| {
            serde_json::from_slice::<ExtractionClaim>(current)
                .is_ok_and(|c| (&c.host, c.pid) == (&claim.host, claim.pid))
        })
    }

    /// The ids of the stored sessions (without reading them).
    pub fn ids(&self) -> Result<Vec<Id>, StoreError> {
        ids_under(
            self.objects.as_deref(),
            "sessions",
            &self.root.join("sessions"),
        )
    }

    /// Every stored session: its meta, or why it cannot be read.
    pub fn list(&self) -> Result<Vec<StoredSession>, StoreError> {
        if let Some(o) = &self.objects {
            let mut out = Vec::new();
            for name in o.children("sessions")? {
                let Ok(id) = Id::parse(&name) else { continue };
                let key = Store::key(id, "meta.json");
                // No meta yet: an upload being accepted (or one a crash cut short).
                let Some(bytes) = o.get(&key)? else { continue };
                let meta = serde_json::from_slice(&bytes).map_err(|err| StoreError::Corrupt {
                    path: PathBuf::from(format!("{}/{key}", o.url())),
                    message: err.to_string(),
                });
                out.push((id, meta));
            }
            return Ok(out);
        }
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
        // meta.json first: without it the session does not exist for any replica, so a
        // removal cut short leaves no half a session that could be loaded.
        if let Some(o) = &self.objects {
            let _ = std::fs::remove_dir_all(self.root.join("cache").join(id.to_string()));
            o.delete(&format!("sessions/{id}/meta.json"))?;
            return o.delete_all(&format!("sessions/{id}"));
        }
        let d = self.dir(id);
        let meta = d.join("meta.json");
        match std::fs::remove_file(&meta) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(&meta)(e)),
        }
        // A write that began before the caller flagged the session deleted (its status,
        // its extraction claim) may land a file while the folder is being emptied: the
        // removal then finds it not empty and goes again (the fuzzer's DELETE right after
        // an upload met this as a 500).
        let mut tries = 0;
        loop {
            match std::fs::remove_dir_all(&d) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::DirectoryNotEmpty && tries < 50 => {
                    tries += 1;
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                Err(e) => return Err(io(&d)(e)),
            }
        }
    }

    /// Whether the store accepts writes (for `/readyz`).
    pub fn writable(&self) -> bool {
        if let Some(o) = &self.objects {
            let key = format!(".readyz-{}", std::process::id());
            return o.put(&key, b"ok").is_ok() && o.delete(&key).is_ok();
        }
        let p = self.root.join(".readyz");
        let ok = std::fs::write(&p, b"ok").is_ok();
        let _ = std::fs::remove_file(&p);
        ok
    }
}

/// The ids one level below `key` in `objects`, or in directory `dir` without them
/// (anything else there — temporaries, leftovers — is not an id and is skipped).
pub(super) fn ids_under(
    objects: Option<&Objects>,
    key: &str,
    dir: &Path,
) -> Result<Vec<Id>, StoreError> {
    let names = match objects {
        Some(o) => o.children(key)?,
        None => std::fs::read_dir(dir)
            .map_err(io(dir))?
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect(),
    };
    Ok(names.iter().filter_map(|n| Id::parse(n).ok()).collect())
}

/// Removes what interrupted writers left in `dir` (a store's `sessions/` or `jobs/`):
/// `.incoming-*` folders, and the temporary files of atomic writes in each entry's
/// folder and its `sub` folder — only where the writer is gone (another replica's may
/// be in progress; see `process::left_behind`).
pub(super) fn remove_leftovers(dir: &Path, sub: &str) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        if e.file_name().to_string_lossy().starts_with(".incoming-") {
            if crate::process::left_behind(&e.path()) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        } else if e.path().is_dir() {
            remove_temps(&e.path());
            remove_temps(&e.path().join(sub));
        }
    }
    Ok(())
}

/// Removes `.NAME.tmp~HOST~PID~SEQ` files (see `write_atomic`) their writer left in `dir`.
fn remove_temps(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with('.') && n.contains(".tmp") && crate::process::left_behind(&e.path()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn to_json<T: Serialize>(value: &T) -> Vec<u8> {
    serde_json::to_vec_pretty(value).expect("store records serialize")
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), StoreError> {
    Ok(write_atomic(path, &to_json(value))?)
}
