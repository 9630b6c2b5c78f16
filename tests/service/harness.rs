//! A `shapeshift serve` process on 127.0.0.1 (port 0) for the service tests, a
//! blocking reqwest client, and the synthetic character's poses as uploads.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[path = "schema.rs"]
pub mod schema;

use reqwest::blocking::{multipart, Client, Response};
use serde_json::{json, Value};
use shapeshift::mesh::export::obj_frame;
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

/// A service under test: in this process (`serve_on` on 127.0.0.1:0, from the same
/// flags as the CLI) or a `shapeshift serve` process, for what only a process shows
/// (kill -9, signals, its log, its memory, several replicas).
pub struct Server {
    runs: Runs,
    pub base: String,
    pub dir: PathBuf,
    pub log: PathBuf,
}

enum Runs {
    Process(Child),
    InProcess {
        stop: Option<tokio::sync::oneshot::Sender<()>>,
        /// Says when the service's thread ends (in a Mutex: a Server is shared by threads).
        done: std::sync::Mutex<std::sync::mpsc::Receiver<()>>,
    },
}

/// SHAPESHIFT_TEST_BIN runs the tests against another build (an older one, to see a test
/// fail before its fix): then every server is a process of it.
fn test_bin() -> Option<std::ffi::OsString> {
    std::env::var_os("SHAPESHIFT_TEST_BIN").filter(|b| !b.is_empty())
}

#[derive(clap::Parser)]
struct Flags {
    #[command(flatten)]
    serve: shapeshift::service::flags::ServeArgs,
}

impl Server {
    /// Starts the service on `dir` with extra flags, in this process.
    pub fn start(dir: &Path, args: &[&str]) -> Server {
        Self::in_process(dir, args, false)
    }

    /// As [`start`](Self::start), and an empty store gets the demo session (as `serve`
    /// without `--no-demo`).
    pub fn start_with_demo(dir: &Path, args: &[&str]) -> Server {
        Self::in_process(dir, args, true)
    }

