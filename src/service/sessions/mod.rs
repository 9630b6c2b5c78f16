//! Sessions: the in-memory index over the store, the bounded extraction queue, and the
//! LRU cache of prepared sessions (pose set + pose configuration + factorization +
//! per-triangle detail), bounded by the bytes they actually hold.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use dashmap::DashMap;
use tokio::sync::Semaphore;

use super::error::ServiceError;
use super::id::Id;
use super::metrics::Metrics;
use super::storage::{SessionMeta, SessionStore, Status, StoreError};

mod accept;
mod cache;
mod extraction;
mod view;

pub use accept::{accept, check_buffer_name, demo_session, NewSession, Upload};
pub use cache::Prepared;
pub use view::{Progress, SessionOptions, SessionView};

pub fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// One session in memory.
pub struct Session {
    pub id: Id,
    meta: Mutex<SessionMeta>,
    progress: Mutex<(String, f64)>,
    last_used_ms: AtomicU64,
    persisted_used_ms: AtomicU64,
    prepared: Mutex<Option<Arc<Prepared>>>,
    rebuild: tokio::sync::Mutex<()>,
    /// Raised once deleted; a prepared session's requests stop at it too.
    deleted: Arc<AtomicBool>,
    /// This process runs (or queued) its extraction.
    extracting_here: AtomicBool,
}

impl Session {
    fn new(id: Id, meta: SessionMeta) -> Session {
        let used = meta.last_used_ms;
        Session {
            id,
            meta: Mutex::new(meta),
            progress: Mutex::new((String::new(), 0.0)),
            last_used_ms: AtomicU64::new(used),
            persisted_used_ms: AtomicU64::new(used),
            prepared: Mutex::new(None),
            rebuild: tokio::sync::Mutex::new(()),
            deleted: Arc::new(AtomicBool::new(false)),
            extracting_here: AtomicBool::new(false),
        }
    }

    pub fn meta(&self) -> SessionMeta {
        self.meta.lock().expect("meta lock").clone()
    }

    pub fn status(&self) -> Status {
        self.meta.lock().expect("meta lock").status
    }

    fn touch(&self) {
        self.last_used_ms.fetch_max(now_ms(), Relaxed);
    }

    fn cached(&self) -> Option<Arc<Prepared>> {
        self.prepared.lock().expect("cache slot").clone()
    }
}

/// Limits of the session manager.
#[derive(Clone, Debug)]
pub struct SessionLimits {
    pub cache_bytes: usize,
    pub ttl: Duration,
    /// Extractions running at once.
    pub extract_workers: usize,
    /// Sessions waiting for or in extraction before uploads get 429.
    pub queue: usize,
    /// Life of an extraction claim without renewal (another replica takes the
    /// extraction over after it; `--job-lease`).
    pub lease: Duration,
    /// Sizes an import (upload or re-import) may have.
    pub import: crate::mesh::import::ImportLimits,
    /// Wall time of one extraction.
    pub extract_timeout: Duration,
}

pub struct Sessions {
    store: SessionStore,
    map: DashMap<Id, Arc<Session>>,
    limits: SessionLimits,
    cache_bytes: AtomicUsize,
    slots: Arc<Semaphore>,
    pending: AtomicUsize,
    metrics: Arc<Metrics>,
    /// Stored sessions of other replicas seen ready or failed (not watched again).
    settled: Mutex<std::collections::HashSet<Id>>,
}

