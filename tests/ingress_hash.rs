//! The ingress's routing, checked with plain nginx in front of three replicas on one
//! data dir: the hash key is the `http-snippet` of deploy/ingress-nginx-config.yaml, taken
//! verbatim, and the variable deploy/ingress.yaml hashes by. Requests naming one session
//! land on one replica; ids spread over all; other paths spread; and when a replica
//! dies, the ids it held move to the others while the rest stay where they were
//! (consistent hashing), and its session is served from the shared store.
//! (ingress-nginx balances `upstream-hash-by` with its Lua consistent hash; nginx's own
//! `hash … consistent` stands in for it here.) Skipped, with a notice, without nginx
//! (`apt-get install nginx`; `.ci/run` installs it and requires it).

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use harness::*;

const REPLICA: &str = "x-shapeshift-replica";

struct Nginx(Child);

impl Drop for Nginx {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn read(p: &str) -> String {
    std::fs::read_to_string(format!("{}/{p}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// The controller snippet of deploy/ingress-nginx-config.yaml, dedented.
fn http_snippet() -> String {
    let yaml = read("deploy/ingress-nginx-config.yaml");
    let mut lines = yaml
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("http-snippet: |"));
    lines.next().expect("the config map has an http-snippet");
    let block: Vec<&str> = lines
        .take_while(|l| l.trim().is_empty() || l.starts_with("    "))
        .collect();
    assert!(!block.is_empty());
    block
        .iter()
        .map(|l| format!("{}\n", l.get(4..).unwrap_or("")))
        .collect()
}

/// The variable deploy/ingress.yaml hashes upstreams by.
fn hash_key() -> String {
    let yaml = read("deploy/ingress.yaml");
    let line = yaml
        .lines()
        .find(|l| l.contains("nginx.ingress.kubernetes.io/upstream-hash-by:"))
        .expect("the ingress hashes by a key");
    line.split_once(':')
        .unwrap()
        .1
        .trim()
        .trim_matches('"')
        .to_string()
}

fn port_of(s: &Server) -> u16 {
    s.base.rsplit(':').next().unwrap().parse().unwrap()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// nginx on 127.0.0.1 in front of `servers`; `None` when nginx is not installed.
fn start_nginx(dir: &Path, servers: &[Server]) -> Option<(Nginx, String)> {
    // On PATH, or where Debian puts it (sbin is not on every user's PATH).
    let nginx = ["nginx", "/usr/sbin/nginx"].into_iter().find(|n| {
        Command::new(n)
            .arg("-v")
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })?;
    let port = free_port();
    let d = dir.display();
    // One process as the calling user, everything under `dir`; proxying as the ingress
    // annotations ask (no buffering either way); a dead upstream is passed over.
    let conf = format!(
        "daemon off;\nmaster_process off;\npid {d}/nginx.pid;\nerror_log {d}/error.log;\n\
         events {{}}\nhttp {{\n  access_log off;\n  client_body_temp_path {d}/body;\n  \
         proxy_temp_path {d}/proxy;\n  fastcgi_temp_path {d}/fastcgi;\n  \
         uwsgi_temp_path {d}/uwsgi;\n  scgi_temp_path {d}/scgi;\n{snippet}\n  \
         upstream shapeshift {{\n    hash {key} consistent;\n{upstreams}  }}\n  \
         server {{\n    listen 127.0.0.1:{port};\n    client_max_body_size 256m;\n    \
         location / {{\n      proxy_pass http://shapeshift;\n      proxy_buffering off;\n      \
         proxy_request_buffering off;\n      proxy_http_version 1.1;\n    }}\n  }}\n}}\n",
        snippet = http_snippet(),
        key = hash_key(),
        upstreams = servers
            .iter()
            .map(|s| format!(
                "    server 127.0.0.1:{} max_fails=1 fail_timeout=30s;\n",
                port_of(s)
            ))
            .collect::<String>(),
    );
    let path = dir.join("nginx.conf");
    std::fs::write(&path, conf).unwrap();
    let check = Command::new(nginx)
        .args(["-t", "-q", "-c"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "nginx rejects the config: {}",
        String::from_utf8_lossy(&check.stderr)
    );
    let child = Command::new(nginx)
        .arg("-c")
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t.elapsed() < Duration::from_secs(10), "nginx did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    Some((Nginx(child), format!("http://127.0.0.1:{port}")))
}

/// The replica that answered `path` through the proxy, and the status.
fn answered_by(c: &reqwest::blocking::Client, proxy: &str, path: &str) -> (String, u16) {
    let r = c.get(format!("{proxy}{path}")).send().unwrap();
    let replica = r
        .headers()
        .get(REPLICA)
        .unwrap_or_else(|| panic!("{path}: no {REPLICA} header"))
        .to_str()
        .unwrap()
        .to_string();
    (replica, r.status().as_u16())
}

#[test]
fn the_ingress_key_pins_a_session_to_one_replica() {
    let tmp = tempfile::tempdir().unwrap();
    let shared = tmp.path().join("shared");
    let mut servers: Vec<Server> = (0..3).map(|_| Server::process(&shared, &[])).collect();
    let Some((_nginx, proxy)) = start_nginx(tmp.path(), &servers) else {
        assert!(
            std::env::var_os("SHAPESHIFT_REQUIRE_NGINX").is_none(),
            "nginx is required here (SHAPESHIFT_REQUIRE_NGINX)"
        );
        notice!("NOTICE: nginx not installed (apt-get install nginx); skipped");
        return;
    };
    let c = client();
    let names: BTreeSet<String> = servers.iter().map(|s| replica(&c, s)).collect();
    assert_eq!(names.len(), 3);

    // A real session, uploaded through the proxy (an upload has no id yet: it lands
    // anywhere), then queried through it: every query on one replica.
    let r = c
        .post(format!("{proxy}/v1/sessions"))
        .multipart(form(&biped_objs(2, 24), &[]))
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = json(r)["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    let home = loop {
        let r = c.get(format!("{proxy}/v1/sessions/{id}")).send().unwrap();
        let replica = r.headers()[REPLICA].to_str().unwrap().to_string();
        let v = json(r);
        if v["status"] == "ready" {
            break replica;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "not ready: {v}");
        std::thread::sleep(Duration::from_millis(100));
    };
    let frames = format!("/v1/sessions/{id}/frames?from=0&to=1&count=3");
    for q in [
        format!("/v1/sessions/{id}"),
        frames.clone(),
        format!("/v1/sessions/{id}/components"),
    ] {
        for _ in 0..3 {
            assert_eq!(answered_by(&c, &proxy, &q), (home.clone(), 200), "{q}");
        }
    }

    // Many ids (unknown ones: 404 from the replica, routed all the same): each always
    // on one replica, every replica used; a job id hashes the same way.
    let ids: Vec<String> = (0..96)
        .map(|k| format!("{:032x}", 0x5eed_u128 * 7919 + k))
        .collect();
    let mut by_id = BTreeMap::new();
    for i in &ids {
        let (first, status) = answered_by(&c, &proxy, &format!("/v1/sessions/{i}"));
        assert_eq!(status, 404);
        for path in [format!("/v1/sessions/{i}/frames"), format!("/v1/jobs/{i}")] {
            assert_eq!(answered_by(&c, &proxy, &path).0, first, "{path}");
        }
        by_id.insert(i.clone(), first);
    }
    let used: BTreeSet<String> = by_id.values().cloned().collect();
    assert_eq!(used, names, "ids spread over every replica");

    // Paths without an id hash on the request id: they spread.
    let spread: BTreeSet<String> = (0..60)
        .map(|_| answered_by(&c, &proxy, "/healthz").0)
        .collect();
    assert_eq!(spread, names, "requests without an id spread");

    // The session's home replica dies: its ids move, the others' stay; the session is
    // served by another replica from the shared store, the same frames.
    let before = c
        .get(format!("{proxy}{frames}"))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let k = servers.iter().position(|s| replica(&c, s) == home).unwrap();
    servers.remove(k).kill9();
    let mut moved = 0;
    for (i, was) in &by_id {
        let (now, status) = answered_by(&c, &proxy, &format!("/v1/sessions/{i}"));
        assert_eq!(status, 404);
        if *was == home {
            assert_ne!(now, home);
            moved += 1;
        } else {
            assert_eq!(&now, was, "{i} moved though its replica lives");
        }
    }
    assert!(moved > 0);
    let r = c.get(format!("{proxy}{frames}")).send().unwrap();
    assert_eq!(r.status(), 200);
    assert_ne!(r.headers()[REPLICA].to_str().unwrap(), home);
    assert_eq!(r.bytes().unwrap(), before);
}
