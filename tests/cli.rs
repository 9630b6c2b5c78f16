//! The command line as scripts call it: JSON on stdout, errors on stderr with a
//! non-zero exit.

#[macro_use]
mod common;

use std::process::Command;

use serde_json::Value;

/// Writes the demo files of `character` (resolution 32) into `dir`.
fn demo(dir: &std::path::Path, character: &str) {
    let (ok, _, err) = shapeshift(&[
        "demo",
        "--out-dir",
        dir.to_str().unwrap(),
        "--character",
        character,
        "--resolution",
        "32",
    ]);
    assert!(ok, "{err}");
}

fn shapeshift(args: &[&str]) -> (bool, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(args)
        .output()
        .unwrap();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (
        out.status.success(),
        json,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn demo_writes_files_that_inspect_reads() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let (ok, json, err) = shapeshift(&[
        "demo",
        "--out-dir",
        out,
        "--character",
        "star",
        "--resolution",
        "28",
    ]);
    assert!(ok, "{err}");
    assert_eq!(json["pose_set"]["poses"], 3);
    assert_eq!(json["pose_set"]["boundary_edges"], 0);
    let rig = dir.path().join("rig.glb");
    let (ok, json, err) =
        shapeshift(&["inspect", rig.to_str().unwrap(), "--anim-times", "0,0.5,2"]);
    assert!(ok, "{err}");
    assert_eq!(json["pose_set"]["poses"], 3);
    assert_eq!(json["inputs"][0]["format"], "glb");
    let anim = dir.path().join("ground-truth.glb");
    let (ok, json, _) = shapeshift(&["inspect", anim.to_str().unwrap(), "--targets", "0,3"]);
    assert!(ok);
    assert_eq!(json["pose_set"]["poses"], 3);
    let files: Vec<_> = [
        "pose-0.glb",
        "pose-1.glb",
        "pose-2.glb",
        "parts.glb",
        "ground-truth.glb",
        "rig.glb",
    ]
    .iter()
    .map(|f| dir.path().join(f))
    .collect();
    common::validate_glb("demo_writes_files", &files);
}

#[test]
fn inspect_prints_counts_for_the_real_data() {
    let Some(dir) = common::data_dir("inspect_real_data") else {
        return;
    };
    let horse = dir.join("three-horse/Horse.glb");
    let (ok, json, err) = shapeshift(&["inspect", horse.to_str().unwrap()]);
    assert!(ok, "{err}");
    let p = &json["pose_set"];
    assert_eq!(
        (
            p["poses"].as_u64(),
            p["vertices_uploaded"].as_u64(),
            p["vertices_welded"].as_u64()
        ),
        (Some(16), Some(796), Some(494))
    );
    assert_eq!(
        (p["pieces_before_weld"].as_u64(), p["pieces"].as_u64()),
        (Some(38), Some(1))
    );
    let cats: Vec<String> = common::cat_files(&dir)
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let mut args = vec!["inspect"];
    args.extend(cats.iter().map(String::as_str));
    let (ok, json, err) = shapeshift(&args);
    assert!(ok, "{err}");
    assert_eq!(json["inputs"].as_array().unwrap().len(), 10);
    assert_eq!(json["pose_set"]["triangles"], 14410);
    assert_eq!(json["inputs"][3]["vertices_welded"], 7207);
}

#[test]
fn errors_exit_non_zero_with_the_reason_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.obj");
    std::fs::write(&bad, "v 0 0 0\nf 1 2 3\n").unwrap();
    let (ok, json, err) = shapeshift(&["inspect", bad.to_str().unwrap()]);
    assert!(!ok);
    assert_eq!(json, Value::Null, "nothing on stdout");
    assert!(err.contains("bad.obj") && err.contains("line 2"), "{err}");
    let (ok, _, err) = shapeshift(&["inspect", "/no/such/file.glb"]);
    assert!(!ok);
    assert_eq!(
        err.matches("No such file").count(),
        1,
        "the reason once: {err}"
    );
}

