//! The web viewer in a real browser: Debian's Chromium driven by playwright-core
//! (tests/browser/viewer.mjs) against a service in this process. The script opens `/`,
//! sees the demo session open, uploads three shared cat poses through the file picker,
//! checks the canvas shows the mesh, that the vertex buffer at δ = 0.5 equals the API's
//! f32 frame, that linear moves it to the API's linear frame, the compare view, that
//! Refine shows the API's refined frame with a smaller edge-length change, a blend,
//! the keyframe player, the rig download and the message of a broken upload; then the
//! slider benchmark (figures printed, a drag must not pile up requests). Screenshots go
//! to target/browser/.
//!
//! Skips with a notice when Chromium, node or playwright-core (`cd tests/browser && npm
//! ci`) is missing, unless `SHAPESHIFT_REQUIRE_BROWSER` is set (CI), and when the shared
//! meshes are absent.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::path::Path;
use std::process::Command;

use harness::Server;

#[test]
fn the_viewer_shows_scrubs_compares_and_blends_the_cat_in_chromium() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser");
    if let Some(why) = common::browser_missing(&dir) {
        assert!(
            std::env::var_os("SHAPESHIFT_REQUIRE_BROWSER").is_none(),
            "SHAPESHIFT_REQUIRE_BROWSER is set but {why}"
        );
        notice!("NOTICE: browser test skipped: {why}");
        return;
    }
    let Some(data) = common::data_dir("browser test") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let server = Server::start_with_demo(&tmp.path().join("data"), &[]);
    let shots = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/browser");
    // A skinned glb (the synthetic biped's rig: one clip, 0–2 s, 3 keys) for the upload
    // of a skinned asset.
    let demo = tmp.path().join("demo");
    let made = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(["demo", "--out-dir"])
        .arg(&demo)
        .output()
        .expect("run shapeshift demo");
    assert!(made.status.success(), "shapeshift demo failed");
    let out = Command::new("node")
        .arg(dir.join("viewer.mjs"))
        .args(["--url", &server.base])
        .arg("--cat")
        .arg(data.join("cat-poses"))
        .arg("--out")
        .arg(&shots)
        .arg("--rig")
        .arg(demo.join("rig.glb"))
        .arg("--textured")
        .arg(demo.join("textured.glb"))
        .arg("--bench")
        .env("CHROMIUM", common::chromium())
        .output()
        .expect("run node");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    notice!("{stdout}");
    assert!(
        out.status.success(),
        "the browser test failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains(r#"{"check":"done"}"#), "{stdout}");
    for shot in [
        "viewer-parts-mms-0.5.png",
        "viewer-compare-mms-linear-0.5.png",
    ] {
        assert!(shots.join(shot).is_file(), "no screenshot {shot}");
    }
}
