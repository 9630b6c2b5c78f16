//! One client cannot hold the service (issue 33): every request is priced before it
//! is worked on, short queries are not held behind long ones, abandoned work stops,
//! connections are bounded in time and number, bad coordinates and node graphs are
//! refused, URL bodies are spooled to disk, and shutdown has a deadline. One test per
//! finding (F1–F9); each ends with `/healthz` answering. Servers that are measured
//! (CPU, memory, signals) run as `shapeshift serve` processes.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use common::{glb, quad};
use harness::*;
use serde_json::{json, Value};

const READY: Duration = Duration::from_secs(180);

/// CPU seconds the process has used (user + system), from /proc.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime), counted from the state (field 3).
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    ticks / 100.0
}

/// CPU seconds used over the next `d`.
fn cpu_over(pid: u32, d: Duration) -> f64 {
    let a = cpu_seconds(pid);
    std::thread::sleep(d);
    cpu_seconds(pid) - a
}

fn rss_mb(pid: u32, field: &str) -> f64 {
    proc_memory(pid, field) as f64 / (1 << 20) as f64
}

fn ready_biped(
    c: &reqwest::blocking::Client,
    s: &Server,
    poses: usize,
    res: usize,
) -> (String, u64) {
    let id = upload(c, s, &biped_objs(poses, res));
    let v = wait_ready(c, s, &id, READY);
    (id, v["stats"]["vertices"].as_u64().unwrap())
}

/// The extrapolated δ of a hog: frames outside the δ grid, each refined on its own.
const HOG_DELTAS: &str = "1.1,1.2,1.3,1.4,1.5,1.6,1.7,1.8,1.9";

/// Vertex-solves of the hog over `v` vertices at 64 steps (service::work's prices).
fn hog_work(v: u64) -> u64 {
    9 * v * (1 + 25 + 3 * 64)
}

