//! Which solver pool a request's work queues on, by its price (`work::units`): the
//! frames' pools and the admission of work both read it.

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
