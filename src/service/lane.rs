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
}

/// The pool of `lane`.
pub fn pool(lane: Lane) -> &'static rayon::ThreadPool {
    match lane {
        Lane::Interactive => solvers(),
        Lane::Bulk => bulk_solvers(),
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
