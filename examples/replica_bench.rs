//! One big job on one replica and on two (release build): `cargo build --release &&
//! cargo run --release --example replica_bench -- [K] [FRAMES]` (default 1, 2000).
//!
//! The cat subdivided K times (×4ᴷ triangles) is uploaded to `shapeshift serve`
//! processes on one shared data dir; a job of FRAMES in-betweens (poses 1 → 9, f32) runs
//! on one replica, then on two. Each replica is pinned to a core of its own (as if each
//! were a machine with one core), so the two-replica run has twice the cores, not
//! twice the threads on the same ones; a first run has one replica on every core. Each
//! replica has the session prepared before the job (one frame queried). Prints the wall
//! times (submission to `done`), their ratio and the frames each replica solved.
#[path = "common/cat.rs"]
mod cat;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use reqwest::blocking::{multipart, Client};
use serde_json::{json, Value};
use shapeshift::mesh::export::obj_frame;
use shapeshift::mesh::import::{import_files, ImportOptions};

/// A `shapeshift serve` process pinned to one core.
struct Replica {
    child: Child,
    base: String,
}

impl Drop for Replica {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn binary() -> PathBuf {
    // target/release/examples/replica_bench → target/release/shapeshift
    let exe = std::env::current_exe().expect("this example's path");
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join("shapeshift");
    assert!(
        bin.is_file(),
        "{} missing: cargo build --release first",
        bin.display()
    );
    bin
}

/// A replica on `core` (`None`: on every core).
fn start(dir: &Path, core: Option<usize>) -> Replica {
    use std::os::unix::process::CommandExt as _;
    let mut cmd = Command::new(binary());
    cmd.args(["serve", "--addr", "127.0.0.1:0", "--no-demo", "--data-dir"])
        .arg(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    // SAFETY: between fork and exec only the async-signal-safe sched_setaffinity runs.
    if let Some(core) = core {
        unsafe {
            cmd.pre_exec(move || {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(core, &mut set);
                if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    let mut child = cmd.spawn().expect("start shapeshift serve");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .expect("the server's first line");
    let base = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    Replica { child, base }
}

fn get(c: &Client, r: &Replica, path: &str) -> Value {
    c.get(format!("{}{path}", r.base))
        .send()
        .and_then(|r| r.json())
        .expect("a JSON answer")
}

fn frames_served(c: &Client, r: &Replica) -> f64 {
    let m = c
        .get(format!("{}/metrics", r.base))
        .send()
        .and_then(|r| r.text())
        .unwrap();
    m.lines()
        .find_map(|l| l.strip_prefix("shapeshift_frames_served_total "))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0)
}

/// Uploads the poses to `r` and waits until the session is ready; its id.
fn upload(c: &Client, r: &Replica, objs: &[(String, Vec<u8>)]) -> String {
    let mut form = multipart::Form::new();
    for (name, bytes) in objs {
        form = form.part(
            "pose",
            multipart::Part::bytes(bytes.clone()).file_name(name.clone()),
        );
    }
    let v: Value = c
        .post(format!("{}/v1/sessions", r.base))
        .multipart(form)
        .send()
        .and_then(|r| r.json())
        .unwrap();
    let id = v["id"]
        .as_str()
        .unwrap_or_else(|| panic!("{v}"))
        .to_string();
    wait(c, r, &format!("/v1/sessions/{id}"), "ready");
    id
}

/// Polls `path` (a session or a job) every 20 ms until its status is `end`.
fn wait(c: &Client, r: &Replica, path: &str, end: &str) {
    loop {
        let v = get(c, r, path);
        match v["status"].as_str() {
            Some(s) if s == end => return,
            Some("failed") => panic!("{path} failed: {v}"),
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// One frame from each replica, so that each has the session prepared (as replicas
/// serving a session for a while have): the times are of the job alone.
fn warm(c: &Client, replicas: &[Replica], session: &str) {
    for r in replicas {
        let q = format!(
            "{}/v1/sessions/{session}/frames?from=1&to=9&count=1",
            r.base
        );
        let ok = c.get(q).send().is_ok_and(|r| r.status().is_success());
        assert!(ok, "a frame from {}", r.base);
    }
}

/// Submits the job to `replicas[0]`; the seconds until it is done and the frames each
/// replica solved.
fn run_job(c: &Client, replicas: &[Replica], session: &str, frames: usize) -> (f64, Vec<f64>) {
    let before: Vec<f64> = replicas.iter().map(|r| frames_served(c, r)).collect();
    let body = json!({"session": session, "requests": [
        {"type": "frames", "from": 1, "to": 9, "count": frames}
    ]});
    let t = Instant::now();
    let v: Value = c
        .post(format!("{}/v1/jobs", replicas[0].base))
        .json(&body)
        .send()
        .and_then(|r| r.json())
        .unwrap();
    let job = v["id"]
        .as_str()
        .unwrap_or_else(|| panic!("{v}"))
        .to_string();
    wait(c, &replicas[0], &format!("/v1/jobs/{job}"), "done");
    let wall = t.elapsed().as_secs_f64();
    let solved = replicas
        .iter()
        .zip(&before)
        .map(|(r, b)| frames_served(c, r) - b)
        .collect();
    let _ = c
        .delete(format!("{}/v1/jobs/{job}", replicas[0].base))
        .send();
    (wall, solved)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let k: usize = args.next().map_or(1, |s| s.parse().expect("K"));
    let frames: usize = args.next().map_or(2000, |s| s.parse().expect("FRAMES"));
    let data = cat::data_dir(std::env::var("SHAPESHIFT_DATA").ok());
    let set = import_files(&cat::cat_files(&data), &ImportOptions::default()).expect("the cat");
    let set = shapeshift::mesh::subdivide(&set, k).expect("subdivision");
    let objs: Vec<(String, Vec<u8>)> = (0..set.pose_count())
        .map(|p| {
            let welded = set.pose(p);
            let uploaded = set.uploaded_positions(welded);
            (
                format!("pose-{p:02}.obj"),
                obj_frame(set.layout(), &uploaded),
            )
        })
        .collect();
    let c = Client::builder().timeout(None).build().unwrap();
    let tmp = tempfile::tempdir().expect("a temporary dir");

    let one_dir = tmp.path().join("one");
    let all = start(&tmp.path().join("all"), None);
    let session = upload(&c, &all, &objs);
    warm(&c, std::slice::from_ref(&all), &session);
    let (all_s, _) = run_job(&c, std::slice::from_ref(&all), &session, frames);
    drop(all);
    let _ = std::fs::remove_dir_all(tmp.path().join("all"));

    let one = start(&one_dir, Some(0));
    let session = upload(&c, &one, &objs);
    warm(&c, std::slice::from_ref(&one), &session);
    let (one_s, one_solved) = run_job(&c, std::slice::from_ref(&one), &session, frames);
    drop(one);
    let _ = std::fs::remove_dir_all(&one_dir);

    let shared = tmp.path().join("two");
    let a = start(&shared, Some(0));
    let b = start(&shared, Some(1));
    let session = upload(&c, &a, &objs);
    let pair = [a, b];
    warm(&c, &pair, &session);
    let (two_s, two_solved) = run_job(&c, &pair, &session, frames);

    println!(
        "{}",
        json!({
            "triangles": set.topology().triangles().len(), "frames": frames,
            "one_replica_s": one_s, "one_solved": one_solved,
            "two_replicas_s": two_s, "two_solved": two_solved,
            "ratio": two_s / one_s, "one_replica_all_cores_s": all_s,
        })
    );
}
