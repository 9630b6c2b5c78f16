//! Render-farm jobs over real TCP: results equal direct queries, a job survives a
//! kill -9 and completes once, cancel, queue bound.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::time::{Duration, Instant};

use harness::*;
use serde_json::{json, Value};

const READY: Duration = Duration::from_secs(180);

fn submit(c: &reqwest::blocking::Client, s: &Server, body: &Value) -> reqwest::blocking::Response {
    c.post(s.url("/v1/jobs")).json(body).send().unwrap()
}

#[test]
fn a_job_produces_the_same_frames_as_direct_queries() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let id = upload(&c, &s, &biped_objs(3, 40));
    // A job naming a pose past the session's is refused when submitted, and the session
    // stays (it is not the job's own).
    let r = submit(
        &c,
        &s,
        &json!({"session": id, "requests": [{"type": "animation", "keys": [0, 3], "frames": 4}]}),
    );
    let (_, msg) = error(r, 400);
    assert!(msg.contains("request 0"), "{msg}");
    let listed = json(c.get(s.url("/v1/jobs")).send().unwrap());
    assert_eq!(listed["jobs"].as_array().unwrap().len(), 0, "{listed}");
    assert_eq!(
        c.get(s.url(&format!("/v1/sessions/{id}")))
            .send()
            .unwrap()
            .status(),
        200
    );
    // Submitted before the session is ready: the job waits for it.
    let r = submit(
        &c,
        &s,
        &json!({"session": id, "requests": [
            {"type": "frames", "from": 1, "to": 2, "count": 9},
            {"type": "frames", "from": 0, "to": 2, "deltas": [0, 0.3, 1], "format": "ndjson", "method": "gradient"},
            {"type": "blend", "weights": [[0.2, 0.3, 0.5], [0, 1, 0]]},
            {"type": "animation", "keys": [0, 2, 1], "frames": 12},
            {"type": "frames", "from": 1, "to": 2, "count": 5, "refine": 4}
        ]}),
    );
    assert_eq!(r.status(), 202, "{}", r.text().unwrap());
    let job = json(r)["id"].as_str().unwrap().to_string();
    wait_ready(&c, &s, &id, READY);
    let v = wait_job(&c, &s, &job, READY);
    assert_eq!(v["progress"]["frames_done"], 9 + 3 + 2 + 12 + 5);
    assert_eq!(v["attempts"], 1);
    let tar = c
        .get(s.url(&format!("/v1/jobs/{job}/result")))
        .send()
        .unwrap();
    assert_eq!(tar.headers()["content-type"], "application/x-tar");
    let files = untar(&tar.bytes().unwrap());
    let manifest: Value = serde_json::from_slice(&files["manifest.json"]).unwrap();
    assert_eq!(manifest["outputs"].as_array().unwrap().len(), 5);
    let direct = |q: &str| {
        c.get(s.url(&format!("/v1/sessions/{id}/frames?{q}")))
            .send()
            .unwrap()
            .bytes()
            .unwrap()
            .to_vec()
    };
    assert_eq!(files["000-frames.f32"], direct("from=1&to=2&count=9"));
    assert_eq!(
        files["001-frames.ndjson"],
        direct("from=0&to=2&deltas=0,0.3,1&format=ndjson&method=gradient")
    );
    // Refined frames: as served directly, not the unrefined ones, and a refinement
    // beyond the contract's 64 iterations is a JSON 400.
    assert_eq!(
        files["004-frames.f32"],
        direct("from=1&to=2&count=5&refine=4")
    );
    assert_ne!(files["004-frames.f32"], direct("from=1&to=2&count=5"));
    let r = c
        .get(s.url(&format!(
            "/v1/sessions/{id}/frames?from=1&to=2&count=5&refine=65"
        )))
        .send()
        .unwrap();
    assert_eq!(r.status(), 400);
    assert!(json(r)["error"]["message"]
        .as_str()
        .unwrap()
        .contains("at most 64"));
    let blend = c
        .post(s.url(&format!("/v1/sessions/{id}/blend")))
        .json(&json!({"weights": [[0.2, 0.3, 0.5], [0, 1, 0]]}))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    assert_eq!(files["002-blend.f32"], blend.to_vec());
    let anim = c
        .post(s.url(&format!("/v1/sessions/{id}/animation")))
        .json(&json!({"keys": [0, 2, 1], "frames": 12}))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    assert_eq!(files["003-animation.glb"], anim.to_vec());
    let p = tmp.path().join("job-animation.glb");
    std::fs::write(&p, &files["003-animation.glb"]).unwrap();
    common::validate_glb("job animation", &[p]);
    let list = json(c.get(s.url("/v1/jobs")).send().unwrap());
    assert_eq!(list["jobs"].as_array().unwrap().len(), 1);
}

