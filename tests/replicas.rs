//! Two `shapeshift serve` processes sharing one data dir act as two replicas: a session
//! created through one is served by the other, and a job whose runner is killed is
//! taken over by the other once its lease expires, and completes once.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::time::{Duration, Instant};

use harness::*;
use serde_json::json;

const READY: Duration = Duration::from_secs(180);

/// Two servers on one data dir, leases of 1 s (and the temporary dir they live in).
fn two_replicas() -> (tempfile::TempDir, Server, Server) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("shared");
    let a = Server::process(&dir, &["--job-lease", "1s"]);
    let b = Server::process(&dir, &["--job-lease", "1s"]);
    (tmp, a, b)
}

/// A session uploaded to `a`, awaited through `b`; both serve the same frames. Returns
/// its id, the frame query and the frames.
fn shared_session(
    c: &reqwest::blocking::Client,
    a: &Server,
    b: &Server,
) -> (String, String, bytes::Bytes) {
    let id = upload(c, a, &biped_objs(3, 40));
    wait_ready(c, b, &id, READY);
    let q = format!("/v1/sessions/{id}/frames?from=1&to=2&count=5");
    let via_a = c.get(a.url(&q)).send().unwrap().bytes().unwrap();
    let via_b = c.get(b.url(&q)).send().unwrap().bytes().unwrap();
    assert_eq!(via_a, via_b);
    (id, q, via_a)
}

#[test]
fn two_servers_on_one_store_share_sessions_and_take_over_jobs() {
    let (_tmp, a, b) = two_replicas();
    let c = client();
    // A session created through A, polled and served through B.
    let (id, _, _) = shared_session(&c, &a, &b);

    job_outlives_its_runner(&c, a, b, &id, READY);
}

/// A job on two replicas is shared: the one that accepted it runs it, the other helps
/// with its chunks; every frame is solved once, and the result is the frames the
/// direct queries give.
#[test]
fn two_replicas_share_one_job_and_solve_each_frame_once() {
    let (_tmp, a, b) = two_replicas();
    let c = client();
    let (id, _, _) = shared_session(&c, &a, &b);
    let before = [frames_served(&c, &a), frames_served(&c, &b)];
    let body = json!({"session": id, "requests": [
        {"type": "frames", "from": 0, "to": 1, "count": FRAMES},
        {"type": "animation", "keys": [0, 1, 2], "frames": 12},
        {"type": "frames", "from": 1, "to": 2, "count": 40, "format": "ndjson"}
    ]});
    let job = submit_job(&c, &a, &body);
    let t = Instant::now();
    let v = wait_job(&c, &b, &job, READY);
    let wall = t.elapsed();
    assert_eq!(v["attempts"], 1, "{v}");
    assert_eq!(v["progress"]["frames_done"], FRAMES + 12 + 40, "{v}");
    let solved = [
        frames_served(&c, &a) - before[0],
        frames_served(&c, &b) - before[1],
    ];
    notice!("NOTICE: {FRAMES}-frame job in {wall:?}; frames solved by A, B: {solved:?}");
    assert_eq!(
        solved[0] + solved[1],
        (FRAMES + 12 + 40) as f64,
        "each frame once"
    );
    assert!(
        solved[0] > 0.0 && solved[1] > 0.0,
        "both replicas worked: {solved:?}"
    );
    assert!(
        b.log_text().contains("helped with the job"),
        "{}",
        b.log_text()
    );

    let files = untar(&get_bytes(&c, &a, &format!("/v1/jobs/{job}/result")));
    let direct = |q: &str| get_bytes(&c, &a, &format!("/v1/sessions/{id}/{q}"));
    assert_eq!(
        files["000-frames.f32"],
        direct(&format!("frames?from=0&to=1&count={FRAMES}")),
        "the parts, in order"
    );
    let ndjson = direct("frames?from=1&to=2&count=40&format=ndjson");
    assert_eq!(files["002-frames.ndjson"], ndjson);
    assert!(files["001-animation.glb"].starts_with(b"glTF"));
    // The parts and their leases are gone once the result holds them.
    let left = walk(&_tmp.path().join(format!("shared/jobs/{job}")));
    assert!(
        left.iter().all(|p| !p.to_string_lossy().contains("/parts/")
            && !p.to_string_lossy().contains("/leases/")),
        "{left:?}"
    );
}