/// F1: work is priced before it is done: a request over `--max-request-work` is
/// refused naming it (frames, blends, animations, rigs, jobs), a client's third long
/// request over `--max-client-work` waits (429), and a short query beside two long
/// refined streams is answered at once.
#[test]
fn requests_are_priced_and_a_short_query_is_not_held_behind_long_ones() {
    let tmp = tempfile::tempdir().unwrap();
    // Priced first with a small budget.
    let mut s = Server::process(&tmp.path().join("a"), &["--max-request-work", "5"]);
    let c = client();
    let (id, v) = ready_biped(&c, &s, 3, 80);
    assert!(hog_work(v) > 5_000_000, "{v} vertices");
    let hog = format!("/v1/sessions/{id}/frames?from=0&to=1&deltas={HOG_DELTAS}&refine=64");
    let t = Instant::now();
    let (code, msg) = error(c.get(s.url(&hog)).send().unwrap(), 413);
    assert_eq!(code, "too_large");
    assert!(
        msg.contains("--max-request-work") && msg.contains("vertex-solves"),
        "{msg}"
    );
    assert!(
        t.elapsed() < Duration::from_secs(2),
        "priced, not worked: {:?}",
        t.elapsed()
    );
    let blends: Vec<Vec<f64>> = (0..40).map(|k| vec![1.0, k as f64 / 40.0, 0.5]).collect();
    let r = c
        .post(s.url(&format!("/v1/sessions/{id}/blend")))
        .json(&json!({"weights": blends, "refine": 64}))
        .send()
        .unwrap();
    assert!(error(r, 413).1.contains("--max-request-work"));
    let keys: Vec<usize> = (0..200).map(|k| k % 3).collect();
    let r = c
        .post(s.url(&format!("/v1/sessions/{id}/animation")))
        .json(&json!({"keys": keys, "frames": 400, "refine": 64}))
        .send()
        .unwrap();
    assert!(error(r, 413).1.contains("--max-request-work"));
    let body = json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1, "count": 10, "refine": 0}]});
    assert_eq!(
        c.post(s.url("/v1/jobs"))
            .json(&body)
            .send()
            .unwrap()
            .status(),
        202
    );
    alive(&c, &mut s);
    drop(s);

    // Fair sharing, with the default budget and two long requests' worth per client.
    let per_client = (hog_work(v) * 5 / 2 / 1_000_000).max(1).to_string();
    let mut s = Server::process(&tmp.path().join("b"), &["--max-client-work", &per_client]);
    let (id, _) = ready_biped(&c, &s, 3, 80);
    let (small, _) = ready_biped(&c, &s, 3, 12);
    let hog = format!("/v1/sessions/{id}/frames?from=0&to=1&deltas={HOG_DELTAS}&refine=64");
    let long: Vec<_> = (0..2)
        .map(|_| {
            let (c, url) = (client(), s.url(&hog));
            std::thread::spawn(move || {
                let t = Instant::now();
                let bytes = c.get(url).send().unwrap().bytes().unwrap();
                (bytes.len(), t.elapsed())
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    // A third long request of the same client waits for one of them to end.
    let (code, msg) = error(c.get(s.url(&hog)).send().unwrap(), 429);
    assert_eq!(code, "queue_full");
    assert!(msg.contains("--max-client-work"), "{msg}");
    let frame = s.url(&format!(
        "/v1/sessions/{small}/frames?from=0&to=1&deltas=0.5"
    ));
    let mut ms: Vec<f64> = (0..20)
        .map(|_| {
            let t = Instant::now();
            assert_eq!(c.get(&frame).send().unwrap().status(), 200);
            let d = t.elapsed().as_secs_f64() * 1e3;
            std::thread::sleep(Duration::from_millis(100));
            d
        })
        .collect();
    ms.sort_by(|a, b| a.total_cmp(b));
    let p95 = ms[ms.len() * 95 / 100 - 1];
    for h in long {
        let (len, took) = h.join().unwrap();
        assert!(len > 0);
        println!("a long refined stream: 9 frames in {took:?}");
        assert!(
            took > Duration::from_secs(3),
            "the hogs were long: {took:?}"
        );
    }
    println!("short frame beside two long refined streams: median {:.1} ms, p95 {p95:.1} ms, max {:.1} ms", ms[ms.len() / 2], ms[ms.len() - 1]);
    assert!(p95 < 250.0, "p95 {p95:.1} ms: {ms:?}");
    alive(&c, &mut s);
}

/// F2 and F3: work nobody waits for stops: an animation past the request timeout,
/// a stream whose client went away, a rig whose client gave up, and an animation
/// whose session is deleted.
#[test]
fn abandoned_work_stops_on_every_path() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::process(&tmp.path().join("data"), &["--request-timeout", "2s"]);
    let c = client();
    let pid = s.pid();
    let (id, _) = ready_biped(&c, &s, 3, 80);
    let idle = cpu_over(pid, Duration::from_millis(500));
    // F2: an animation past its deadline (a random walk over the poses, refined).
    let keys: Vec<usize> = (0..60).map(|k| (k * 7 + k / 3) % 3).collect();
    let anim = json!({"keys": keys, "frames": 90, "refine": 64});
    let t = Instant::now();
    let r = c
        .post(s.url(&format!("/v1/sessions/{id}/animation")))
        .json(&anim)
        .send()
        .unwrap();
    assert_eq!(error(r, 503).0, "timeout");
    assert!(t.elapsed() < Duration::from_secs(4), "{:?}", t.elapsed());
    std::thread::sleep(Duration::from_millis(1000));
    let after = cpu_over(pid, Duration::from_secs(2));
    println!("CPU over 2 s after a timed-out animation: {after:.2} s (idle {idle:.2} s per 0.5 s)");
    assert!(
        after < 0.4,
        "the animation went on: {after:.2} CPU-seconds in 2 s"
    );

    // A stream whose client goes away after its first frame.
    let hog = s.url(&format!(
        "/v1/sessions/{id}/frames?from=0&to=1&deltas={HOG_DELTAS}&refine=64&format=ndjson"
    ));
    let mut r = c.get(&hog).send().unwrap();
    let mut first = [0u8; 16];
    r.read_exact(&mut first).unwrap();
    drop(r);
    std::thread::sleep(Duration::from_millis(1500));
    let after = cpu_over(pid, Duration::from_secs(2));
    println!("CPU over 2 s after a stream's client left: {after:.2} s");
    assert!(
        after < 0.4,
        "the stream went on: {after:.2} CPU-seconds in 2 s"
    );

    // F3: eight rigs at once whose clients give up after 200 ms.
    let gave_up: Vec<_> = (0..8)
        .map(|_| {
            let url = s.url(&format!("/v1/sessions/{id}/rig?keys=0,1,2,0&frames=48"));
            std::thread::spawn(move || {
                let quick = reqwest::blocking::Client::builder()
                    .timeout(Duration::from_millis(200))
                    .build()
                    .unwrap();
                quick.get(url).send().is_err()
            })
        })
        .collect();
    for g in gave_up {
        assert!(
            g.join().unwrap(),
            "a rig answered within 200 ms: too small to test"
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    let after = cpu_over(pid, Duration::from_secs(2));
    println!("CPU over 2 s after 8 rig clients gave up: {after:.2} s");
    assert!(
        after < 0.4,
        "the rigs went on: {after:.2} CPU-seconds in 2 s"
    );

    // A DELETE stops an animation of the session at once.
    let anim = json!({"keys": [0, 1, 2, 0], "frames": 60, "refine": 64});
    let url = s.url(&format!("/v1/sessions/{id}/animation"));
    let running = {
        let c = client();
        std::thread::spawn(move || {
            let t = Instant::now();
            let status = c.post(url).json(&anim).send().unwrap().status().as_u16();
            (status, t.elapsed())
        })
    };
    std::thread::sleep(Duration::from_millis(400));
    let t = Instant::now();
    assert_eq!(
        c.delete(s.url(&format!("/v1/sessions/{id}")))
            .send()
            .unwrap()
            .status(),
        204
    );
    let (status, _) = running.join().unwrap();
    let stopped = t.elapsed();
    println!("an animation stopped {stopped:?} after its session's DELETE ({status})");
    assert_eq!(status, 404);
    assert!(stopped < Duration::from_secs(1), "{stopped:?}");
    alive(&c, &mut s);
}

/// Sends `bytes` on a new connection and says whether the server closed it within `d`.
fn closed_within(s: &Server, bytes: &[u8], d: Duration) -> bool {
    let mut tcp = TcpStream::connect(s.base.trim_start_matches("http://")).unwrap();
    tcp.write_all(bytes).unwrap();
    tcp.set_read_timeout(Some(d)).unwrap();
    let mut buf = Vec::new();
    tcp.read_to_end(&mut buf).is_ok()
}

/// The status line a connection that sends `bytes` is answered with (None: closed
/// without an answer).
fn status_line(s: &Server, bytes: &[u8]) -> Option<String> {
    let mut tcp = TcpStream::connect(s.base.trim_start_matches("http://")).ok()?;
    tcp.write_all(bytes).ok()?;
    tcp.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut buf = Vec::new();
    let _ = tcp.read_to_end(&mut buf);
    let text = String::from_utf8_lossy(&buf);
    text.lines()
        .next()
        .filter(|l| !l.is_empty())
        .map(str::to_owned)
}

/// F4: slow-header, silent and idle keep-alive connections are closed after their
/// timeouts; at the connection cap `/healthz` and `/readyz` still answer and other
/// requests get a JSON 503; memory comes back after a flood.
#[test]
fn connections_are_bounded_in_time_and_number() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::process(
        &tmp.path().join("data"),
        &[
            "--header-timeout",
            "3s",
            "--keep-alive-timeout",
            "2s",
            "--max-connections",
            "100",
        ],
    );
    let c = client();
    // Silent, slow header, idle keep-alive.
    assert!(closed_within(&s, b"", Duration::from_secs(5)));
    assert!(closed_within(
        &s,
        b"GET /healthz HTTP/1.1\r\nHo",
        Duration::from_secs(5)
    ));
    let t = Instant::now();
    assert!(closed_within(
        &s,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n",
        Duration::from_secs(5)
    ));
    assert!(
        t.elapsed() >= Duration::from_millis(1900),
        "kept alive {:?}",
        t.elapsed()
    );
    // A flood of silent connections past the cap.
    let pid = s.pid();
    let before = rss_mb(pid, "VmRSS");
    let opened = Instant::now();
    let flood: Vec<TcpStream> = (0..600)
        .filter_map(|_| TcpStream::connect(s.base.trim_start_matches("http://")).ok())
        .collect();
    // A probe right behind the flood, while silent ones still hold the probes'
    // places: its request line is seen on accept, and it is answered.
    let line = status_line(&s, b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n");
    println!(
        "a probe {:?} after a flood of {} began: {line:?}",
        opened.elapsed(),
        flood.len()
    );
    assert_eq!(line.as_deref(), Some("HTTP/1.1 200 OK"));
    // The probes' places are free again once the flood's silent ones time out.
    std::thread::sleep(Duration::from_millis(800));
    let during = rss_mb(pid, "VmRSS");
    let t = Instant::now();
    let probe = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(5))
        .build()
        .unwrap();
    let h = probe.get(s.url("/healthz")).send().unwrap();
    assert_eq!(h.status(), 200);
    assert_eq!(probe.get(s.url("/readyz")).send().unwrap().status(), 200);
    println!("/healthz at the cap in {:?}", t.elapsed());
    let r = probe.get(s.url("/v1/sessions")).send().unwrap();
    assert_eq!(error(r, 503).0, "too_many_connections");
    drop(flood);
    std::thread::sleep(Duration::from_secs(4));
    // The flood's connections time out; what they held is given back.
    let after = rss_mb(pid, "VmRSS");
    println!("RSS before a 600-connection flood {before:.0} MB, during {during:.0} MB, after {after:.0} MB");
    assert!(after < before + 30.0, "{before:.0} → {after:.0} MB");
    assert_eq!(c.get(s.url("/v1/sessions")).send().unwrap().status(), 200);
    alive(&c, &mut s);
}

/// F5: a coordinate past f32 is refused with its file, line and vertex; a frame the
/// motion carries past f32 is refused, never sent as `inf` (f32, ndjson, glb).
#[test]
fn coordinates_past_f32_are_refused_and_frames_are_never_infinite() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let mut poses = biped_objs(2, 12);
    let bad =
        String::from_utf8(poses[1].1.clone())
            .unwrap()
            .replacen("v ", "v 1e39 1e39 1e39 #", 1);
    poses[1].1 = bad.into_bytes();
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&poses, &[]))
        .send()
        .unwrap();
    let (code, msg) = error(r, 422);
    assert_eq!(code, "bad_input");
    assert!(
        msg.contains("biped-1.obj") && msg.contains("line") && msg.contains("vertex 0"),
        "{msg}"
    );
    // Poses within f32, far out and moved further: δ = 2 lands past f32.
    let moved: Vec<(String, Vec<u8>)> = biped_objs(2, 12)
        .into_iter()
        .enumerate()
        .map(|(i, (n, b))| {
            let shift = if i == 0 { 2.9e38 } else { 3.3e38 };
            let text: String = String::from_utf8(b)
                .unwrap()
                .lines()
                .map(|l| match l.strip_prefix("v ") {
                    Some(xyz) => {
                        let c: Vec<f64> =
                            xyz.split_whitespace().map(|x| x.parse().unwrap()).collect();
                        format!(
                            "v {} {} {}\n",
                            c[0] * 1e37 + shift,
                            c[1] * 1e37,
                            c[2] * 1e37
                        )
                    }
                    None => format!("{l}\n"),
                })
                .collect();
            (n, text.into_bytes())
        })
        .collect();
    let id = upload(&c, &s, &moved);
    wait_ready(&c, &s, &id, READY);
    for format in ["f32", "ndjson", "glb"] {
        let r = c
            .get(s.url(&format!(
                "/v1/sessions/{id}/frames?from=0&to=1&deltas=2&format={format}"
            )))
            .send()
            .unwrap();
        let (code, msg) = error(r, 422);
        assert_eq!(code, "bad_input", "{format}");
        assert!(msg.contains("not a finite 32-bit number"), "{msg}");
        // In a stream the frame before is sent whole and the stream ends broken.
        let r = c
            .get(s.url(&format!(
                "/v1/sessions/{id}/frames?from=0&to=1&deltas=0.5,2&format={format}"
            )))
            .send()
            .unwrap();
        let body = r.bytes().map(|b| b.to_vec()).unwrap_or_default();
        if format == "ndjson" {
            for line in String::from_utf8_lossy(&body).lines() {
                serde_json::from_str::<Value>(line).unwrap_or_else(|e| panic!("{e}: {line:.80}"));
            }
        }
        if format == "f32" {
            for (_, _, p) in parse_f32(&body) {
                assert!(p.iter().flatten().all(|x| x.is_finite()));
            }
        }
    }
    alive(&c, &mut s);
}

