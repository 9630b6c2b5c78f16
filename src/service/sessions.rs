//! Sessions: the in-memory index over the store, the bounded extraction queue, and the
//! LRU cache of prepared sessions (pose set + pose configuration + factorization +
//! per-triangle detail), bounded by the bytes they actually hold.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use dashmap::DashMap;
use serde_json::{json, Value};
use tokio::sync::Semaphore;

use super::error::ServiceError;
use super::id::Id;
use super::metrics::Metrics;
use super::storage::{
    ExtractionClaim, SessionMeta, SessionStats, SessionStore, Status, StoreError, StoredInput,
};
use crate::interp::{FrameScratch, Interpolator};
use crate::mesh::import::{
    import_files, import_inputs, BufferResolver, Format, ImportError, ImportOptions, Input,
};
use crate::mesh::PoseSet;
use crate::mms::{extract_until, ExtractError, ExtractParams, PoseConfiguration, Stop};
use crate::process::host_name;
use std::collections::HashMap;

pub fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// Everything a frame query needs, built once per session (or per cache miss).
pub struct Prepared {
    pub set: PoseSet,
    pub config: PoseConfiguration,
    pub interp: Interpolator,
    /// Heap bytes held (pose set + interpolator), the unit of the cache bound.
    pub bytes: usize,
    /// Frame workspaces and welded-position buffers, reused across requests.
    scratch: Mutex<Vec<(FrameScratch, Vec<crate::math::Point>)>>,
}

impl Prepared {
    pub fn build(set: PoseSet, config: PoseConfiguration) -> Result<Prepared, String> {
        let interp = Interpolator::new(&set, &config).map_err(|e| e.to_string())?;
        let bytes = set.heap_bytes()
            + interp.heap_bytes()
            + config.labels.capacity() * 4
            + config.transforms.iter().map(Vec::len).sum::<usize>() * 96;
        Ok(Prepared {
            set,
            config,
            interp,
            bytes,
            scratch: Mutex::new(Vec::new()),
        })
    }

    /// Runs `f` with a frame workspace and a position buffer from the pool.
    pub fn with_scratch<R>(
        &self,
        f: impl FnOnce(&mut (FrameScratch, Vec<crate::math::Point>)) -> R,
    ) -> R {
        let taken = self.scratch.lock().map(|mut v| v.pop()).unwrap_or(None);
        let mut s = taken.unwrap_or_else(|| (self.interp.scratch(), Vec::new()));
        let r = f(&mut s);
        if let Ok(mut v) = self.scratch.lock() {
            if v.len() < 64 {
                v.push(s);
            }
        }
        r
    }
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
    deleted: AtomicBool,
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
            deleted: AtomicBool::new(false),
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

/// A new session's accepted inputs, already imported (so bad input is answered at once).
pub struct NewSession {
    pub files: Vec<(String, Vec<u8>)>,
    pub meta: SessionMeta,
    pub set: PoseSet,
}

/// An uploaded file: the client's name and its bytes.
pub struct Upload {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// External glTF buffers brought as parts, by URI.
struct MemoryBuffers(HashMap<String, Vec<u8>>);

impl BufferResolver for MemoryBuffers {
    fn resolve(&self, uri: &str) -> Option<Vec<u8>> {
        self.0.get(uri).cloned()
    }
}

/// A buffer's URI must be a plain file name: it becomes a file in the store.
pub fn check_buffer_name(name: &str) -> Result<(), ServiceError> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && !name.starts_with("pose-")
        && name
            .bytes()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'_' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(ServiceError::bad_request(format!(
            "buffer part '{}': its file name must be the plain name the glTF refers to (letters, digits, '.', '_', '-')",
            name.chars().take(60).collect::<String>()
        )))
    }
}

