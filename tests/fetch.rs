//! Inputs by URL and job callbacks: fetched only from allowed hosts, never from private
//! addresses unless listed, redirects checked; callbacks signed and retried.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use harness::*;
use reqwest::blocking::multipart::Form;
use serde_json::{json, Value};

const READY: Duration = Duration::from_secs(180);

/// A received request: method, path, headers (lowercase names), body.
type Seen = (String, String, Vec<(String, String)>, Vec<u8>);

/// A small HTTP server on 127.0.0.1: GET /f/NAME serves `files`, GET /redirect?to=URL
/// redirects, POST /hook answers 500 to the first call and 200 after.
fn peer(files: Vec<(String, Vec<u8>)>) -> (String, Arc<Mutex<Vec<Seen>>>) {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let base = format!("http://{}", l.local_addr().unwrap());
    let seen: Arc<Mutex<Vec<Seen>>> = Arc::default();
    let log = seen.clone();
    std::thread::spawn(move || {
        for conn in l.incoming() {
            let Ok(mut conn) = conn else { continue };
            let mut r = BufReader::new(conn.try_clone().unwrap());
            let mut line = String::new();
            if r.read_line(&mut line).is_err() {
                continue;
            }
            let parts: Vec<String> = line.split_whitespace().map(str::to_string).collect();
            let (method, path) = (parts[0].clone(), parts[1].clone());
            let mut headers = Vec::new();
            loop {
                let mut h = String::new();
                r.read_line(&mut h).unwrap();
                let h = h.trim_end();
                if h.is_empty() {
                    break;
                }
                if let Some((k, v)) = h.split_once(':') {
                    headers.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
                }
            }
            let len: usize = headers
                .iter()
                .find(|h| h.0 == "content-length")
                .map(|h| h.1.parse().unwrap())
                .unwrap_or(0);
            let mut body = vec![0u8; len];
            r.read_exact(&mut body).unwrap();
            let hooks = {
                let mut s = log.lock().unwrap();
                s.push((method.clone(), path.clone(), headers, body));
                s.iter().filter(|x| x.1 == "/hook").count()
            };
            let (status, extra, payload): (&str, String, Vec<u8>) =
                if let Some(n) = path.strip_prefix("/f/") {
                    match files.iter().find(|f| f.0 == n) {
                        Some(f) => ("200 OK", String::new(), f.1.clone()),
                        None => ("404 Not Found", String::new(), Vec::new()),
                    }
                } else if let Some(to) = path.strip_prefix("/redirect?to=") {
                    ("302 Found", format!("Location: {to}\r\n"), Vec::new())
                } else if path == "/hook" {
                    if hooks == 1 {
                        ("500 Internal Server Error", String::new(), Vec::new())
                    } else {
                        ("200 OK", String::new(), Vec::new())
                    }
                } else {
                    ("404 Not Found", String::new(), Vec::new())
                };
            let _ = write!(
                conn,
                "HTTP/1.1 {status}\r\n{extra}Content-Length: {}\r\nConnection: close\r\n\r\n",
                payload.len()
            );
            let _ = conn.write_all(&payload);
        }
    });
    (base, seen)
}

fn url_form(urls: &[String]) -> Form {
    let mut f = Form::new();
    for u in urls {
        f = f.text("url", u.clone());
    }
    f
}

#[test]
fn urls_are_fetched_only_when_allowed_and_never_from_private_addresses_otherwise() {
    let objs = biped_objs(3, 32);
    let (base, _) = peer(objs.clone());
    let urls: Vec<String> = objs.iter().map(|(n, _)| format!("{base}/f/{n}")).collect();
    let tmp = tempfile::tempdir().unwrap();
    let c = client();

    // Allowed: the loopback address listed explicitly.
    let ok = Server::start(&tmp.path().join("a"), &["--allow-fetch", "127.0.0.1"]);
    let r = c
        .post(ok.url("/v1/sessions"))
        .multipart(url_form(&urls))
        .send()
        .unwrap();
    assert_eq!(r.status(), 202, "{}", r.text().unwrap());
    let id = json(r)["id"].as_str().unwrap().to_string();
    let v = wait_ready(&c, &ok, &id, READY);
    assert_eq!(v["inputs"][0], "biped-0.obj");
    // A redirect to a host that is not listed is refused.
    let hop = format!(
        "{base}/redirect?to=http://localhost:{}/f/biped-0.obj",
        base.rsplit(':').next().unwrap()
    );
    let r = c
        .post(ok.url("/v1/sessions"))
        .multipart(url_form(&[hop.clone(), urls[1].clone()]))
        .send()
        .unwrap();
    let (code, msg) = error(r, 422);
    assert_eq!(code, "fetch_refused");
    assert!(
        msg.contains("localhost") && msg.contains("not in --allow-fetch"),
        "{msg}"
    );

    // Fetching not enabled.
    let none = Server::start(&tmp.path().join("b"), &[]);
    let r = c
        .post(none.url("/v1/sessions"))
        .multipart(url_form(&urls))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(msg.contains("not enabled"), "{msg}");

    // Any public host: a loopback address is refused, by literal and by name.
    let any = Server::start(&tmp.path().join("c"), &["--allow-fetch", "*"]);
    let r = c
        .post(any.url("/v1/sessions"))
        .multipart(url_form(&urls))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(
        msg.contains("loopback address") && msg.contains("127.0.0.1"),
        "{msg}"
    );
    let by_name: Vec<String> = urls
        .iter()
        .map(|u| u.replace("127.0.0.1", "localhost"))
        .collect();
    let r = c
        .post(any.url("/v1/sessions"))
        .multipart(url_form(&by_name))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(
        msg.contains("localhost resolves to") && msg.contains("loopback"),
        "{msg}"
    );
    // A private address listed by pattern is still refused; bad schemes too.
    let r = c
        .post(any.url("/v1/sessions"))
        .multipart(url_form(&[
            "http://10.0.0.1/x.obj".into(),
            "file:///etc/passwd".into(),
        ]))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(msg.contains("private address"), "{msg}");
    let r = c
        .post(any.url("/v1/sessions"))
        .multipart(url_form(&["file:///etc/passwd".into()]))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(msg.contains("only http and https"), "{msg}");
    assert_eq!(c.get(any.url("/healthz")).send().unwrap().status(), 200);
}