/// F6 and F7: an upload of more parts than `--max-parts` is refused as it is read
/// (and deletes meanwhile are not held up); a glTF whose nodes form a cycle is refused.
#[test]
fn many_part_uploads_and_node_cycles_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let id = upload(&c, &s, &biped_objs(2, 12));
    wait_ready(&c, &s, &id, READY);
    let mut body = Vec::new();
    let boundary = "XyZ";
    for k in 0..100_000 {
        write!(
            body,
            "--{boundary}\r\nContent-Disposition: form-data; name=\"buffer\"; filename=\"b{k}.bin\"\r\n\r\nab\r\n"
        )
        .unwrap();
    }
    write!(body, "--{boundary}--\r\n").unwrap();
    let t = Instant::now();
    let r = c
        .post(s.url("/v1/sessions"))
        .header(
            "content-type",
            format!("multipart/form-data; boundary={boundary}"),
        )
        .body(body)
        .send()
        .unwrap();
    let (code, msg) = error(r, 413);
    assert_eq!(code, "too_large");
    assert!(msg.contains("--max-parts"), "{msg}");
    println!("100,000-part upload refused in {:?}", t.elapsed());
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    let t = Instant::now();
    assert_eq!(
        c.delete(s.url(&format!("/v1/sessions/{id}")))
            .send()
            .unwrap()
            .status(),
        204
    );
    assert!(t.elapsed() < Duration::from_secs(1));
    // F7: nodes 0 → 1 → 0.
    let (mut j, b) = quad();
    j["nodes"] = json!([{"children": [1]}, {"children": [0], "mesh": 0}]);
    let r = c
        .post(s.url("/v1/sessions"))
        .header("content-type", "model/gltf-binary")
        .body(glb(&j, &b))
        .send()
        .unwrap();
    let (code, msg) = error(r, 422);
    assert_eq!(code, "bad_input");
    assert!(msg.contains("cycle") && msg.contains("forest"), "{msg}");
    alive(&c, &mut s);
}