impl Sessions {
    /// Loads every stored session; the ones that were queued or extracting when the
    /// process stopped are queued again (their inputs are whole: they were accepted),
    /// unless another live replica's claim on the extraction is fresh.
    pub fn load(
        store: SessionStore,
        limits: SessionLimits,
        metrics: Arc<Metrics>,
    ) -> Result<Arc<Sessions>, StoreError> {
        let sessions = Arc::new(Sessions {
            store,
            map: DashMap::new(),
            slots: Arc::new(Semaphore::new(limits.extract_workers.max(1))),
            limits,
            cache_bytes: AtomicUsize::new(0),
            pending: AtomicUsize::new(0),
            metrics,
            settled: Mutex::new(Default::default()),
        });
        let mut requeue = Vec::new();
        for (id, meta) in sessions.store.list()? {
            let mut meta = match meta {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!(session = %id, error = %e, "stored session skipped");
                    continue;
                }
            };
            match meta.status {
                Status::Queued | Status::Extracting if !sessions.take_claim(id) => {}
                Status::Queued | Status::Extracting => {
                    meta.status = Status::Queued;
                    meta.requeued += 1;
                    let _ = sessions.store.write_meta(id, &meta);
                    requeue.push(id);
                }
                Status::Ready => {
                    if let Err(e) = sessions.store.read_config(id) {
                        meta.status = Status::Failed;
                        meta.error = Some(format!("pose configuration lost: {e}"));
                        let _ = sessions.store.write_meta(id, &meta);
                    }
                }
                Status::Failed => {}
            }
            let s = Arc::new(Session::new(id, meta));
            // Re-queued here (extracted by `resume`, claimed meanwhile); another live
            // replica's stay its own.
            s.extracting_here.store(requeue.contains(&id), Relaxed);
            sessions.map.insert(id, s);
        }
        Ok(sessions)
    }

    pub fn store(&self) -> &SessionStore {
        &self.store
    }

    /// Accepts a new session: stored whole, then queued for extraction.
    pub fn create(self: &Arc<Self>, new: NewSession) -> Result<Arc<Session>, ServiceError> {
        let queued = self.pending.fetch_add(1, Relaxed);
        if queued >= self.limits.queue {
            self.pending.fetch_sub(1, Relaxed);
            return Err(ServiceError::Busy {
                message: format!(
                    "{queued} sessions are waiting for extraction (limit {}); retry later",
                    self.limits.queue
                ),
                retry_after: super::limits::SESSION_RETRY_AFTER_S,
            });
        }
        let id = Id::random();
        let files: Vec<(String, &[u8])> = new
            .files
            .iter()
            .map(|(n, b)| (n.clone(), b.as_slice()))
            .collect();
        if let Err(e) = self.store.create(id, &files, &self.claim(), &new.meta) {
            self.pending.fetch_sub(1, Relaxed);
            return Err(ServiceError::internal(format!(
                "cannot store the session: {e}"
            )));
        }
        let s = Arc::new(Session::new(id, new.meta));
        // Marked before it is visible, so a query never refreshes it from the store.
        s.extracting_here.store(true, Relaxed);
        self.map.insert(id, s.clone());
        tracing::info!(session = %id, poses = new.set.pose_count(), "session accepted");
        self.spawn_extraction(s.clone(), Some((new.set, new.asset)));
        Ok(s)
    }

    /// Persists the change before queries see it (under the lock): a client told
    /// `ready` finds it so after a kill -9 too.
    fn update_meta(&self, s: &Session, f: impl FnOnce(&mut SessionMeta)) {
        let mut m = s.meta.lock().expect("meta lock");
        let mut meta = m.clone();
        f(&mut meta);
        if !s.deleted.load(Relaxed) {
            if let Err(e) = self.store.write_meta(s.id, &meta) {
                tracing::error!(session = %s.id, error = %e, "cannot persist session meta");
            }
        }
        *m = meta;
    }

    /// The session, from memory or else from the store: with a shared store another
    /// replica may have created it. A session this process is not extracting, seen
    /// queued or extracting, is refreshed from the store (the other replica's progress).
    pub fn get(&self, id: Id) -> Result<Arc<Session>, ServiceError> {
        if let Some(s) = self.map.get(&id).map(|e| e.value().clone()) {
            if s.deleted.load(Relaxed) {
                return Err(ServiceError::not_found(format!("no session {id}")));
            }
            let stale = matches!(s.status(), Status::Queued | Status::Extracting)
                && !s.extracting_here.load(Relaxed);
            if stale {
                if let Some(m) = self.store.read_meta(id) {
                    // Re-checked under the lock: never put an older state back over
                    // an extraction this process started meanwhile.
                    let mut cur = s.meta.lock().expect("meta lock");
                    let still = matches!(cur.status, Status::Queued | Status::Extracting)
                        && !s.extracting_here.load(Relaxed);
                    if still {
                        *cur = m;
                    }
                }
            }
            return Ok(s);
        }
        let meta = self
            .store
            .read_meta(id)
            .ok_or_else(|| ServiceError::not_found(format!("no session {id}")))?;
        let s = Arc::new(Session::new(id, meta));
        s.touch();
        Ok(self.map.entry(id).or_insert(s).value().clone())
    }

    pub fn list(&self) -> Vec<Arc<Session>> {
        let mut v: Vec<_> = self.map.iter().map(|e| e.value().clone()).collect();
        v.sort_by_key(|s| s.meta.lock().map(|m| m.created_ms).unwrap_or(0));
        v
    }

    /// Removes a session from memory and disk.
    pub fn delete(&self, id: Id) -> Result<(), ServiceError> {
        // Through `get`: a session another replica created is deleted here too.
        let s = self.get(id)?;
        // Requests on it stop within a slice of their work (their prepared session
        // shares the flag).
        s.deleted.store(true, Relaxed);
        // The store first, the map after: while the entry is in the map (flagged) a query
        // answers 404, and once it is gone `get` finds nothing to load back.
        let removed = self
            .store
            .delete(id)
            .map_err(|e| ServiceError::internal(format!("cannot remove session {id}: {e}")));
        self.map.remove(&id);
        self.evict(&s);
        removed?;
        tracing::info!(session = %id, "deleted");
        Ok(())
    }

    /// Expires sessions unused for the TTL and persists recent use (at most once a
    /// minute per session, so queries do not write to disk).
    pub fn sweep(&self) {
        let now = now_ms();
        let ttl = self.limits.ttl.as_millis() as u64;
        let all: Vec<Arc<Session>> = self.map.iter().map(|e| e.value().clone()).collect();
        for s in all {
            let mut used = s.last_used_ms.load(Relaxed);
            let busy = matches!(s.status(), Status::Queued | Status::Extracting);
            if !busy && now.saturating_sub(used) > ttl {
                // Another replica may have served it since: its use is in the store.
                let stored = self.store.read_meta(s.id).map_or(0, |m| m.last_used_ms);
                if stored > used {
                    s.last_used_ms.fetch_max(stored, Relaxed);
                    s.persisted_used_ms.fetch_max(stored, Relaxed);
                    used = stored;
                }
            }
            if !busy && now.saturating_sub(used) > ttl {
                tracing::info!(session = %s.id, "expired");
                let _ = self.delete(s.id);
                continue;
            }
            if used > s.persisted_used_ms.load(Relaxed) + 60_000 {
                s.persisted_used_ms.store(used, Relaxed);
                self.update_meta(&s, |m| m.last_used_ms = used);
            }
        }
    }

    /// Sessions by state, for /metrics.
    pub fn counts(&self) -> [(&'static str, usize); 4] {
        Status::ALL.map(|st| {
            let n = self.map.iter().filter(|e| e.value().status() == st).count();
            (st.name(), n)
        })
    }

    /// The JSON of `GET /v1/sessions/{id}`.
    pub fn view(&self, s: &Session) -> SessionView {
        let m = s.meta();
        let (stage, fraction) = s.progress.lock().map(|p| p.clone()).unwrap_or_default();
        let used = s.last_used_ms.load(Relaxed);
        let cached = s.cached();
        let progress = match m.status {
            Status::Ready => ("done".to_string(), 1.0),
            Status::Queued => ("queued".to_string(), 0.0),
            _ => (stage, fraction),
        };
        SessionView {
            id: s.id.to_string(),
            status: m.status,
            error: m.error,
            progress: Progress {
                stage: progress.0,
                fraction: progress.1,
            },
            stats: m.stats,
            timings_ms: m.timings_ms,
            inputs: m.inputs.into_iter().map(|i| i.name).collect(),
            warnings: m.warnings,
            options: SessionOptions {
                import: m.import,
                extract: m.extract,
            },
            created_ms: m.created_ms,
            last_used_ms: used,
            expires_ms: used + self.limits.ttl.as_millis() as u64,
            requeued: m.requeued,
            cached: cached.is_some(),
            memory_bytes: cached.map(|p| p.bytes),
        }
    }
}
