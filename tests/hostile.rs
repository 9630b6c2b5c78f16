//! Hostile requests against a running service: each is refused before the work it asks
//! for is started (or stopped when asked), with a JSON error, and the server is alive
//! and answering `/healthz` afterwards. One test per finding of the reliability review
//! (F1–F7), plus the contract decisions that came with it. The service runs in the test
//! process (an abort there fails the test binary), and as a `shapeshift serve` process
//! where a test reads its memory or its log.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use common::{glb, quad};
use harness::*;
use serde_json::{json, Value};

const READY: Duration = Duration::from_secs(120);

/// Peak resident memory of the process so far, bytes.
fn peak_rss(pid: u32) -> u64 {
    proc_memory(pid, "VmHWM")
}

fn ready_demo_like(c: &reqwest::blocking::Client, s: &Server) -> String {
    let id = upload(c, s, &biped_objs(3, 40));
    wait_ready(c, s, &id, READY);
    id
}

/// F1: a job's frame count is checked before its deltas are allocated.
#[test]
fn a_job_asking_for_a_trillion_frames_is_refused_and_the_server_lives() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let id = ready_demo_like(&c, &s);
    for count in [1_000_000_000_000u64, 4_294_967_297, 1 << 62, 100_001] {
        let body = json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1, "count": count}]});
        let (code, msg) = error(c.post(s.url("/v1/jobs")).json(&body).send().unwrap(), 413);
        assert_eq!(code, "too_large");
        assert!(
            msg.contains("--max-frames") && msg.contains("request 0"),
            "{msg}"
        );
        alive(&c, &mut s);
    }
    // The same limit on GET …/frames, and as a server setting.
    let r = c
        .get(s.url(&format!(
            "/v1/sessions/{id}/frames?from=0&to=1&count=100001"
        )))
        .send()
        .unwrap();
    error(r, 413);
    alive(&c, &mut s);
}

