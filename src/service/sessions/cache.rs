//! The cache of prepared sessions (pose set, pose configuration, factorization,
//! per-triangle detail): LRU by the bytes each holds, rebuilt from the store on a miss
//! without extracting again.

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::{Session, Sessions};
use crate::interp::{BatchScratch, FrameScratch, Interpolator, BATCH_FRAMES};
use crate::mesh::{Asset, PoseSet};
use crate::mms::PoseConfiguration;
use crate::service::error::ServiceError;
use crate::service::storage::Status;

/// Everything a frame query needs, built once per session (or per cache miss).
pub struct Prepared {
    pub set: PoseSet,
    /// The input asset outputs are written back into.
    pub asset: Asset,
    pub config: PoseConfiguration,
    pub interp: Interpolator,
    /// Heap bytes held (pose set + interpolator), the unit of the cache bound.
    pub bytes: usize,
    /// Frame workspaces and welded-position buffers, reused across requests.
    scratch: Mutex<Vec<(FrameScratch, Vec<crate::math::Point>)>>,
    /// Batch workspaces (jobs' frames on large meshes), reused likewise.
    batches: Mutex<Vec<(BatchScratch, Vec<Vec<crate::math::Point>>)>>,
    /// Raised when the session is deleted: every request's work on it stops.
    pub deleted: Arc<AtomicBool>,
}

impl Prepared {
    pub fn build(
        set: PoseSet,
        asset: Asset,
        config: PoseConfiguration,
    ) -> Result<Prepared, String> {
        let interp = Interpolator::new(&set, &config).map_err(|e| e.to_string())?;
        let bytes = set.heap_bytes()
            + asset.heap_bytes()
            + interp.heap_bytes()
            + config.labels.capacity() * 4
            + config.transforms.iter().map(Vec::len).sum::<usize>() * 96;
        Ok(Prepared {
            set,
            asset,
            config,
            interp,
            bytes,
            scratch: Mutex::new(Vec::new()),
            batches: Mutex::new(Vec::new()),
            deleted: Arc::new(AtomicBool::new(false)),
        })
    }

    /// Where frames are written: the uploaded layout and the input asset.
    pub fn output(&self) -> crate::mesh::export::Output<'_> {
        crate::mesh::export::Output::new(&self.set, Some(&self.asset))
    }

    /// Runs `f` with a frame workspace and a position buffer from the pool.
    pub fn with_scratch<R>(
        &self,
        f: impl FnOnce(&mut (FrameScratch, Vec<crate::math::Point>)) -> R,
    ) -> R {
        pooled(&self.scratch, 64, || (self.interp.scratch(), Vec::new()), f)
    }

    /// Frames a batch of [`Prepared::batch_frames`] holds when batching pays on this
    /// mesh ([`Interpolator::batches`]), else `None`.
    pub fn batch_frames(&self) -> Option<usize> {
        self.interp.batches().then_some(BATCH_FRAMES)
    }

    /// Runs `f` with a batch workspace of [`BATCH_FRAMES`] frames and their position
    /// buffers from the pool (one per solver thread at most is kept).
    pub fn with_batch<R>(
        &self,
        f: impl FnOnce(&mut (BatchScratch, Vec<Vec<crate::math::Point>>)) -> R,
    ) -> R {
        let keep = crate::service::lane::solvers().current_num_threads();
        let make = || {
            (
                self.interp.batch_scratch(BATCH_FRAMES),
                vec![Vec::new(); BATCH_FRAMES],
            )
        };
        pooled(&self.batches, keep, make, f)
    }
}

/// Runs `f` with a workspace from `pool` (or a new one from `make`), then returns it to
/// the pool unless the pool already keeps `keep`.
fn pooled<T, R>(
    pool: &Mutex<Vec<T>>,
    keep: usize,
    make: impl FnOnce() -> T,
    f: impl FnOnce(&mut T) -> R,
) -> R {
    let taken = pool.lock().map(|mut v| v.pop()).unwrap_or(None);
    let mut w = taken.unwrap_or_else(make);
    let r = f(&mut w);
    if let Ok(mut v) = pool.lock() {
        if v.len() < keep {
            v.push(w);
        }
    }
    r
}

impl Sessions {
    /// The prepared session, from the cache or rebuilt from the store (inputs and the
    /// stored pose configuration: extraction is not run again). 409 unless ready.
    pub async fn prepared(
        self: &Arc<Self>,
        s: &Arc<Session>,
    ) -> Result<Arc<Prepared>, ServiceError> {
        s.touch();
        match s.status() {
            Status::Ready => {}
            st => {
                return Err(ServiceError::NotReady(
                    format!("session {} is {st:?}, not ready", s.id).to_lowercase(),
                ))
            }
        }
        if let Some(p) = s.cached() {
            return Ok(p);
        }
        let _guard = s.rebuild.lock().await;
        if let Some(p) = s.cached() {
            return Ok(p);
        }
        let this = self.clone();
        let session = s.clone();
        let built = tokio::task::spawn_blocking(move || {
            let t = Instant::now();
            let meta = session.meta();
            let (set, asset) = this
                .reimport(session.id, &meta)
                .map_err(|e| format!("re-reading the stored inputs: {e}"))?;
            let bytes = this
                .store
                .read_config(session.id)
                .map_err(|e| e.to_string())?;
            let config: PoseConfiguration = serde_json::from_slice(&bytes)
                .map_err(|e| format!("stored pose configuration: {e}"))?;
            let mut p = Prepared::build(set, asset, config)?;
            p.deleted = session.deleted.clone();
            tracing::info!(session = %session.id, ms = t.elapsed().as_secs_f64() * 1e3, "rebuilt from the store");
            Ok::<_, String>(p)
        })
        .await
        .map_err(|e| ServiceError::internal(format!("rebuild task: {e}")))?
        .map_err(|e| ServiceError::internal(format!("session {}: {e}", s.id)))?;
        self.metrics.cache_rebuilds.inc();
        let p = Arc::new(built);
        self.insert_cache(s, p.clone());
        Ok(p)
    }

    /// Caches `p` for `s`, then evicts least recently used others while over budget
    /// (the newest entry stays even if it alone exceeds the budget).
    pub(super) fn insert_cache(&self, s: &Arc<Session>, p: Arc<Prepared>) {
        if s.deleted.load(Relaxed) {
            return;
        }
        let added = p.bytes;
        let old = s.prepared.lock().expect("cache slot").replace(p);
        self.cache_bytes.fetch_add(added, Relaxed);
        if let Some(o) = old {
            self.cache_bytes.fetch_sub(o.bytes, Relaxed);
        }
        while self.cache_bytes.load(Relaxed) > self.limits.cache_bytes {
            let victim = self
                .map
                .iter()
                .filter(|e| e.key() != &s.id && e.value().cached().is_some())
                .min_by_key(|e| e.value().last_used_ms.load(Relaxed))
                .map(|e| e.value().clone());
            let Some(v) = victim else { break };
            self.evict(&v);
        }
    }

    pub(super) fn evict(&self, s: &Session) {
        if let Some(o) = s.prepared.lock().expect("cache slot").take() {
            self.cache_bytes.fetch_sub(o.bytes, Relaxed);
            self.metrics.cache_evictions.inc();
            tracing::info!(session = %s.id, bytes = o.bytes, "evicted from the cache");
        }
    }

    pub fn cache_bytes(&self) -> usize {
        self.cache_bytes.load(Relaxed)
    }

    pub fn cached_count(&self) -> usize {
        self.map
            .iter()
            .filter(|e| e.value().cached().is_some())
            .count()
    }
}
