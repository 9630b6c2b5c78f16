//! The session store on an S3-compatible server (moto's, from PyPI: `pip install
//! 'moto[server]'`; `.ci/run` installs it): sessions written by one replica are served
//! by a fresh one with an empty data dir, and deletes reach the bucket; jobs are queued,
//! leased (conditional writes: If-None-Match, If-Match on the ETag) and written there,
//! and one whose runner is killed is finished by the other replica. Skipped, with a
//! notice, where `moto_server` is not installed.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use harness::*;

struct Moto(Child);

impl Drop for Moto {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts moto on a free port of 127.0.0.1; `None` when it is not installed.
fn start_moto() -> Option<(Moto, String)> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let port_arg = port.to_string();
    let listen = ["-H", "127.0.0.1", "-p", port_arg.as_str()];
    // The installed script, or the module where scripts are not on PATH.
    let mut tries = [
        ("moto_server", vec![]),
        ("python3", vec!["-m", "moto.server"]),
    ]
    .into_iter()
    .filter(|(program, pre)| {
        Command::new(program)
            .args(pre)
            .arg("--help")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    });
    let (program, pre) = tries.next()?;
    let child = Command::new(program)
        .args(pre)
        .args(listen)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .ok()?;
    let moto = Moto(child);
    let url = format!("http://127.0.0.1:{port}");
    let t = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t.elapsed() < Duration::from_secs(30), "moto did not start");
        std::thread::sleep(Duration::from_millis(100));
    }
    Some((moto, url))
}

/// The bucket's listing (XML) of the session's objects.
fn objects_of(c: &reqwest::blocking::Client, endpoint: &str, id: &str) -> String {
    let url = format!("{endpoint}/frames-bucket?list-type=2&prefix=shapeshift/sessions/{id}/");
    c.get(url).send().unwrap().text().unwrap()
}

/// moto with the bucket `frames-bucket`, or `None` (with a notice) where moto is not
/// installed and not required.
fn moto_bucket(c: &reqwest::blocking::Client) -> Option<(Moto, String)> {
    let Some((moto, endpoint)) = start_moto() else {
        assert!(
            std::env::var_os("SHAPESHIFT_REQUIRE_MOTO").is_none(),
            "moto_server is required here (SHAPESHIFT_REQUIRE_MOTO)"
        );
        notice!("NOTICE: moto_server not installed (pip install 'moto[server]'); skipped");
        return None;
    };
    // moto accepts an unsigned bucket creation.
    let r = c.put(format!("{endpoint}/frames-bucket")).send().unwrap();
    assert!(r.status().is_success(), "create bucket: {}", r.status());
    Some((moto, endpoint))
}

/// The settings a replica reads to reach moto.
fn aws_env(endpoint: &str) -> [(&'static str, &str); 5] {
    [
        ("AWS_ENDPOINT", endpoint),
        ("AWS_ALLOW_HTTP", "true"),
        ("AWS_ACCESS_KEY_ID", "test"),
        ("AWS_SECRET_ACCESS_KEY", "test"),
        ("AWS_REGION", "us-east-1"),
    ]
}

const STORE: [&str; 2] = ["--store-url", "s3://frames-bucket/shapeshift"];

#[test]
fn sessions_live_in_an_s3_bucket() {
    let c = client();
    let Some((_moto, endpoint)) = moto_bucket(&c) else {
        return;
    };
    let env = aws_env(&endpoint);
    let args = STORE;
    let tmp = tempfile::tempdir().unwrap();
    let a = Server::start_env(&tmp.path().join("a"), &args, &env);
    let id = upload(&c, &a, &biped_objs(3, 40));
    wait_ready(&c, &a, &id, Duration::from_secs(180));
    let q = format!("/v1/sessions/{id}/frames?from=0&to=2&count=4");
    let via_a = c.get(a.url(&q)).send().unwrap().bytes().unwrap();
    assert_eq!(parse_f32(&via_a).len(), 4);
    assert_eq!(c.get(a.url("/readyz")).send().unwrap().status(), 200);
    // The objects are in the bucket, under the prefix.
    let listing = objects_of(&c, &endpoint, &id);
    for key in ["meta.json", "config.json", "inputs/pose-000.obj"] {
        assert!(
            listing.contains(&format!("shapeshift/sessions/{id}/{key}")),
            "{key}: {listing}"
        );
    }
    a.kill9();

    let b = Server::start_env(&tmp.path().join("b"), &args, &env);
    let via_b = c.get(b.url(&q)).send().unwrap().bytes().unwrap();
    assert_eq!(via_b, via_a, "a fresh replica serves the same frames");
    let r = c
        .delete(b.url(&format!("/v1/sessions/{id}")))
        .send()
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    let listing = objects_of(&c, &endpoint, &id);
    assert!(!listing.contains("<Key>"), "objects left: {listing}");
}

#[test]
fn jobs_in_an_s3_bucket_outlive_their_runner() {
    let c = client();
    let Some((_moto, endpoint)) = moto_bucket(&c) else {
        return;
    };
    let env = aws_env(&endpoint);
    let args = [STORE[0], STORE[1], "--job-lease", "1s"];
    // No shared directory: each replica has a data dir of its own.
    let tmp = tempfile::tempdir().unwrap();
    let a = Server::start_env(&tmp.path().join("a"), &args, &env);
    let b = Server::start_env(&tmp.path().join("b"), &args, &env);
    let id = upload(&c, &a, &biped_objs(3, 40));
    wait_ready(&c, &b, &id, Duration::from_secs(180));
    let job = job_outlives_its_runner(&c, a, b, &id, Duration::from_secs(180));
    let url = format!("{endpoint}/frames-bucket?list-type=2&prefix=shapeshift/jobs/{job}/");
    let listing = c.get(url).send().unwrap().text().unwrap();
    for key in ["job.json", "state.json", "result.tar"] {
        assert!(
            listing.contains(&format!("shapeshift/jobs/{job}/{key}")),
            "{key}: {listing}"
        );
    }
    // The frames' parts and their chunks' leases went once the result held them.
    for gone in ["/parts/", "/leases/"] {
        assert!(!listing.contains(gone), "{gone}: {listing}");
    }
    assert!(!tmp.path().join(format!("a/jobs/{job}")).exists());
}
