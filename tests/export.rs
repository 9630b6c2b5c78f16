//! Written files read back as they were meant: one frame, an animation, a component
//! view, OBJ frames, a rig; all in the uploaded layout; every glb passes the Khronos
//! validator (when node and the validator are installed).

#[macro_use]
mod common;

use std::path::PathBuf;

use shapeshift::math::Point;
use shapeshift::mesh::export::{glb_animation, glb_frame, glb_labels, obj_frame, write_atomic};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mesh::PoseSet;
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

/// f32 round trip of coordinates of order 1.
const F32_TOL: f64 = 1e-5;

fn max_dist(a: &[Point], b: &[Point]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}

fn star() -> (Character, Vec<JointPose>, PoseSet) {
    let c = Character::new(
        CharacterKind::Star { arms: 3 },
        &CharacterParams {
            resolution: 32,
            ..Default::default()
        },
    );
    let keys = vec![
        JointPose::rest(c.part_count()),
        c.random_pose(7, &PoseRange::default()),
        c.random_pose(8, &PoseRange::default()),
    ];
    let set = c.pose_set(&keys).unwrap();
    (c, keys, set)
}

#[test]
fn written_glb_files_read_back_and_pass_the_validator() {
    let (c, keys, set) = star();
    let dir = tempfile::tempdir().unwrap();
    let layout = set.layout();
    let path = |n: &str| dir.path().join(n);
    let mut written: Vec<PathBuf> = Vec::new();

    // One frame.
    let frame = set.uploaded_positions(set.pose(1));
    write_atomic(&path("frame.glb"), &glb_frame(layout, &frame)).unwrap();
    let back = import_files(&[path("frame.glb")], &ImportOptions::default()).unwrap();
    assert_eq!(
        back.layout(),
        layout,
        "uploaded vertex order, count and triangles are kept"
    );
    assert!(max_dist(back.pose(0), set.pose(1)) < F32_TOL);
    written.push(path("frame.glb"));

    // A morph-target animation: base + one target per later frame.
    let frames: Vec<Vec<Point>> = (0..=6)
        .map(|k| c.pose(&JointPose::interpolate(&keys[1], &keys[2], k as f64 / 6.0)))
        .collect();
    write_atomic(&path("anim.glb"), &glb_animation(layout, &frames, 24.0)).unwrap();
    let back = import_files(&[path("anim.glb")], &ImportOptions::default()).unwrap();
    assert_eq!(back.pose_count(), 7);
    for (k, f) in frames.iter().enumerate() {
        assert!(max_dist(back.pose(k), f) < F32_TOL, "frame {k}");
    }
    written.push(path("anim.glb"));

    // Component view: 3 unshared corners per triangle.
    let labels: Vec<Option<u32>> = c.labels.iter().map(|&l| Some(l)).collect();
    write_atomic(&path("parts.glb"), &glb_labels(layout, &c.rest, &labels)).unwrap();
    let back = import_files(&[path("parts.glb")], &ImportOptions::default()).unwrap();
    assert_eq!(back.layout().vertex_count, 3 * layout.triangles.len());
    assert_eq!(
        back.topology().vertex_count(),
        set.topology().vertex_count(),
        "welds back to the mesh"
    );
    written.push(path("parts.glb"));

    // A rig sampled at its keys and between them matches posing the character directly.
    let times = [0.0, 1.0, 2.0];
    write_atomic(&path("rig.glb"), &c.skinned_glb(&keys, &times)).unwrap();
    written.push(path("rig.glb"));

    if let Some(reports) = common::validate_glb("written_glb_files", &written) {
        eprintln!("validator: {reports:?}");
    }
}

#[test]
fn skinned_glb_round_trips_against_independent_posing() {
    let (c, keys, _) = star();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.glb");
    write_atomic(&path, &c.skinned_glb(&keys, &[0.0, 1.0, 2.0])).unwrap();
    let times = vec![0.0, 0.25, 1.0, 1.5, 2.0];
    let set = import_files(
        &[&path],
        &ImportOptions {
            anim_times: Some(times.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    let diag = set.bbox(0).diagonal();
    for (p, &t) in times.iter().enumerate() {
        let (a, b, s) = if t <= 1.0 {
            (&keys[0], &keys[1], t)
        } else {
            (&keys[1], &keys[2], t - 1.0)
        };
        let expect = c.pose(&JointPose::interpolate(a, b, s));
        let err = max_dist(set.pose(p), &expect);
        assert!(
            err < 1e-5 * diag,
            "t = {t}: sampled pose is {err} away from the directly posed character"
        );
    }
}

#[test]
fn obj_frames_round_trip_in_uploaded_layout() {
    let (_, _, set) = star();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frame.obj");
    write_atomic(
        &path,
        &obj_frame(set.layout(), &set.uploaded_positions(set.pose(2))),
    )
    .unwrap();
    let back = import_files(&[&path], &ImportOptions::default()).unwrap();
    assert_eq!(back.layout(), set.layout());
    assert!(max_dist(back.pose(0), set.pose(2)) < F32_TOL);
}

#[test]
fn split_vertex_uploads_are_written_back_split() {
    let Some(data) = common::data_dir("split_vertex_uploads_are_written_back_split") else {
        return;
    };
    let horse = data.join("three-horse/Horse.glb");
    let set = import_files(&[&horse], &ImportOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<Point>> = (0..4)
        .map(|p| set.uploaded_positions(set.pose(p)))
        .collect();
    let out = dir.path().join("horse-anim.glb");
    write_atomic(&out, &glb_animation(set.layout(), &frames, 10.0)).unwrap();
    let back = import_files(&[&out], &ImportOptions::default()).unwrap();
    assert_eq!(back.layout().vertex_count, 796);
    assert_eq!(back.topology().vertex_count(), 494);
    let diag = set.bbox(0).diagonal();
    for p in 0..4 {
        assert!(max_dist(back.pose(p), set.pose(p)) < 1e-6 * diag);
    }
    common::validate_glb("split_vertex_uploads_are_written_back_split", &[out]);
}

#[test]
fn atomic_write_leaves_no_partial_file_on_failure() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no/such/dir/out.glb");
    let e = write_atomic(&missing, b"x").unwrap_err();
    assert!(e.to_string().contains("out.glb"), "{e}");
    let ok = dir.path().join("out.glb");
    write_atomic(&ok, b"first").unwrap();
    write_atomic(&ok, b"second").unwrap();
    assert_eq!(std::fs::read(&ok).unwrap(), b"second");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}