/// A server on 127.0.0.1 whose every GET answers 200 with a body that never ends.
fn endless_peer() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let base = format!("http://{}", l.local_addr().unwrap());
    std::thread::spawn(move || {
        for conn in l.incoming() {
            let Ok(mut conn) = conn else { continue };
            std::thread::spawn(move || {
                let mut head = [0u8; 1024];
                let _ = conn.read(&mut head);
                let _ = conn.write_all(b"HTTP/1.1 200 OK\r\nContent-Type: text/plain\r\n\r\n");
                let chunk = vec![b'v'; 1 << 16];
                while conn.write_all(&chunk).is_ok() {}
            });
        }
    });
    base
}

/// F8: URL bodies are written to disk as they arrive, and only `--max-fetches` run at
/// once: six endless bodies do not take six times the upload limit in memory.
#[test]
fn url_inputs_are_spooled_to_disk_and_fetches_are_capped() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = Server::process(
        &tmp.path().join("data"),
        &[
            "--allow-fetch",
            "127.0.0.1",
            "--max-upload-mb",
            "64",
            "--max-fetches",
            "2",
        ],
    );
    let c = client();
    let peer = endless_peer();
    let pid = s.pid();
    let before = rss_mb(pid, "VmHWM");
    let uploads: Vec<_> = (0..6)
        .map(|k| {
            let (c, url, peer) = (client(), s.url("/v1/sessions"), peer.clone());
            std::thread::spawn(move || {
                let form = reqwest::blocking::multipart::Form::new()
                    .text("url", format!("{peer}/a{k}.obj"))
                    .text("url", format!("{peer}/b{k}.obj"));
                c.post(url).multipart(form).send().unwrap()
            })
        })
        .collect();
    for u in uploads {
        let (code, msg) = error(u.join().unwrap(), 413);
        assert_eq!(code, "payload_too_large", "{msg}");
    }
    let peak = rss_mb(pid, "VmHWM");
    println!("peak RSS {before:.0} → {peak:.0} MB over six endless 64 MiB-capped URL inputs");
    assert!(peak - before < 100.0, "{before:.0} → {peak:.0} MB");
    alive(&c, &mut s);
}