#[test]
fn a_multipart_job_brings_its_poses_and_a_refused_one_makes_no_session() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let poses = biped_objs(3, 40);
    let post = |fields: &[(&str, &str)]| {
        c.post(s.url("/v1/jobs"))
            .multipart(form(&poses, fields))
            .send()
            .unwrap()
    };
    let sessions = || json(c.get(s.url("/v1/sessions")).send().unwrap())["sessions"].clone();

    // Refused before any session is made: no job field, a session named beside the
    // poses, a bad request, a bad session option.
    let (code, msg) = error(post(&[]), 400);
    assert!(
        code == "bad_request" && msg.contains("'job' field"),
        "{msg}"
    );
    let with_session = r#"{"session": "00000000000000000000000000000000", "requests": [{"type": "frames", "from": 0, "to": 1}]}"#;
    let (_, msg) = error(post(&[("job", with_session)]), 400);
    assert!(msg.contains("no 'session'"), "{msg}");
    let bad = r#"{"requests": [{"type": "frames", "from": 0, "to": 1, "count": 0}]}"#;
    let r = post(&[("job", bad)]);
    assert!(r.status().is_client_error(), "{}", r.status());
    let (_, msg) = error(post(&[("job", "{\"requests\": 3}")]), 422);
    assert!(msg.contains("field 'job'"), "{msg}");
    let good = r#"{"requests": [{"type": "frames", "from": 1, "to": 2, "count": 6}]}"#;
    let (_, msg) = error(post(&[("job", good), ("epsilon", "-1")]), 400);
    assert!(msg.contains("epsilon"), "{msg}");
    // Poses the upload does not have: refused at submit, and the session made for the
    // job goes with it.
    let past = r#"{"requests": [{"type": "frames", "from": 0, "to": 1, "count": 2}, {"type": "frames", "from": 1, "to": 3, "count": 2}]}"#;
    let (code, msg) = error(post(&[("job", past)]), 400);
    assert!(
        code == "bad_request"
            && msg.contains("request 1")
            && msg.contains("to = 3")
            && msg.contains("0..2"),
        "{msg}"
    );
    let blend = r#"{"requests": [{"type": "blend", "weights": [[0.5, 0.5]]}]}"#;
    let (_, msg) = error(post(&[("job", blend)]), 400);
    assert!(
        msg.contains("2 weights") && msg.contains("3 poses"),
        "{msg}"
    );
    assert_eq!(
        sessions().as_array().unwrap().len(),
        0,
        "a refused job made a session"
    );

    // Accepted: a new session from the poses, and the job over it.
    let r = post(&[("job", good)]);
    assert_eq!(r.status(), 202, "{}", r.text().unwrap());
    let v = json(r);
    let (job, id) = (v["id"].as_str().unwrap(), v["session"].as_str().unwrap());
    assert_eq!(sessions().as_array().unwrap().len(), 1);
    wait_job(&c, &s, job, READY);
    let files = untar(&get_bytes(&c, &s, &format!("/v1/jobs/{job}/result")));
    let direct = get_bytes(
        &c,
        &s,
        &format!("/v1/sessions/{id}/frames?from=1&to=2&count=6"),
    );
    assert_eq!(files["000-frames.f32"], direct);
}