    fn in_process(dir: &Path, args: &[&str], demo: bool) -> Server {
        if test_bin().is_some() {
            assert!(
                !demo,
                "a demo server under SHAPESHIFT_TEST_BIN is not supported"
            );
            return Self::process(dir, args);
        }
        use clap::Parser;
        std::fs::create_dir_all(dir).unwrap();
        let mut argv: Vec<std::ffi::OsString> = ["serve", "--addr", "127.0.0.1:0", "--no-demo"]
            .iter()
            .map(Into::into)
            .collect();
        argv.extend(["--data-dir".into(), dir.as_os_str().to_owned()]);
        argv.extend(args.iter().map(Into::into));
        let mut flags = Flags::try_parse_from(argv).unwrap_or_else(|e| panic!("{args:?}: {e}"));
        if !args.contains(&"--token") {
            flags.serve.token = None; // as the process is started without SHAPESHIFT_TOKEN
        }
        let mut config = flags.serve.config().expect("flags a service runs with");
        config.demo = demo;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (done_tx, done) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let rt = shapeshift::service::runtime(1).expect("a runtime");
            let result = rt.block_on(async move {
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
                let _ = addr_tx.send(listener.local_addr()?);
                let shutdown = async {
                    let _ = stopped.await;
                };
                shapeshift::service::serve_on(listener, &config, shutdown)
                    .await
                    .map_err(std::io::Error::other)
            });
            if let Err(e) = result {
                eprintln!("the service stopped: {e}");
            }
            rt.shutdown_timeout(Duration::from_secs(2));
            let _ = done_tx.send(());
        });
        let addr = addr_rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the service binds a port");
        let base = format!("http://{addr}");
        // Serving once the store is open: /healthz answers.
        let c = Client::new();
        let t = Instant::now();
        while c.get(format!("{base}/healthz")).send().is_err() {
            // A service that failed to start has said why on stderr and ended.
            assert!(
                done.try_recv().is_err(),
                "the service stopped while starting"
            );
            assert!(
                t.elapsed() < Duration::from_secs(60),
                "the service did not start"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        Server {
            runs: Runs::InProcess {
                stop: Some(stop),
                done: std::sync::Mutex::new(done),
            },
            base,
            dir: dir.to_path_buf(),
            log: PathBuf::new(),
        }
    }

    /// Starts a `shapeshift serve` process on `dir`, and waits for its "listening" line.
    pub fn process(dir: &Path, args: &[&str]) -> Server {
        Self::start_env(dir, args, &[])
    }

    /// A process with extra environment variables.
    pub fn start_env(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Server {
        std::fs::create_dir_all(dir).unwrap();
        let log = dir.with_extension(format!("log{}", std::process::id()));
        let err = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .unwrap();
        let bin = test_bin().unwrap_or_else(|| env!("CARGO_BIN_EXE_shapeshift").into());
        let mut cmd = Command::new(bin);
        cmd.args(["serve", "--addr", "127.0.0.1:0", "--no-demo", "--data-dir"])
            .arg(dir)
            .args(args)
            .env_remove("SHAPESHIFT_TOKEN")
            .stdout(Stdio::piped())
            .stderr(Stdio::from(err));
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().expect("start shapeshift serve");
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut lines = BufReader::new(stdout).lines();
            if let Some(Ok(l)) = lines.next() {
                let _ = tx.send(l);
            }
            for _ in lines {}
        });
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|_| panic!("server did not start; log: {}", read(&log)));
        let base = line
            .strip_prefix("listening on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_string();
        Server {
            runs: Runs::Process(child),
            base,
            dir: dir.to_path_buf(),
            log,
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn child(&mut self) -> &mut Child {
        match &mut self.runs {
            Runs::Process(c) => c,
            Runs::InProcess { .. } => panic!("this test needs Server::process"),
        }
    }

    /// SIGKILL: no shutdown code runs.
    pub fn kill9(mut self) {
        let c = self.child();
        let _ = c.kill();
        let _ = c.wait();
    }

    /// The server has not stopped.
    pub fn running(&mut self) -> bool {
        match &mut self.runs {
            Runs::Process(c) => matches!(c.try_wait(), Ok(None)),
            Runs::InProcess { done, .. } => {
                let done = done.get_mut().unwrap().try_recv();
                matches!(done, Err(std::sync::mpsc::TryRecvError::Empty))
            }
        }
    }

    pub fn pid(&self) -> u32 {
        match &self.runs {
            Runs::Process(c) => c.id(),
            Runs::InProcess { .. } => panic!("this test needs Server::process"),
        }
    }

    /// Waits for the process to exit by itself.
    pub fn wait_exit(mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let t = Instant::now();
        while t.elapsed() < limit {
            if let Ok(Some(s)) = self.child().try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }

    /// The process's log (stderr); an in-process service logs nowhere.
    pub fn log_text(&self) -> String {
        match self.runs {
            Runs::Process(_) => read(&self.log),
            Runs::InProcess { .. } => "(in process: no log)".to_string(),
        }
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

impl Drop for Server {
    fn drop(&mut self) {
        match &mut self.runs {
            Runs::Process(c) => {
                let _ = c.kill();
                let _ = c.wait();
            }
            Runs::InProcess { stop, done } => {
                if let Some(stop) = stop.take() {
                    let _ = stop.send(());
                }
                // Open requests finish first; a stuck one must not hang the test.
                if let Ok(done) = done.get_mut() {
                    let _ = done.recv_timeout(Duration::from_secs(10));
                }
            }
        }
    }
}

pub fn client() -> Client {
    Client::builder()
        .timeout(Duration::from_secs(300))
        .build()
        .unwrap()
}

/// Body of a response as JSON (panics with the text otherwise), checked against its
/// schema in api/openapi.yaml.
pub fn json(r: Response) -> Value {
    let status = r.status();
    let path = r.url().path().to_string();
    let text = r.text().unwrap();
    let v =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{status}: not JSON ({e}): {text}"));
    schema::check(&path, status.as_u16(), &v);
    v
}

/// Asserts `r` is a JSON error with `status`; returns (code, message).
pub fn error(r: Response, status: u16) -> (String, String) {
    let got = r.status().as_u16();
    let ctype = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let v = json(r);
    assert_eq!(got, status, "expected {status}, got {got}: {v}");
    assert!(
        ctype.starts_with("application/json"),
        "content type {ctype}"
    );
    let code = v["error"]["code"]
        .as_str()
        .unwrap_or_else(|| panic!("no code: {v}"));
    let msg = v["error"]["message"]
        .as_str()
        .unwrap_or_else(|| panic!("no message: {v}"));
    (code.to_string(), msg.to_string())
}

/// The synthetic biped (rest + `n − 1` random poses) as OBJ uploads.
pub fn biped_objs(n: usize, resolution: usize) -> Vec<(String, Vec<u8>)> {
    let c = Character::new(
        CharacterKind::Biped,
        &CharacterParams {
            resolution,
            ..CharacterParams::default()
        },
    );
    let mut keys = vec![JointPose::rest(c.part_count())];
    keys.extend((1..n as u64).map(|s| c.random_pose(s, &PoseRange::default())));
    let set = c.pose_set(&keys).unwrap();
    (0..n)
        .map(|i| {
            (
                format!("biped-{i}.obj"),
                obj_frame(set.layout(), &set.uploaded_positions(set.pose(i))),
            )
        })
        .collect()
}

/// Files as uploads: (file name, bytes).
pub fn uploads_of(paths: &[PathBuf]) -> Vec<(String, Vec<u8>)> {
    paths
        .iter()
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(p).unwrap(),
            )
        })
        .collect()
}

/// A multipart form of `pose` parts (and option fields).
pub fn form(files: &[(String, Vec<u8>)], fields: &[(&str, &str)]) -> multipart::Form {
    let mut f = multipart::Form::new();
    for (name, bytes) in files {
        f = f.part(
            "pose",
            multipart::Part::bytes(bytes.clone()).file_name(name.clone()),
        );
    }
    for (k, v) in fields {
        f = f.text(k.to_string(), v.to_string());
    }
    f
}

/// Uploads `files`; returns the new session id (asserting 202).
pub fn upload(c: &Client, s: &Server, files: &[(String, Vec<u8>)]) -> String {
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(files, &[]))
        .send()
        .unwrap();
    assert_eq!(r.status().as_u16(), 202, "{}", r.text().unwrap());
    assert!(r.headers().get("location").is_some());
    json(r)["id"].as_str().unwrap().to_string()
}

