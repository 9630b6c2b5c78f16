//! Where jobs live: a directory (the data dir, or a volume replicas share) or object
//! storage (beside the sessions, under `jobs/`). Layout, the same in both:
//!
//! ```text
//! jobs/{id}/job.json       the accepted spec (written once)
//! jobs/{id}/state.json     status, progress, outputs (whole rewrites; written last at
//!                          submission, so a job without it is not one yet)
//! jobs/{id}/lease          the runner's lease: {"owner", "expires_ms"}
//! jobs/{id}/outputs/NAME   one file per finished request
//! jobs/{id}/result.tar     manifest + outputs, once done
//! ```
//!
//! The lease is the one place two replicas race ([`super::lease`]). A `file://` object
//! store keeps its jobs as a directory: the `object_store` crate's local backend has no
//! conditional replace, the filesystem's own primitives do the same job.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::id::Id;
use super::lease::Place;
use super::objects::Objects;
use super::store::{ids_under, remove_leftovers};
use crate::mesh::export::{write_atomic, AtomicFile};

pub enum JobStore {
    Dir(PathBuf),
    Objects {
        objects: Arc<Objects>,
        /// Local copies of finished results, served as files.
        cache: PathBuf,
    },
}

fn io_err(p: &Path, e: std::io::Error) -> String {
    format!("{}: {e}", p.display())
}

/// Writes a file atomically, making its directory first (`outputs/` appears with the
/// first output).
fn write_file(p: &Path, bytes: &[u8]) -> Result<(), String> {
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).map_err(|e| io_err(parent, e))?;
    }
    write_atomic(p, bytes).map_err(|e| e.to_string())
}

impl JobStore {
    /// The jobs of a store rooted at `root`, or in `objects` when given.
    pub fn open(root: &Path, objects: Option<Arc<Objects>>) -> Result<JobStore, String> {
        let store = match objects {
            Some(o) => match o.local_dir() {
                Some(dir) => JobStore::Dir(dir.join("jobs")),
                None => JobStore::Objects {
                    objects: o,
                    cache: root.join("cache").join("jobs"),
                },
            },
            None => JobStore::Dir(root.join("jobs")),
        };
        let dir = store.local();
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        Ok(store)
    }

    /// The local folder: the jobs themselves, or the cache of an object store's.
    fn local(&self) -> &Path {
        match self {
            JobStore::Dir(d) => d,
            JobStore::Objects { cache, .. } => cache,
        }
    }

    /// Where messages say the jobs are.
    pub fn location(&self) -> String {
        match self {
            JobStore::Dir(d) => d.display().to_string(),
            JobStore::Objects { objects, .. } => format!("{}/jobs", objects.url()),
        }
    }

    fn key(id: Id, name: &str) -> String {
        format!("jobs/{id}/{name}")
    }

    fn path(&self, id: Id, name: &str) -> PathBuf {
        self.local().join(id.to_string()).join(name)
    }

    /// Removes what interrupted writers left: a directory's `.incoming-*` submissions
    /// and the temporary files of atomic writes in a job's folder, its `outputs/` or
    /// the object-store cache — only where the writer is gone (another replica's may be
    /// in progress).
    pub fn clean_leftovers(&self) {
        let _ = remove_leftovers(self.local(), "outputs");
    }

    /// The ids of the stored jobs (complete or not: [`JobStore::read`] tells).
    pub fn ids(&self) -> Result<Vec<Id>, String> {
        match self {
            JobStore::Dir(d) => ids_under(None, "jobs", d),
            JobStore::Objects { objects, cache } => ids_under(Some(objects), "jobs", cache),
        }
        .map_err(|e| e.to_string())
    }

    /// One of the job's files; `None` if absent or unreadable.
    pub fn read(&self, id: Id, name: &str) -> Option<Vec<u8>> {
        match self {
            JobStore::Dir(_) => std::fs::read(self.path(id, name)).ok(),
            JobStore::Objects { objects, .. } => objects.get(&Self::key(id, name)).ok().flatten(),
        }
    }

    /// Writes one of the job's files whole (atomically).
    pub fn write(&self, id: Id, name: &str, bytes: &[u8]) -> Result<(), String> {
        match self {
            JobStore::Dir(_) => write_file(&self.path(id, name), bytes),
            JobStore::Objects { objects, .. } => objects
                .put(&Self::key(id, name), bytes)
                .map_err(|e| e.to_string()),
        }
    }