/// F2: a glTF whose mesh repeats one morph target many times is sized from its JSON.
#[test]
fn a_glb_with_thousands_of_morph_targets_is_refused_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::process(&tmp.path().join("data"), &[]);
    let c = client();
    let (mut j, mut b) = quad();
    let off = b.len();
    b.extend(common::f32_bytes(&[0.0, 0.0, 1.0].repeat(4)));
    j["buffers"][0]["byteLength"] = json!(b.len());
    j["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(json!({"buffer": 0, "byteOffset": off, "byteLength": 48}));
    j["accessors"].as_array_mut().unwrap().push(json!({"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 1.0], "max": [0.0, 0.0, 1.0]}));
    for n in [3_000usize, 100_000] {
        j["meshes"][0]["primitives"][0]["targets"] = json!(vec![json!({"POSITION": 2}); n]);
        let body = glb(&j, &b);
        let t = Instant::now();
        let r = c
            .post(s.url("/v1/sessions"))
            .header("content-type", "model/gltf-binary")
            .body(body)
            .send()
            .unwrap();
        let (code, msg) = error(r, 413);
        assert_eq!(code, "too_large");
        assert!(
            msg.contains("--max-poses") && msg.contains(&format!("{} poses", n + 1)),
            "{msg}"
        );
        assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
        alive(&c, &mut s);
    }
    assert!(
        peak_rss(s.pid()) < 400 << 20,
        "peak RSS {} MB",
        peak_rss(s.pid()) >> 20
    );
}

/// A biped subdivided to ~100k triangles: an extraction of several seconds.
fn slow_poses() -> Vec<(String, Vec<u8>)> {
    use shapeshift::mesh::export::obj_frame;
    use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
    let c = Character::new(CharacterKind::Biped, &CharacterParams::default());
    let mut keys = vec![JointPose::rest(c.part_count())];
    keys.extend((1..8u64).map(|s| c.random_pose(s, &PoseRange::default())));
    let set = shapeshift::mesh::subdivide(&c.pose_set(&keys).unwrap(), 2).unwrap();
    (0..set.pose_count())
        .map(|i| {
            (
                format!("big-{i}.obj"),
                obj_frame(set.layout(), &set.uploaded_positions(set.pose(i))),
            )
        })
        .collect()
}

fn status(c: &reqwest::blocking::Client, s: &Server, id: &str) -> Value {
    json(c.get(s.url(&format!("/v1/sessions/{id}"))).send().unwrap())
}

/// F3: DELETE stops a running extraction; the next upload does not wait behind it.
/// Also the extraction's wall-time budget.
#[test]
fn delete_stops_an_extraction_and_a_budget_ends_a_long_one() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::process(&tmp.path().join("data"), &["--max-upload-mb", "512"]);
    let c = client();
    let big = slow_poses();
    let id = upload(&c, &s, &big);
    let t = Instant::now();
    while status(&c, &s, &id)["progress"]["stage"] != "mean shift" {
        assert!(t.elapsed() < READY, "{}", status(&c, &s, &id));
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(status(&c, &s, &id)["status"], "extracting");
    let r = c
        .delete(s.url(&format!("/v1/sessions/{id}")))
        .send()
        .unwrap();
    assert_eq!(r.status(), 204);
    let deleted = Instant::now();
    // The extraction worker is free again at once: a small upload is ready soon after.
    let small = upload(&c, &s, &biped_objs(2, 24));
    wait_ready(&c, &s, &small, READY);
    let took = deleted.elapsed();
    assert!(
        took < Duration::from_secs(1),
        "the next upload took {took:?}"
    );
    let t = Instant::now();
    while !s.log_text().contains("extraction stopped") {
        assert!(t.elapsed() < Duration::from_secs(5), "{}", s.log_text());
        std::thread::sleep(Duration::from_millis(20));
    }
    alive(&c, &mut s);
    drop(s);

    let mut s = Server::process(
        &tmp.path().join("budget"),
        &["--max-upload-mb", "512", "--extract-timeout", "500ms"],
    );
    let id = upload(&c, &s, &big);
    let t = Instant::now();
    let v = loop {
        let v = status(&c, &s, &id);
        if v["status"] == "failed" {
            break v;
        }
        assert_ne!(v["status"], "ready", "{v}");
        assert!(t.elapsed() < Duration::from_secs(20), "{v}");
        std::thread::sleep(Duration::from_millis(20));
    };
    let why = v["error"].as_str().unwrap();
    assert!(
        why.contains("ran out of time") && why.contains("--extract-timeout"),
        "{why}"
    );
    alive(&c, &mut s);
}

/// F4: tiny bodies that would keep the extraction worker busy for minutes.
#[test]
fn piles_of_repeated_faces_and_huge_polygons_are_refused_at_upload() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let mut pile = b"v 0 0 0\nv 1 0 0\nv 0 1 0\n".to_vec();
    for _ in 0..1_000_000 {
        pile.extend_from_slice(b"f 1 2 3\n");
    }
    let files = vec![
        ("a.obj".to_string(), pile.clone()),
        ("b.obj".to_string(), pile),
    ];
    let t = Instant::now();
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&files, &[]))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(
        msg.contains("a.obj") && msg.contains("1000000 triangles over 3 used vertices"),
        "{msg}"
    );
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
    alive(&c, &mut s);

    let mut polygon = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf".to_vec();
    for k in 0..100_002 {
        polygon.extend_from_slice(format!(" {}", k % 3 + 1).as_bytes());
    }
    polygon.push(b'\n');
    let files = vec![
        ("p.obj".to_string(), polygon.clone()),
        ("q.obj".to_string(), polygon),
    ];
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&files, &[]))
        .send()
        .unwrap();
    let (_, msg) = error(r, 413);
    assert!(
        msg.contains("p.obj") && msg.contains("line 4") && msg.contains("more than 256 corners"),
        "{msg}"
    );
    alive(&c, &mut s);
}

