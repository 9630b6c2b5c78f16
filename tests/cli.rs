//! The command line as scripts call it: JSON on stdout, errors on stderr with a
//! non-zero exit.

mod common;

use std::process::Command;

use serde_json::Value;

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
