//! Object storage (the `object_store` crate: S3 and compatible servers; `memory://` in
//! tests) as a [`Backend`], for replicas that cannot share a directory.
//!
//! Every object is written whole by one PUT, so a reader sees an old or a new
//! version, never a part. The store's calls are synchronous (the store is used from
//! blocking threads and async handlers alike); each runs its request on this
//! backend's own runtime from a scoped thread, so it never blocks inside, or nests,
//! the caller's runtime.

use std::future::Future;
use std::sync::Arc;

use futures_util::TryStreamExt;
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStore, PutMode, PutOptions, PutPayload, UpdateVersion};

use super::{Backend, StoreError, Version};

/// Part size of streamed uploads (S3's minimum is 5 MiB).
const PART: usize = 8 << 20;

/// An object store under a key prefix.
pub struct Objects {
    store: Arc<dyn ObjectStore>,
    prefix: ObjectPath,
    /// The URL it was opened from, for messages.
    url: String,
    runtime: tokio::runtime::Runtime,
}

impl std::fmt::Debug for Objects {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Objects").field("url", &self.url).finish()
    }
}

impl Objects {
    /// Opens `url` (`s3://bucket/prefix`, `memory://`). S3 settings
    /// (credentials, region, endpoint, `AWS_ALLOW_HTTP`, …) come from the `AWS_*`
    /// environment variables, as in the AWS tools.
    pub fn open(url: &str) -> Result<Objects, StoreError> {
        let fail = |message: String| StoreError::Object {
            key: url.to_string(),
            message,
        };
        let parsed = url::Url::parse(url).map_err(|e| fail(format!("not a URL: {e}")))?;
        let options: Vec<(String, String)> = std::env::vars()
            .filter(|(k, _)| k.starts_with("AWS_"))
            .map(|(k, v)| (k.to_ascii_lowercase(), v))
            .collect();
        let (store, prefix) =
            object_store::parse_url_opts(&parsed, options).map_err(|e| fail(e.to_string()))?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("object-store")
            .enable_all()
            .build()
            .map_err(|e| fail(format!("runtime: {e}")))?;
        Ok(Objects {
            store: Arc::from(store),
            prefix,
            url: url.to_string(),
            runtime,
        })
    }

    fn path(&self, key: &str) -> ObjectPath {
        key.split('/')
            .filter(|p| !p.is_empty())
            .fold(self.prefix.clone(), |p, part| p.child(part))
    }

    fn error(&self, key: &str, e: impl std::fmt::Display) -> StoreError {
        StoreError::Object {
            key: format!("{}/{key}", self.url.trim_end_matches('/')),
            message: e.to_string(),
        }
    }

    /// Runs `f` on this backend's runtime, from a thread of its own.
    fn run<T: Send>(&self, f: impl Future<Output = T> + Send) -> T {
        std::thread::scope(|s| {
            s.spawn(|| self.runtime.block_on(f))
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p))
        })
    }
}

impl Backend for Objects {
    fn location(&self) -> String {
        self.url.clone()
    }

    fn local_path(&self, _key: &str) -> Option<std::path::PathBuf> {
        None
    }

    /// The object's bytes, `None` if there is none.
    fn get(&self, key: &str) -> Result<Option<Vec<u8>>, StoreError> {
        let path = self.path(key);
        self.run(async {
            match self.store.get(&path).await {
                Ok(r) => r.bytes().await.map(|b| Some(b.to_vec())),
                Err(object_store::Error::NotFound { .. }) => Ok(None),
                Err(e) => Err(e),
            }
        })
        .map_err(|e| self.error(key, e))
    }

    /// Writes the object whole (replacing it).
    fn put(&self, key: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let path = self.path(key);
        let payload = PutPayload::from(bytes.to_vec());
        self.run(self.store.put(&path, payload))
            .map(|_| ())
            .map_err(|e| self.error(key, e))
    }

