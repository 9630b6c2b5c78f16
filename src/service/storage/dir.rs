//! A directory as a [`Backend`]: a key is a path under the root. Records are written
//! by atomic rename, so a reader sees a whole old or new record, never a missing or
//! half-written one; a group appears by renaming its `.incoming-` folder into place.
//! Conditional writes (create-if-absent, replace-if-unchanged) hold an exclusive
//! `flock` on a lock file beside the record while they compare and rename: the kernel
//! releases it when its holder dies, so a crash never leaves the record locked, and
//! replicas on one volume (NFS included) see one another's locks.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::{Backend, StoreError, Version};
use crate::mesh::export::write_atomic;

#[derive(Debug)]
pub struct Dir {
    root: PathBuf,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn not_found(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::NotFound
}

/// Makes the folder `path` lives in.
fn parent_of(path: &Path) -> Result<(), StoreError> {
    match path.parent() {
        Some(p) => std::fs::create_dir_all(p).map_err(io(p)),
        None => Ok(()),
    }
}

/// Syncs a folder, so that a rename into it is durable (best effort: not every
/// filesystem lets a directory be opened for sync).
fn sync_dir(dir: &Path) {
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Times [`Backend::delete_all`] tries again when a write lands in the folder it empties.
const DELETE_TRIES: usize = 50;

impl Dir {
    /// Opens (creating) the directory.
    pub fn open(root: &Path) -> Result<Dir, StoreError> {
        std::fs::create_dir_all(root).map_err(io(root))?;
        Ok(Dir {
            root: root.to_path_buf(),
        })
    }

    fn path(&self, key: &str) -> PathBuf {
        key.split('/')
            .filter(|p| !p.is_empty())
            .fold(self.root.clone(), |p, part| p.join(part))
    }

    /// Runs `f` holding the exclusive lock of the record at `path` (its folder must
    /// exist: a lock never brings back the folder of a removed session or job).
    fn locked<T>(path: &Path, f: impl FnOnce() -> Result<T, StoreError>) -> Result<T, StoreError> {
        use std::os::fd::AsRawFd;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let lock = path.with_file_name(format!(".{name}.lock"));
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock)
            .map_err(io(&lock))?;
        // SAFETY: flock on a descriptor this function owns; closing it (the drop below)
        // releases the lock.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX) } != 0 {
            return Err(io(&lock)(std::io::Error::last_os_error()));
        }
        let r = f();
        drop(file);
        r
    }
}

impl Backend for Dir {
    fn location(&self) -> String {
        self.root.display().to_string()
    }

    fn local_path(&self, key: &str) -> Option<PathBuf> {
        Some(self.path(key))
    }

    fn get(&self, key: &str) -> Result<Option<Vec<u8>>, StoreError> {
        let p = self.path(key);
        match std::fs::read(&p) {
            Ok(b) => Ok(Some(b)),
            Err(e) if not_found(&e) => Ok(None),
            Err(e) => Err(io(&p)(e)),
        }
    }

    fn get_into(&self, key: &str, out: &mut (dyn Write + Send)) -> Result<bool, StoreError> {
        let p = self.path(key);
        let mut f = match std::fs::File::open(&p) {
            Ok(f) => f,
            Err(e) if not_found(&e) => return Ok(false),
            Err(e) => return Err(io(&p)(e)),
        };
        std::io::copy(&mut f, out).map_err(io(&p))?;
        Ok(true)
    }

    fn get_versioned(&self, key: &str) -> Result<Option<(Vec<u8>, Version)>, StoreError> {
        Ok(self.get(key)?.map(|b| (b.clone(), Version::Contents(b))))
    }

    fn exists(&self, key: &str) -> Result<bool, StoreError> {
        let p = self.path(key);
        p.try_exists().map_err(io(&p))
    }

    fn children(&self, prefix: &str) -> Result<Vec<String>, StoreError> {
        let p = self.path(prefix);
        let entries = match std::fs::read_dir(&p) {
            Ok(e) => e,
            Err(e) if not_found(&e) => return Ok(Vec::new()),
            Err(e) => return Err(io(&p)(e)),
        };
        let mut names: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        Ok(names)
    }

    fn put(&self, key: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let p = self.path(key);
        parent_of(&p)?;
        Ok(write_atomic(&p, bytes)?)
    }

    fn put_file(&self, key: &str, file: &Path) -> Result<(), StoreError> {
        let p = self.path(key);
        if p == file {
            return Ok(());
        }
        parent_of(&p)?;
        std::fs::rename(file, &p).map_err(io(&p))
    }

    fn put_new(&self, key: &str, bytes: &[u8]) -> Result<bool, StoreError> {
        let p = self.path(key);
        parent_of(&p)?;
        Dir::locked(&p, || {
            if p.try_exists().map_err(io(&p))? {
                return Ok(false);
            }
            write_atomic(&p, bytes)?;
            Ok(true)
        })
    }

    fn put_if(&self, key: &str, bytes: &[u8], version: &Version) -> Result<bool, StoreError> {
        let Version::Contents(judged) = version else {
            return Ok(false); // another backend's version: never this record's
        };
        let p = self.path(key);
        Dir::locked(&p, || {
            match std::fs::read(&p) {
                Ok(current) if &current == judged => {}
                Ok(_) => return Ok(false),
                Err(e) if not_found(&e) => return Ok(false),
                Err(e) => return Err(io(&p)(e)),
            }
            write_atomic(&p, bytes)?;
            Ok(true)
        })
    }

    fn put_all(&self, prefix: &str, files: &[(String, &[u8])]) -> Result<(), StoreError> {
        let dest = self.path(prefix);
        parent_of(&dest)?;
        let parent = dest.parent().unwrap_or(&self.root).to_path_buf();
        let name = dest
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // The writer's tag tells a dead writer's leftover from one in progress.
        let tmp = parent.join(format!(".incoming-{name}{}", crate::process::writer_tag()));
        let result = (|| {
            for (file, bytes) in files {
                let p = tmp.join(file);
                parent_of(&p)?;
                write_atomic(&p, bytes)?;
            }
            std::fs::rename(&tmp, &dest).map_err(io(&dest))?;
            sync_dir(&parent);
            Ok(())
        })();
        if result.is_err() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
        result
    }

    fn delete(&self, key: &str) -> Result<(), StoreError> {
        let p = self.path(key);
        match std::fs::remove_file(&p) {
            Ok(()) => Ok(()),
            Err(e) if not_found(&e) => Ok(()),
            Err(e) => Err(io(&p)(e)),
        }
    }

    fn delete_all(&self, prefix: &str) -> Result<(), StoreError> {
        let d = self.path(prefix);
        // A write that began before its session or job was flagged deleted may land a
        // file while the folder is being emptied: the removal then finds it not empty
        // and goes again (the fuzzer's DELETE right after an upload met this as a 500).
        let mut tries = 0;
        loop {
            match std::fs::remove_dir_all(&d) {
                Ok(()) => return Ok(()),
                Err(e) if not_found(&e) => return Ok(()),
                Err(e)
                    if e.kind() == std::io::ErrorKind::DirectoryNotEmpty
                        && tries < DELETE_TRIES =>
                {
                    tries += 1;
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                Err(e) => return Err(io(&d)(e)),
            }
        }
    }
}