#[test]
fn extract_writes_config_json_and_a_valid_colored_glb() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let (ok, _, err) = shapeshift(&[
        "demo",
        "--out-dir",
        out,
        "--character",
        "chain",
        "--resolution",
        "32",
    ]);
    assert!(ok, "{err}");
    let poses: Vec<String> = (0..3)
        .map(|i| {
            dir.path()
                .join(format!("pose-{i}.glb"))
                .display()
                .to_string()
        })
        .collect();
    let config = dir.path().join("config.json");
    let colors = dir.path().join("parts.glb");
    let mut args = vec!["extract"];
    args.extend(poses.iter().map(String::as_str));
    let (c, p) = (config.display().to_string(), colors.display().to_string());
    args.extend(["--out", c.as_str(), "--colors", p.as_str()]);
    let (ok, _, err) = shapeshift(&args);
    assert!(ok, "{err}");
    assert!(err.contains("components"), "summary on stderr: {err}");
    let cfg: Value = serde_json::from_slice(&std::fs::read(&config).unwrap()).unwrap();
    let triangles = cfg["triangles"].as_u64().unwrap() as usize;
    assert_eq!(cfg["labels"].as_array().unwrap().len(), triangles);
    assert!(
        cfg["parents"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p.is_null())
            .count()
            >= 1
    );
    assert_eq!(cfg["roots"].as_array().unwrap().len(), 1);
    assert!(cfg["timings_ms"]["total"].as_f64().unwrap() > 0.0);
    assert!(
        cfg["components"].as_u64().unwrap() >= 2,
        "a bent chain has several components"
    );
    common::validate_glb("extract_colored_glb", &[colors]);
    // Bad method → error naming it.
    let (ok, _, err) = shapeshift(&[
        "extract",
        poses[0].as_str(),
        poses[1].as_str(),
        "--method",
        "kmeans",
        "--out",
        c.as_str(),
    ]);
    assert!(!ok && err.contains("kmeans"), "{err}");
    // One pose → clear error, no config written.
    let lone = dir.path().join("lone.json");
    let (ok, _, err) = shapeshift(&[
        "extract",
        poses[0].as_str(),
        "--out",
        lone.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("at least 2 poses"), "{err}");
    assert!(!lone.exists());
}

#[test]
fn interpolate_writes_a_valid_animation_and_frames_that_start_and_end_on_the_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).display().to_string();
    demo(dir.path(), "chain");
    let poses = [d("pose-0.glb"), d("pose-1.glb"), d("pose-2.glb")];
    let with = |extra: &[&str]| {
        let mut a = vec![
            "interpolate",
            poses[0].as_str(),
            poses[1].as_str(),
            poses[2].as_str(),
        ];
        a.extend_from_slice(extra);
        shapeshift(&a)
    };
    // One glb animation: base + one morph target per later frame.
    let anim = d("anim.glb");
    let (ok, _, err) = with(&["--from", "1", "--to", "2", "--frames", "5", "--out", &anim]);
    assert!(ok, "{err}");
    let (ok, json, err) = shapeshift(&["inspect", &anim]);
    assert!(ok, "{err}");
    assert_eq!(json["pose_set"]["poses"], 5);
    common::validate_glb("interpolate_glb", &[std::path::PathBuf::from(&anim)]);
    // OBJ frames with a saved configuration and each method: δ = 0 and 1 are the inputs.
    let config = d("config.json");
    let (ok, _, err) = shapeshift(&[
        "extract",
        poses[0].as_str(),
        poses[1].as_str(),
        poses[2].as_str(),
        "--out",
        config.as_str(),
    ]);
    assert!(ok, "{err}");
    for method in ["mms", "linear", "gradient"] {
        let out = d(&format!("frames-{method}"));
        let (ok, _, err) = with(&[
            "--from",
            "2",
            "--to",
            "1",
            "--deltas",
            "0,0.5,1",
            "--method",
            method,
            "--config",
            &config,
            "--out-dir",
            &out,
        ]);
        assert!(ok, "{method}: {err}");
        let first = shapeshift::mesh::import::import_files(
            &[format!("{out}/frame-0000.obj"), poses[2].clone()],
            &Default::default(),
        )
        .unwrap();
        let last = shapeshift::mesh::import::import_files(
            &[format!("{out}/frame-0002.obj"), poses[1].clone()],
            &Default::default(),
        )
        .unwrap();
        for set in [first, last] {
            let e = shapeshift::eval::boundary_error(set.pose(0), set.pose(1));
            assert!(
                e < 1e-5,
                "{method}: frame differs from its input by {e:e} of the diagonal (f32 files)"
            );
        }
    }
    // Errors: a pose that does not exist, a config for other inputs, a bad method.
    let (ok, _, err) = with(&["--from", "0", "--to", "7", "--frames", "3", "--out", &anim]);
    assert!(!ok && err.contains("pose 7"), "{err}");
    let (ok, _, err) = shapeshift(&[
        "interpolate",
        poses[0].as_str(),
        poses[1].as_str(),
        "--from",
        "0",
        "--to",
        "1",
        "--frames",
        "3",
        "--config",
        &config,
        "--out",
        &anim,
    ]);
    assert!(!ok && err.contains("3 poses"), "{err}");
    let (ok, _, err) = with(&[
        "--from", "0", "--to", "1", "--frames", "3", "--method", "cubic", "--out", &anim,
    ]);
    assert!(!ok && err.contains("cubic"), "{err}");
}