    /// Writes the object from the file at `file`, streamed in parts (a multipart upload:
    /// memory holds a few parts, not the file).
    fn put_file(&self, key: &str, file: &std::path::Path) -> Result<(), StoreError> {
        use std::io::Read;
        let path = self.path(key);
        let mut f = std::fs::File::open(file).map_err(|e| self.error(key, e))?;
        self.run(async {
            let upload = self.store.put_multipart(&path).await?;
            let mut w = object_store::WriteMultipart::new_with_chunk_size(upload, PART);
            let mut buf = vec![0u8; PART];
            loop {
                let n = match f.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => n,
                    Err(e) => {
                        let _ = w.abort().await;
                        return Err(object_store::Error::Generic {
                            store: "local file",
                            source: Box::new(e),
                        });
                    }
                };
                w.wait_for_capacity(2).await?;
                w.write(&buf[..n]);
            }
            w.finish().await.map(|_| ())
        })
        .map_err(|e| self.error(key, e))
    }

    /// Streams the object into `out`; false if there is none.
    fn get_into(
        &self,
        key: &str,
        out: &mut (dyn std::io::Write + Send),
    ) -> Result<bool, StoreError> {
        let path = self.path(key);
        self.run(async {
            let r = match self.store.get(&path).await {
                Ok(r) => r,
                Err(object_store::Error::NotFound { .. }) => return Ok(false),
                Err(e) => return Err(e),
            };
            let mut chunks = r.into_stream();
            while let Some(chunk) = chunks.try_next().await? {
                out.write_all(&chunk)
                    .map_err(|e| object_store::Error::Generic {
                        store: "local file",
                        source: Box::new(e),
                    })?;
            }
            Ok(true)
        })
        .map_err(|e| self.error(key, e))
    }

    fn put_new(&self, key: &str, bytes: &[u8]) -> Result<bool, StoreError> {
        let path = self.path(key);
        let payload = PutPayload::from(bytes.to_vec());
        let opts = PutOptions {
            mode: PutMode::Create,
            ..Default::default()
        };
        match self.run(self.store.put_opts(&path, payload, opts)) {
            Ok(_) => Ok(true),
            Err(object_store::Error::AlreadyExists { .. }) => Ok(false),
            Err(e) => Err(self.error(key, e)),
        }
    }

    /// The object's bytes with the version a conditional [`Objects::put_if`] names.
    fn get_versioned(&self, key: &str) -> Result<Option<(Vec<u8>, Version)>, StoreError> {
        let path = self.path(key);
        self.run(async {
            match self.store.get(&path).await {
                Ok(r) => {
                    let version = Version::Tag(UpdateVersion {
                        e_tag: r.meta.e_tag.clone(),
                        version: r.meta.version.clone(),
                    });
                    r.bytes().await.map(|b| Some((b.to_vec(), version)))
                }
                Err(object_store::Error::NotFound { .. }) => Ok(None),
                Err(e) => Err(e),
            }
        })
        .map_err(|e| self.error(key, e))
    }

    /// Replaces the object only if it is still at `version`: false if another writer
    /// changed (or removed) it since. S3 does this with `If-Match` on the ETag.
    fn put_if(&self, key: &str, bytes: &[u8], version: &Version) -> Result<bool, StoreError> {
        let Version::Tag(version) = version else {
            return Ok(false); // a directory's version: never this object's
        };
        let path = self.path(key);
        let payload = PutPayload::from(bytes.to_vec());
        let opts = PutOptions {
            mode: PutMode::Update(version.clone()),
            ..Default::default()
        };
        match self.run(self.store.put_opts(&path, payload, opts)) {
            Ok(_) => Ok(true),
            Err(
                object_store::Error::Precondition { .. } | object_store::Error::NotFound { .. },
            ) => Ok(false),
            Err(e) => Err(self.error(key, e)),
        }
    }

    /// Whether the object exists.
    fn exists(&self, key: &str) -> Result<bool, StoreError> {
        let path = self.path(key);
        match self.run(self.store.head(&path)) {
            Ok(_) => Ok(true),
            Err(object_store::Error::NotFound { .. }) => Ok(false),
            Err(e) => Err(self.error(key, e)),
        }
    }

    /// Names one level below `key` that hold objects (`sessions` → the session ids).
    fn children(&self, key: &str) -> Result<Vec<String>, StoreError> {
        let path = self.path(key);
        let listed = self
            .run(self.store.list_with_delimiter(Some(&path)))
            .map_err(|e| self.error(key, e))?;
        let mut names: Vec<String> = listed
            .common_prefixes
            .iter()
            .filter_map(|p| p.filename().map(str::to_string))
            .collect();
        names.sort();
        Ok(names)
    }

    /// Removes every object under `key`.
    fn delete_all(&self, key: &str) -> Result<(), StoreError> {
        let path = self.path(key);
        self.run(async {
            let objects: Vec<_> = self.store.list(Some(&path)).try_collect().await?;
            for o in objects {
                match self.store.delete(&o.location).await {
                    Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                    Err(e) => return Err(e),
                }
            }
            Ok(())
        })
        .map_err(|e| self.error(key, e))
    }

    /// Removes one object (none is fine).
    fn delete(&self, key: &str) -> Result<(), StoreError> {
        let path = self.path(key);
        match self.run(self.store.delete(&path)) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(self.error(key, e)),
        }
    }

    fn put_all(&self, prefix: &str, files: &[(String, &[u8])]) -> Result<(), StoreError> {
        // In order, the record that makes the group exist last; a failure removes the
        // part written.
        let stored = files
            .iter()
            .try_for_each(|(name, bytes)| self.put(&format!("{prefix}/{name}"), bytes));
        if stored.is_err() {
            let _ = self.delete_all(prefix);
        }
        stored
    }
}
