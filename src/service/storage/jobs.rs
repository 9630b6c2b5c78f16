//! The layout of a job in the store (a directory, or object storage beside the
//! sessions, under `jobs/`):
//!
//! ```text
//! jobs/{id}/job.json       the accepted spec (written once)
//! jobs/{id}/state.json     status, progress, outputs (whole rewrites; written last at
//!                          submission, so a job without it is not one yet)
//! jobs/{id}/lease          the runner's lease: {"owner", "expires_ms"}
//! jobs/{id}/outputs/NAME   an animation or rig request's output
//! jobs/{id}/parts/NAME.A-B frames A..B of a frames request's output (see jobs::chunks)
//! jobs/{id}/leases/K-A     the lease of the chunk of request K from frame A
//! jobs/{id}/result.tar     manifest + outputs, once done
//! ```
//!
//! The leases are the one place replicas race ([`Lease`]). Outputs and the result are
//! written as local files first (in place in a directory, in `cache/jobs/` for object
//! storage, then uploaded in parts).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::super::id::Id;
use super::{ids_in, leftovers, Backend, Lease, StoreError};
use crate::mesh::export::AtomicFile;

#[derive(Debug)]
pub struct JobStore {
    backend: Arc<dyn Backend>,
    /// Local copies of outputs and results (object storage).
    cache: PathBuf,
}