/// F5: a job's outputs stream to the store; its memory does not grow with its frames.
#[test]
fn a_long_job_streams_its_frames_to_the_store() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::process(&tmp.path().join("data"), &[]);
    let c = client();
    let id = upload(&c, &s, &biped_objs(3, 56));
    let v = wait_ready(&c, &s, &id, READY);
    let vertices = v["stats"]["uploaded_vertices"].as_u64().unwrap();
    let before = peak_rss(s.pid());
    let frames = 4000u64;
    let body = json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1, "count": frames}]});
    let r = c.post(s.url("/v1/jobs")).json(&body).send().unwrap();
    assert_eq!(r.status(), 202);
    let job = json(r)["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    loop {
        let v = json(c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap());
        if v["status"] == "done" {
            break;
        }
        assert_eq!(v["error"], Value::Null, "{v}");
        assert!(t.elapsed() < Duration::from_secs(300), "{v}");
        std::thread::sleep(Duration::from_millis(100));
    }
    let output = frames * (12 + 12 * vertices);
    let grew = peak_rss(s.pid()).saturating_sub(before);
    assert!(
        grew < output / 4,
        "RSS grew {} MB for a job of {} MB of frames",
        grew >> 20,
        output >> 20
    );
    // The result holds every frame.
    let mut r = c
        .get(s.url(&format!("/v1/jobs/{job}/result")))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    let mut tar = Vec::new();
    r.read_to_end(&mut tar).unwrap();
    let mut archive = tar::Archive::new(&tar[..]);
    let sizes: Vec<(String, u64)> = archive
        .entries()
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.path().unwrap().to_string_lossy().into_owned(), e.size())
        })
        .collect();
    assert_eq!(
        sizes[1],
        ("000-frames.f32".to_string(), output),
        "{sizes:?}"
    );
    // A DELETE stops a running job at its next frame and removes it from the store.
    let r = c.post(s.url("/v1/jobs")).json(&body).send().unwrap();
    let job = json(r)["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    // Its frames go to part files as they are solved.
    let folder = s.dir.join("jobs").join(&job).join("parts");
    while std::fs::read_dir(&folder).map_or(0, |d| d.count()) == 0 {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the job does not start"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let deleted = Instant::now();
    let r = c.delete(s.url(&format!("/v1/jobs/{job}"))).send().unwrap();
    assert_eq!(r.status(), 204);
    while folder.exists() {
        assert!(
            deleted.elapsed() < Duration::from_secs(1),
            "the job's folder is still there"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(
        c.get(s.url(&format!("/v1/jobs/{job}")))
            .send()
            .unwrap()
            .status(),
        404
    );
    alive(&c, &mut s);
}

/// F6: animation keys and size are bounded before the glb is built.
#[test]
fn animations_with_endless_keys_or_over_the_budget_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &["--max-animation-mb", "8"]);
    let c = client();
    let id = ready_demo_like(&c, &s);
    let keys: Vec<usize> = [0usize, 1, 2].repeat(33_334);
    let body = json!({"keys": keys, "frames": 2000});
    let url = s.url(&format!("/v1/sessions/{id}/animation"));
    let (_, msg) = error(c.post(&url).json(&body).send().unwrap(), 413);
    assert!(
        msg.contains("100002 keys") && msg.contains("--max-keys"),
        "{msg}"
    );
    alive(&c, &mut s);
    let (_, msg) = error(
        c.post(&url)
            .json(&json!({"keys": [0, 1, 2, 0], "frames": 2000}))
            .send()
            .unwrap(),
        413,
    );
    assert!(msg.contains("--max-animation-mb"), "{msg}");
    alive(&c, &mut s);
    // As a job request, too.
    let body =
        json!({"session": id, "requests": [{"type": "animation", "keys": keys, "frames": 2000}]});
    error(c.post(s.url("/v1/jobs")).json(&body).send().unwrap(), 413);
    let body =
        json!({"session": id, "requests": [{"type": "animation", "keys": [0, 1], "frames": 2000}]});
    let (_, msg) = error(c.post(s.url("/v1/jobs")).json(&body).send().unwrap(), 413);
    assert!(msg.contains("--max-animation-mb"), "{msg}");
    // And one that fits is served.
    let r = c
        .post(&url)
        .json(&json!({"keys": [0, 1, 0], "frames": 8}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    alive(&c, &mut s);
}

/// A raw HTTP/1.1 exchange (for heads reqwest would not send).
fn raw(s: &Server, request: &[u8]) -> (u16, String, String) {
    let addr = s.base.trim_start_matches("http://");
    let mut tcp = std::net::TcpStream::connect(addr).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let _ = tcp.write_all(request);
    let mut out = Vec::new();
    let _ = tcp.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head.get(9..12).and_then(|c| c.parse().ok()).unwrap_or(0);
    (status, head.to_ascii_lowercase(), body.to_string())
}

/// F7: the answers hyper makes itself (414, 431, 400) are JSON errors too.
#[test]
fn uri_too_long_and_header_floods_are_answered_with_json() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let long = format!(
        "GET /v1/sessions?x={} HTTP/1.1\r\nHost: x\r\n\r\n",
        "a".repeat(100_000)
    );
    let many: String = (0..200)
        .map(|i| format!("X-{i}: {}\r\n", "b".repeat(100)))
        .collect();
    let large = format!("X-Big: {}\r\n", "c".repeat(500_000));
    for (request, status, code) in [
        (long, 414, "uri_too_long"),
        (
            format!("GET /healthz HTTP/1.1\r\nHost: x\r\n{many}\r\n"),
            431,
            "headers_too_large",
        ),
        (
            format!("GET /healthz HTTP/1.1\r\nHost: x\r\n{large}\r\n"),
            431,
            "headers_too_large",
        ),
        (
            "GET /he\x01lthz HTTP/1.1\r\nHost: x\r\n\r\n".to_string(),
            400,
            "bad_request",
        ),
    ] {
        let (got, head, body) = raw(&s, request.as_bytes());
        assert_eq!(got, status, "{head}");
        assert!(head.contains("content-type: application/json"), "{head}");
        assert!(head.contains("x-shapeshift-replica:"), "{head}");
        let v: Value = serde_json::from_str(&body).unwrap_or_else(|e| panic!("{e}: {body}"));
        assert_eq!(v["error"]["code"], code, "{v}");
        assert_eq!(head.matches("content-length:").count(), 1, "{head}");
        alive(&c, &mut s);
    }
}

/// Contract decisions: integral floats are integers, `null` is refused (leave a field out), δ and
/// blend weights are bounded, and the limits are named.
#[test]
fn integral_numbers_null_fps_and_extrapolation_bounds() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let id = ready_demo_like(&c, &s);
    let url = s.url(&format!("/v1/sessions/{id}/animation"));
    let r = c
        .post(&url)
        .json(&json!({"keys": [0.0, 1, 2.0], "frames": 6.0}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200, "{}", r.text().unwrap());
    let r = c
        .post(&url)
        .json(&json!({"keys": [0, 1], "frames": 6, "fps": null}))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(msg.contains("'fps' is null"), "{msg}");
    let (_, msg) = error(
        c.post(&url)
            .json(&json!({"keys": [0, 1], "frames": 6.5}))
            .send()
            .unwrap(),
        422,
    );
    assert!(msg.contains("6.5"), "{msg}");
    for deltas in ["0,2.5", "-1.5"] {
        let r = c
            .get(s.url(&format!(
                "/v1/sessions/{id}/frames?from=0&to=1&deltas={deltas}"
            )))
            .send()
            .unwrap();
        let (_, msg) = error(r, 400);
        assert!(msg.contains("from -1 to 2"), "{msg}");
    }
    let r = c
        .get(s.url(&format!(
            "/v1/sessions/{id}/frames?from=0&to=1&deltas=-0.5,1.5"
        )))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    let blend = s.url(&format!("/v1/sessions/{id}/blend"));
    let (_, msg) = error(
        c.post(&blend)
            .json(&json!({"weights": [4, -3, 0]}))
            .send()
            .unwrap(),
        400,
    );
    assert!(msg.contains("weights are normalized"), "{msg}");
    let r = c
        .post(&blend)
        .json(&json!({"weights": [1.5, -0.5, 0]}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    let body = json!({"session": id, "requests": [{"type": "frames", "from": 0.0, "to": 1.0, "count": 3.0}]});
    assert_eq!(
        c.post(s.url("/v1/jobs"))
            .json(&body)
            .send()
            .unwrap()
            .status(),
        202
    );
    // A pose that repeats another is accepted with a warning (Horse.glb's base is its
    // target 0).
    let mut files = biped_objs(2, 24);
    files.push(("again.obj".into(), files[0].1.clone()));
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&files, &[]))
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    let v = json(r);
    let w = v["warnings"][0].as_str().unwrap_or_else(|| panic!("{v}"));
    assert!(
        w.contains("pose 2 (again.obj) equals pose 0 (biped-0.obj)"),
        "{w}"
    );
    let plain = upload(&c, &s, &biped_objs(2, 24));
    assert_eq!(status(&c, &s, &plain)["warnings"], json!([]));
    alive(&c, &mut s);
}

/// A job whose outputs would not fit the disk budget is refused at submission.
#[test]
fn a_job_over_the_disk_budget_is_refused_and_names_the_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &["--max-job-mb", "2"]);
    let c = client();
    let id = ready_demo_like(&c, &s);
    let body = json!({"session": id, "requests": [
        {"type": "frames", "from": 0, "to": 1, "count": 10},
        {"type": "frames", "from": 0, "to": 1, "count": 1000, "format": "ndjson"}]});
    let (code, msg) = error(c.post(s.url("/v1/jobs")).json(&body).send().unwrap(), 413);
    assert_eq!(code, "too_large");
    assert!(
        msg.contains("--max-job-mb") && msg.contains("at most 2 MiB"),
        "{msg}"
    );
    let small =
        json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1, "count": 10}]});
    assert_eq!(
        c.post(s.url("/v1/jobs"))
            .json(&small)
            .send()
            .unwrap()
            .status(),
        202
    );
    alive(&c, &mut s);
}

