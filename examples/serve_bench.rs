//! Load benchmark of the HTTP service on a ready cat session (release build):
//! `cargo run --release --example serve_bench [-- SECONDS CLIENTS]`.
//!
//! Starts `shapeshift serve` in-process on a free port of 127.0.0.1 (or uses
//! `$SHAPESHIFT_URL`), uploads the 10 cat poses, waits for the session, then measures
//! 1. frames per second streamed by one request (2000 frames, f32),
//! 2. single-frame queries (random pose pair and δ, f32) from CLIENTS concurrent clients
//!    for SECONDS: p50 / p99 / max latency, throughput and errors,
//! 3. memory held by the prepared session and the server's resident set.
use std::time::{Duration, Instant};

use reqwest::blocking::{multipart, Client};
use serde_json::Value;
use shapeshift::service::{serve, ServeConfig};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|k| k.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seconds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(30);
    let clients: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(32);
    let data = std::env::var("SHAPESHIFT_DATA").unwrap_or_else(|_| "../shared/data".into());
    let base = match std::env::var("SHAPESHIFT_URL") {
        Ok(u) => u,
        Err(_) => {
            let port = std::net::TcpListener::bind("127.0.0.1:0")
                .unwrap()
                .local_addr()
                .unwrap()
                .port();
            let dir = std::env::temp_dir().join(format!("shapeshift-bench-{}", std::process::id()));
            let config = ServeConfig {
                addr: ([127, 0, 0, 1], port).into(),
                data_dir: dir,
                ..ServeConfig::default()
            };
            std::thread::spawn(move || {
                // As `serve` runs by default (one async worker).
                shapeshift::service::runtime(1)
                    .unwrap()
                    .block_on(serve(config))
                    .unwrap()
            });
            let base = format!("http://127.0.0.1:{port}");
            let c = Client::new();
            let t = Instant::now();
            while c.get(format!("{base}/healthz")).send().is_err() {
                assert!(
                    t.elapsed() < Duration::from_secs(30),
                    "server did not start"
                );
                std::thread::sleep(Duration::from_millis(50));
            }
            base
        }
    };
    let c = Client::builder()
        .timeout(Duration::from_secs(600))
        .build()
        .unwrap();
    let mut form = multipart::Form::new();
    let mut files = vec![format!("{data}/cat-poses/cat-reference.obj")];
    files.extend((1..=9).map(|i| format!("{data}/cat-poses/cat-{i:02}.obj")));
    for f in &files {
        let bytes = std::fs::read(f).unwrap_or_else(|e| panic!("{f}: {e} (set SHAPESHIFT_DATA)"));
        form = form.part("pose", multipart::Part::bytes(bytes).file_name(f.clone()));
    }
    let v: Value = c
        .post(format!("{base}/v1/sessions"))
        .multipart(form)
        .send()
        .unwrap()
        .json()
        .unwrap();
    let id = v["id"].as_str().unwrap().to_string();
    let session = loop {
        let v: Value = c
            .get(format!("{base}/v1/sessions/{id}"))
            .send()
            .unwrap()
            .json()
            .unwrap();
        match v["status"].as_str().unwrap() {
            "ready" => break v,
            "failed" => panic!("{v}"),
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    println!(
        "cat session ready: {} components; import {:.0} ms, extract {:.0} ms, prepare {:.0} ms; prepared session holds {:.1} MB; process RSS {:.0} MB",
        session["stats"]["components"],
        session["timings_ms"]["import"].as_f64().unwrap_or(0.0),
        session["timings_ms"]["extract"].as_f64().unwrap_or(0.0),
        session["timings_ms"]["prepare"].as_f64().unwrap_or(0.0),
        session["memory_bytes"].as_f64().unwrap_or(0.0) / 1e6,
        rss_mb()
    );

    // 1. One streaming request.
    let n = 2000;
    let mut rates = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let mut r = c
            .get(format!(
                "{base}/v1/sessions/{id}/frames?from=0&to=5&count={n}&format=f32"
            ))
            .send()
            .unwrap();
        let mut sink = std::io::sink();
        let bytes = std::io::copy(&mut r, &mut sink).unwrap();
        let s = t.elapsed().as_secs_f64();
        assert_eq!(bytes as usize, n * (12 + 7207 * 12));
        rates.push(n as f64 / s);
    }
    rates.sort_by(f64::total_cmp);
    println!(
        "streamed by one request: {:.0} frames/s (median of 3 × {n} frames, {:.0} MB/s)",
        rates[1],
        rates[1] * (12.0 + 7207.0 * 12.0) / 1e6
    );

    // 2. Single-frame queries from concurrent clients: wrk (Debian's package) when
    // asked for and installed, whose C client leaves the cores to the server; else
    // threads of reqwest clients in this process.
    if args.get(3).map(String::as_str) == Some("wrk") {
        let script =
            std::env::temp_dir().join(format!("shapeshift-wrk-{}.lua", std::process::id()));
        std::fs::write(
            &script,
            format!(
                "math.randomseed(7)\nrequest = function()\n  local f = math.random(0, 9)\n  local t = math.random(0, 9)\n  local d = math.random(0, 9999) / 10000\n  return wrk.format(\"GET\", \"/v1/sessions/{id}/frames?from=\" .. f .. \"&to=\" .. t .. \"&deltas=\" .. d)\nend\n"
            ),
        )
        .unwrap();
        let out = std::process::Command::new("wrk")
            .args([
                "-t",
                "2",
                "-c",
                &clients.to_string(),
                "-d",
                &format!("{seconds}s"),
                "--latency",
                "-s",
            ])
            .arg(&script)
            .arg(&base)
            .output()
            .expect("wrk (apt-get install wrk)");
        let text = String::from_utf8_lossy(&out.stdout);
        println!("single-frame queries by wrk, {clients} connections × {seconds} s:\n{text}");
        println!("process RSS after the load: {:.0} MB", rss_mb());
        return;
    }
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let workers: Vec<_> = (0..clients)
        .map(|k| {
            let (base, id) = (base.clone(), id.clone());
            std::thread::spawn(move || {
                let c = Client::builder()
                    .timeout(Duration::from_secs(60))
                    .build()
                    .unwrap();
                let mut rng =
                    0x9E3779B97F4A7C15u64 ^ (k as u64 + 1).wrapping_mul(0xBF58476D1CE4E5B9);
                let mut next = move || {
                    rng ^= rng << 13;
                    rng ^= rng >> 7;
                    rng ^= rng << 17;
                    rng
                };
                let (mut lat, mut errors) = (Vec::new(), 0usize);
                while Instant::now() < deadline {
                    let (from, to) = (next() % 10, next() % 10);
                    let d = (next() % 10_000) as f64 / 10_000.0;
                    let t = Instant::now();
                    let ok = c
                        .get(format!(
                            "{base}/v1/sessions/{id}/frames?from={from}&to={to}&deltas={d}"
                        ))
                        .send()
                        .ok()
                        .filter(|r| r.status().is_success())
                        .and_then(|r| r.bytes().ok())
                        .is_some_and(|b| b.len() == 12 + 7207 * 12);
                    if ok {
                        lat.push(t.elapsed().as_secs_f64() * 1e3);
                    } else {
                        errors += 1;
                    }
                }
                (lat, errors)
            })
        })
        .collect();
    let (mut lat, mut errors) = (Vec::new(), 0);
    for w in workers {
        let (l, e) = w.join().unwrap();
        lat.extend(l);
        errors += e;
    }
    lat.sort_by(f64::total_cmp);
    println!(
        "single-frame queries, {clients} clients × {seconds} s: {} requests ({:.0}/s), p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms, errors {errors}",
        lat.len(),
        lat.len() as f64 / seconds as f64,
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat.last().copied().unwrap_or(0.0)
    );
    println!("process RSS after the load: {:.0} MB", rss_mb());
}
