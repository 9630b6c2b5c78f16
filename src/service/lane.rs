//! The solver pools, and which one a request's work queues on by its price
//! (`work::units`): the frames, the sessions' caches and the admission of work read it.

/// Most work a request may be to run on the interactive pool (~0.1 s on one core,
/// half on both: any frame of the cat, an unrefined frame of the cat ×16).
pub const INTERACTIVE_WORK: u64 = 250_000;

/// Which solver pool a request's work queues on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lane {
    /// Short queries: normal priority.
    Interactive,
    /// Long streams, animations, rigs, jobs: the lowest priority.
    Bulk,
    /// One frame of a large session asked alone while the bulk pool has work: a
    /// thread of its own at the lowest priority, so it shares the cores with a stream's
    /// batches instead of queueing behind them ([`Lane::for_lone_frame`]).
    Lone,
}

impl Lane {
    /// The lane of a request of `work` vertex-solves.
    pub fn of(work: u64) -> Lane {
        if work <= INTERACTIVE_WORK {
            Lane::Interactive
        } else {
            Lane::Bulk
        }
    }

    /// The lane of a request of one frame of `work` vertex-solves: the bulk pool's
    /// when it is idle (both its threads then solve the frame), else
    /// [`Lane::Lone`]. On the bulk pool behind a stream the frame would wait for a
    /// batch to end, and a worker waiting inside the frame's own split would take
    /// the stream's next batch before finishing it (rayon steals while it waits).
    /// At most `LONE_WORK`: a dearer frame (refined, building grid nodes) is long
    /// work and queues with it.
    pub fn for_lone_frame(work: u64) -> Lane {
        match Lane::of(work) {
            Lane::Bulk if work <= LONE_WORK && bulk_jobs() > 0 => Lane::Lone,
            lane => lane,
        }
    }
}

/// Most work one frame may be to take [`Lane::Lone`] (~0.4 s of one core: an
/// unrefined frame of a mesh up to a million vertices).
pub const LONE_WORK: u64 = 4 * INTERACTIVE_WORK;

/// Jobs queued or running on the bulk pool ([`enter`] counts them).
static BULK_JOBS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Jobs queued or running on the bulk pool.
pub fn bulk_jobs() -> usize {
    BULK_JOBS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Counts a job on `lane` from its queueing until the returned guard drops (after it
/// ran, or with it unrun).
pub fn enter(lane: Lane) -> Queued {
    if lane == Lane::Bulk {
        BULK_JOBS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
    Queued(lane)
}

/// A job counted by [`enter`].
pub struct Queued(Lane);

impl Drop for Queued {
    fn drop(&mut self) {
        if self.0 == Lane::Bulk {
            BULK_JOBS.fetch_sub(1, std::sync::atomic::Ordering::Relaxed);
        }
    }
}

/// The pool of `lane`.
pub fn pool(lane: Lane) -> &'static rayon::ThreadPool {
    match lane {
        Lane::Interactive => solvers(),
        Lane::Bulk => bulk_solvers(),
        Lane::Lone => lone_solver(),
    }
}

/// Threads of each solver pool: one per core.
fn threads() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get())
}

/// The pool that solves short queries: one thread per core, normal priority.
pub fn solvers() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads())
            .thread_name(|i| format!("solver-{i}"))
            .build()
            .expect("the solver thread pool")
    })
}

/// The pool of long work (streams, animations, rigs and jobs over
/// [`INTERACTIVE_WORK`]): one thread per core at the lowest priority, so
/// the kernel runs a short query's solver first whenever both want a core, and the
/// bulk work takes every core the queries leave.
pub fn bulk_solvers() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads())
            .thread_name(|i| format!("bulk-{i}"))
            .start_handler(|_| lowest_priority())
            .build()
            .expect("the bulk solver thread pool")
    })
}

/// The pool of [`Lane::Lone`]: one thread at the lowest priority. Its frames run one
/// at a time, FIFO, each on one thread (no split for a stolen half to wait on).
pub fn lone_solver() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .thread_name(|_| "bulk-lone".into())
            .start_handler(|_| lowest_priority())
            .build()
            .expect("the lone-frame solver thread pool")
    })
}

/// Nice 19 for the calling thread (Linux: a thread's nice value is its own).
fn lowest_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: gettid and setpriority only read and set the calling thread's priority.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        if libc::setpriority(libc::PRIO_PROCESS, tid, 19) != 0 {
            tracing::warn!("bulk solver thread: cannot lower its priority");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_frame_goes_beside_the_bulk_work_when_there_is_some() {
        // A bulk job queued or running (counted as on_lane counts it).
        let held = enter(Lane::Bulk);
        assert!(bulk_jobs() >= 1);
        assert_eq!(Lane::for_lone_frame(INTERACTIVE_WORK + 1), Lane::Lone);
        assert_eq!(Lane::for_lone_frame(LONE_WORK), Lane::Lone);
        // Short frames keep the interactive pool; long ones queue with the bulk work.
        assert_eq!(Lane::for_lone_frame(1_000), Lane::Interactive);
        assert_eq!(Lane::for_lone_frame(LONE_WORK + 1), Lane::Bulk);
        drop(held);
        // Its pool is one thread of its own.
        assert_eq!(pool(Lane::Lone).current_num_threads(), 1);
        let name = pool(Lane::Lone).install(|| std::thread::current().name().map(String::from));
        assert_eq!(name.as_deref(), Some("bulk-lone"));
    }
}
