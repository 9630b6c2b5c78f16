//! Extractions: the bounded queue, the claim on each (a lease in the store, renewed while
//! it runs and taken over from a replica that died), the work itself with its stop
//! (a delete) and its wall-time budget.

use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::Instant;

use super::{now_ms, Prepared, Session, Sessions};
use crate::mesh::import::{import_files_with_asset, ImportOptions};
use crate::mesh::{Asset, PoseSet};
use crate::mms::{extract_until, ExtractError, PoseConfiguration, Stop};
use crate::process::host_name;
use crate::service::id::Id;
use crate::service::storage::{ExtractionClaim, SessionMeta, Status};

impl Sessions {
    /// This process's claim on an extraction, as of now.
    pub(super) fn claim(&self) -> ExtractionClaim {
        ExtractionClaim {
            host: host_name().to_string(),
            pid: std::process::id(),
            at_ms: now_ms(),
        }
    }

    /// Takes the session's extraction if no other live process holds it: no claim, or
    /// one older than the lease (its replica died or stalled), or a dead process's on
    /// this host. Conditional in the store: of two replicas, one takes it.
    pub(super) fn take_claim(&self, id: Id) -> bool {
        let now = now_ms();
        let lease = self.limits.lease.as_millis() as u64;
        self.store.take_claim(id, &self.claim(), |current| {
            let Some(c) = current else { return true };
            let here = c.host == host_name();
            let fresh = now.saturating_sub(c.at_ms) < lease;
            // This process's own, or its host's dead process's (a restart), or stale.
            (here && (c.pid == std::process::id() || !crate::process::alive_here(c.pid))) || !fresh
        })
    }

    /// Renews this process's claims, and takes over the extractions whose claim went
    /// stale (their replica died): run every third of the lease.
    pub fn tend_extractions(self: &Arc<Self>) {
        // Sessions other replicas accepted since this one looked: the busy ones are
        // watched (a dead replica's would wait for a query otherwise).
        // A ready or failed one stays so: its meta is read once, not at every tick.
        let Ok(stored_ids) = self.store.ids() else {
            return;
        };
        self.forget_deleted_elsewhere(&stored_ids);
        let mut settled = self.settled.lock().expect("settled ids");
        let mut still_settled = std::collections::HashSet::new();
        for id in stored_ids {
            if self.map.contains_key(&id) {
                continue;
            }
            if settled.contains(&id) {
                still_settled.insert(id);
                continue;
            }
            if let Some(meta) = self.store.read_meta(id) {
                if matches!(meta.status, Status::Queued | Status::Extracting) {
                    self.map
                        .entry(id)
                        .or_insert_with(|| Arc::new(Session::new(id, meta)));
                } else {
                    still_settled.insert(id);
                }
            }
        }
        *settled = still_settled;
        drop(settled);
        let all: Vec<Arc<Session>> = self.map.iter().map(|e| e.value().clone()).collect();
        for s in all {
            if s.deleted.load(Relaxed) || !matches!(s.status(), Status::Queued | Status::Extracting)
            {
                continue;
            }
            if s.extracting_here.load(Relaxed) {
                if !self.store.renew_claim(s.id, &self.claim()) {
                    // Stalled past the lease and taken over: the other replica's result
                    // is the same; this one finishes too (both writes are whole).
                    tracing::warn!(session = %s.id, "extraction claim lost to another replica");
                }
                continue;
            }
            // Another replica's: is it still at work (or deleted there)?
            let Some(stored) = self.store.read_meta(s.id) else {
                self.forget(&s);
                continue;
            };
            let busy = matches!(stored.status, Status::Queued | Status::Extracting);
            if busy && self.take_claim(s.id) {
                let claimed = {
                    let mut cur = s.meta.lock().expect("meta lock");
                    if s.extracting_here.swap(true, Relaxed) {
                        false // started here meanwhile
                    } else {
                        *cur = stored;
                        cur.status = Status::Queued;
                        cur.requeued += 1;
                        true
                    }
                };
                if claimed {
                    tracing::info!(session = %s.id, "extraction taken over from a stale claim");
                    self.update_meta(&s, |_| {});
                    self.pending.fetch_add(1, Relaxed);
                    self.spawn_extraction(s, None);
                }
                continue;
            }
            let mut cur = s.meta.lock().expect("meta lock");
            if !s.extracting_here.load(Relaxed) {
                *cur = stored;
            }
        }
    }