/// A DELETE right after an upload, while its extraction starts writing into the
/// session's folder, removes it (the fuzzer found a 500 here: the folder was not empty).
#[test]
fn a_session_deleted_right_after_its_upload_is_gone() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let files = biped_objs(2, 16);
    for _ in 0..40 {
        let id = upload(&c, &s, &files);
        let r = c
            .delete(s.url(&format!("/v1/sessions/{id}")))
            .send()
            .unwrap();
        assert_eq!(r.status(), 204, "{}", r.text().unwrap());
        assert!(!s.dir.join("sessions").join(&id).exists());
    }
    alive(&c, &mut s);
}

/// Resident memory now, bytes.
fn rss(pid: u32) -> u64 {
    proc_memory(pid, "VmRSS")
}

/// Memory: under a mixed load (frames and blends from four clients, a new upload every
/// half second) resident memory stays within the cache budget plus the fixed overhead
/// docs/decisions.md states (the runtime and one extraction in progress), and returns
/// near it when idle. glibc's per-thread arenas kept freed extraction memory: before
/// `service::memory`, RSS settled at several times the budget and stayed there.
#[test]
fn resident_memory_stays_within_the_cache_budget_under_load() {
    const CACHE_MB: u64 = 16;
    // Measured here (2026-12-14, release): peak RSS 71 MB under this load, 35 MB idle;
    // with `service::memory` switched off, 145 MB under load.
    const LOAD_OVERHEAD_MB: u64 = 96;
    const IDLE_OVERHEAD_MB: u64 = 48;
    let tmp = tempfile::tempdir().unwrap();
    let cache = CACHE_MB.to_string();
    let mut s = Server::process(
        &tmp.path().join("data"),
        &["--cache-mb", &cache, "--queue", "64"],
    );
    let c = client();
    let main = upload(&c, &s, &biped_objs(6, 56));
    wait_ready(&c, &s, &main, READY);
    let until = Instant::now() + Duration::from_secs(12);
    let peak = std::sync::atomic::AtomicU64::new(0);
    let made = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for k in 0..4u64 {
            let (c, s, main) = (&c, &s, &main);
            scope.spawn(move || {
                let mut n = k;
                while Instant::now() < until {
                    n += 1;
                    let r = if n % 2 == 0 {
                        let d = (n % 97) as f64 / 97.0;
                        c.get(s.url(&format!(
                            "/v1/sessions/{main}/frames?from={}&to={}&deltas={d}",
                            n % 6,
                            (n + 1) % 6
                        )))
                        .send()
                        .unwrap()
                    } else {
                        let w: Vec<f64> = (0..6).map(|i| ((n + i) % 5 + 1) as f64).collect();
                        c.post(s.url(&format!("/v1/sessions/{main}/blend")))
                            .json(&json!({"weights": w}))
                            .send()
                            .unwrap()
                    };
                    assert_eq!(r.status(), 200);
                    let _ = r.bytes().unwrap();
                }
            });
        }
        scope.spawn(|| {
            let mut seed = 0;
            while Instant::now() < until {
                seed += 1;
                let mut poses = biped_objs(4 + seed % 3, 48 + 4 * (seed % 3));
                poses.rotate_left(seed % 4);
                made.lock().unwrap().push(upload(&c, &s, &poses));
                std::thread::sleep(Duration::from_millis(500));
            }
        });
        while Instant::now() < until {
            peak.fetch_max(rss(s.pid()), std::sync::atomic::Ordering::Relaxed);
            std::thread::sleep(Duration::from_millis(200));
        }
    });
    for id in made.into_inner().unwrap() {
        wait_ready(&c, &s, &id, READY);
    }
    let peak = peak.into_inner();
    let budget = (CACHE_MB + LOAD_OVERHEAD_MB) << 20;
    assert!(
        peak <= budget,
        "RSS reached {} MB under load; the cache budget is {CACHE_MB} MiB + {LOAD_OVERHEAD_MB} MiB overhead",
        peak >> 20
    );
    // Idle: the cache is all that stays (freed extraction memory is returned).
    std::thread::sleep(Duration::from_secs(2));
    let idle = rss(s.pid());
    assert!(
        idle <= (CACHE_MB + IDLE_OVERHEAD_MB) << 20,
        "RSS {} MB idle after the load; the cache budget is {CACHE_MB} MiB + {IDLE_OVERHEAD_MB} MiB",
        idle >> 20
    );
    notice!(
        "memory under load: peak RSS {} MB, idle {} MB (cache budget {CACHE_MB} MiB)",
        peak >> 20,
        idle >> 20
    );
    alive(&c, &mut s);
}
