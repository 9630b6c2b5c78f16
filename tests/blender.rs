//! Our glbs in Blender (issue 38): `tests/blender/` is a pytest suite run in Blender as a
//! Python module (PyPI `bpy` 5.0.1, its bundled glTF importer): the frames, animation,
//! blend, components, rig and textured-asset glbs this build's CLI writes import
//! without a warning or an error in the importer's report, and evaluated in Blender at
//! each key time they are the CLI's OBJ frames within 1e-4 of the bounding-box
//! diagonal; shape keys carry `extras.targetNames`; the textured asset keeps its
//! material, image and UV map.
//!
//! And the add-on's own suite (clients/blender/tests), below.
//!
//! The Python is `$SHAPESHIFT_BLENDER_PYTHON` (a venv with `pip install bpy==5.0.1
//! pytest`; .ci/run makes one). Without it the suite skips with a notice, unless
//! `SHAPESHIFT_REQUIRE_BLENDER` is set (CI). Bounded by `timeout` (4 minutes, against
//! ~30 s measured).

#[macro_use]
mod common;

use std::path::Path;
use std::process::Command;

/// The Python with `bpy`, or None (and a notice) when there is none and CI does not
/// require it.
fn blender_python() -> Option<String> {
    let py = std::env::var("SHAPESHIFT_BLENDER_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_bpy = Command::new(&py)
        .args(["-c", "import bpy, numpy, pytest"])
        .output()
        .is_ok_and(|o| o.status.success());
    if has_bpy {
        return Some(py);
    }
    assert!(
        std::env::var_os("SHAPESHIFT_REQUIRE_BLENDER").is_none(),
        "SHAPESHIFT_REQUIRE_BLENDER is set but {py} cannot import bpy, numpy and pytest"
    );
    notice!(
        "NOTICE: Blender suites skipped: {py} has no bpy \
         (python3.11 -m venv V && V/bin/pip install bpy==5.0.1 pytest; \
         SHAPESHIFT_BLENDER_PYTHON=V/bin/python)"
    );
    None
}

/// Runs the pytest suite in `dir` (relative to the checkout) under `timeout`, with this
/// build as `SHAPESHIFT_BIN`; fails with its output, prints what it measured.
fn pytest(py: &str, dir: &str, seconds: u32, data: Option<&Path>) {
    let mut cmd = Command::new("timeout");
    if let Some(d) = data {
        cmd.env("SHAPESHIFT_DATA", d);
    }
    let out = cmd
        .args(["--kill-after=10", &seconds.to_string(), py])
        .args(["-m", "pytest", "-v", "-s", "-p", "no:cacheprovider"])
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(dir))
        .env("SHAPESHIFT_BIN", env!("CARGO_BIN_EXE_shapeshift"))
        .output()
        .expect("pytest runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The glTF importer logs every step at INFO; what the suite measured is kept.
    let text: Vec<&str> = stdout.lines().filter(|l| !l.contains("| INFO:")).collect();
    let text = text.join("\n");
    assert!(
        out.status.success(),
        "{dir} failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !text.contains("SKIPPED"),
        "a test of {dir} skipped:\n{text}"
    );
    notice!("{text}");
}

#[test]
fn our_glbs_import_into_blender_as_they_should() {
    if let Some(py) = blender_python() {
        pytest(&py, "tests/blender", 240, None);
    }
}

/// The add-on (clients/blender) in headless Blender against a real server: uploads
/// from selected objects and from shape keys, in-betweens as shape keys equal to the
/// service's f32 frames, a baked animation, the rig at its key poses, the parts as
/// colours, reports for an unreachable server, a refused upload and a remote server
/// without online access, and the built extension installed. Needs the shared cat
/// poses (skips, with its notice, without them).
#[test]
fn the_blender_add_on_works_against_the_server() {
    let Some(py) = blender_python() else { return };
    let Some(data) = common::data_dir("Blender add-on suite") else {
        return;
    };
    if !data.join("cat-poses").is_dir() {
        notice!(
            "NOTICE: Blender add-on suite skipped: no cat poses in {}",
            data.display()
        );
        return;
    }
    pytest(&py, "clients/blender", 240, Some(&data));
}