/// Frames of the shared job: long enough (a few seconds) for the idle replica to join.
const FRAMES: usize = 6000;

/// Replicas without a shared directory: sessions in an object store (`file://`, the
/// same object_store code path as S3), each process with a data dir of its own.
#[test]
fn two_servers_on_one_object_store_share_sessions() {
    let tmp = tempfile::tempdir().unwrap();
    let bucket = tmp.path().join("bucket");
    std::fs::create_dir_all(&bucket).unwrap();
    let url = format!("file://{}", bucket.display());
    let args = ["--store-url", url.as_str()];
    let c = client();
    let a = Server::process(&tmp.path().join("a"), &args);
    let b = Server::process(&tmp.path().join("b"), &args);
    let (id, q, via_a) = shared_session(&c, &a, &b);
    assert_eq!(parse_f32(&via_a).len(), 5);
    // The objects are the store: nothing of the session sits in A's or B's directory
    // but B's cached inputs.
    assert!(bucket.join(format!("sessions/{id}/meta.json")).is_file());
    assert!(bucket.join(format!("sessions/{id}/config.json")).is_file());
    assert!(!tmp.path().join(format!("a/sessions/{id}")).exists());
    assert_eq!(c.get(b.url("/readyz")).send().unwrap().status(), 200);

    // A new replica with an empty data dir serves it after A and B are gone.
    a.kill9();
    b.kill9();
    let fresh = Server::process(&tmp.path().join("c"), &args);
    let listed = json(c.get(fresh.url("/v1/sessions")).send().unwrap());
    assert!(listed.to_string().contains(&id), "{listed}");
    let via_fresh = c.get(fresh.url(&q)).send().unwrap().bytes().unwrap();
    assert_eq!(via_fresh, via_a);

    // Delete removes it from the object store.
    let r = c
        .delete(fresh.url(&format!("/v1/sessions/{id}")))
        .send()
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    let left: Vec<_> = walk(&bucket.join(format!("sessions/{id}")));
    assert!(left.is_empty(), "objects left: {left:?}");
    assert_eq!(
        c.get(fresh.url(&q)).send().unwrap().status(),
        404,
        "deleted session served"
    );
}

/// An extraction cut short by kill -9 on a `file://` store is taken up again by the next
/// process (its claim, a lease in the store, was the dead process's). The store once
/// went through the `object_store` crate's local backend, which has no conditional
/// replace: the dead claim could never be taken and the session stayed queued.
#[test]
fn an_extraction_killed_on_a_file_store_is_resumed_after_a_restart() {
    let tmp = tempfile::tempdir().unwrap();
    let bucket = tmp.path().join("bucket");
    std::fs::create_dir_all(&bucket).unwrap();
    let url = format!("file://{}", bucket.display());
    let args = ["--store-url", url.as_str()];
    let c = client();
    let a = Server::process(&tmp.path().join("a"), &args);
    let id = upload(&c, &a, &biped_objs(5, 72));
    a.kill9();
    let meta: serde_json::Value = serde_json::from_slice(
        &std::fs::read(bucket.join(format!("sessions/{id}/meta.json"))).unwrap(),
    )
    .unwrap();
    if meta["status"] == "ready" {
        notice!("NOTICE: the extraction finished before the kill");
    }
    let b = Server::process(&tmp.path().join("b"), &args);
    let v = wait_ready(&c, &b, &id, READY);
    if meta["status"] != "ready" {
        assert_eq!(v["requeued"], 1, "{v}");
    }
    let r = c
        .get(b.url(&format!("/v1/sessions/{id}/frames?from=0&to=4&count=3")))
        .send()
        .unwrap();
    assert_eq!(parse_f32(&r.bytes().unwrap()).len(), 3);
}

