//! Where sessions and jobs live. A [`Backend`] holds keyed records — a directory
//! ([`Dir`]: the data dir, a volume replicas share, a `file://` URL) or object storage
//! ([`Objects`]: S3 and compatible) — and the layouts over it say which keys a session
//! ([`SessionStore`]) or a job ([`JobStore`]) has. Replicas race only for leases
//! ([`Lease`]): a conditional write settles each race, whatever the backend.
//!
//! Every record is written whole: a reader sees an old or a new version, never a part.
//! A group of records that must appear together (a new session's inputs and meta, a
//! job's spec and state) is written by [`Backend::put_all`], which a crash leaves
//! either whole or absent (plus a leftover [`leftovers::remove`] clears at a later start).

mod dir;
mod jobs;
mod lease;
pub mod leftovers;
mod objects;
mod sessions;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use dir::Dir;
pub use jobs::JobStore;
pub use lease::Lease;
pub use objects::Objects;
pub use sessions::{ExtractionClaim, SessionMeta, SessionStats, SessionStore, Status, StoredInput};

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
    #[error("{location}: corrupt: {message}")]
    Corrupt { location: String, message: String },
    #[error("{location}: missing")]
    Missing { location: String },
    #[error("{key}: {message}")]
    Object { key: String, message: String },
}

/// The version of a record a conditional write ([`Backend::put_if`]) is made against.
#[derive(Clone, Debug)]
pub enum Version {
    /// A directory's: the bytes that were read (the record is replaced only if it still
    /// holds them).
    Contents(Vec<u8>),
    /// Object storage's: the ETag or version the store gave.
    Tag(object_store::UpdateVersion),
}

/// Keyed records (`sessions/{id}/meta.json`, …). Calls are synchronous: the service
/// makes them from blocking threads.
pub trait Backend: Send + Sync + std::fmt::Debug {
    /// Where the store is, for messages: a directory or a URL.
    fn location(&self) -> String;

    /// The file that holds `key` when the store is a directory (readers use it in
    /// place); `None` for object storage, whose records are fetched into a cache.
    fn local_path(&self, key: &str) -> Option<PathBuf>;

    /// The record, `None` if there is none.
    fn get(&self, key: &str) -> Result<Option<Vec<u8>>, StoreError>;

    /// Streams the record into `out`; false if there is none.
    fn get_into(&self, key: &str, out: &mut (dyn Write + Send)) -> Result<bool, StoreError>;

    /// The record with the version a conditional write names.
    fn get_versioned(&self, key: &str) -> Result<Option<(Vec<u8>, Version)>, StoreError>;

    fn exists(&self, key: &str) -> Result<bool, StoreError>;

    /// Names one level below `prefix` (`sessions` → the session folders).
    fn children(&self, prefix: &str) -> Result<Vec<String>, StoreError>;

    /// Writes the record whole, replacing it.
    fn put(&self, key: &str, bytes: &[u8]) -> Result<(), StoreError>;

    /// Writes the record from a local file, streamed (object storage: in parts).
    fn put_file(&self, key: &str, file: &Path) -> Result<(), StoreError>;

    /// Writes the record only if there is none: false if one exists.
    fn put_new(&self, key: &str, bytes: &[u8]) -> Result<bool, StoreError>;

    /// Replaces the record only if it is still at `version`: false if another writer
    /// changed or removed it since. Of two writers racing from one version, one wins.
    fn put_if(&self, key: &str, bytes: &[u8], version: &Version) -> Result<bool, StoreError>;

    /// Writes `files` (names under `prefix`) so that they appear together; the last one
    /// is the record that makes the group exist for readers of object storage.
    fn put_all(&self, prefix: &str, files: &[(String, &[u8])]) -> Result<(), StoreError>;

    /// Removes the record (none is fine).
    fn delete(&self, key: &str) -> Result<(), StoreError>;

    /// Removes every record under `prefix`.
    fn delete_all(&self, prefix: &str) -> Result<(), StoreError>;

    /// Whether the store accepts writes (for `/readyz`).
    fn writable(&self) -> bool {
        let key = format!(".readyz{}", crate::process::writer_tag());
        self.put(&key, b"ok").is_ok() && self.delete(&key).is_ok()
    }
}

/// The store `--store-url` names (`s3://bucket/prefix`, `file:///dir`), or the data dir
/// `root` without one. A `file://` store is a directory: the filesystem's own rename
/// and exclusive create settle lease races (the `object_store` crate's local backend
/// has no conditional replace).
pub fn open(root: &Path, url: Option<&str>) -> Result<Arc<dyn Backend>, StoreError> {
    let Some(url) = url else {
        return Ok(Arc::new(Dir::open(root)?));
    };
    let parsed = url::Url::parse(url).map_err(|e| StoreError::Object {
        key: url.to_string(),
        message: format!("not a URL: {e}"),
    })?;
    if parsed.scheme() == "file" {
        let dir = parsed.to_file_path().map_err(|()| StoreError::Object {
            key: url.to_string(),
            message: "not a local path".into(),
        })?;
        return Ok(Arc::new(Dir::open(&dir)?));
    }
    Ok(Arc::new(Objects::open(url)?))
}