#[test]
fn the_cat_job_equals_direct_queries() {
    let Some(data) = common::data_dir("the_cat_job_equals_direct_queries") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let files = uploads_of(&common::cat_files(&data));
    let id = upload(&c, &s, &files);
    wait_ready(&c, &s, &id, READY);
    let r = submit(
        &c,
        &s,
        &json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 5, "count": 50}]}),
    );
    let job = json(r)["id"].as_str().unwrap().to_string();
    wait_job(&c, &s, &job, READY);
    let files = untar(
        &c.get(s.url(&format!("/v1/jobs/{job}/result")))
            .send()
            .unwrap()
            .bytes()
            .unwrap(),
    );
    let direct = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=0&to=5&count=50")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    assert_eq!(parse_f32(&files["000-frames.f32"]).len(), 50);
    assert_eq!(files["000-frames.f32"], direct.to_vec());
}

#[test]
fn a_job_accepted_before_a_kill_completes_after_the_restart_once() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("data");
    let c = client();
    let s = Server::process(&dir, &["--job-lease", "1s"]);
    let id = upload(&c, &s, &biped_objs(3, 40));
    wait_ready(&c, &s, &id, READY);
    let body = json!({"session": id, "requests": [
        {"type": "frames", "from": 1, "to": 2, "count": 40},
        {"type": "frames", "from": 0, "to": 1, "count": 1500}
    ]});
    let job = json(submit(&c, &s, &body))["id"]
        .as_str()
        .unwrap()
        .to_string();
    // Kill it mid-run: once the first output is written, before the end.
    let t = Instant::now();
    loop {
        let v = json(c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap());
        if !v["outputs"].as_array().unwrap().is_empty() || v["status"] == "done" {
            break;
        }
        assert!(t.elapsed() < READY);
        std::thread::sleep(Duration::from_millis(20));
    }
    s.kill9();
    let state: Value = serde_json::from_slice(
        &std::fs::read(dir.join("jobs").join(&job).join("state.json")).unwrap(),
    )
    .unwrap();
    let interrupted = state["status"] != "done";

    let s = Server::process(&dir, &["--job-lease", "1s"]);
    let v = wait_job(&c, &s, &job, READY);
    // Interrupted: run again after the restart (attempt 2). (A race once put a stale
    // state over the running job's, and the restart then counted 1: fixed in `refresh`.)
    if interrupted {
        assert_eq!(v["attempts"], 2, "{v}");
    } else {
        notice!("NOTICE: the job finished before the kill");
    }
    assert_eq!(v["progress"]["frames_done"], 1540);
    let files = untar(
        &c.get(s.url(&format!("/v1/jobs/{job}/result")))
            .send()
            .unwrap()
            .bytes()
            .unwrap(),
    );
    let f0 = parse_f32(&files["000-frames.f32"]);
    let f1 = parse_f32(&files["001-frames.f32"]);
    assert_eq!((f0.len(), f1.len()), (40, 1500), "each frame once");
    let direct = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=0&to=1&count=1500")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    assert_eq!(files["001-frames.f32"], direct.to_vec());
    // Done once: no lease left, finished once.
    assert!(!dir.join("jobs").join(&job).join("lease").exists());
}

#[test]
fn cancel_removes_a_running_job_and_a_full_queue_answers_429() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &["--job-queue", "1"]);
    let c = client();
    let id = upload(&c, &s, &biped_objs(3, 40));
    wait_ready(&c, &s, &id, READY);
    let big = json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1, "count": 20000}]});
    let job = json(submit(&c, &s, &big))["id"]
        .as_str()
        .unwrap()
        .to_string();
    // The queue holds one job: the next is refused.
    let r = submit(&c, &s, &big);
    assert!(r.headers().get("retry-after").is_some());
    let (code, _) = error(r, 429);
    assert_eq!(code, "queue_full");
    // Not done: no result yet.
    error(
        c.get(s.url(&format!("/v1/jobs/{job}/result")))
            .send()
            .unwrap(),
        409,
    );
    let r = c.delete(s.url(&format!("/v1/jobs/{job}"))).send().unwrap();
    assert_eq!(r.status(), 204);
    error(
        c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap(),
        404,
    );
    let t = Instant::now();
    while s.dir.join("jobs").join(&job).exists() {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "cancelled job's files remain"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Room again; bad jobs are refused up front.
    let small =
        json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1, "count": 2}]});
    assert_eq!(submit(&c, &s, &small).status(), 202);
    error(submit(&c, &s, &json!({"session": id, "requests": []})), 400);
    error(
        submit(
            &c,
            &s,
            &json!({"session": "0123456789abcdef0123456789abcdef", "requests": [{"type": "frames", "from": 0, "to": 1, "count": 2}]}),
        ),
        404,
    );
    error(
        submit(
            &c,
            &s,
            &json!({"session": id, "requests": [{"type": "frames", "from": 0, "to": 1}]}),
        ),
        400,
    );
    error(
        submit(
            &c,
            &s,
            &json!({"session": id, "requests": [{"type": "wobble"}]}),
        ),
        422,
    );
    error(c.get(s.url("/v1/jobs/nothex")).send().unwrap(), 400);
}