#[test]
fn a_session_deleted_through_one_replica_is_gone_from_both() {
    let (tmp, a, b) = two_replicas();
    let c = client();
    let (id, q, _) = shared_session(&c, &a, &b);
    // A holds it prepared in its cache; B deletes it.
    let r = c
        .delete(b.url(&format!("/v1/sessions/{id}")))
        .send()
        .unwrap();
    assert_eq!(r.status(), 204);
    assert!(!tmp.path().join(format!("shared/sessions/{id}")).exists());
    assert_eq!(c.get(b.url(&q)).send().unwrap().status(), 404);
    // A notices within a third of its lease (1 s).
    let t = Instant::now();
    while c.get(a.url(&q)).send().unwrap().status() != 404 {
        assert!(t.elapsed() < Duration::from_secs(10), "A still serves it");
        std::thread::sleep(Duration::from_millis(50));
    }
    let listed = json(c.get(a.url("/v1/sessions")).send().unwrap());
    assert!(!listed.to_string().contains(&id), "{listed}");
}

/// Files under `dir` (none if it does not exist).
fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .flat_map(|e| {
            if e.path().is_dir() {
                walk(&e.path())
            } else {
                vec![e.path()]
            }
        })
        .collect()
}

/// Polls until the session is extracting (or already ready); returns which.
fn wait_extracting(c: &reqwest::blocking::Client, s: &Server, id: &str) -> String {
    let t = Instant::now();
    loop {
        let v = json(c.get(s.url(&format!("/v1/sessions/{id}"))).send().unwrap());
        if v["status"] == "extracting" || v["status"] == "ready" {
            return v["status"].as_str().unwrap().to_string();
        }
        assert!(t.elapsed() < READY, "never started: {v}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// An extraction is claimed by its replica: the other leaves it alone while the claim
/// is renewed, and takes it over when the claimant dies.
#[test]
fn a_dead_replicas_extraction_is_taken_over_and_a_live_ones_is_not() {
    let (tmp, a, b) = two_replicas();
    let c = client();
    // A lives: B serves the session A extracted, without extracting it again.
    let id = upload(&c, &a, &biped_objs(3, 40));
    let v = wait_ready(&c, &b, &id, READY);
    assert_eq!(v["requeued"], 0, "{v}");
    // A replica starting while A extracts leaves the extraction to A.
    let id = upload(&c, &a, &biped_objs(4, 60));
    wait_extracting(&c, &a, &id);
    let late = Server::process(&tmp.path().join("shared"), &["--job-lease", "1s"]);
    let v = wait_ready(&c, &late, &id, READY);
    assert_eq!(v["requeued"], 0, "{v}");
    let log = late.log_text();
    assert!(
        !log.lines()
            .any(|l| l.contains("re-queued") && l.contains(&id)),
        "{log}"
    );

    // A dies while extracting: B takes over once A's claim is stale.
    let id = upload(&c, &a, &biped_objs(4, 60));
    let killed_while = wait_extracting(&c, &a, &id);
    a.kill9();
    let v = wait_ready(&c, &b, &id, READY);
    if killed_while == "ready" {
        notice!("NOTICE: the extraction finished before its replica was killed");
    } else {
        assert_eq!(v["requeued"], 1, "{v}; log {}", b.log_text());
    }
    let frames = c
        .get(b.url(&format!("/v1/sessions/{id}/frames?from=0&to=3&count=3")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    assert_eq!(parse_f32(&frames).len(), 3);
}

#[test]
fn a_starting_replica_removes_only_what_dead_writers_left() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("shared");
    let sessions = dir.join("sessions");
    let host = shapeshift::process::host_name();
    // In the making by live processes (pid 1 always runs; another host's, young) and
    // left by a dead one (no pid is u32::MAX).
    let live = sessions.join(format!(".incoming-{}~{host}~1", "a".repeat(32)));
    let foreign = sessions.join(format!(".incoming-{}~elsewhere~7", "b".repeat(32)));
    let dead = sessions.join(format!(".incoming-{}~{host}~{}", "c".repeat(32), u32::MAX));
    let jobs = dir.join("jobs");
    let dead_job = jobs.join(format!(".incoming-{}~{host}~{}", "d".repeat(32), u32::MAX));
    let live_job = jobs.join(format!(".incoming-{}~{host}~1", "e".repeat(32)));
    for d in [&live, &foreign, &dead, &dead_job, &live_job] {
        std::fs::create_dir_all(d).unwrap();
    }
    // Started (it prints its address after opening the store).
    let _s = Server::process(&dir, &[]);
    assert!(live.exists() && foreign.exists() && live_job.exists());
    assert!(!dead.exists() && !dead_job.exists());
}