/// The ids among `names` (anything else — temporaries, leftovers — is skipped).
fn ids_in(names: Vec<String>) -> Vec<super::id::Id> {
    names
        .iter()
        .filter_map(|n| super::id::Id::parse(n).ok())
        .collect()
}

fn to_json<T: serde::Serialize>(value: &T) -> Vec<u8> {
    serde_json::to_vec_pretty(value).expect("store records serialize")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both kinds of backend, over fresh storage.
    pub(super) fn backends(tmp: &Path) -> Vec<Arc<dyn Backend>> {
        vec![
            Arc::new(Dir::open(&tmp.join("dir")).unwrap()),
            Arc::new(Objects::open("memory://").unwrap()),
        ]
    }

    #[test]
    fn records_round_trip_create_once_list_and_delete() {
        let tmp = tempfile::tempdir().unwrap();
        for b in backends(tmp.path()) {
            let at = b.location();
            assert_eq!(b.get("sessions/a/meta.json").unwrap(), None, "{at}");
            b.put("sessions/a/meta.json", b"one").unwrap();
            b.put("sessions/a/inputs/pose-000.obj", b"v 0 0 0").unwrap();
            b.put("sessions/b/meta.json", b"two").unwrap();
            b.put("sessions/a/meta.json", b"uno").unwrap();
            assert_eq!(b.get("sessions/a/meta.json").unwrap().unwrap(), b"uno");
            assert!(b.exists("sessions/a/inputs/pose-000.obj").unwrap());
            assert!(!b.exists("sessions/c/meta.json").unwrap());
            assert!(b.put_new("lease", b"x").unwrap());
            assert!(!b.put_new("lease", b"y").unwrap());
            assert_eq!(b.get("lease").unwrap().unwrap(), b"x");
            assert_eq!(b.children("sessions").unwrap(), ["a", "b"], "{at}");
            assert!(b.children("nothing").unwrap().is_empty());
            let mut out = Vec::new();
            assert!(b.get_into("sessions/b/meta.json", &mut out).unwrap());
            assert_eq!(out, b"two");
            assert!(!b.get_into("sessions/c/meta.json", &mut out).unwrap());
            b.delete_all("sessions/a").unwrap();
            assert_eq!(b.children("sessions").unwrap(), ["b"], "{at}");
            assert_eq!(b.get("sessions/a/inputs/pose-000.obj").unwrap(), None);
            b.delete("lease").unwrap();
            b.delete("lease").unwrap();
            assert!(b.writable());
            // Usable from inside a runtime too (the service calls it from handlers).
            let rt = tokio::runtime::Runtime::new().unwrap();
            rt.block_on(async {
                assert_eq!(b.get("sessions/b/meta.json").unwrap().unwrap(), b"two")
            });
        }
    }

    #[test]
    fn a_conditional_put_fails_once_the_record_changed() {
        let tmp = tempfile::tempdir().unwrap();
        for b in backends(tmp.path()) {
            assert!(b.put_new("jobs/a/lease", b"one").unwrap());
            let (bytes, v1) = b.get_versioned("jobs/a/lease").unwrap().unwrap();
            assert_eq!(bytes, b"one");
            assert!(b.put_if("jobs/a/lease", b"two", &v1).unwrap());
            // A second writer holding the first version loses.
            assert!(
                !b.put_if("jobs/a/lease", b"three", &v1).unwrap(),
                "{}",
                b.location()
            );
            assert_eq!(b.get("jobs/a/lease").unwrap().unwrap(), b"two");
            let (_, v2) = b.get_versioned("jobs/a/lease").unwrap().unwrap();
            b.delete("jobs/a/lease").unwrap();
            assert!(!b.put_if("jobs/a/lease", b"four", &v2).unwrap());
            assert_eq!(b.get_versioned("jobs/a/lease").unwrap().map(|v| v.0), None);
        }
    }

    #[test]
    fn a_group_appears_whole() {
        let tmp = tempfile::tempdir().unwrap();
        for b in backends(tmp.path()) {
            let files = [
                ("inputs/pose-000.obj".to_string(), &b"v"[..]),
                ("meta.json".to_string(), &b"{}"[..]),
            ];
            b.put_all("sessions/x", &files).unwrap();
            assert_eq!(b.children("sessions").unwrap(), ["x"], "{}", b.location());
            assert_eq!(
                b.get("sessions/x/inputs/pose-000.obj").unwrap().unwrap(),
                b"v"
            );
            assert_eq!(b.get("sessions/x/meta.json").unwrap().unwrap(), b"{}");
        }
    }

    #[test]
    fn a_file_url_opens_a_directory() {
        let tmp = tempfile::tempdir().unwrap();
        let url = format!("file://{}", tmp.path().display());
        let b = open(Path::new("unused"), Some(&url)).unwrap();
        assert_eq!(
            b.local_path("sessions/a"),
            Some(tmp.path().join("sessions/a"))
        );
        assert!(open(Path::new("unused"), Some("nope://x")).is_err());
        assert!(open(Path::new("unused"), Some("not a url")).is_err());
    }
}