    /// Drops what this process holds of sessions another replica deleted: without it a
    /// cached session would be served here until it expired.
    fn forget_deleted_elsewhere(&self, stored_ids: &[Id]) {
        let stored: std::collections::HashSet<Id> = stored_ids.iter().copied().collect();
        let gone: Vec<Arc<Session>> = self
            .map
            .iter()
            .filter(|e| !stored.contains(e.key()) && !e.value().extracting_here.load(Relaxed))
            .map(|e| e.value().clone())
            .collect();
        for s in gone {
            // Read again: one created here after the listing is in the store by now.
            if self.store.read_meta(s.id).is_none() {
                self.forget(&s);
            }
        }
    }

    /// Drops a session another replica deleted from the store.
    fn forget(&self, s: &Arc<Session>) {
        tracing::info!(session = %s.id, "deleted by another replica");
        s.deleted.store(true, Relaxed);
        self.map.remove(&s.id);
        self.evict(s);
    }

    /// Starts the extractions that a restart re-queued (needs the tokio runtime).
    pub fn resume(self: &Arc<Self>) {
        let queued: Vec<Arc<Session>> = self
            .map
            .iter()
            .filter(|e| {
                e.value().status() == Status::Queued && e.value().extracting_here.load(Relaxed)
            })
            .map(|e| e.value().clone())
            .collect();
        for s in queued {
            tracing::info!(session = %s.id, "re-queued after restart");
            self.pending.fetch_add(1, Relaxed);
            self.spawn_extraction(s, None);
        }
    }

    pub(super) fn spawn_extraction(
        self: &Arc<Self>,
        s: Arc<Session>,
        set: Option<(PoseSet, Asset)>,
    ) {
        s.extracting_here.store(true, Relaxed);
        let this = self.clone();
        tokio::spawn(async move {
            let permit = this.slots.clone().acquire_owned().await;
            let worker = this.clone();
            let s_done = s.clone();
            // The queue place is given back on the extracting thread as soon as the
            // session is ready, not after a hop back to the async worker (a client
            // that saw `ready` and uploaded at once could still find the queue full).
            let result = tokio::task::spawn_blocking(move || {
                worker.extract_and_trim(&s, set);
                worker.pending.fetch_sub(1, Relaxed);
            })
            .await;
            drop(permit);
            s_done.extracting_here.store(false, Relaxed);
            if let Err(e) = result {
                this.pending.fetch_sub(1, Relaxed); // the panic skipped it
                tracing::error!(error = %e, "extraction task panicked");
            }
        });
    }

    /// The stored inputs of a session, imported again (under this server's limits).
    /// The pose set and asset of the stored inputs.
    pub(super) fn reimport(&self, id: Id, meta: &SessionMeta) -> Result<(PoseSet, Asset), String> {
        let paths = self
            .store
            .input_paths(id, meta)
            .map_err(|e| e.to_string())?;
        let opts = ImportOptions {
            limits: self.limits.import,
            ..meta.import.clone()
        };
        import_files_with_asset(&paths, &opts).map_err(|e| e.to_string())
    }

    /// Imports (if not given), extracts, stores the configuration, prepares and caches.
    fn extract_now(&self, s: &Arc<Session>, set: Option<(PoseSet, Asset)>) {
        if s.deleted.load(Relaxed) {
            return;
        }
        let span = tracing::info_span!("extract", session = %s.id);
        let _enter = span.enter();
        self.update_meta(s, |m| m.status = Status::Extracting);
        if let Err(why) = self.extract_and_prepare(s, set) {
            tracing::warn!(error = %why, "session failed");
            self.update_meta(s, |m| {
                m.status = Status::Failed;
                m.error = Some(why);
            });
        }
    }

