//! A lease on shared storage (a job's runner, a session's extraction claim): one small
//! record that replicas race to create, renew and take over, over any [`Backend`]:
//! create-if-absent, and replace-if-unchanged on the version just read (a directory
//! settles that race by rename, object storage by `If-Match` on the ETag).

use super::Backend;

/// The lease record at `key`.
pub struct Lease<'a> {
    backend: &'a dyn Backend,
    key: String,
}

impl<'a> Lease<'a> {
    pub fn new(backend: &'a dyn Backend, key: String) -> Lease<'a> {
        Lease { backend, key }
    }

    /// Takes the lease: creates the record if there is none, or replaces it when
    /// `takeable` says the current one may be (expired; unreadable bytes are passed as
    /// they are). Of two replicas racing, one wins.
    pub fn take(&self, lease: &[u8], takeable: impl Fn(&[u8]) -> bool) -> bool {
        // Read first: a lease held elsewhere (the common case) costs one read.
        match self.backend.get_versioned(&self.key) {
            Ok(None) => self.backend.put_new(&self.key, lease).unwrap_or(false),
            Ok(Some((current, version))) if takeable(&current) => self
                .backend
                .put_if(&self.key, lease, &version)
                .unwrap_or(false),
            Ok(Some(_)) => false,
            Err(e) => {
                tracing::warn!(key = %self.key, error = %e, "cannot read a lease");
                false
            }
        }
    }

    /// Renews the lease if `ours` says the record is still this holder's. Conditional:
    /// a taker that replaced it meanwhile keeps it.
    pub fn renew(&self, lease: &[u8], ours: impl Fn(&[u8]) -> bool) -> bool {
        match self.backend.get_versioned(&self.key) {
            Ok(Some((current, version))) if ours(&current) => self
                .backend
                .put_if(&self.key, lease, &version)
                .unwrap_or(false),
            _ => false,
        }
    }

    pub fn release(&self) {
        let _ = self.backend.delete(&self.key);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` takers race for an expired lease at `place`: how many win.
    fn race(place: &Lease<'_>, n: usize) -> usize {
        std::thread::scope(|s| {
            let takers: Vec<_> = (0..n)
                .map(|k| {
                    s.spawn(move || {
                        let mine = format!("taker {k}");
                        place.take(mine.as_bytes(), |cur| cur == b"expired")
                    })
                })
                .collect();
            takers
                .into_iter()
                .filter_map(|t| t.join().unwrap().then_some(()))
                .count()
        })
    }

    #[test]
    fn of_racing_takers_exactly_one_wins() {
        let tmp = tempfile::tempdir().unwrap();
        let backends = super::super::tests::backends(tmp.path());
        for round in 0..40 {
            for b in &backends {
                let place = Lease::new(&**b, format!("jobs/{round}/lease"));
                assert!(place.take(b"expired", |_| false), "a free lease is taken");
                assert_eq!(race(&place, 6), 1, "round {round}");
                // The winner holds it; a renewal by another fails, by the winner works.
                assert!(!place.renew(b"x", |cur| cur == b"expired"));
                assert!(place.renew(b"held", |cur| cur.starts_with(b"taker")));
                assert_eq!(race(&place, 3), 0, "a held lease is not taken");
                place.release();
            }
        }
    }

    /// A renewal never shows a reader a missing or half-written record (a replica that
    /// started then would have taken a live lease as free).
    #[test]
    fn readers_always_see_a_whole_lease_while_it_is_renewed() {
        let tmp = tempfile::tempdir().unwrap();
        for b in super::super::tests::backends(tmp.path()) {
            let lease = Lease::new(&*b, "jobs/x/lease".into());
            assert!(lease.take(b"holder 0000", |_| false));
            let stop = std::sync::atomic::AtomicBool::new(false);
            std::thread::scope(|s| {
                s.spawn(|| {
                    for k in 0..300 {
                        let mine = format!("holder {k:04}");
                        assert!(lease.renew(mine.as_bytes(), |c| c.starts_with(b"holder")));
                    }
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                });
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let seen = b.get("jobs/x/lease").unwrap();
                    let seen = seen.expect("the lease is always there");
                    assert_eq!(seen.len(), 11, "{}: {seen:?}", b.location());
                    assert!(!lease.take(b"taker", |_| false), "a held lease was taken");
                }
            });
        }
    }
}
