//! Two `shapeshift serve` processes sharing one data dir act as two replicas: a session
//! created through one is served by the other, and a job whose runner is killed is
//! taken over by the other once its lease expires, and completes once.

mod common;
#[path = "service/harness.rs"]
mod harness;

use std::time::{Duration, Instant};

use harness::*;
use serde_json::{json, Value};

const READY: Duration = Duration::from_secs(180);

fn replica(c: &reqwest::blocking::Client, s: &Server) -> String {
    json(c.get(s.url("/healthz")).send().unwrap())["replica"]
        .as_str()
        .unwrap()
        .to_string()
}

#[test]
fn two_servers_on_one_store_share_sessions_and_take_over_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("shared");
    let c = client();
    let a = Server::start(&dir, &["--job-lease", "1s"]);
    let b = Server::start(&dir, &["--job-lease", "1s"]);
    // A session created through A, polled and served through B.
    let id = upload(&c, &a, &biped_objs(3, 40));
    wait_ready(&c, &b, &id, READY);
    let q = format!("/v1/sessions/{id}/frames?from=1&to=2&count=5");
    let via_a = c.get(a.url(&q)).send().unwrap().bytes().unwrap();
    let via_b = c.get(b.url(&q)).send().unwrap().bytes().unwrap();
    assert_eq!(via_a, via_b);

    // A job accepted by A; whichever replica holds its lease is killed mid-run.
    let body = json!({"session": id, "requests": [
        {"type": "frames", "from": 1, "to": 2, "count": 30},
        {"type": "frames", "from": 0, "to": 1, "count": 1500}
    ]});
    let r = c.post(a.url("/v1/jobs")).json(&body).send().unwrap();
    assert_eq!(r.status(), 202);
    let job = json(r)["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    let runner = loop {
        let v = json(c.get(b.url(&format!("/v1/jobs/{job}"))).send().unwrap());
        if !v["outputs"].as_array().unwrap().is_empty() {
            if let Some(r) = v["runner"].as_str() {
                break r.to_string();
            }
        }
        assert!(t.elapsed() < READY, "job not started: {v}");
        std::thread::sleep(Duration::from_millis(20));
    };
    let (ra, rb) = (replica(&c, &a), replica(&c, &b));
    let survivor = if runner == ra {
        a.kill9();
        b
    } else {
        assert_eq!(runner, rb);
        b.kill9();
        a
    };
    let t = Instant::now();
    let v: Value = loop {
        let v = json(
            c.get(survivor.url(&format!("/v1/jobs/{job}")))
                .send()
                .unwrap(),
        );
        if v["status"] == "done" {
            break v;
        }
        assert_ne!(v["status"], "failed", "{v}");
        assert!(
            t.elapsed() < READY,
            "not taken over: {v}; log {}",
            survivor.log_text()
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let finished_mid_run = v["attempts"] == 1;
    if finished_mid_run {
        eprintln!("NOTICE: the job finished before its runner was killed");
    } else {
        assert_eq!(v["attempts"], 2, "{v}");
    }
    assert_eq!(v["progress"]["frames_done"], 1530);
    let tar = c
        .get(survivor.url(&format!("/v1/jobs/{job}/result")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let mut files = std::collections::BTreeMap::new();
    let mut archive = tar::Archive::new(&tar[..]);
    for e in archive.entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().to_string_lossy().into_owned();
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut e, &mut bytes).unwrap();
        files.insert(name, bytes);
    }
    assert_eq!(parse_f32(&files["000-frames.f32"]).len(), 30);
    let direct = c
        .get(survivor.url(&format!("/v1/sessions/{id}/frames?from=0&to=1&count=1500")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    assert_eq!(
        files["001-frames.f32"],
        direct.to_vec(),
        "each frame once, in order"
    );
}
