//! What a request costs, priced before any of it is done, and where its work runs.
//!
//! The unit is a *vertex-solve*: one vertex through one frame's solve (gradients,
//! right-hand side, back-substitution). A frame of a mesh of V welded vertices is V; a
//! refinement of `n` L-BFGS steps is V × ([`REFINE_SETUP`] + n × [`REFINE_STEP`]);
//! fitting a rig is V × [`RIG_PER_SAMPLE`] per sample it fits to. The constants were
//! measured on the cat ×16 (`examples/work_price.rs`, docs/decisions.md "Work
//! budgets"), so a budget in vertex-solves is a budget in time: about 0.38 µs each on
//! one core of this machine, half that on both.
//!
//! Requests up to [`INTERACTIVE_WORK`] run on the interactive solver pool, the rest on
//! the bulk pool, whose threads run at the lowest CPU priority: the kernel gives a short
//! query the core within its scheduling latency, however long the bulk work is.

use std::net::IpAddr;
use std::sync::Arc;

use dashmap::DashMap;

use super::error::ServiceError;
use super::frames::{AnimationPlan, FramePlan};
pub use super::lane::{Lane, INTERACTIVE_WORK};
use super::sessions::Prepared;
use crate::interp::Interpolation;

/// Vertex-solves of setting up one refinement (targets, normals, the preconditioner's
/// factorization), in solves of the frame.
pub const REFINE_SETUP: u64 = 25;
/// Vertex-solves of one refinement step (L-BFGS direction, line search, energy).
pub const REFINE_STEP: u64 = 3;
/// Vertex-solves per sample of a rig's skin fit (the poses and the in-betweens fitted
/// to: solving them, then eight rounds of weights and motions).
pub const RIG_PER_SAMPLE: u64 = 3;
/// Vertex-solves of `solves` frames and `refinements` refinements of `how.refine` steps
/// over `vertices` vertices.
pub fn units(vertices: usize, solves: usize, refinements: usize, how: Interpolation) -> u64 {
    let per_refinement =
        REFINE_SETUP.saturating_add((how.refine as u64).saturating_mul(REFINE_STEP));
    (vertices as u64).saturating_mul(
        (solves as u64).saturating_add((refinements as u64).saturating_mul(per_refinement)),
    )
}

/// The work of a frames or blend request on a prepared session (grid nodes it kept
/// cost nothing).
pub fn frames_work(p: &Prepared, plan: &FramePlan, how: Interpolation) -> u64 {
    plan_work(p.interp.vertex_count(), plan, how, |from, to, deltas| {
        p.interp.pair_refinements(from, to, deltas, how)
    })
}

/// [`frames_work`] of a job's request before its session is in memory (no grid node
/// counted as kept).
pub fn planned_work(vertices: usize, plan: &FramePlan, how: Interpolation) -> u64 {
    plan_work(vertices, plan, how, |from, to, deltas| {
        crate::interp::refinements_at_most(deltas.iter().map(|&d| (from, to, d)), how)
    })
}

/// The work of `plan` over `vertices` vertices, a pair's refinements counted by
/// `pair_refinements(from, to, deltas)`; each refined blend is one of its own.
fn plan_work(
    vertices: usize,
    plan: &FramePlan,
    how: Interpolation,
    pair_refinements: impl FnOnce(usize, usize, &[f64]) -> usize,
) -> u64 {
    match plan {
        FramePlan::Pair { from, to, deltas } => units(
            vertices,
            deltas.len(),
            pair_refinements(*from, *to, deltas),
            how,
        ),
        FramePlan::Blend { weights } => {
            let r = if how.refine > 0 { weights.len() } else { 0 };
            units(vertices, weights.len(), r, how)
        }
    }
}

/// The work of an animation on a prepared session.
pub fn animation_work(p: &Prepared, plan: &AnimationPlan, how: Interpolation) -> u64 {
    let r = p.interp.keyframe_refinements(&plan.keys, plan.frames, how);
    units(p.interp.vertex_count(), plan.frames, r, how)
}

/// The work of a rig over a mesh of `vertices` vertices and `poses` poses.
pub fn rig_work(vertices: usize, poses: usize) -> u64 {
    let samples = poses + poses.saturating_sub(1).min(crate::interp::RIG_FIT_POSES) * 3;
    (vertices as u64)
        .saturating_mul(samples as u64)
        .saturating_mul(RIG_PER_SAMPLE)
}

/// [`planned_work`] of an animation.
pub fn planned_animation_work(vertices: usize, plan: &AnimationPlan, how: Interpolation) -> u64 {
    let frames = crate::interp::keyframe_pairs(&plan.keys, plan.frames);
    units(
        vertices,
        plan.frames,
        crate::interp::refinements_at_most(frames, how),
        how,
    )
}