    /// [`Sessions::extract_now`]'s stages; `Ok` also when a delete stopped them (the
    /// session is gone), `Err` with the reason the session failed.
    fn extract_and_prepare(
        &self,
        s: &Arc<Session>,
        set: Option<(PoseSet, Asset)>,
    ) -> Result<(), String> {
        let meta = s.meta();
        let t = Instant::now();
        let ((set, asset), reimport_ms) = match set {
            Some(set) => (set, None),
            None => {
                let set = self
                    .reimport(s.id, &meta)
                    .map_err(|e| format!("re-reading the stored inputs: {e}"))?;
                (set, Some(t.elapsed().as_secs_f64() * 1e3))
            }
        };
        let Some((config, extract_s)) = self.extract_config(s, &set, &meta)? else {
            return Ok(());
        };
        if s.deleted.load(Relaxed) {
            return Ok(());
        }
        let bytes = serde_json::to_vec(&config).expect("a configuration serializes");
        self.store
            .write_config(s.id, &bytes)
            .map_err(|e| format!("cannot store the pose configuration: {e}"))?;
        let components = config.components;
        let t = Instant::now();
        let mut prepared = Prepared::build(set, asset, config)
            .map_err(|e| format!("preparing the interpolation: {e}"))?;
        prepared.deleted = s.deleted.clone();
        let prepare_ms = t.elapsed().as_secs_f64() * 1e3;
        tracing::info!(ms = prepare_ms, bytes = prepared.bytes, "prepared");
        // Cached before it is marked ready: a client that sees `ready` finds it warm.
        self.insert_cache(s, Arc::new(prepared));
        self.update_meta(s, |m| {
            m.status = Status::Ready;
            m.error = None;
            m.stats.components = Some(components);
            if let Some(ms) = reimport_ms {
                m.timings_ms.insert("import".into(), ms);
            }
            m.timings_ms.insert("extract".into(), extract_s * 1e3);
            m.timings_ms.insert("prepare".into(), prepare_ms);
        });
        if let Ok(mut p) = s.progress.lock() {
            *p = ("done".into(), 1.0);
        }
        Ok(())
    }

    /// The pose configuration and the seconds it took, its progress on the session;
    /// `None` when a delete stopped it (and freed its memory), an error when it failed
    /// or ran past the wall-time budget.
    fn extract_config(
        &self,
        s: &Session,
        set: &PoseSet,
        meta: &SessionMeta,
    ) -> Result<Option<(PoseConfiguration, f64)>, String> {
        let progress = |stage: &str, f: f64| {
            if let Ok(mut p) = s.progress.lock() {
                *p = (stage.to_string(), f);
            }
        };
        let stop = Stop::new(Some(&*s.deleted), Some(self.limits.extract_timeout));
        let t = Instant::now();
        let config = match extract_until(set, &meta.extract, &progress, &stop) {
            Ok(c) => c,
            Err(ExtractError::Cancelled) => {
                tracing::info!("extraction stopped: the session was deleted");
                return Ok(None);
            }
            Err(e) => return Err(format!("extraction: {e}")),
        };
        let extract_s = t.elapsed().as_secs_f64();
        self.metrics.extraction_seconds(extract_s);
        tracing::info!(
            ms = extract_s * 1e3,
            components = config.components,
            "extracted"
        );
        Ok(Some((config, extract_s)))
    }

    /// [`Sessions::extract_now`], then the extraction's transient memory back to the system.
    fn extract_and_trim(&self, s: &Arc<Session>, set: Option<(PoseSet, Asset)>) {
        self.extract_now(s, set);
        crate::service::memory::trim();
    }
}