#[test]
fn job_callbacks_are_signed_and_retried_until_delivered() {
    use hmac::Mac;
    let (base, seen) = peer(Vec::new());
    let tmp = tempfile::tempdir().unwrap();
    let c = client();
    // Without a secret a callback is refused up front.
    let plain = Server::start(&tmp.path().join("p"), &["--allow-fetch", "127.0.0.1"]);
    let id = upload(&c, &plain, &biped_objs(2, 24));
    let r = c
        .post(plain.url("/v1/jobs"))
        .json(&json!({"session": id, "callback": format!("{base}/hook"), "requests": [{"type": "frames", "from": 0, "to": 1, "count": 2}]}))
        .send()
        .unwrap();
    let (_, msg) = error(r, 400);
    assert!(msg.contains("--callback-secret"), "{msg}");

    let s = Server::start(
        &tmp.path().join("s"),
        &["--allow-fetch", "127.0.0.1", "--callback-secret", "s3cret"],
    );
    let id = upload(&c, &s, &biped_objs(2, 24));
    wait_ready(&c, &s, &id, READY);
    let r = c
        .post(s.url("/v1/jobs"))
        .json(&json!({"session": id, "callback": format!("{base}/hook"), "requests": [{"type": "frames", "from": 0, "to": 1, "count": 3}]}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = json(r)["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    let v: Value = loop {
        let v = json(c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap());
        if v["callback"]["status"] == 200 {
            break v;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "callback not delivered: {v}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(
        v["callback"]["attempts"], 2,
        "the first delivery got a 500: {v}"
    );
    let hooks: Vec<Seen> = seen
        .lock()
        .unwrap()
        .iter()
        .filter(|x| x.1 == "/hook")
        .cloned()
        .collect();
    assert_eq!(hooks.len(), 2);
    for (method, _, headers, body) in &hooks {
        assert_eq!(method, "POST");
        let sig = headers
            .iter()
            .find(|h| h.0 == "x-shapeshift-signature")
            .map(|h| h.1.clone())
            .unwrap();
        let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(b"s3cret").unwrap();
        mac.update(body);
        assert_eq!(
            sig,
            format!("sha256={}", hex::encode(mac.finalize().into_bytes()))
        );
        let notice: Value = serde_json::from_slice(body).unwrap();
        assert_eq!(notice["job"], job.as_str());
        assert_eq!(notice["status"], "done");
        assert_eq!(notice["result"], format!("/v1/jobs/{job}/result"));
    }
    // A callback to a private address the rules do not list is refused at submission.
    let r = c
        .post(s.url("/v1/jobs"))
        .json(&json!({"session": id, "callback": "http://10.1.1.1/hook", "requests": [{"type": "frames", "from": 0, "to": 1, "count": 2}]}))
        .send()
        .unwrap();
    let (code, _) = error(r, 422);
    assert_eq!(code, "fetch_refused");
}

#[test]
fn a_job_over_input_urls_creates_its_session_and_runs() {
    let objs = biped_objs(3, 32);
    let (base, _) = peer(objs.clone());
    let urls: Vec<String> = objs.iter().map(|(n, _)| format!("{base}/f/{n}")).collect();
    let tmp = tempfile::tempdir().unwrap();
    let c = client();
    let s = Server::start(&tmp.path().join("d"), &["--allow-fetch", "127.0.0.1"]);
    let r = c
        .post(s.url("/v1/jobs"))
        .json(
            &json!({"inputs": {"urls": urls, "options": {"levels": "5"}},
                      "requests": [{"type": "frames", "from": 1, "to": 2, "count": 4}]}),
        )
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    let v = json(r);
    let (job, session) = (
        v["id"].as_str().unwrap().to_string(),
        v["session"].as_str().unwrap().to_string(),
    );
    let t = Instant::now();
    while json(c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap())["status"] != "done" {
        assert!(t.elapsed() < READY, "job not done");
        std::thread::sleep(Duration::from_millis(50));
    }
    let tar = c
        .get(s.url(&format!("/v1/jobs/{job}/result")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let direct = c
        .get(s.url(&format!(
            "/v1/sessions/{session}/frames?from=1&to=2&count=4"
        )))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let mut a = tar::Archive::new(&tar[..]);
    let mut found = false;
    for e in a.entries().unwrap() {
        let mut e = e.unwrap();
        if e.path().unwrap().to_string_lossy() == "000-frames.f32" {
            let mut b = Vec::new();
            e.read_to_end(&mut b).unwrap();
            assert_eq!(b, direct.to_vec());
            found = true;
        }
    }
    assert!(found);
    // Neither or both of session and inputs: refused.
    let r = c
        .post(s.url("/v1/jobs"))
        .json(&json!({"requests": [{"type": "frames", "from": 0, "to": 1, "count": 2}]}))
        .send()
        .unwrap();
    error(r, 400);
}
