//! A lease on shared storage (a job's runner, a session's extraction claim): one small
//! record that replicas race to create, renew and take over. A directory settles the
//! race with exclusive create and rename (of two renames of the same expired record
//! one fails); object storage with conditional writes: create-if-absent, and
//! replace-if-unchanged on the version (ETag) just read.

use std::io::Write;
use std::path::PathBuf;

use super::id::Id;
use super::objects::Objects;
use crate::mesh::export::write_atomic;

/// Where a lease record lives.
pub enum Place<'a> {
    File(PathBuf),
    Object(&'a Objects, String),
}

impl Place<'_> {
    /// Takes the lease: creates the record if there is none, or replaces it when
    /// `takeable` says the current one may be (expired; unreadable bytes are passed as
    /// they are). Of two replicas racing, one wins.
    pub fn take(&self, lease: &[u8], takeable: impl Fn(&[u8]) -> bool) -> bool {
        // Read first: a lease held elsewhere (the common case) costs one read.
        match self {
            Place::File(p) => {
                let create = || {
                    std::fs::OpenOptions::new()
                        .write(true)
                        .create_new(true)
                        .open(p)
                        .and_then(|mut f| {
                            f.write_all(lease)?;
                            f.sync_all()
                        })
                };
                match std::fs::read(p) {
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => create().is_ok(),
                    Err(_) => false,
                    Ok(current) if takeable(&current) => {
                        let stale = p.with_extension(format!("stale-{}", Id::random()));
                        if std::fs::rename(p, &stale).is_err() {
                            return false; // another taker was first
                        }
                        // What was renamed away must be the record judged: a faster taker
                        // may have replaced it meanwhile. Then its lease is put back
                        // (a link never replaces a newer one) and this taker loses.
                        let moved = std::fs::read(&stale).unwrap_or_default();
                        if moved != current {
                            let _ = std::fs::hard_link(&stale, p);
                            let _ = std::fs::remove_file(&stale);
                            return false;
                        }
                        let _ = std::fs::remove_file(&stale);
                        create().is_ok()
                    }
                    Ok(_) => false,
                }
            }
            Place::Object(objects, key) => match objects.get_versioned(key) {
                Ok(None) => objects.put_new(key, lease).unwrap_or(false),
                Ok(Some((current, version))) if takeable(&current) => {
                    objects.put_if(key, lease, &version).unwrap_or(false)
                }
                Ok(Some(_)) => false,
                Err(e) => {
                    tracing::warn!(key = %key, error = %e, "cannot read a lease");
                    false
                }
            },
        }
    }

    /// Renews the lease if `ours` says the record is still this holder's.
    pub fn renew(&self, lease: &[u8], ours: impl Fn(&[u8]) -> bool) -> bool {
        match self {
            Place::File(p) => {
                std::fs::read(p).is_ok_and(|b| ours(&b)) && write_atomic(p, lease).is_ok()
            }
            Place::Object(objects, key) => match objects.get_versioned(key) {
                // Conditional: a taker that replaced it meanwhile keeps it.
                Ok(Some((current, version))) if ours(&current) => {
                    objects.put_if(key, lease, &version).unwrap_or(false)
                }
                _ => false,
            },
        }
    }

    pub fn release(&self) {
        match self {
            Place::File(p) => {
                let _ = std::fs::remove_file(p);
            }
            Place::Object(objects, key) => {
                let _ = objects.delete(key);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` takers race for an expired lease at `place`: how many win.
    fn race(place: &Place<'_>, n: usize) -> usize {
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
        let dir = tempfile::tempdir().unwrap();
        let objects = Objects::open("memory://").unwrap();
        for round in 0..40 {
            let file = Place::File(dir.path().join(format!("lease-{round}")));
            let object = Place::Object(&objects, format!("jobs/{round}/lease"));
            for place in [file, object] {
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
}