/// Imports the uploads (errors name the client's file) and lays out the stored files.
pub fn accept(
    poses: Vec<Upload>,
    buffers: HashMap<String, Vec<u8>>,
    import: ImportOptions,
    extract: ExtractParams,
) -> Result<NewSession, ServiceError> {
    let mut files = Vec::new();
    let mut stored = Vec::new();
    for (k, u) in poses.iter().enumerate() {
        let format = Format::detect(&u.name, &u.bytes).ok_or_else(|| {
            ServiceError::Unsupported(format!("{}: not an OBJ, glTF or glb file", u.name))
        })?;
        let ext = match format {
            Format::Obj => "obj",
            Format::Gltf => "gltf",
            Format::Glb => "glb",
        };
        let file = format!("pose-{k:03}.{ext}");
        stored.push(StoredInput {
            file: file.clone(),
            name: u.name.clone(),
        });
        files.push((file, u.bytes.clone()));
    }
    let inputs: Vec<Input> = poses
        .into_iter()
        .map(|u| Input {
            name: u.name,
            bytes: u.bytes,
        })
        .collect();
    let resolver = MemoryBuffers(buffers);
    let resolvers: Vec<&dyn BufferResolver> = inputs.iter().map(|_| &resolver as _).collect();
    let t = Instant::now();
    let set = import_inputs(&inputs, &resolvers, &import).map_err(|e| match e {
        ImportError::Limit { .. } => ServiceError::TooLarge(e.to_string()),
        e => ServiceError::bad_input(e.to_string()),
    })?;
    let import_ms = t.elapsed().as_secs_f64() * 1e3;
    if set.pose_count() < 2 {
        let names: Vec<&str> = inputs.iter().map(|i| i.name.as_str()).collect();
        return Err(ServiceError::bad_input(format!(
            "{}: {} pose: interpolation needs at least 2 (several files, or one glTF with morph targets or a skinned animation)",
            names.join(", "),
            set.pose_count()
        )));
    }
    let mut names: Vec<String> = resolver.0.keys().cloned().collect();
    names.sort();
    for n in &names {
        files.push((n.clone(), resolver.0[n].clone()));
    }
    let now = now_ms();
    let meta = SessionMeta {
        status: Status::Queued,
        error: None,
        created_ms: now,
        last_used_ms: now,
        inputs: stored,
        buffers: names,
        import,
        extract,
        stats: SessionStats {
            poses: set.pose_count(),
            vertices: set.topology().vertex_count(),
            triangles: set.topology().triangles().len(),
            uploaded_vertices: set.layout().vertex_count,
            components: None,
        },
        timings_ms: [("import".to_string(), import_ms)].into(),
        requeued: 0,
        warnings: repeated_poses(&set),
    };
    for w in &meta.warnings {
        tracing::warn!(warning = %w, "upload");
    }
    Ok(NewSession { files, meta, set })
}

/// A warning per pose that repeats an earlier one exactly (Horse.glb's base is its
/// target 0): it adds nothing to extraction, and interpolating between the two is still.
fn repeated_poses(set: &PoseSet) -> Vec<String> {
    use std::hash::{Hash, Hasher};
    let key = |p: usize| {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for v in set.pose(p) {
            [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()].hash(&mut h);
        }
        h.finish()
    };
    let mut first: HashMap<u64, usize> = HashMap::new();
    let names = set.names();
    let mut out = Vec::new();
    for p in 0..set.pose_count() {
        let q = *first.entry(key(p)).or_insert(p);
        if q != p && set.pose(q) == set.pose(p) {
            out.push(format!(
                "pose {p} ({}) equals pose {q} ({}): it adds nothing to extraction, and frames between the two do not move",
                names[p], names[q]
            ));
        }
    }
    out
}