/// Polls the session until ready (panics when it fails or takes over `limit`).
pub fn wait_ready(c: &Client, s: &Server, id: &str, limit: Duration) -> Value {
    let t = Instant::now();
    loop {
        let v = json(c.get(s.url(&format!("/v1/sessions/{id}"))).send().unwrap());
        match v["status"].as_str().unwrap() {
            "ready" => return v,
            "failed" => panic!("session failed: {v}"),
            _ => {}
        }
        assert!(
            t.elapsed() < limit,
            "not ready after {limit:?}: {v}; log {}",
            s.log_text()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Frames of the `f32` format: (index, δ, positions).
pub fn parse_f32(bytes: &[u8]) -> Vec<(u32, f32, Vec<[f32; 3]>)> {
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let mut out = Vec::new();
    let mut o = 0;
    while o < bytes.len() {
        let (i, d, n) = (u32_at(o), f32_at(o + 4), u32_at(o + 8) as usize);
        o += 12;
        let p = (0..n)
            .map(|v| {
                [
                    f32_at(o + 12 * v),
                    f32_at(o + 12 * v + 4),
                    f32_at(o + 12 * v + 8),
                ]
            })
            .collect();
        o += 12 * n;
        out.push((i, d, p));
    }
    assert_eq!(o, bytes.len(), "trailing bytes");
    out
}

/// The `v` lines of an OBJ file.
pub fn obj_positions(text: &str) -> Vec<[f32; 3]> {
    text.lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let v: Vec<f32> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

pub fn max_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max)
}

pub fn diagonal(p: &[[f32; 3]]) -> f32 {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in p {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>().sqrt()
}

/// The body of a GET of `path` (any status).
pub fn get_bytes(c: &Client, s: &Server, path: &str) -> Vec<u8> {
    c.get(s.url(path)).send().unwrap().bytes().unwrap().to_vec()
}

/// The value of an unlabelled metric in a `/metrics` text.
pub fn metric(text: &str, name: &str) -> f64 {
    text.lines()
        .find(|l| l.starts_with(name) && l[name.len()..].starts_with(' '))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("metric {name} missing"))
}

/// Frames a server has solved and sent (streams and jobs).
pub fn frames_served(c: &Client, s: &Server) -> f64 {
    let m = c.get(s.url("/metrics")).send().unwrap().text().unwrap();
    metric(&m, "shapeshift_frames_served_total")
}

/// The replica name a server gives in `/healthz`.
pub fn replica(c: &Client, s: &Server) -> String {
    json(c.get(s.url("/healthz")).send().unwrap())["replica"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Submits a job to `s` (202 expected); its id.
pub fn submit_job(c: &Client, s: &Server, body: &Value) -> String {
    let r = c.post(s.url("/v1/jobs")).json(body).send().unwrap();
    assert_eq!(r.status(), 202);
    json(r)["id"].as_str().unwrap().to_string()
}

/// The job's view once it is done, asked of `s` (a failed job or `limit` passed panics).
pub fn wait_job(c: &Client, s: &Server, id: &str, limit: Duration) -> Value {
    let t = Instant::now();
    loop {
        let v = json(c.get(s.url(&format!("/v1/jobs/{id}"))).send().unwrap());
        match v["status"].as_str().unwrap() {
            "done" => return v,
            "failed" => panic!("job failed: {v}"),
            _ => {}
        }
        assert!(
            t.elapsed() < limit,
            "job not done after {limit:?}: {v}; log {}",
            s.log_text()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Two replicas on one store (leases of 1 s) and a ready session `id`: a job accepted
/// by `a` has whichever replica holds its lease killed (SIGKILL) mid-run; the other
/// takes it over, and the result holds every frame once, equal to direct queries.
/// Returns the job's id.
pub fn job_outlives_its_runner(
    c: &Client,
    a: Server,
    b: Server,
    id: &str,
    limit: Duration,
) -> String {
    // A job accepted by A; whichever replica holds its lease is killed mid-run.
    let body = json!({"session": id, "requests": [
        {"type": "frames", "from": 1, "to": 2, "count": 30},
        {"type": "frames", "from": 0, "to": 1, "count": 1500}
    ]});
    let job = submit_job(c, &a, &body);
    let t = Instant::now();
    let runner = loop {
        let v = json(c.get(b.url(&format!("/v1/jobs/{job}"))).send().unwrap());
        if !v["outputs"].as_array().unwrap().is_empty() {
            if let Some(r) = v["runner"].as_str() {
                break r.to_string();
            }
        }
        assert!(t.elapsed() < limit, "job not started: {v}");
        std::thread::sleep(Duration::from_millis(20));
    };
    let (ra, rb) = (replica(c, &a), replica(c, &b));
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
            t.elapsed() < limit,
            "not taken over: {v}; log {}",
            survivor.log_text()
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let finished_mid_run = v["attempts"] == 1;
    if finished_mid_run {
        notice!("NOTICE: the job finished before its runner was killed");
    } else {
        assert_eq!(v["attempts"], 2, "{v}");
    }
    assert_eq!(v["progress"]["frames_done"], 1530);
    let tar = get_bytes(c, &survivor, &format!("/v1/jobs/{job}/result"));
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
    let direct = get_bytes(
        c,
        &survivor,
        &format!("/v1/sessions/{id}/frames?from=0&to=1&count=1500"),
    );
    assert_eq!(files["001-frames.f32"], direct, "each frame once, in order");
    job
}

/// The files of a tar, by name.
pub fn untar(bytes: &[u8]) -> std::collections::BTreeMap<String, Vec<u8>> {
    use std::io::Read as _;
    let mut a = tar::Archive::new(bytes);
    let mut out = std::collections::BTreeMap::new();
    for e in a.entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().to_string_lossy().into_owned();
        let mut b = Vec::new();
        e.read_to_end(&mut b).unwrap();
        out.insert(name, b);
    }
    out
}

/// The server still runs and `/healthz` answers 200.
pub fn alive(c: &Client, s: &mut Server) {
    assert!(s.running(), "the server died; log: {}", s.log_text());
    let r = c.get(s.url("/healthz")).send().unwrap();
    assert_eq!(r.status(), 200);
}

/// A memory figure of the process from /proc (`VmHWM`: peak so far, `VmRSS`: now), bytes.
pub fn proc_memory(pid: u32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|v| {
            v.trim_start_matches(':')
                .trim()
                .trim_end_matches("kB")
                .trim()
                .parse::<u64>()
                .ok()
        })
        .unwrap()
        * 1024
}