#[test]
fn eval_reports_every_measure_for_every_method() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).display().to_string();
    demo(dir.path(), "star");
    // ground-truth.glb holds 25 true in-betweens of poses 1 → 2: frames 0..=24.
    let truth = d("ground-truth.glb");
    let (ok, json, err) = shapeshift(&[
        "eval", &truth, "--from", "0", "--to", "24", "--truth", "6,12,18",
    ]);
    assert!(ok, "{err}");
    for m in ["mms", "linear", "gradient", "refined"] {
        let r = &json["methods"][m];
        assert!(r["boundary_error"].as_f64().unwrap() <= 1e-6, "{m}: {r}");
        assert_eq!(r["inbetween_error"]["frames"].as_array().unwrap().len(), 3);
        assert!(r["inbetween_error"]["mean"].as_f64().unwrap().is_finite());
        let d = &r["distortion"]["0.5"];
        for k in ["edge_length", "area", "bending_rad", "volume"] {
            assert!(d[k].as_f64().unwrap() >= 0.0, "{m} {k}: {d}");
        }
        assert!(d["folded_triangles"].as_u64().is_some(), "{m}: {d}");
        assert!(d["flipped_triangles"].as_u64().is_some(), "{m}: {d}");
        assert!(r["frame_ms"].as_f64().unwrap() > 0.0);
    }
    let edge = |m: &str| {
        json["methods"][m]["distortion"]["0.5"]["edge_length"]
            .as_f64()
            .unwrap()
    };
    assert!(
        edge("refined") < edge("mms"),
        "refinement keeps edges closer"
    );
    // Without --from/--to: the reference to every other pose, with a summary.
    let poses = [d("pose-0.glb"), d("pose-1.glb"), d("pose-2.glb")];
    let (ok, all, err) = shapeshift(&[
        "eval",
        &poses[0],
        &poses[1],
        &poses[2],
        "--method",
        "mms,refined",
    ]);
    assert!(ok, "{err}");
    assert_eq!(all["pairs"].as_array().unwrap().len(), 2);
    assert!(
        all["summary"]["refined"]["edge_length"]["worst"]
            .as_f64()
            .unwrap()
            >= 0.0
    );
    // Frames worse than mms's, counted on each measure a refinement must not worsen.
    let worse = &all["summary"]["refined"]["worse_than_mms"];
    let frames = worse["frames"].as_u64().unwrap();
    assert_eq!(frames, 2 * 3, "{worse}");
    for k in [
        "worst_edge",
        "intersecting_pairs",
        "volume",
        "flipped_triangles",
    ] {
        assert!(
            worse[k].as_u64().is_some_and(|n| n <= frames),
            "{k}: {worse}"
        );
    }
    let mms = json["methods"]["mms"]["inbetween_error"]["mean"]
        .as_f64()
        .unwrap();
    let lin = json["methods"]["linear"]["inbetween_error"]["mean"]
        .as_f64()
        .unwrap();
    assert!(
        mms < lin,
        "MMS {mms} should beat linear {lin} on true in-betweens of bent limbs"
    );
    let (ok, _, err) = shapeshift(&["eval", &truth, "--from", "0", "--to", "24", "--truth", "99"]);
    assert!(!ok && err.contains("pose 99"), "{err}");
}

#[test]
fn animate_and_blend_write_valid_glb() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).display().to_string();
    demo(dir.path(), "chain");
    let poses = [d("pose-0.glb"), d("pose-1.glb"), d("pose-2.glb")];
    let run = |cmd: &str, extra: &[&str]| {
        let mut a = vec![cmd, poses[0].as_str(), poses[1].as_str(), poses[2].as_str()];
        a.extend_from_slice(extra);
        shapeshift(&a)
    };
    let (anim, blend) = (d("keys.glb"), d("blend.glb"));
    let (ok, _, err) = run(
        "animate",
        &["--keys", "1,0,2", "--frames", "9", "--out", &anim],
    );
    assert!(ok, "{err}");
    let (ok, json, err) = shapeshift(&["inspect", &anim]);
    assert!(ok, "{err}");
    assert_eq!(json["pose_set"]["poses"], 9);
    // The middle frame of keys 1,0,2 is key 0.
    let frames = shapeshift::mesh::import::import_files(&[&anim], &Default::default()).unwrap();
    let key0 = shapeshift::mesh::import::import_files(&[&poses[0]], &Default::default()).unwrap();
    let e = shapeshift::eval::boundary_error(frames.pose(4), key0.pose(0));
    assert!(e < 1e-5, "middle frame is off key 0 by {e:e}");
    let (ok, _, err) = run("blend", &["--weights", "0.2,0.3,0.5", "--out", &blend]);
    assert!(ok, "{err}");
    common::validate_glb(
        "animate_and_blend",
        &[anim.clone().into(), blend.clone().into()],
    );
    // The same blend as OBJ when its name says so: the glb's frame, as text.
    let blend_obj = d("blend.obj");
    let (ok, _, err) = run("blend", &["--weights", "0.2,0.3,0.5", "--out", &blend_obj]);
    assert!(ok, "{err}");
    let text = std::fs::read(&blend_obj).unwrap();
    assert!(
        !text.starts_with(b"glTF"),
        "blend --out blend.obj wrote a glb"
    );
    let as_obj =
        shapeshift::mesh::import::import_files(&[&blend_obj], &Default::default()).unwrap();
    let as_glb = shapeshift::mesh::import::import_files(&[&blend], &Default::default()).unwrap();
    let e = shapeshift::eval::boundary_error(as_obj.pose(0), as_glb.pose(0));
    assert!(e < 1e-5, "the OBJ blend is off the glb's by {e:e}");
    let (ok, _, err) = run("blend", &["--weights", "1,2", "--out", &blend]);
    assert!(!ok && err.contains("2 weights for 3 poses"), "{err}");
    let (ok, _, err) = run(
        "animate",
        &["--keys", "0,5", "--frames", "9", "--out", &anim],
    );
    assert!(!ok && err.contains("key pose 5"), "{err}");
}

