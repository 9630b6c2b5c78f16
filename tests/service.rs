//! The HTTP service over real TCP on 127.0.0.1: a `shapeshift serve` process per test,
//! a reqwest client. Sessions, streamed frames in every format, blends, animations,
//! bad input, restarts, eviction, ids, tokens, limits, and the OpenAPI contract.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use harness::schema;
use harness::*;
use serde_json::{json, Value};

const READY: Duration = Duration::from_secs(180);

#[test]
fn a_synthetic_session_from_upload_to_frames_blends_and_animation() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let files = biped_objs(3, 40);
    let id = upload(&c, &s, &files);
    let v = wait_ready(&c, &s, &id, READY);
    let nv = v["stats"]["uploaded_vertices"].as_u64().unwrap() as usize;
    assert_eq!(v["stats"]["poses"], 3);
    assert!(v["stats"]["components"].as_u64().unwrap() >= 5, "{v}");
    assert!(v["expires_ms"].as_u64().unwrap() > v["last_used_ms"].as_u64().unwrap());
    assert!(v["timings_ms"]["extract"].as_f64().unwrap() > 0.0);
    // Listed.
    let all = json(c.get(s.url("/v1/sessions")).send().unwrap());
    assert!(all["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x["id"] == id.as_str()));

    // f32 frames: count, δ, vertex count, the ends equal the inputs.
    let r = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=1&to=2&count=5")))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["x-frame-count"], "5");
    assert_eq!(r.headers()["content-type"], "application/octet-stream");
    let frames = parse_f32(&r.bytes().unwrap());
    assert_eq!(frames.len(), 5);
    let pose = |k: usize| obj_positions(std::str::from_utf8(&files[k].1).unwrap());
    let diag = diagonal(&pose(1));
    for (k, (i, d, p)) in frames.iter().enumerate() {
        assert_eq!(*i as usize, k);
        assert!((d - k as f32 / 4.0).abs() < 1e-6);
        assert_eq!(p.len(), nv);
    }
    assert!(max_diff(&frames[0].2, &pose(1)) < 1e-5 * diag);
    assert!(max_diff(&frames[4].2, &pose(2)) < 1e-5 * diag);
    // The stream solves its frames after the first in a batch: each is the frame a
    // query for its δ alone gets, to the bit.
    for (k, (_, d, p)) in frames.iter().enumerate() {
        let one = c
            .get(s.url(&format!("/v1/sessions/{id}/frames?from=1&to=2&deltas={d}")))
            .send()
            .unwrap()
            .bytes()
            .unwrap();
        let alone = parse_f32(&one);
        assert_eq!(alone.len(), 1);
        assert_eq!(
            &alone[0].2, p,
            "frame {k} streamed differs from frame {k} alone"
        );
    }

    // ndjson: the same frames as f32 (both are f32 values).
    let text = c
        .get(s.url(&format!(
            "/v1/sessions/{id}/frames?from=1&to=2&count=5&format=ndjson"
        )))
        .send()
        .unwrap()
        .text()
        .unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 5);
    for (l, f) in lines.iter().zip(&frames) {
        let flat: Vec<f32> = l["positions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();
        let pts: Vec<[f32; 3]> = flat.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        assert_eq!(max_diff(&pts, &f.2), 0.0);
    }

    // glb: one glb per frame, back to back, each valid.
    let bytes = c
        .get(s.url(&format!(
            "/v1/sessions/{id}/frames?from=0&to=2&deltas=0,0.5,1&format=glb"
        )))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let mut glbs = Vec::new();
    let mut o = 0;
    while o < bytes.len() {
        assert_eq!(&bytes[o..o + 4], b"glTF");
        let n = u32::from_le_bytes(bytes[o + 8..o + 12].try_into().unwrap()) as usize;
        glbs.push(bytes[o..o + n].to_vec());
        o += n;
    }
    assert_eq!(glbs.len(), 3);
    let mut paths = Vec::new();
    for (k, g) in glbs.iter().enumerate() {
        let p = tmp.path().join(format!("frame-{k}.glb"));
        std::fs::write(&p, g).unwrap();
        paths.push(p);
    }

    // Components: JSON and a coloured glb.
    let comp = json(
        c.get(s.url(&format!("/v1/sessions/{id}/components")))
            .send()
            .unwrap(),
    );
    assert_eq!(
        comp["labels"].as_array().unwrap().len() as u64,
        v["stats"]["triangles"].as_u64().unwrap()
    );
    assert_eq!(comp["components"], v["stats"]["components"]);
    let colors = c
        .get(s.url(&format!("/v1/sessions/{id}/components?format=glb")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let p = tmp.path().join("components.glb");
    std::fs::write(&p, &colors).unwrap();
    paths.push(p);

    // Blend: one weight vector reproduces its pose; a list gives one frame each.
    let one = c
        .post(s.url(&format!("/v1/sessions/{id}/blend")))
        .json(&json!({"weights": [0.0, 1.0, 0.0]}))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let one = parse_f32(&one);
    assert_eq!(one.len(), 1);
    assert!(max_diff(&one[0].2, &pose(1)) < 1e-4 * diag);
    let two = c
        .post(s.url(&format!("/v1/sessions/{id}/blend")))
        .json(&json!({"weights": [[0.5, 0.5, 0.0], [0.2, 0.3, 0.5]], "method": "linear"}))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let two = parse_f32(&two);
    assert_eq!(two.len(), 2);
    // Linear blend is the weighted mean of the inputs.
    let mean: Vec<[f32; 3]> = pose(0)
        .iter()
        .zip(pose(1))
        .map(|(a, b)| {
            [
                0.5 * (a[0] + b[0]),
                0.5 * (a[1] + b[1]),
                0.5 * (a[2] + b[2]),
            ]
        })
        .collect();
    assert!(max_diff(&two[0].2, &mean) < 1e-5 * diag);

    // A keyframe animation: one valid glb.
    let r = c
        .post(s.url(&format!("/v1/sessions/{id}/animation")))
        .json(&json!({"keys": [0, 1, 2, 0], "frames": 24}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "model/gltf-binary");
    let p = tmp.path().join("animation.glb");
    std::fs::write(&p, r.bytes().unwrap()).unwrap();
    paths.push(p);
    common::validate_glb("service glb outputs", &paths);

    // The contract is served as written.
    let yaml = c
        .get(s.url("/v1/openapi.yaml"))
        .send()
        .unwrap()
        .text()
        .unwrap();
    assert_eq!(yaml, include_str!("../api/openapi.yaml"));

    // Delete: gone from memory and disk.
    let r = c
        .delete(s.url(&format!("/v1/sessions/{id}")))
        .send()
        .unwrap();
    assert_eq!(r.status(), 204);
    error(
        c.get(s.url(&format!("/v1/sessions/{id}"))).send().unwrap(),
        404,
    );
    assert!(!s.dir.join("sessions").join(&id).exists());
}

#[test]
fn frames_of_a_session_not_ready_are_409() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &["--extract-workers", "1"]);
    let c = client();
    // The first session occupies the only extraction slot; the second waits queued.
    let first = upload(&c, &s, &biped_objs(4, 64));
    let second = upload(&c, &s, &biped_objs(3, 40));
    let status = |id: &str| {
        json(c.get(s.url(&format!("/v1/sessions/{id}"))).send().unwrap())["status"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let before = status(&second);
    let r = c
        .get(s.url(&format!("/v1/sessions/{second}/frames?from=0&to=1&count=2")))
        .send()
        .unwrap();
    let after = status(&second);
    if before != "ready" && after != "ready" {
        let (code, msg) = error(r, 409);
        assert_eq!(code, "not_ready");
        assert!(msg.contains(&second), "{msg}");
    } else {
        notice!("NOTICE: extraction finished before the 409 check ({before} → {after})");
    }
    wait_ready(&c, &s, &first, READY);
    wait_ready(&c, &s, &second, READY);
}

#[test]
fn the_cat_streams_the_same_frames_as_the_cli() {
    let Some(data) = common::data_dir("the_cat_streams_the_same_frames_as_the_cli") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let cat = common::cat_files(&data);
    let files = uploads_of(&cat);
    let id = upload(&c, &s, &files);
    let v = wait_ready(&c, &s, &id, READY);
    assert_eq!(v["stats"]["poses"], 10);
    let t = Instant::now();
    let bytes = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=0&to=5&count=50")))
        .send()
        .unwrap()
        .bytes()
        .unwrap();
    let frames = parse_f32(&bytes);
    eprintln!(
        "cat: 50 frames streamed in {:.0} ms (debug build), session holds {} MB",
        t.elapsed().as_secs_f64() * 1e3,
        v["memory_bytes"].as_u64().unwrap_or(0) / (1 << 20)
    );
    assert_eq!(frames.len(), 50);
    // The CLI, same request.
    let out = tmp.path().join("cli");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .arg("interpolate")
        .args(&cat)
        .args([
            "--from",
            "0",
            "--to",
            "5",
            "--frames",
            "50",
            "--format",
            "obj",
            "--out-dir",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let diag = diagonal(&frames[0].2);
    let mut worst = 0.0f32;
    for (k, f) in frames.iter().enumerate() {
        let text = std::fs::read_to_string(out.join(format!("frame-{k:04}.obj"))).unwrap();
        worst = worst.max(max_diff(&f.2, &obj_positions(&text)));
    }
    eprintln!(
        "cat: largest difference to the CLI's frames {:.2e} of the diagonal",
        worst / diag
    );
    assert!(
        worst <= 1e-6 * diag,
        "frames differ from the CLI's by {worst}"
    );
}

#[test]
fn the_horse_glb_upload_gives_a_valid_animation() {
    let Some(data) = common::data_dir("the_horse_glb_upload_gives_a_valid_animation") else {
        return;
    };
    let horse = data.join("three-horse/Horse.glb");
    if !horse.exists() {
        notice!("NOTICE: Horse.glb absent; skipped");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let r = c
        .post(s.url("/v1/sessions"))
        .header("content-type", "model/gltf-binary")
        .body(std::fs::read(&horse).unwrap())
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = json(r)["id"].as_str().unwrap().to_string();
    let v = wait_ready(&c, &s, &id, READY);
    assert_eq!(v["stats"]["poses"], 16);
    let r = c
        .post(s.url(&format!("/v1/sessions/{id}/animation")))
        .json(&json!({"keys": [0, 4, 8, 12], "frames": 40, "fps": 30}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    let p = tmp.path().join("horse-animation.glb");
    std::fs::write(&p, r.bytes().unwrap()).unwrap();
    common::validate_glb("horse animation from the service", &[p]);
}

/// (file name, bytes, options, what the message must mention).
type BadUpload = (
    String,
    Vec<u8>,
    Vec<(&'static str, &'static str)>,
    &'static str,
);

/// The bad inputs of the foundation issue, as uploads: (file name, bytes, options,
/// what the message must mention).
fn bad_uploads() -> Vec<BadUpload> {
    use common::{glb, quad};
    let (j, b) = quad();
    let full = glb(&j, &b);
    let mut v: Vec<BadUpload> = Vec::new();
    v.push((
        "cut.glb".into(),
        full[..full.len() - 3].to_vec(),
        vec![],
        "header says the file has",
    ));
    v.push(("cut12.glb".into(), full[..12].to_vec(), vec![], "cut12.glb"));
    let noise: Vec<u8> = (0..997u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    v.push(("noise.glb".into(), noise, vec![], "noise.glb"));
    let mut m = full.clone();
    m[0..4].copy_from_slice(b"glTf");
    v.push(("magic.glb".into(), m, vec![], "wrong magic"));
    let mut m = full.clone();
    m[12..16].copy_from_slice(&100_000u32.to_le_bytes());
    v.push(("lie.glb".into(), m, vec![], "chunk 0 claims 100000 bytes"));
    let mut m = full.clone();
    m[8..12].copy_from_slice(&2_000_000_000u32.to_le_bytes());
    v.push(("huge.glb".into(), m, vec![], "2000000000"));
    let mut jj = j.clone();
    jj["accessors"][0]["count"] = json!(2_147_483_648u64);
    v.push((
        "count.glb".into(),
        glb(&jj, &b),
        vec![],
        "2147483648 elements",
    ));
    let mut jj = j.clone();
    jj["buffers"][0]["byteLength"] = json!(2_000_000_000u64);
    v.push(("buf.glb".into(), glb(&jj, &b), vec![], "buffer 0"));
    let mut jj = j.clone();
    jj["accessors"][0]["byteOffset"] = json!(40);
    v.push(("oob.glb".into(), glb(&jj, &b), vec![], "accessor 0"));
    let mut jj = j.clone();
    jj["bufferViews"][1]["byteLength"] = json!(400);
    v.push(("view.glb".into(), glb(&jj, &b), vec![], "buffer view 1"));
    let mut bb = b.clone();
    bb[48 + 10..48 + 12].copy_from_slice(&7u16.to_le_bytes());
    v.push(("idx.glb".into(), glb(&j, &bb), vec![], "vertex 7"));
    let mut bb = b.clone();
    bb[16..20].copy_from_slice(&f32::NAN.to_le_bytes());
    v.push(("nan.glb".into(), glb(&j, &bb), vec![], "vertex 1"));
    v.push((
        "inf.obj".into(),
        b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
        vec![],
        "vertex 0",
    ));
    let mut jj = j.clone();
    jj["meshes"][0]["primitives"][0]["attributes"] = json!({"NORMAL": 0});
    v.push(("nopos.glb".into(), glb(&jj, &b), vec![], "POSITION"));
    let mut jj = j.clone();
    jj["accessors"][1]["count"] = json!(0);
    v.push(("empty.glb".into(), glb(&jj, &b), vec![], "no triangles"));
    let mut jj = j.clone();
    jj["meshes"] = json!([]);
    jj["nodes"] = json!([{}]);
    v.push(("nomesh.glb".into(), glb(&jj, &b), vec![], "no mesh"));
    v.push((
        "empty.obj".into(),
        b"# nothing here\n".to_vec(),
        vec![],
        "no triangles",
    ));
    let mut jj = j.clone();
    jj["meshes"][0]["primitives"][0]["mode"] = json!(1);
    v.push(("lines.glb".into(), glb(&jj, &b), vec![], "LINES"));
    v.push((
        "missing.obj".into(),
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n".to_vec(),
        vec![],
        "vertex 4",
    ));
    v.push((
        "rel.obj".into(),
        b"v 0 0 0\nf -1 -2 -3\n".to_vec(),
        vec![],
        "-2",
    ));
    v.push((
        "q.glb".into(),
        full.clone(),
        vec![("targets", "0")],
        "no morph targets",
    ));
    v.push((
        "q.glb".into(),
        full.clone(),
        vec![("anim_times", "0")],
        "skinned",
    ));
    v.push((
        "q.glb".into(),
        full.clone(),
        vec![("mesh", "horse")],
        "horse",
    ));
    v.push((
        "q.glb".into(),
        full.clone(),
        vec![("reference", "3")],
        "reference pose 3",
    ));
    let mut jj = j.clone();
    jj["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(9);
    v.push((
        "pos.glb".into(),
        glb(&jj, &b),
        vec![],
        "POSITION refers to accessor 9",
    ));
    // A single valid quad: one pose is not enough to interpolate.
    v.push(("one.glb".into(), full, vec![], "at least 2"));
    v
}

/// Two poses of a quad (valid input, for option checks).
fn tiny_poses() -> Vec<(String, Vec<u8>)> {
    let q = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n".to_vec();
    vec![("q0.obj".into(), q.clone()), ("q1.obj".into(), q)]
}

#[test]
fn bad_input_is_answered_with_4xx_json_and_the_server_keeps_serving() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    for (name, bytes, opts, mention) in bad_uploads() {
        let r = c
            .post(s.url("/v1/sessions"))
            .multipart(form(&[(name.clone(), bytes)], &opts))
            .send()
            .unwrap();
        let status = r.status().as_u16();
        assert!((400..500).contains(&status), "{name}: status {status}");
        let (code, msg) = error(r, status);
        assert!(
            msg.contains(mention),
            "{name}: {code}: {msg:?} should mention {mention:?}"
        );
        assert!(
            msg.contains(&name) || opts.iter().any(|o| o.0 == "reference"),
            "{name}: {msg}"
        );
    }
    // Poses that disagree, named.
    let a = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n".to_vec();
    let b3 = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&[("a.obj".into(), a), ("b.obj".into(), b3)], &[]))
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(msg.contains("b.obj") && msg.contains("a.obj"), "{msg}");
    // An unknown format, content type, option, an empty form, an oversized body.
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&[("blob.bin".into(), vec![0xff, 0, 0x13])], &[]))
        .send()
        .unwrap();
    let (_, msg) = error(r, 415);
    assert!(msg.contains("blob.bin"), "{msg}");
    let r = c
        .post(s.url("/v1/sessions"))
        .header("content-type", "text/plain")
        .body("hi")
        .send()
        .unwrap();
    error(r, 415);
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&tiny_poses(), &[("levles", "3")]))
        .send()
        .unwrap();
    let (_, msg) = error(r, 400);
    assert!(msg.contains("levles"), "{msg}");
    let r = c
        .post(s.url("/v1/sessions?epsilon=-1"))
        .multipart(form(&tiny_poses(), &[]))
        .send()
        .unwrap();
    error(r, 400);
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&[], &[]))
        .send()
        .unwrap();
    error(r, 400);
    // The framework's own errors are JSON too.
    error(c.get(s.url("/no/such/route")).send().unwrap(), 404);
    error(c.put(s.url("/v1/sessions")).send().unwrap(), 405);

    // Bad frame, blend and animation requests on a ready session.
    let id = upload(&c, &s, &biped_objs(3, 32));
    wait_ready(&c, &s, &id, READY);
    for (q, frag) in [
        ("from=0&to=7&count=3", "to = 7"),
        ("from=0&count=3", "'to' is required"),
        ("from=0&to=1&count=0", "count = 0"),
        ("from=0&to=1", "exactly one"),
        ("from=0&to=1&count=2&deltas=0", "exactly one"),
        ("from=0&to=1&deltas=0,x", "'x'"),
        ("from=0&to=1&deltas=0,NaN", "not finite"),
        ("from=0&to=1&count=2&format=xml", "xml"),
        ("from=0&to=1&count=2&method=magic", "magic"),
        ("from=-1&to=1&count=2", "from"),
    ] {
        let r = c
            .get(s.url(&format!("/v1/sessions/{id}/frames?{q}")))
            .send()
            .unwrap();
        let (_, msg) = error(r, 400);
        assert!(msg.contains(frag), "{q}: {msg}");
    }
    let post = |path: &str, body: &str| {
        c.post(s.url(&format!("/v1/sessions/{id}/{path}")))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .unwrap()
    };
    error(post("blend", r#"{"weights": [1, 0]}"#), 400);
    error(post("blend", r#"{"weights": [0, 0, 0]}"#), 400);
    error(post("blend", r#"{"weights": [[1, 0, 0], [1]]}"#), 400);
    error(post("blend", r#"{"weights": "#), 422);
    error(post("blend", r#"{"weights": [1, 0, 0], "colour": 1}"#), 422);
    error(post("animation", r#"{"keys": [0, 9], "frames": 10}"#), 400);
    error(post("animation", r#"{"keys": [0], "frames": 10}"#), 400);
    error(
        post("animation", r#"{"keys": [0, 1], "frames": 1000000}"#),
        400,
    );
    error(post("components?format=obj", "{}"), 405);
    let r = c
        .get(s.url(&format!("/v1/sessions/{id}/components?format=obj")))
        .send()
        .unwrap();
    error(r, 400);

    // Still serving.
    assert_eq!(c.get(s.url("/healthz")).send().unwrap().status(), 200);
    let r = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=0&to=1&count=2")))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(parse_f32(&r.bytes().unwrap()).len(), 2);
}

#[test]
fn an_oversized_body_is_413_json() {
    use std::io::{Read, Write};
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &["--max-upload-mb", "1"]);
    // Announce 3 MiB and send none of it: the answer must come from the header alone.
    let addr = s.base.trim_start_matches("http://").to_string();
    let mut tcp = std::net::TcpStream::connect(&addr).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    write!(
        tcp,
        "POST /v1/sessions HTTP/1.1\r\nHost: {addr}\r\nContent-Type: model/gltf-binary\r\nContent-Length: {}\r\n\r\n",
        3 << 20
    )
    .unwrap();
    let mut buf = vec![0u8; 4096];
    let n = tcp.read(&mut buf).unwrap();
    let text = String::from_utf8_lossy(&buf[..n]).to_string();
    assert!(text.starts_with("HTTP/1.1 413"), "{text}");
    assert!(
        text.contains("application/json") && text.contains("payload_too_large"),
        "{text}"
    );
    // A multipart upload over the limit, through a client.
    let c = client();
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(
            &[
                ("big.obj".into(), vec![b'#'; 900 << 10]),
                ("big2.obj".into(), vec![b'#'; 900 << 10]),
            ],
            &[],
        ))
        .send();
    if let Ok(r) = r {
        error(r, 413);
    }
    assert_eq!(
        client().get(s.url("/healthz")).send().unwrap().status(),
        200
    );
}

#[test]
fn a_gltf_upload_brings_its_buffers_as_parts() {
    use reqwest::blocking::multipart::{Form, Part};
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    // Two poses as .gltf + .bin (the bin referred to by URI).
    let objs = biped_objs(2, 32);
    let mut form = Form::new();
    let mut missing = Form::new();
    for (k, (_, obj)) in objs.iter().enumerate() {
        let set = common::import_one("p.obj", obj.clone(), &Default::default()).unwrap();
        let g =
            shapeshift::mesh::export::glb_frame(set.layout(), &set.uploaded_positions(set.pose(0)));
        let jlen = u32::from_le_bytes(g[12..16].try_into().unwrap()) as usize;
        let mut j: Value = serde_json::from_slice(&g[20..20 + jlen]).unwrap();
        let bin = g[20 + jlen + 8..].to_vec();
        let uri = format!("pose{k}.bin");
        j["buffers"][0]["uri"] = json!(uri);
        let text = serde_json::to_vec(&j).unwrap();
        form = form
            .part(
                "pose",
                Part::bytes(text.clone()).file_name(format!("pose{k}.gltf")),
            )
            .part("buffer", Part::bytes(bin).file_name(uri));
        missing = missing.part("pose", Part::bytes(text).file_name(format!("pose{k}.gltf")));
    }
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(missing)
        .send()
        .unwrap();
    let (_, msg) = error(r, 422);
    assert!(
        msg.contains("pose0.gltf") && msg.contains("pose0.bin"),
        "{msg}"
    );
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form)
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = json(r)["id"].as_str().unwrap().to_string();
    wait_ready(&c, &s, &id, READY);
    // A buffer named like a path is refused before anything is stored.
    let bad = Form::new()
        .part("pose", Part::bytes(objs[0].1.clone()).file_name("a.obj"))
        .part("buffer", Part::bytes(vec![0u8; 4]).file_name("../x.bin"));
    let (_, msg) = error(
        c.post(s.url("/v1/sessions")).multipart(bad).send().unwrap(),
        400,
    );
    assert!(msg.contains("plain name"), "{msg}");
}

#[test]
fn sessions_survive_a_kill_and_interrupted_extractions_are_requeued() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("data");
    let c = client();
    let s = Server::process(&dir, &[]);
    let id = upload(&c, &s, &biped_objs(3, 40));
    let before = wait_ready(&c, &s, &id, READY);
    let q = format!("/v1/sessions/{id}/frames?from=0&to=2&count=7");
    let frames = c.get(s.url(&q)).send().unwrap().bytes().unwrap();
    // Another one killed while (probably) extracting.
    let busy = upload(&c, &s, &biped_objs(5, 72));
    s.kill9();
    let meta: Value = serde_json::from_slice(
        &std::fs::read(dir.join("sessions").join(&busy).join("meta.json")).unwrap(),
    )
    .unwrap();
    let interrupted = meta["status"] != "ready";

    let s = Server::process(&dir, &[]);
    let after = json(c.get(s.url(&format!("/v1/sessions/{id}"))).send().unwrap());
    assert_eq!(after["status"], "ready");
    assert_eq!(
        after["timings_ms"]["extract"], before["timings_ms"]["extract"],
        "not extracted again"
    );
    assert_eq!(after["cached"], false);
    let again = c.get(s.url(&q)).send().unwrap().bytes().unwrap();
    assert_eq!(frames, again, "frames after the restart differ");
    let b = json(
        c.get(s.url(&format!("/v1/sessions/{busy}")))
            .send()
            .unwrap(),
    );
    assert_ne!(b["status"], "failed", "{b}");
    if interrupted {
        assert_eq!(b["requeued"], 1, "{b}");
    } else {
        notice!("NOTICE: the second extraction finished before the kill");
    }
    wait_ready(&c, &s, &busy, READY);
    let r = c
        .get(s.url(&format!("/v1/sessions/{busy}/frames?from=0&to=4&count=3")))
        .send()
        .unwrap();
    assert_eq!(parse_f32(&r.bytes().unwrap()).len(), 3);
    // No leftovers of the killed process's half-written files (the live server may
    // be writing its own right now: their names carry its pid).
    let live = format!("~{}~", s.pid());
    for e in walk(&dir) {
        let n = e.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            (!n.contains(".tmp") || n.contains(&live)) && !n.starts_with(".incoming-"),
            "leftover {n}"
        );
    }
}

fn walk(d: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        }
        out.push(p);
    }
    out
}

#[test]
fn an_evicted_session_is_rebuilt_from_the_store_without_extracting_again() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &["--cache-mb", "1"]);
    let c = client();
    let a = upload(&c, &s, &biped_objs(3, 40));
    wait_ready(&c, &s, &a, READY);
    let q = format!("/v1/sessions/{a}/frames?from=1&to=2&count=4");
    let first = c.get(s.url(&q)).send().unwrap().bytes().unwrap();
    let b = upload(&c, &s, &biped_objs(3, 36));
    wait_ready(&c, &s, &b, READY);
    let va = json(c.get(s.url(&format!("/v1/sessions/{a}"))).send().unwrap());
    assert_eq!(va["cached"], false, "A should have been evicted: {va}");
    let again = c.get(s.url(&q)).send().unwrap().bytes().unwrap();
    let (f1, f2) = (parse_f32(&first), parse_f32(&again));
    for (a, b) in f1.iter().zip(&f2) {
        assert_eq!(
            max_diff(&a.2, &b.2),
            0.0,
            "frame {} differs after the rebuild",
            a.0
        );
    }
    let m = c.get(s.url("/metrics")).send().unwrap().text().unwrap();
    assert_eq!(metric(&m, "shapeshift_cache_rebuilds_total"), 1.0, "{m}");
    assert_eq!(metric(&m, "shapeshift_extraction_seconds_count"), 2.0);
    assert!(metric(&m, "shapeshift_cache_evictions_total") >= 1.0);
    assert!(metric(&m, "shapeshift_cache_bytes") > 0.0);
}

#[test]
fn ids_are_checked_strictly() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let unknown = "0123456789abcdef0123456789abcdef";
    let (code, _) = error(
        c.get(s.url(&format!("/v1/sessions/{unknown}")))
            .send()
            .unwrap(),
        404,
    );
    assert_eq!(code, "not_found");
    error(
        c.delete(s.url(&format!("/v1/sessions/{unknown}")))
            .send()
            .unwrap(),
        404,
    );
    error(
        c.get(s.url(&format!(
            "/v1/sessions/{unknown}/frames?from=0&to=1&count=2"
        )))
        .send()
        .unwrap(),
        404,
    );
    for bad in [
        "xyz",
        "0123456789ABCDEF0123456789abcdef",
        "0123456789abcdef0123456789abcdef0",
        "..%2F..%2Fetc",
    ] {
        let (code, _) = error(
            c.get(s.url(&format!("/v1/sessions/{bad}"))).send().unwrap(),
            400,
        );
        assert_eq!(code, "bad_id");
        error(
            c.get(s.url(&format!("/v1/sessions/{bad}/components")))
                .send()
                .unwrap(),
            400,
        );
    }
}

#[test]
fn the_token_is_enforced_when_set() {
    let tmp = tempfile::tempdir().unwrap();
    let c = client();
    for s in [
        Server::start(&tmp.path().join("a"), &["--token", "s3cret"]),
        Server::start_env(
            &tmp.path().join("b"),
            &[],
            &[("SHAPESHIFT_TOKEN", "s3cret")],
        ),
    ] {
        let r = c.get(s.url("/v1/sessions")).send().unwrap();
        assert_eq!(r.headers()["www-authenticate"], "Bearer");
        error(r, 401);
        error(
            c.get(s.url("/v1/sessions"))
                .bearer_auth("wrong")
                .send()
                .unwrap(),
            401,
        );
        error(c.get(s.url("/metrics")).send().unwrap(), 401);
        let r = c
            .get(s.url("/v1/sessions"))
            .bearer_auth("s3cret")
            .send()
            .unwrap();
        assert_eq!(r.status(), 200);
        assert_eq!(c.get(s.url("/healthz")).send().unwrap().status(), 200);
        assert_eq!(c.get(s.url("/readyz")).send().unwrap().status(), 200);
    }
}

#[test]
fn the_router_serves_exactly_the_routes_of_the_openapi_document() {
    let yaml =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml")).unwrap();
    // Paths are the two-space keys under `paths:`, methods the four-space keys below.
    let mut documented = BTreeSet::new();
    let mut in_paths = false;
    let mut path = String::new();
    for line in yaml.lines() {
        if line.starts_with("paths:") {
            in_paths = true;
            continue;
        }
        if in_paths && !line.starts_with(' ') && !line.is_empty() {
            in_paths = false;
        }
        if !in_paths {
            continue;
        }
        if let Some(p) = line.strip_prefix("  /") {
            path = format!("/{}", p.trim_end_matches(':'));
        } else if let Some(m) = line.strip_prefix("    ") {
            let key = m.split(':').next().unwrap();
            if ["get", "post", "put", "delete", "patch", "head", "options"].contains(&key) {
                documented.insert((key.to_string(), path.clone()));
            }
        }
    }
    let served: BTreeSet<(String, String)> =
        shapeshift::service::route_table().into_iter().collect();
    assert!(!served.is_empty());
    let undocumented: Vec<_> = served.difference(&documented).collect();
    let unserved: Vec<_> = documented.difference(&served).collect();
    assert!(
        undocumented.is_empty(),
        "served but not in api/openapi.yaml: {undocumented:?}"
    );
    assert!(
        unserved.is_empty(),
        "in api/openapi.yaml but not served: {unserved:?}"
    );
}

#[test]
fn sessions_expire_after_the_ttl() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &["--session-ttl", "2s"]);
    let c = client();
    let id = upload(&c, &s, &biped_objs(2, 24));
    let v = wait_ready(&c, &s, &id, READY);
    assert!(v["expires_ms"].as_u64().unwrap() <= v["last_used_ms"].as_u64().unwrap() + 2000);
    let t = Instant::now();
    loop {
        let r = c.get(s.url(&format!("/v1/sessions/{id}"))).send().unwrap();
        if r.status() == 404 {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(30), "not expired");
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(!s.dir.join("sessions").join(&id).exists());
}

#[test]
fn a_full_queue_answers_429_with_retry_after() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &["--queue", "1"]);
    let c = client();
    let first = upload(&c, &s, &biped_objs(5, 72));
    let r = c
        .post(s.url("/v1/sessions"))
        .multipart(form(&biped_objs(2, 24), &[]))
        .send()
        .unwrap();
    let still_busy = json(
        c.get(s.url(&format!("/v1/sessions/{first}")))
            .send()
            .unwrap(),
    )["status"]
        != "ready";
    if r.status() == 429 || still_busy {
        assert!(r.headers().get("retry-after").is_some());
        let (code, _) = error(r, 429);
        assert_eq!(code, "queue_full");
    } else {
        notice!("NOTICE: the first extraction finished before the second upload");
    }
    wait_ready(&c, &s, &first, READY);
    // Room again.
    upload(&c, &s, &biped_objs(2, 24));
}

#[test]
fn cors_gzip_probes_and_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(
        &tmp.path().join("data"),
        &["--cors-origin", "http://tool.example"],
    );
    let c = client();
    let r = c
        .get(s.url("/healthz"))
        .header("origin", "http://tool.example")
        .send()
        .unwrap();
    assert_eq!(
        r.headers()["access-control-allow-origin"],
        "http://tool.example"
    );
    let r = c
        .get(s.url("/healthz"))
        .header("origin", "http://evil.example")
        .send()
        .unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none());
    let pre = c
        .request(reqwest::Method::OPTIONS, s.url("/v1/sessions"))
        .header("origin", "http://tool.example")
        .header("access-control-request-method", "POST")
        .send()
        .unwrap();
    assert!(pre.status().is_success());
    assert_eq!(c.get(s.url("/readyz")).send().unwrap().status(), 200);

    let id = upload(&c, &s, &biped_objs(2, 32));
    wait_ready(&c, &s, &id, READY);
    let nd = c
        .get(s.url(&format!(
            "/v1/sessions/{id}/frames?from=0&to=1&count=3&format=ndjson"
        )))
        .header("accept-encoding", "gzip")
        .send()
        .unwrap();
    assert_eq!(nd.headers()["content-encoding"], "gzip");
    let f = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=0&to=1&count=3")))
        .header("accept-encoding", "gzip")
        .send()
        .unwrap();
    assert!(
        f.headers().get("content-encoding").is_none(),
        "f32 must not be gzipped"
    );
    assert_eq!(parse_f32(&f.bytes().unwrap()).len(), 3);

    let m = c.get(s.url("/metrics")).send().unwrap().text().unwrap();
    assert!(m.contains("shapeshift_requests_total{method=\"GET\",route=\"/v1/sessions/{id}/frames\",status=\"200\"}"), "{m}");
    assert!(m.contains("shapeshift_request_duration_seconds_bucket"));
    assert!(metric(&m, "shapeshift_frames_served_total") >= 3.0);
    assert!(m.contains("shapeshift_sessions{state=\"ready\"} 1"));
    assert!(metric(&m, "shapeshift_frame_solve_seconds_count") >= 3.0);
    assert!(metric(&m, "shapeshift_extraction_seconds_count") >= 1.0);
}

#[test]
fn sigterm_shuts_down_gracefully() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::process(&tmp.path().join("data"), &[]);
    assert_eq!(
        client().get(s.url("/healthz")).send().unwrap().status(),
        200
    );
    let st = std::process::Command::new("kill")
        .args(["-TERM", &s.pid().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let exit = s
        .wait_exit(Duration::from_secs(20))
        .expect("exited after SIGTERM");
    assert!(exit.success(), "{exit:?}");
}

/// A failure of ours is a 500 that says "internal error" and the request id, never the
/// detail (paths, store errors); the log has the detail under the same id.
#[test]
fn an_internal_error_names_the_request_id_and_logs_the_detail() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("data");
    let c = client();
    let s = Server::process(&dir, &[]);
    let id = upload(&c, &s, &biped_objs(3, 40));
    wait_ready(&c, &s, &id, READY);
    s.kill9();
    // The stored pose configuration is damaged; a new process has nothing cached.
    std::fs::write(dir.join("sessions").join(&id).join("config.json"), b"{oops").unwrap();
    let s = Server::process(&dir, &[]);
    let r = c
        .get(s.url(&format!("/v1/sessions/{id}/frames?from=0&to=1&count=2")))
        .send()
        .unwrap();
    let rid = r
        .headers()
        .get("x-request-id")
        .expect("every response names its request")
        .to_str()
        .unwrap()
        .to_string();
    let (code, msg) = error(r, 500);
    assert_eq!(code, "internal");
    assert!(
        msg.starts_with("internal error") && msg.contains(&rid),
        "{msg}"
    );
    assert!(
        !msg.contains("config") && !msg.contains(&id),
        "detail leaked: {msg}"
    );
    let t = Instant::now();
    loop {
        let log = s.log_text();
        let line = log
            .lines()
            .find(|l| l.contains(&rid) && l.contains("internal error"));
        if let Some(l) = line {
            assert!(l.contains("pose configuration"), "{l}");
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(5), "not logged: {log}");
        std::thread::sleep(Duration::from_millis(50));
    }
    // Other requests answer as before.
    assert_eq!(c.get(s.url("/healthz")).send().unwrap().status(), 200);
}

/// The service runs in process on a listener of the caller's (port 0) and stops when
/// the caller's shutdown future resolves, after finishing open requests.
#[test]
fn the_service_runs_in_process_on_a_given_listener() {
    let tmp = tempfile::tempdir().unwrap();
    let config = shapeshift::service::ServeConfig {
        data_dir: tmp.path().join("data"),
        demo: true,
        ..Default::default()
    };
    let rt = shapeshift::service::runtime(1).unwrap();
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let served = rt.spawn(async move {
        shapeshift::service::serve_on(listener, &config, async {
            let _ = stopped.await;
        })
        .await
    });
    let c = client();
    let base = format!("http://{addr}");
    let t = Instant::now();
    let listed = loop {
        match c.get(format!("{base}/v1/sessions")).send() {
            Ok(r) if r.status() == 200 => break json(r),
            _ => {
                assert!(t.elapsed() < Duration::from_secs(30), "never served");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    };
    assert_eq!(listed["sessions"].as_array().unwrap().len(), 1, "{listed}");
    stop.send(()).unwrap();
    rt.block_on(served).unwrap().unwrap();
    assert!(
        c.get(format!("{base}/healthz")).send().is_err(),
        "still serving"
    );
}

#[test]
fn the_response_schemas_refuse_bodies_the_contract_does_not_describe() {
    // Every JSON response of every operation has a schema the checker compiled.
    assert!(
        schema::json_responses() >= 40,
        "{}",
        schema::json_responses()
    );
    let id = "0123456789abcdef0123456789abcdef";
    let refused = |path: &str, status: u16, body: Value| {
        let r = std::panic::catch_unwind(|| schema::check(path, status, &body));
        assert!(r.is_err(), "{status} {path} accepted {body}");
    };
    refused("/healthz", 200, json!({"status": "ok"}));
    refused(
        "/healthz",
        200,
        json!({"status": "ok", "replica": "r", "extra": 1}),
    );
    refused(
        &format!("/v1/sessions/{id}"),
        200,
        json!({"id": id, "status": "ready"}),
    );
    refused("/v1/jobs", 200, json!({"jobs": [{"id": id}]}));
    refused(
        &format!("/v1/jobs/{id}"),
        404,
        json!({"error": {"code": "not_found"}}),
    );
    refused("/v1/sessions", 201, json!({}));
    refused("/v1/nowhere", 200, json!({}));
    // An error any route may answer is an Error.
    schema::check(
        &format!("/v1/sessions/{id}/frames"),
        503,
        &json!({"error": {"code": "timeout", "message": "m"}}),
    );
}

#[test]
fn the_mesh_draws_frames_and_the_viewer_is_served_without_the_token() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &["--token", "s3cret"]);
    let c = client();
    let auth = |r: reqwest::blocking::RequestBuilder| r.bearer_auth("s3cret");

    // The page and its files need no token; the API behind them does.
    let page = c.get(s.url("/")).send().unwrap();
    assert_eq!(page.status(), 200);
    assert!(page.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/html"));
    let csp = page.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .to_string();
    let tag = page.headers()["etag"].clone();
    let html = page.text().unwrap();
    assert!(
        html.contains("viewer/app.js") && csp.contains("script-src 'self' 'sha256-"),
        "{csp}"
    );
    let again = c
        .get(s.url("/"))
        .header("if-none-match", tag)
        .send()
        .unwrap();
    assert_eq!(again.status(), 304);
    for file in [
        "app.js",
        "vendor/three/three.module.js",
        "vendor/three/OrbitControls.js",
    ] {
        let r = c.get(s.url(&format!("/viewer/{file}"))).send().unwrap();
        assert_eq!(r.status(), 200, "{file}");
        assert!(r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/javascript"));
    }
    let (code, message) = error(c.get(s.url("/viewer/secrets.txt")).send().unwrap(), 404);
    assert_eq!(code, "not_found");
    assert!(message.contains("secrets.txt"), "{message}");
    error(c.get(s.url("/v1/sessions")).send().unwrap(), 401);

    // /mesh: the uploaded triangles and each one's part, as /components has them.
    let files = biped_objs(2, 24);
    let form = files
        .iter()
        .fold(reqwest::blocking::multipart::Form::new(), |f, (n, b)| {
            f.part(
                "pose",
                reqwest::blocking::multipart::Part::bytes(b.clone()).file_name(n.clone()),
            )
        });
    let v = json(
        auth(c.post(s.url("/v1/sessions")))
            .multipart(form)
            .send()
            .unwrap(),
    );
    let id = v["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    loop {
        let v = json(
            auth(c.get(s.url(&format!("/v1/sessions/{id}"))))
                .send()
                .unwrap(),
        );
        if v["status"] == "ready" {
            break;
        }
        assert!(t.elapsed() < READY, "{v}");
        std::thread::sleep(Duration::from_millis(50));
    }
    let mesh = json(
        auth(c.get(s.url(&format!("/v1/sessions/{id}/mesh"))))
            .send()
            .unwrap(),
    );
    let comp = json(
        auth(c.get(s.url(&format!("/v1/sessions/{id}/components"))))
            .send()
            .unwrap(),
    );
    let view = json(
        auth(c.get(s.url(&format!("/v1/sessions/{id}"))))
            .send()
            .unwrap(),
    );
    assert_eq!(mesh["vertices"], view["stats"]["uploaded_vertices"]);
    assert_eq!(mesh["poses"].as_array().unwrap().len(), 2);
    let tris = mesh["triangles"].as_array().unwrap();
    let parts = mesh["parts"].as_array().unwrap();
    assert_eq!(tris.len(), parts.len());
    let n = mesh["vertices"].as_u64().unwrap();
    assert!(tris
        .iter()
        .flat_map(|t| t.as_array().unwrap())
        .all(|i| i.as_u64().unwrap() < n));
    // Every part a triangle names is a component, and every component has a triangle.
    let k = comp["components"].as_u64().unwrap();
    let named: BTreeSet<u64> = parts.iter().filter_map(Value::as_u64).collect();
    assert_eq!(named, (0..k).collect::<BTreeSet<u64>>());
}

/// A glb sent as the whole body is named by its `Content-Disposition` file name (its
/// last path segment, the extension added when missing), else `upload.glb`.
#[test]
fn a_raw_body_upload_takes_its_name_from_content_disposition() {
    use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
    let ch = Character::new(
        CharacterKind::Chain { parts: 3 },
        &CharacterParams {
            resolution: 16,
            ..CharacterParams::default()
        },
    );
    let keys = [
        JointPose::rest(ch.part_count()),
        ch.random_pose(1, &PoseRange::default()),
    ];
    let glb = shapeshift::synth::textured_glb(&ch, &keys);
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    for (disposition, name) in [
        (
            Some(r#"attachment; filename="../walk cycle.glb""#),
            "walk cycle.glb",
        ),
        (Some("attachment; filename=fox"), "fox.glb"),
        (None, "upload.glb"),
    ] {
        let mut req = c
            .post(s.url("/v1/sessions"))
            .header("content-type", "model/gltf-binary")
            .body(glb.clone());
        if let Some(d) = disposition {
            req = req.header("content-disposition", d);
        }
        let r = req.send().unwrap();
        assert_eq!(r.status(), 202, "{disposition:?}");
        assert_eq!(json(r)["inputs"], json!([name]), "{disposition:?}");
    }
}
