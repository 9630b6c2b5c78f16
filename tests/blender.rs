//! Our glbs in Blender (issue 38): `tests/blender/` is a pytest suite run in Blender as a
//! Python module (PyPI `bpy` 5.0.1, its bundled glTF importer): the frames, animation,
//! blend, components, rig and textured-asset glbs this build's CLI writes import
//! without a warning or an error in the importer's report, and evaluated in Blender at
//! each key time they are the CLI's OBJ frames within 1e-4 of the bounding-box
//! diagonal; shape keys carry `extras.targetNames`; the textured asset keeps its
//! material, image and UV map.
//!
//! The Python is `$SHAPESHIFT_BLENDER_PYTHON` (a venv with `pip install bpy==5.0.1
//! pytest`; .ci/run makes one). Without it the suite skips with a notice, unless
//! `SHAPESHIFT_REQUIRE_BLENDER` is set (CI). Bounded by `timeout` (4 minutes, against
//! ~30 s measured).

#[macro_use]
mod common;

use std::path::Path;
use std::process::Command;

#[test]
fn our_glbs_import_into_blender_as_they_should() {
    let py = std::env::var("SHAPESHIFT_BLENDER_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_bpy = Command::new(&py)
        .args(["-c", "import bpy, numpy, pytest"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_bpy {
        assert!(
            std::env::var_os("SHAPESHIFT_REQUIRE_BLENDER").is_none(),
            "SHAPESHIFT_REQUIRE_BLENDER is set but {py} cannot import bpy, numpy and pytest"
        );
        notice!(
            "NOTICE: Blender import checks skipped: {py} has no bpy \
             (python3.11 -m venv V && V/bin/pip install bpy==5.0.1 pytest; \
             SHAPESHIFT_BLENDER_PYTHON=V/bin/python)"
        );
        return;
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/blender");
    let out = Command::new("timeout")
        .args(["--kill-after=10", "240", &py])
        .args(["-m", "pytest", "-v", "-s", "-p", "no:cacheprovider"])
        .current_dir(&dir)
        .env("SHAPESHIFT_BIN", env!("CARGO_BIN_EXE_shapeshift"))
        .output()
        .expect("pytest runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The importer logs every step at INFO; what the suite measured is kept.
    let kept: Vec<&str> = stdout.lines().filter(|l| !l.contains("| INFO:")).collect();
    let text = kept.join("\n");
    assert!(
        out.status.success(),
        "the Blender import checks failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !text.contains("SKIPPED"),
        "a Blender check skipped:\n{text}"
    );
    notice!("{text}");
}