/// Refuses `work` over the per-request budget `max` (vertex-solves), naming the flag.
pub fn check_request(work: u64, max: u64, what: &str) -> Result<(), ServiceError> {
    if work > max {
        return Err(ServiceError::too_large(
            format!(
                "{what} is {} M vertex-solves of work (about {:.0} s on one core); at most {} M per request",
                work / 1_000_000,
                seconds(work),
                max / 1_000_000
            ),
            "--max-request-work",
        ));
    }
    Ok(())
}

/// About how long `work` vertex-solves take on one core here.
pub fn seconds(work: u64) -> f64 {
    work as f64 * SECONDS_PER_UNIT
}

/// Seconds of a vertex-solve on one core (the cat ×16's frame alone on one thread,
/// 44 ms over 115,282 vertices, 2026-12-21).
pub const SECONDS_PER_UNIT: f64 = 0.38e-6;

/// The work each client has in flight, bounded by `--max-client-work`: a client that
/// opens many expensive requests at once is told to wait (429) rather than hold every
/// solver. Clients are told apart by their peer address.
pub struct Ledger {
    open: DashMap<IpAddr, u64>,
    max: u64,
}

/// A client's share of the ledger while its request runs; returned when dropped.
pub struct Hold {
    ledger: Arc<Ledger>,
    client: IpAddr,
    work: u64,
}

impl Ledger {
    pub fn new(max: u64) -> Arc<Ledger> {
        Arc::new(Ledger {
            open: DashMap::new(),
            max,
        })
    }

    /// Books `work` for `client`, or refuses when its open work would pass the limit (a
    /// client with nothing open may always start one request within the per-request
    /// budget). Short queries ([`Lane::Interactive`]) are not booked: they never
    /// wait behind the client's own long work.
    pub fn hold(self: &Arc<Ledger>, client: IpAddr, work: u64) -> Result<Hold, ServiceError> {
        if Lane::of(work) == Lane::Interactive {
            return Ok(Hold {
                ledger: self.clone(),
                client,
                work: 0,
            });
        }
        let mut open = self.open.entry(client).or_insert(0);
        if *open > 0 && open.saturating_add(work) > self.max {
            return Err(ServiceError::Busy {
                message: format!(
                    "this client has {} M vertex-solves of work running; with this request's {} M that is over {} M (--max-client-work): retry when one ends",
                    *open / 1_000_000,
                    work / 1_000_000,
                    self.max / 1_000_000
                ),
                retry_after: 1u64.max(seconds(*open).ceil() as u64 / 2),
            });
        }
        *open = open.saturating_add(work);
        Ok(Hold {
            ledger: self.clone(),
            client,
            work,
        })
    }

    /// Work `client` has open.
    pub fn open(&self, client: IpAddr) -> u64 {
        self.open.get(&client).map_or(0, |w| *w)
    }
}

impl Drop for Hold {
    fn drop(&mut self) {
        if self.work == 0 {
            return;
        }
        let gone = match self.ledger.open.get_mut(&self.client) {
            Some(mut w) => {
                *w = w.saturating_sub(self.work);
                *w == 0
            }
            None => false,
        };
        if gone {
            self.ledger.open.remove_if(&self.client, |_, w| *w == 0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_over_its_open_work_waits_and_gets_it_back() {
        let c: IpAddr = "127.0.0.1".parse().unwrap();
        let w = INTERACTIVE_WORK + 1;
        let l = Ledger::new(3 * w);
        let a = l.hold(c, 2 * w).unwrap();
        assert!(matches!(l.hold(c, 2 * w), Err(ServiceError::Busy { .. })));
        // Short queries are not booked; another client has its own account.
        let _q = l.hold(c, INTERACTIVE_WORK).unwrap();
        let other: IpAddr = "10.0.0.1".parse().unwrap();
        let _b = l.hold(other, 2 * w).unwrap();
        drop(a);
        assert_eq!(l.open(c), 0);
        // Alone, one request of any size within the per-request budget may start.
        let _c = l.hold(c, 5 * w).unwrap();
        assert_eq!(l.open(c), 5 * w);
    }

    #[test]
    fn refinement_is_priced_by_its_steps() {
        let how = |refine| Interpolation::new(None, Some(refine)).unwrap();
        assert_eq!(units(1000, 3, 0, how(0)), 3000);
        assert_eq!(
            units(1000, 1, 2, how(16)),
            1000 * (1 + 2 * (REFINE_SETUP + 16 * REFINE_STEP))
        );
        assert_eq!(Lane::of(INTERACTIVE_WORK), Lane::Interactive);
        assert_eq!(Lane::of(INTERACTIVE_WORK + 1), Lane::Bulk);
    }
}