    /// A file of the job to write as a stream (an output, the result): local until
    /// [`JobStore::publish`].
    pub fn create_file(&self, id: Id, name: &str) -> Result<AtomicFile, String> {
        let p = self.path(id, name);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).map_err(|e| io_err(parent, e))?;
        }
        AtomicFile::create(&p).map_err(|e| e.to_string())
    }

    /// Publishes a file made by [`JobStore::create_file`]: renamed into place, and on
    /// object storage uploaded in parts (the local copy stays until
    /// [`JobStore::drop_local_outputs`]).
    pub fn publish(&self, id: Id, name: &str, file: AtomicFile) -> Result<(), String> {
        file.commit().map_err(|e| e.to_string())?;
        match self {
            JobStore::Dir(_) => Ok(()),
            JobStore::Objects { objects, .. } => objects
                .put_file(&Self::key(id, name), &self.path(id, name))
                .map_err(|e| e.to_string()),
        }
    }

    /// One of the job's files, opened for reading from a local copy (object storage:
    /// downloaded first, streamed to disk, when this replica has none).
    pub fn open_file(&self, id: Id, name: &str) -> Result<std::fs::File, String> {
        let p = self.path(id, name);
        if let JobStore::Objects { objects, .. } = self {
            if !p.is_file() {
                let key = Self::key(id, name);
                let mut f = self.create_file(id, name)?;
                if !objects.get_into(&key, &mut f).map_err(|e| e.to_string())? {
                    return Err(format!("{}/{key}: missing", objects.url()));
                }
                f.commit().map_err(|e| e.to_string())?;
            }
        }
        std::fs::File::open(&p).map_err(|e| io_err(&p, e))
    }

    /// Object storage: removes this replica's local copies of a job's outputs (they are
    /// in the bucket, and in the result once packed).
    pub fn drop_local_outputs(&self, id: Id) {
        if let JobStore::Objects { cache, .. } = self {
            let _ = std::fs::remove_dir_all(cache.join(id.to_string()).join("outputs"));
        }
    }

    pub fn exists(&self, id: Id, name: &str) -> Result<bool, String> {
        match self {
            JobStore::Dir(_) => Ok(self.path(id, name).exists()),
            JobStore::Objects { objects, .. } => objects
                .exists(&Self::key(id, name))
                .map_err(|e| e.to_string()),
        }
    }

    /// Stores a new job whole: its spec, then its state (which makes it a job).
    pub fn create(&self, id: Id, spec: &[u8], state: &[u8]) -> Result<(), String> {
        match self {
            JobStore::Dir(d) => {
                let tmp = d.join(format!(".incoming-{id}{}", crate::process::writer_tag()));
                let stored = (|| {
                    std::fs::create_dir_all(tmp.join("outputs")).map_err(|e| io_err(&tmp, e))?;
                    write_atomic(&tmp.join("job.json"), spec).map_err(|e| e.to_string())?;
                    write_atomic(&tmp.join("state.json"), state).map_err(|e| e.to_string())?;
                    let dest = d.join(id.to_string());
                    std::fs::rename(&tmp, &dest).map_err(|e| io_err(&tmp, e))?;
                    if let Ok(f) = std::fs::File::open(d) {
                        let _ = f.sync_all();
                    }
                    Ok::<_, String>(())
                })();
                if stored.is_err() {
                    let _ = std::fs::remove_dir_all(&tmp);
                }
                stored
            }
            JobStore::Objects { objects, .. } => {
                let stored = objects
                    .put(&Self::key(id, "job.json"), spec)
                    .and_then(|()| objects.put(&Self::key(id, "state.json"), state));
                if stored.is_err() {
                    let _ = objects.delete_all(&format!("jobs/{id}"));
                }
                stored.map_err(|e| e.to_string())
            }
        }
    }

    /// Removes the job (its state first: a removal cut short leaves no job behind).
    pub fn remove(&self, id: Id) {
        match self {
            JobStore::Dir(d) => {
                let _ = std::fs::remove_file(self.path(id, "state.json"));
                let _ = std::fs::remove_dir_all(d.join(id.to_string()));
            }
            JobStore::Objects { objects, cache } => {
                let _ = objects.delete(&Self::key(id, "state.json"));
                let _ = objects.delete_all(&format!("jobs/{id}"));
                let _ = std::fs::remove_dir_all(cache.join(id.to_string()));
            }
        }
    }

    /// The job's lease record (see [`super::lease`]).
    pub fn lease(&self, id: Id) -> Place<'_> {
        match self {
            JobStore::Dir(_) => Place::File(self.path(id, "lease")),
            JobStore::Objects { objects, .. } => Place::Object(objects, Self::key(id, "lease")),
        }
    }

    /// The finished result as a local file (object storage: downloaded once into the
    /// cache; a result never changes once written).
    pub fn result_file(&self, id: Id) -> Result<PathBuf, String> {
        self.open_file(id, "result.tar")?;
        Ok(self.path(id, "result.tar"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stores(tmp: &Path) -> Vec<JobStore> {
        let objects = Arc::new(Objects::open("memory://").unwrap());
        vec![
            JobStore::open(&tmp.join("dir"), None).unwrap(),
            JobStore::open(&tmp.join("obj"), Some(objects)).unwrap(),
        ]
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