/// On a mesh large enough that frames are solved eight to a pass (55,012 triangles),
/// a frame of a run is the frame asked for alone, byte for byte.
#[test]
fn interpolate_on_a_large_mesh_batches_frames_without_changing_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).display().to_string();
    let (ok, _, err) = shapeshift(&[
        "demo",
        "--out-dir",
        dir.path().to_str().unwrap(),
        "--character",
        "biped",
        "--resolution",
        "100",
    ]);
    assert!(ok, "{err}");
    let run = |deltas: &str, out: &str| {
        let (ok, _, err) = shapeshift(&[
            "interpolate",
            &d("pose-0.glb"),
            &d("pose-1.glb"),
            &d("pose-2.glb"),
            "--from",
            "1",
            "--to",
            "2",
            "--deltas",
            deltas,
            "--out-dir",
            out,
        ]);
        assert!(ok, "{err}");
    };
    let all = d("all");
    run("0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1", &all);
    let alone = d("alone");
    run("0.9", &alone);
    let read = |p: String| std::fs::read(&p).unwrap();
    assert_eq!(
        read(format!("{all}/frame-0009.obj")),
        read(format!("{alone}/frame-0000.obj")),
        "the second batch's second frame"
    );
    assert_ne!(
        read(format!("{all}/frame-0008.obj")),
        read(format!("{alone}/frame-0000.obj"))
    );
}

/// `serve` on an empty store prints where it listens, then the viewer's link to the
/// demo session: the page, with the session in its hash, and the session exists.
#[test]
fn serve_prints_the_viewers_link_to_the_demo_session() {
    use std::io::{BufRead, BufReader};
    let tmp = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(["serve", "--addr", "127.0.0.1:0", "--data-dir"])
        .arg(tmp.path().join("data"))
        .env_remove("SHAPESHIFT_TOKEN")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let second = lines.next().unwrap().unwrap();
    let base = first
        .strip_prefix("listening on ")
        .expect(&first)
        .to_string();
    let link = second
        .strip_prefix("viewer: ")
        .and_then(|l| l.split(' ').next())
        .unwrap_or_else(|| panic!("second line {second:?}"));
    let id = link
        .strip_prefix(&format!("{base}/#session="))
        .unwrap_or_else(|| panic!("{link} is not the page's link to a session"));
    assert!(
        id.len() == 32 && id.bytes().all(|b| b.is_ascii_hexdigit()),
        "{id}"
    );
    let client = reqwest::blocking::Client::new();
    let page = client.get(link).send().unwrap();
    assert_eq!(page.status(), 200);
    assert!(page.text().unwrap().contains("<title>"));
    let session: Value = client
        .get(format!("{base}/v1/sessions/{id}"))
        .send()
        .unwrap()
        .json()
        .unwrap();
    assert_eq!(session["id"], id);
    child.kill().unwrap();
    child.wait().unwrap();
}

/// A reader that goes away (`shapeshift demo | head`) ends the command quietly, as it
/// ends any Unix tool: no panic on stderr, and the files are whole.
#[test]
fn a_closed_stdout_ends_the_command_without_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(["demo", "--resolution", "32", "--out-dir"])
        .arg(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader is gone before the summary is printed
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    use std::os::unix::process::ExitStatusExt as _;
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
    let (ok, json, err) = shapeshift(&["inspect", dir.path().join("pose-0.glb").to_str().unwrap()]);
    assert!(ok && json["pose_set"]["poses"] == 1, "{err}");
}
