//! Helpers shared by the integration tests: hand-built glTF files (independent of
//! the crate's own writer), the real-data folder, and the Khronos validator.
#![allow(dead_code)]

/// `eprintln!` past cargo's output capture (it captures the print macros only), so a
/// skip notice reaches the terminal of `cargo test`.
#[allow(unused_macros)]
macro_rules! notice {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{json, Value};
use shapeshift::mesh::import::{import_inputs, ImportError, ImportOptions, Input};
use shapeshift::mesh::PoseSet;

/// A glb container around `json` and `bin`, padded as the spec asks.
pub fn glb(json: &Value, bin: &[u8]) -> Vec<u8> {
    let mut text = serde_json::to_vec(json).unwrap();
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    let mut bin = bin.to_vec();
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    out
}

pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub fn u16_bytes(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A unit quad (4 vertices, 2 triangles) as glTF JSON + bin. Accessor 0 = POSITION
/// (48 bytes at 0), accessor 1 = u16 indices (12 bytes at 48).
pub fn quad() -> (Value, Vec<u8>) {
    let pos = [
        0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0,
    ];
    let idx = [0u16, 1, 2, 0, 2, 3];
    let mut bin = f32_bytes(&pos);
    bin.extend(u16_bytes(&idx));
    let json = json!({
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"name": "quad", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 12}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ]
    });
    (json, bin)
}

pub fn input(name: &str, bytes: Vec<u8>) -> Input {
    Input {
        name: name.to_string(),
        bytes,
    }
}

pub fn import_one(
    name: &str,
    bytes: Vec<u8>,
    opts: &ImportOptions,
) -> Result<PoseSet, ImportError> {
    import_inputs(&[input(name, bytes)], &[], opts)
}

/// The real meshes: `$SHAPESHIFT_DATA` or `../shared/data`; `None` (with a printed
/// notice) when absent.
pub fn data_dir(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("SHAPESHIFT_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    if dir.join("cat-poses").is_dir() || dir.join("three-horse").is_dir() {
        Some(dir)
    } else {
        notice!(
            "NOTICE: {test} skipped: real meshes not found at {} (set SHAPESHIFT_DATA)",
            dir.display()
        );
        None
    }
}

/// The cat poses in order: reference, then 01..09.
pub fn cat_files(dir: &Path) -> Vec<PathBuf> {
    let c = dir.join("cat-poses");
    let mut v = vec![c.join("cat-reference.obj")];
    v.extend((1..=9).map(|i| c.join(format!("cat-{i:02}.obj"))));
    v
}

/// Runs the Khronos glTF validator on `files`. `None` (with a notice) when node or
/// the validator package is missing (a failure instead when
/// `SHAPESHIFT_REQUIRE_VALIDATOR` is set, as in CI); `Some(report lines)` otherwise, panicking when a
/// file has errors.
pub fn validate_glb(test: &str, files: &[PathBuf]) -> Option<Vec<Value>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/validator");
    let required = std::env::var_os("SHAPESHIFT_REQUIRE_VALIDATOR").is_some();
    if !dir.join("node_modules/gltf-validator").is_dir() {
        assert!(
            !required,
            "SHAPESHIFT_REQUIRE_VALIDATOR is set but the validator is not installed"
        );
        notice!(
            "NOTICE: {test}: glTF validator not installed (cd tests/validator && npm ci); skipped"
        );
        return None;
    }
    let out = match Command::new("node")
        .arg(dir.join("validate.mjs"))
        .args(files)
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            assert!(
                !required,
                "SHAPESHIFT_REQUIRE_VALIDATOR is set but node cannot run: {e}"
            );
            notice!("NOTICE: {test}: node not runnable ({e}); validator skipped");
            return None;
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let reports: Vec<Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert_eq!(
        reports.len(),
        files.len(),
        "validator output: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for r in &reports {
        assert_eq!(r["errors"], 0, "validator errors: {r}");
    }
    assert!(out.status.success(), "validator failed: {text}");
    Some(reports)
}

/// Debian's Chromium, or `$CHROMIUM`.
pub fn chromium() -> PathBuf {
    std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"))
}

/// Why the browser scripts in `dir` (tests/browser) cannot run here, if they cannot.
pub fn browser_missing(dir: &Path) -> Option<String> {
    if !chromium().is_file() {
        return Some(format!(
            "{} not found (apt-get install chromium)",
            chromium().display()
        ));
    }
    for package in ["playwright-core", "three"] {
        if !dir.join("node_modules").join(package).is_dir() {
            return Some(format!(
                "{package} not installed (cd tests/browser && npm ci)"
            ));
        }
    }
    let node = Command::new("node").arg("--version").output();
    if !node.is_ok_and(|o| o.status.success()) {
        return Some("node not runnable".into());
    }
    None
}

/// Renders `files` with three.js in Chromium (tests/browser/render_glb.mjs), screenshots
/// into `out`; one JSON result per file (red and blue pixel shares, drawn share). `None`
/// with a notice when the browser cannot run (a failure when `SHAPESHIFT_REQUIRE_BROWSER`
/// is set, as in CI).
pub fn render_glb(test: &str, files: &[PathBuf], out: &Path) -> Option<Vec<Value>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser");
    if let Some(why) = browser_missing(&dir) {
        assert!(
            std::env::var_os("SHAPESHIFT_REQUIRE_BROWSER").is_none(),
            "SHAPESHIFT_REQUIRE_BROWSER is set but {why}"
        );
        notice!("NOTICE: {test}: render skipped: {why}");
        return None;
    }
    std::fs::create_dir_all(out).unwrap();
    let run = Command::new("node")
        .arg(dir.join("render_glb.mjs"))
        .arg("--out")
        .arg(out)
        .args(files)
        .env("CHROMIUM", chromium())
        .output()
        .expect("run node");
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "rendering failed:\n{text}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let results: Vec<Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert_eq!(results.len(), files.len(), "{text}");
    Some(results)
}

/// The synthetic biped at `resolution` in its rest pose, then the random poses `seeds`.
pub fn biped(
    resolution: usize,
    seeds: &[u64],
) -> (
    shapeshift::synth::Character,
    Vec<shapeshift::synth::JointPose>,
) {
    use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
    let c = Character::new(
        CharacterKind::Biped,
        &CharacterParams {
            resolution,
            ..Default::default()
        },
    );
    let range = PoseRange::default();
    let poses = std::iter::once(JointPose::rest(c.part_count()))
        .chain(seeds.iter().map(|&s| c.random_pose(s, &range)))
        .collect();
    (c, poses)
}