fn key(id: Id, name: &str) -> String {
    format!("jobs/{id}/{name}")
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl JobStore {
    /// The jobs in `backend`, with local copies under `cache` when it is not a directory.
    pub fn open(backend: Arc<dyn Backend>, cache: PathBuf) -> Result<JobStore, StoreError> {
        let store = JobStore { backend, cache };
        let dir = store.local();
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        Ok(store)
    }

    /// The local folder: the jobs themselves, or the cache of an object store's.
    fn local(&self) -> PathBuf {
        self.backend
            .local_path("jobs")
            .unwrap_or_else(|| self.cache.clone())
    }

    /// Where messages say the jobs are.
    pub fn location(&self) -> String {
        format!("{}/jobs", self.backend.location().trim_end_matches('/'))
    }

    /// The local file of one of the job's files.
    fn path(&self, id: Id, name: &str) -> PathBuf {
        self.backend
            .local_path(&key(id, name))
            .unwrap_or_else(|| self.cache.join(id.to_string()).join(name))
    }

    /// Whether the files are the store itself (a directory) rather than copies.
    fn in_place(&self) -> bool {
        self.backend.local_path("").is_some()
    }

    /// Removes what interrupted writers left: a directory's `.incoming-*` submissions
    /// and the temporary files of atomic writes in a job's folder, its `outputs/` or
    /// the object-store cache — only where the writer is gone (another replica's may be
    /// in progress).
    pub fn clean_leftovers(&self) {
        let _ = leftovers::remove(&self.local(), &["outputs", "parts"]);
    }

    /// The ids of the stored jobs (complete or not: [`JobStore::read`] tells).
    pub fn ids(&self) -> Result<Vec<Id>, StoreError> {
        Ok(ids_in(self.backend.children("jobs")?))
    }

    /// One of the job's files; `None` if absent or unreadable.
    pub fn read(&self, id: Id, name: &str) -> Option<Vec<u8>> {
        self.backend.get(&key(id, name)).ok().flatten()
    }

    /// Writes one of the job's files whole (atomically).
    pub fn write(&self, id: Id, name: &str, bytes: &[u8]) -> Result<(), StoreError> {
        self.backend.put(&key(id, name), bytes)
    }

    /// A file of the job to write as a stream (an output, the result): local until
    /// [`JobStore::publish`].
    pub fn create_file(&self, id: Id, name: &str) -> Result<AtomicFile, StoreError> {
        let p = self.path(id, name);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).map_err(io(parent))?;
        }
        Ok(AtomicFile::create(&p)?)
    }

    /// Publishes a file made by [`JobStore::create_file`]: renamed into place, and on
    /// object storage uploaded in parts (the local copy stays until
    /// [`JobStore::drop_local_outputs`]).
    pub fn publish(&self, id: Id, name: &str, file: AtomicFile) -> Result<(), StoreError> {
        file.commit()?;
        if self.in_place() {
            return Ok(());
        }
        self.backend.put_file(&key(id, name), &self.path(id, name))
    }

    /// One of the job's files, opened for reading from a local copy (object storage:
    /// downloaded first, streamed to disk, when this replica has none).
    pub fn open_file(&self, id: Id, name: &str) -> Result<std::fs::File, StoreError> {
        let p = self.path(id, name);
        if !self.in_place() && !p.is_file() {
            let mut f = self.create_file(id, name)?;
            if !self.backend.get_into(&key(id, name), &mut f)? {
                return Err(StoreError::Missing {
                    location: format!("{}/{}", self.backend.location(), key(id, name)),
                });
            }
            f.commit()?;
        }
        std::fs::File::open(&p).map_err(io(&p))
    }

    /// Object storage: removes this replica's local copies of a job's outputs (they are
    /// in the bucket, and in the result once packed).
    pub fn drop_local_outputs(&self, id: Id) {
        if !self.in_place() {
            let _ = std::fs::remove_dir_all(self.cache.join(id.to_string()).join("outputs"));
        }
    }

    pub fn exists(&self, id: Id, name: &str) -> Result<bool, StoreError> {
        self.backend.exists(&key(id, name))
    }

    /// Stores a new job whole: its spec, then its state (which makes it a job).
    pub fn create(&self, id: Id, spec: &[u8], state: &[u8]) -> Result<(), StoreError> {
        let group = [
            ("job.json".to_string(), spec),
            ("state.json".to_string(), state),
        ];
        self.backend.put_all(&format!("jobs/{id}"), &group)
    }

    /// Removes the job (its state first: a removal cut short leaves no job behind).
    pub fn remove(&self, id: Id) {
        let _ = self.backend.delete(&key(id, "state.json"));
        let _ = self.backend.delete_all(&format!("jobs/{id}"));
        if !self.in_place() {
            let _ = std::fs::remove_dir_all(self.cache.join(id.to_string()));
        }
    }

    /// The job's lease record (see [`Lease`]).
    pub fn lease(&self, id: Id) -> Lease<'_> {
        self.lease_at(id, "lease")
    }

    /// A lease record among the job's files (a chunk's: see `jobs::chunks`).
    pub fn lease_at(&self, id: Id, name: &str) -> Lease<'_> {
        Lease::new(&*self.backend, key(id, name))
    }

    /// Removes the job's part files once the result holds them (and, on object
    /// storage, this replica's copies), and what its chunks' leases left.
    pub fn remove_chunks(&self, id: Id) {
        let _ = self.backend.delete_all(&key(id, "parts"));
        let _ = self.backend.delete_all(&key(id, "leases"));
        if !self.in_place() {
            let _ = std::fs::remove_dir_all(self.cache.join(id.to_string()).join("parts"));
        }
    }

    /// The finished result as a local file (object storage: downloaded once into the
    /// cache; a result never changes once written).
    pub fn result_file(&self, id: Id) -> Result<PathBuf, StoreError> {
        self.open_file(id, "result.tar")?;
        Ok(self.path(id, "result.tar"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stores(tmp: &Path) -> Vec<JobStore> {
        super::super::tests::backends(tmp)
            .into_iter()
            .map(|b| JobStore::open(b, tmp.join("cache").join("jobs")).unwrap())
            .collect()
    }

    #[test]
    fn a_job_is_stored_whole_listed_and_removed() {
        let tmp = tempfile::tempdir().unwrap();
        for s in stores(tmp.path()) {
            let id = Id::random();
            s.create(id, b"spec", b"state").unwrap();
            assert_eq!(s.ids().unwrap(), [id], "{}", s.location());
            assert_eq!(s.read(id, "job.json").unwrap(), b"spec");
            s.write(id, "outputs/000.f32", b"frames").unwrap();
            assert!(s.exists(id, "outputs/000.f32").unwrap());
            assert!(!s.exists(id, "outputs/001.f32").unwrap());
            s.write(id, "result.tar", b"tar").unwrap();
            assert_eq!(std::fs::read(s.result_file(id).unwrap()).unwrap(), b"tar");
            s.remove(id);
            assert!(s.ids().unwrap().is_empty());
            assert_eq!(s.read(id, "state.json"), None);
        }
    }

    /// A dead writer's temporary files go at start; a live writer's stay.
    #[test]
    fn leftovers_of_dead_writers_are_removed() {
        let tmp = tempfile::tempdir().unwrap();
        let host = crate::process::host_name();
        for s in stores(tmp.path()) {
            let id = Id::random();
            s.create(id, b"spec", b"state").unwrap();
            s.write(id, "outputs/000.f32", b"frames").unwrap();
            let dead = format!(".000.f32.tmp~{host}~{}~3", u32::MAX);
            let live = format!(".state.json.tmp~{host}~1~0");
            let files = [
                s.path(id, &format!("outputs/{dead}")),
                s.path(id, &dead),
                s.path(id, &live),
            ];
            for f in &files {
                std::fs::create_dir_all(f.parent().unwrap()).unwrap();
                std::fs::write(f, b"half").unwrap();
            }
            s.clean_leftovers();
            assert!(!files[0].exists() && !files[1].exists(), "{}", s.location());
            // pid 1 lives (unless this test is pid 1 itself, whose leftovers are its own).
            assert_eq!(files[2].exists(), std::process::id() != 1);
            assert!(s.exists(id, "outputs/000.f32").unwrap());
            assert_eq!(s.read(id, "job.json").unwrap(), b"spec");
        }
    }

    #[test]
    fn one_lease_holder_at_a_time() {
        let tmp = tempfile::tempdir().unwrap();
        for s in stores(tmp.path()) {
            let id = Id::random();
            s.create(id, b"spec", b"state").unwrap();
            let lease = s.lease(id);
            let expired = |b: &[u8]| b == b"a-expired";
            assert!(lease.take(b"a", expired));
            // Held and not expired: neither a taker nor another's renewal gets it.
            assert!(!lease.take(b"b", expired));
            assert!(!lease.renew(b"b", |cur| cur == b"b"));
            assert!(lease.renew(b"a-expired", |cur| cur == b"a"));
            assert_eq!(s.read(id, "lease").unwrap(), b"a-expired");
            // Expired: taken over, and the old holder's renewal then fails.
            assert!(lease.take(b"b", expired));
            assert!(!lease.renew(b"a", |cur| cur.starts_with(b"a")));
            assert_eq!(s.read(id, "lease").unwrap(), b"b");
            lease.release();
            assert!(lease.take(b"c", |_| false));
        }
    }
}