/// The demo session: the synthetic biped in its rest pose and two random poses, as
/// OBJ uploads (it goes through the same path as a client's upload).
pub fn demo_session() -> Result<NewSession, ServiceError> {
    use crate::mesh::export::obj_frame;
    use crate::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
    let c = Character::new(CharacterKind::Biped, &CharacterParams::default());
    let range = PoseRange::default();
    let keys = [
        JointPose::rest(c.part_count()),
        c.random_pose(1, &range),
        c.random_pose(2, &range),
    ];
    let set = c
        .pose_set(&keys)
        .map_err(|e| ServiceError::internal(format!("demo character: {e}")))?;
    let uploads = (0..keys.len())
        .map(|i| Upload {
            name: format!("biped-pose-{i}.obj"),
            bytes: obj_frame(set.layout(), &set.uploaded_positions(set.pose(i))),
        })
        .collect();
    accept(
        uploads,
        HashMap::new(),
        ImportOptions::default(),
        ExtractParams::default(),
    )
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

    /// This process's claim on an extraction, as of now.
    fn claim(&self) -> ExtractionClaim {
        ExtractionClaim {
            host: host_name().to_string(),
            pid: std::process::id(),
            at_ms: now_ms(),
        }
    }

    /// Takes the session's extraction if no other live process holds it: no claim, or
    /// one older than the lease (its replica died or stalled), or a dead process's on
    /// this host. Conditional in the store: of two replicas, one takes it.
    fn take_claim(&self, id: Id) -> bool {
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
                retry_after: 5,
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
        self.spawn_extraction(s.clone(), Some(new.set));
        Ok(s)
    }

    fn spawn_extraction(self: &Arc<Self>, s: Arc<Session>, set: Option<PoseSet>) {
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

    fn update_meta(&self, s: &Session, f: impl FnOnce(&mut SessionMeta)) {
        let meta = {
            let mut m = s.meta.lock().expect("meta lock");
            f(&mut m);
            m.clone()
        };
        if !s.deleted.load(Relaxed) {
            if let Err(e) = self.store.write_meta(s.id, &meta) {
                tracing::error!(session = %s.id, error = %e, "cannot persist session meta");
            }
        }
    }

    /// The stored inputs of a session, imported again (under this server's limits).
    fn reimport(&self, id: Id, meta: &SessionMeta) -> Result<PoseSet, String> {
        let paths = self
            .store
            .input_paths(id, meta)
            .map_err(|e| e.to_string())?;
        let opts = ImportOptions {
            limits: self.limits.import,
            ..meta.import.clone()
        };
        import_files(&paths, &opts).map_err(|e| e.to_string())
    }

    /// Imports (if not given), extracts, stores the configuration, prepares and caches.
    fn extract_now(&self, s: &Arc<Session>, set: Option<PoseSet>) {
        if s.deleted.load(Relaxed) {
            return;
        }
        let span = tracing::info_span!("extract", session = %s.id);
        let _enter = span.enter();
        let fail = |why: String| {
            tracing::warn!(error = %why, "session failed");
            self.update_meta(s, |m| {
                m.status = Status::Failed;
                m.error = Some(why);
            });
        };
        self.update_meta(s, |m| m.status = Status::Extracting);
        let meta = s.meta();
        let t = Instant::now();
        let (set, reimport_ms) = match set {
            Some(set) => (set, None),
            None => match self.reimport(s.id, &meta) {
                Ok(set) => (set, Some(t.elapsed().as_secs_f64() * 1e3)),
                Err(e) => return fail(format!("re-reading the stored inputs: {e}")),
            },
        };
        let t = Instant::now();
        let progress = |stage: &str, f: f64| {
            if let Ok(mut p) = s.progress.lock() {
                *p = (stage.to_string(), f);
            }
        };
        // A delete stops the extraction at its next check (and frees its memory); the
        // wall-time budget fails it with the reason.
        let stop = Stop::new(Some(&s.deleted), Some(self.limits.extract_timeout));
        let config = match extract_until(&set, &meta.extract, &progress, &stop) {
            Ok(c) => c,
            Err(ExtractError::Cancelled) => {
                tracing::info!("extraction stopped: the session was deleted");
                return;
            }
            Err(e) => return fail(format!("extraction: {e}")),
        };
        let extract_s = t.elapsed().as_secs_f64();
        self.metrics.extraction_seconds(extract_s);
        tracing::info!(
            ms = extract_s * 1e3,
            components = config.components,
            "extracted"
        );
        if s.deleted.load(Relaxed) {
            return;
        }
        let bytes = serde_json::to_vec(&config).expect("a configuration serializes");
        if let Err(e) = self.store.write_config(s.id, &bytes) {
            return fail(format!("cannot store the pose configuration: {e}"));
        }
        let components = config.components;
        let t = Instant::now();
        let prepared = match Prepared::build(set, config) {
            Ok(p) => p,
            Err(e) => return fail(format!("preparing the interpolation: {e}")),
        };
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
    }

    /// [`Sessions::extract_now`], then the extraction's transient memory back to the system.
    fn extract_and_trim(&self, s: &Arc<Session>, set: Option<PoseSet>) {
        self.extract_now(s, set);
        super::memory::trim();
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
            let set = this
                .reimport(session.id, &meta)
                .map_err(|e| format!("re-reading the stored inputs: {e}"))?;
            let bytes = this
                .store
                .read_config(session.id)
                .map_err(|e| e.to_string())?;
            let config: PoseConfiguration = serde_json::from_slice(&bytes)
                .map_err(|e| format!("stored pose configuration: {e}"))?;
            let p = Prepared::build(set, config)?;
            tracing::info!(session = %session.id, ms = t.elapsed().as_secs_f64() * 1e3, "rebuilt from the store");
            Ok::<_, String>(p)
        })
        .await
        .map_err(|e| ServiceError::internal(format!("rebuild task: {e}")))?
        .map_err(|e| ServiceError::internal(format!("session {}: {e}", s.id)))?;
        self.metrics.cache_rebuilds.fetch_add(1, Relaxed);
        let p = Arc::new(built);
        self.insert_cache(s, p.clone());
        Ok(p)
    }

    /// Caches `p` for `s`, then evicts least recently used others while over budget
    /// (the newest entry stays even if it alone exceeds the budget).
    fn insert_cache(&self, s: &Arc<Session>, p: Arc<Prepared>) {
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

    fn evict(&self, s: &Session) {
        if let Some(o) = s.prepared.lock().expect("cache slot").take() {
            self.cache_bytes.fetch_sub(o.bytes, Relaxed);
            self.metrics.cache_evictions.fetch_add(1, Relaxed);
            tracing::info!(session = %s.id, bytes = o.bytes, "evicted from the cache");
        }
    }

    /// Removes a session from memory and disk.
    pub fn delete(&self, id: Id) -> Result<(), ServiceError> {
        // Through `get`: a session another replica created is deleted here too.
        let s = self.get(id)?;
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
    pub fn counts(&self) -> Vec<(&'static str, usize)> {
        let mut c = [0usize; 4];
        for e in self.map.iter() {
            c[e.value().status() as usize] += 1;
        }
        vec![
            ("queued", c[0]),
            ("extracting", c[1]),
            ("ready", c[2]),
            ("failed", c[3]),
        ]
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

    /// The JSON of `GET /v1/sessions/{id}`.
    pub fn view(&self, s: &Session) -> Value {
        let m = s.meta();
        let (stage, fraction) = s.progress.lock().map(|p| p.clone()).unwrap_or_default();
        let used = s.last_used_ms.load(Relaxed);
        let cached = s.cached();
        let progress = match m.status {
            Status::Ready => json!({"stage": "done", "fraction": 1.0}),
            Status::Queued => json!({"stage": "queued", "fraction": 0.0}),
            _ => json!({"stage": stage, "fraction": fraction}),
        };
        let timings: BTreeMap<String, f64> = m.timings_ms.clone();
        json!({
            "id": s.id.to_string(),
            "status": m.status,
            "error": m.error,
            "progress": progress,
            "stats": m.stats,
            "timings_ms": timings,
            "inputs": m.inputs.iter().map(|i| &i.name).collect::<Vec<_>>(),
            "warnings": m.warnings,
            "options": {"import": m.import, "extract": m.extract},
            "created_ms": m.created_ms,
            "last_used_ms": used,
            "expires_ms": used + self.limits.ttl.as_millis() as u64,
            "requeued": m.requeued,
            "cached": cached.is_some(),
            "memory_bytes": cached.map(|p| p.bytes),
        })
    }
}