/// `shapeshift client …` against a server.
fn client_cmd(s: &Server, args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(["client", "--url", &s.base])
        .args(args)
        .env_remove("SHAPESHIFT_TOKEN")
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).trim().to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn the_client_uploads_waits_fetches_frames_and_runs_a_job() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let mut files = Vec::new();
    for (name, bytes) in biped_objs(3, 40) {
        let p = tmp.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        files.push(p.to_string_lossy().into_owned());
    }
    let mut args = vec!["upload", "--wait", "--option", "levels=5"];
    args.extend(files.iter().map(String::as_str));
    let (ok, id, err) = client_cmd(&s, &args);
    assert!(ok, "{err}");
    assert_eq!(id.len(), 32, "{id}");
    let out = tmp.path().join("frames.f32");
    let (ok, _, err) = client_cmd(
        &s,
        &[
            "frames",
            &id,
            "--from",
            "1",
            "--to",
            "2",
            "--count",
            "6",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(ok, "{err}");
    let c = client();
    let direct = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=1&to=2&count=6")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), direct.to_vec());
    let reqs = tmp.path().join("requests.json");
    std::fs::write(
        &reqs,
        r#"[{"type": "frames", "from": 1, "to": 2, "count": 6}, {"type": "animation", "keys": [0, 1], "frames": 5}]"#,
    )
    .unwrap();
    let tar_path = tmp.path().join("result.tar");
    let (ok, job, err) = client_cmd(
        &s,
        &[
            "job",
            &id,
            "--requests",
            reqs.to_str().unwrap(),
            "--out",
            tar_path.to_str().unwrap(),
        ],
    );
    assert!(ok, "{err}");
    assert_eq!(job.len(), 32);
    let files = untar(&std::fs::read(&tar_path).unwrap());
    assert_eq!(files["000-frames.f32"], direct.to_vec());
    assert!(files.contains_key("001-animation.glb"));
    // Errors are the service's message, with a non-zero exit.
    let (ok, _, err) = client_cmd(&s, &["wait", "0123456789abcdef0123456789abcdef"]);
    assert!(
        !ok && err.contains("404") && err.contains("no session"),
        "{err}"
    );
}

/// On a mesh large enough that one pass of the solve serves several frames (55,012
/// triangles), a job solves its frames eight at a time; they are the frames direct
/// queries give, byte for byte.
#[test]
fn a_job_on_a_large_mesh_solves_frames_in_batches_as_direct_queries() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let id = upload(&c, &s, &biped_objs(3, 100));
    wait_ready(&c, &s, &id, READY);
    let count = 21; // two batches of eight and one of five
    let r = submit(
        &c,
        &s,
        &json!({"session": id, "requests": [
            {"type": "frames", "from": 1, "to": 2, "count": count},
            {"type": "frames", "from": 0, "to": 1, "count": 9, "refine": 2, "method": "gradient"}
        ]}),
    );
    assert_eq!(r.status(), 202, "{}", r.text().unwrap());
    let job = json(r)["id"].as_str().unwrap().to_string();
    let v = wait_job(&c, &s, &job, READY);
    assert_eq!(v["progress"]["frames_done"], count + 9, "{v}");
    let files = untar(&get_bytes(&c, &s, &format!("/v1/jobs/{job}/result")));
    let direct = |q: &str| get_bytes(&c, &s, &format!("/v1/sessions/{id}/frames?{q}"));
    assert_eq!(
        files["000-frames.f32"],
        direct(&format!("from=1&to=2&count={count}"))
    );
    assert_eq!(
        files["001-frames.f32"],
        direct("from=0&to=1&count=9&refine=2&method=gradient")
    );
}