/// F9: after SIGTERM a slow reader is cut at `--shutdown-timeout`, and a running job
/// releases its lease at once (another replica need not wait for it to expire).
#[test]
fn shutdown_cuts_slow_readers_at_its_deadline_and_releases_running_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("data");
    let s = Server::process(&dir, &["--shutdown-timeout", "2s", "--job-lease", "60s"]);
    let c = client();
    let (id, _) = ready_biped(&c, &s, 3, 40);
    let job = submit_job(
        &c,
        &s,
        &json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1, "count": 50000, "refine": 64}]}),
    );
    // A reader at a few KB/s of a long stream.
    let mut tcp = TcpStream::connect(s.base.trim_start_matches("http://")).unwrap();
    write!(
        tcp,
        "GET /v1/sessions/{id}/frames?from=0&to=1&count=20000&format=ndjson HTTP/1.1\r\nHost: x\r\n\r\n"
    )
    .unwrap();
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop = done.clone();
    let reader = std::thread::spawn(move || {
        let mut buf = [0u8; 512];
        while let Ok(n) = tcp.read(&mut buf) {
            if n == 0 || stop.load(std::sync::atomic::Ordering::Relaxed) {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    });
    let lease = dir.join("jobs").join(&job).join("lease");
    let t = Instant::now();
    while !lease.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the job never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: kill only sends a signal to the server's process.
    unsafe { libc::kill(s.pid() as i32, libc::SIGTERM) };
    let t = Instant::now();
    let status = s.wait_exit(Duration::from_secs(10));
    let exited = t.elapsed();
    assert!(status.is_some(), "still running 10 s after SIGTERM");
    println!("exited {exited:?} after SIGTERM with a slow reader and a running job");
    assert!(exited < Duration::from_secs(5), "{exited:?}");
    assert!(!lease.exists(), "the job's lease was kept");
    // (What the kernel had buffered for the reader it may still read.)
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    reader.join().unwrap();
    // A restarted replica takes the job over at once.
    let mut s = Server::process(&dir, &["--job-lease", "60s"]);
    let t = Instant::now();
    loop {
        let v = json(c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap());
        if v["status"] == "running" && v["attempts"].as_u64() >= Some(2) {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "not taken over: {v}");
        std::thread::sleep(Duration::from_millis(100));
    }
    alive(&c, &mut s);
}
