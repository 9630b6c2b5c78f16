//! The importers read what users hand in: OBJ variants, .gltf with embedded or
//! side-by-side buffers, .glb, mesh choice, merged primitives, node transforms,
//! strips and fans, morph targets (dense and sparse), skins.

#[macro_use]
mod common;

use base64::Engine;
use common::{f32_bytes, glb, import_one, quad, u16_bytes};
use serde_json::json;
use shapeshift::math::Point;
use shapeshift::mesh::import::{import_files, ImportOptions};

const TOL: f64 = 1e-6;

fn close(a: &Point, b: [f64; 3]) -> bool {
    (a - Point::from(b)).norm() < TOL
}

#[test]
fn several_obj_files_make_one_pose_each() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for k in 0..3 {
        let p = dir.path().join(format!("p{k}.obj"));
        std::fs::write(
            &p,
            format!("v 0 0 {k}\nv 1 0 {k}\nv 0 1 {k}\nvt 0 0\nf 1/1 2/1 3/1\n"),
        )
        .unwrap();
        files.push(p);
    }
    let set = import_files(
        &files,
        &ImportOptions {
            reference: 1,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(set.pose_count(), 3);
    assert_eq!(set.reference(), 1);
    assert!(close(&set.pose(2)[0], [0.0, 0.0, 2.0]));
    assert!(set.names()[2].ends_with("p2.obj"));
}

#[test]
fn gltf_with_data_uri_and_with_side_by_side_bin() {
    let (mut j, b) = quad();
    j["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&b)
    ));
    let set = import_one(
        "embedded.gltf",
        serde_json::to_vec(&j).unwrap(),
        &ImportOptions::default(),
    )
    .unwrap();
    assert_eq!(set.topology().triangles().len(), 2);

    let dir = tempfile::tempdir().unwrap();
    let (mut j, b) = quad();
    j["buffers"][0]["uri"] = json!("quad%20data.bin");
    std::fs::write(dir.path().join("quad data.bin"), &b).unwrap();
    let path = dir.path().join("quad.gltf");
    std::fs::write(&path, serde_json::to_vec(&j).unwrap()).unwrap();
    let set = import_files(&[&path], &ImportOptions::default()).unwrap();
    assert!(close(&set.pose(0)[2], [1.0, 1.0, 0.0]));

    std::fs::remove_file(dir.path().join("quad data.bin")).unwrap();
    let e = import_files(&[&path], &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("quad.gltf") && e.contains("buffer 0") && e.contains("quad%20data.bin"),
        "{e}"
    );
}

/// Two meshes; "pair" has two primitives sharing the quad's data, the second one
/// offset through a second POSITION accessor.
fn two_meshes() -> (serde_json::Value, Vec<u8>) {
    let (mut j, mut b) = quad();
    let shifted: Vec<f32> = [
        0.0f32, 0.0, 5.0, 1.0, 0.0, 5.0, 1.0, 1.0, 5.0, 0.0, 1.0, 5.0,
    ]
    .to_vec();
    let off = b.len();
    b.extend(f32_bytes(&shifted));
    j["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(json!({"buffer": 0, "byteOffset": off, "byteLength": 48}));
    j["accessors"].as_array_mut().unwrap().push(json!({"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 5.0], "max": [1.0, 1.0, 5.0]}));
    j["buffers"][0]["byteLength"] = json!(b.len());
    j["meshes"]
        .as_array_mut()
        .unwrap()
        .push(json!({"name": "pair", "primitives": [
            {"attributes": {"POSITION": 0}, "indices": 1},
            {"attributes": {"POSITION": 2}, "indices": 1}
        ]}));
    // node 0: quad; node 1 (translated parent) → node 2 (scaled child) holds "pair".
    j["nodes"] = json!([
        {"mesh": 0},
        {"translation": [10.0, 0.0, 0.0], "children": [2]},
        {"scale": [2.0, 2.0, 2.0], "mesh": 1}
    ]);
    j["scenes"] = json!([{"nodes": [0, 1]}]);
    (j, b)
}

#[test]
fn mesh_by_name_merges_primitives_in_world_space() {
    let (j, b) = two_meshes();
    let set = import_one(
        "two.glb",
        glb(&j, &b),
        &ImportOptions {
            mesh: Some("pair".into()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(set.layout().vertex_count, 8);
    assert_eq!(set.topology().triangles().len(), 4);
    assert_eq!(set.topology().piece_count(), 2);
    // world = translate(10,0,0) · scale(2)
    assert!(close(&set.pose(0)[2], [12.0, 2.0, 0.0]));
    assert!(close(&set.pose(0)[6], [12.0, 2.0, 10.0]));
    // by index, and the default (first) mesh
    let set = import_one(
        "two.glb",
        glb(&j, &b),
        &ImportOptions {
            mesh: Some("1".into()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(set.layout().vertex_count, 8);
    let set = import_one("two.glb", glb(&j, &b), &ImportOptions::default()).unwrap();
    assert_eq!(set.layout().vertex_count, 4);
}

#[test]
fn matrix_nodes_are_applied() {
    let (mut j, b) = quad();
    // column-major: translation (0, 0, 3) and a 90° turn about z.
    j["nodes"] = json!([{"mesh": 0, "matrix": [0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0, 1.0]}]);
    let set = import_one("m.glb", glb(&j, &b), &ImportOptions::default()).unwrap();
    assert!(
        close(&set.pose(0)[1], [0.0, 1.0, 3.0]),
        "{:?}",
        set.pose(0)[1]
    );
}

#[test]
fn strips_and_fans_become_triangles_with_their_winding() {
    for (mode, indices, expect) in [
        (5, vec![0u16, 1, 3, 2], vec![[0u32, 1, 3], [1, 2, 3]]),
        (6, vec![0u16, 1, 2, 3], vec![[1u32, 2, 0], [2, 3, 0]]),
    ] {
        let (mut j, mut b) = quad();
        b.truncate(48);
        b.extend(u16_bytes(&indices));
        j["bufferViews"][1]["byteLength"] = json!(8);
        j["accessors"][1]["count"] = json!(4);
        j["buffers"][0]["byteLength"] = json!(b.len());
        j["meshes"][0]["primitives"][0]["mode"] = json!(mode);
        let set = import_one("s.glb", glb(&j, &b), &ImportOptions::default()).unwrap();
        assert_eq!(set.layout().triangles, expect, "mode {mode}");
        // both windings face +z like the quad
        for t in set.topology().triangles() {
            let [a, b2, c] = t.map(|v| set.pose(0)[v as usize]);
            assert!((b2 - a).cross(&(c - a)).z > 0.0, "mode {mode}: {t:?}");
        }
    }
}

/// The quad with two morph targets: target 0 dense (+1 z everywhere), target 1
/// sparse (vertex 2 moves +x by 0.5).
fn morph_quad() -> (serde_json::Value, Vec<u8>) {
    let (mut j, mut b) = quad();
    let dense = f32_bytes(&[0.0, 0.0, 1.0].repeat(4));
    let off = b.len();
    b.extend(dense);
    let sparse_idx_off = b.len();
    b.extend(u16_bytes(&[2, 0]));
    let sparse_val_off = b.len();
    b.extend(f32_bytes(&[0.5, 0.0, 0.0]));
    j["buffers"][0]["byteLength"] = json!(b.len());
    let views = j["bufferViews"].as_array_mut().unwrap();
    views.push(json!({"buffer": 0, "byteOffset": off, "byteLength": 48}));
    views.push(json!({"buffer": 0, "byteOffset": sparse_idx_off, "byteLength": 2}));
    views.push(json!({"buffer": 0, "byteOffset": sparse_val_off, "byteLength": 12}));
    let acc = j["accessors"].as_array_mut().unwrap();
    acc.push(json!({"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 1.0], "max": [0.0, 0.0, 1.0]}));
    acc.push(json!({"componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [0.5, 0.0, 0.0],
        "sparse": {"count": 1, "indices": {"bufferView": 3, "componentType": 5123}, "values": {"bufferView": 4}}}));
    j["meshes"][0]["primitives"][0]["targets"] = json!([{"POSITION": 2}, {"POSITION": 3}]);
    j["meshes"][0]["extras"] = json!({"targetNames": ["up", "stretch"]});
    (j, b)
}

#[test]
fn morph_targets_are_poses_after_the_base() {
    let (j, b) = morph_quad();
    let set = import_one("morph.glb", glb(&j, &b), &ImportOptions::default()).unwrap();
    assert_eq!(set.pose_count(), 3);
    assert!(close(&set.pose(1)[0], [0.0, 0.0, 1.0]));
    assert!(
        close(&set.pose(2)[2], [1.5, 1.0, 0.0]),
        "sparse displacement"
    );
    assert!(close(&set.pose(2)[1], [1.0, 0.0, 0.0]));
    assert_eq!(set.names()[1], "morph.glb#target 0 (up)");
    let set = import_one(
        "morph.glb",
        glb(&j, &b),
        &ImportOptions {
            targets: Some(vec![1]),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(set.pose_count(), 2);
    assert_eq!(set.names()[1], "morph.glb#target 1 (stretch)");
    let e = import_one(
        "morph.glb",
        glb(&j, &b),
        &ImportOptions {
            targets: Some(vec![5]),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("morph target 5 does not exist"),
        "{e}"
    );
}

#[test]
fn skinned_mesh_under_matrix_parent_with_step_and_cubic_channels() {
    // Vertex 0,1 bound to joint 0 (node 1), 2,3 to joint 1 (node 2, child of node 1).
    // Node 3 is a matrix parent of joint 0 translating by (0,0,1); node 0 (the skinned
    // mesh) has its own translation, which the spec says to ignore.
    let (mut j, mut b) = quad();
    let joints_off = b.len();
    b.extend(u16_bytes(&[0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]));
    let weights_off = b.len();
    b.extend(f32_bytes(&[1.0, 0.0, 0.0, 0.0].repeat(4)));
    let times_off = b.len();
    b.extend(f32_bytes(&[0.0, 1.0]));
    let step_off = b.len();
    // joint 1 translation STEP: (0,1,0) then (0,1,2)
    b.extend(f32_bytes(&[0.0, 1.0, 0.0, 0.0, 1.0, 2.0]));
    let cubic_off = b.len();
    // joint 0 translation CUBICSPLINE, zero tangents: (0,0,0) → (4,0,0)
    b.extend(f32_bytes(&[
        0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 4., 0., 0., 0., 0., 0.,
    ]));
    let ibm_off = b.len();
    let mut ibm = vec![];
    for t in [[0.0f32, 0.0, -1.0], [0.0, -1.0, -1.0]] {
        ibm.extend([
            1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., t[0], t[1], t[2], 1.,
        ]);
    }
    b.extend(f32_bytes(&ibm));
    j["buffers"][0]["byteLength"] = json!(b.len());
    let views = j["bufferViews"].as_array_mut().unwrap();
    for (off, len) in [
        (joints_off, 32),
        (weights_off, 64),
        (times_off, 8),
        (step_off, 24),
        (cubic_off, 72),
        (ibm_off, 128),
    ] {
        views.push(json!({"buffer": 0, "byteOffset": off, "byteLength": len}));
    }
    let acc = j["accessors"].as_array_mut().unwrap();
    acc.push(json!({"bufferView": 2, "componentType": 5123, "count": 4, "type": "VEC4"})); // 2
    acc.push(json!({"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"})); // 3
    acc.push(json!({"bufferView": 4, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]})); // 4
    acc.push(json!({"bufferView": 5, "componentType": 5126, "count": 2, "type": "VEC3"})); // 5
    acc.push(json!({"bufferView": 6, "componentType": 5126, "count": 6, "type": "VEC3"})); // 6
    acc.push(json!({"bufferView": 7, "componentType": 5126, "count": 2, "type": "MAT4"})); // 7
    j["meshes"][0]["primitives"][0]["attributes"] =
        json!({"POSITION": 0, "JOINTS_0": 2, "WEIGHTS_0": 3});
    j["nodes"] = json!([
        {"mesh": 0, "skin": 0, "translation": [100.0, 0.0, 0.0]},
        {"translation": [0.0, 0.0, 0.0], "children": [2]},
        {"translation": [0.0, 1.0, 0.0]},
        {"matrix": [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0], "children": [1]}
    ]);
    j["scenes"] = json!([{"nodes": [0, 3]}]);
    j["skins"] = json!([{"joints": [1, 2], "inverseBindMatrices": 7}]);
    j["animations"] = json!([{"samplers": [
        {"input": 4, "output": 5, "interpolation": "STEP"},
        {"input": 4, "output": 6, "interpolation": "CUBICSPLINE"}
    ], "channels": [
        {"sampler": 0, "target": {"node": 2, "path": "translation"}},
        {"sampler": 1, "target": {"node": 1, "path": "translation"}}
    ]}]);
    let opts = ImportOptions {
        anim_times: Some(vec![0.0, 0.5, 1.0, 7.0]),
        ..Default::default()
    };
    let set = import_one("skin.glb", glb(&j, &b), &opts).unwrap();
    assert_eq!(set.pose_count(), 4);
    // At rest (t=0) the bind pose is reproduced: the mesh node's translation is ignored.
    assert!(
        close(&set.pose(0)[1], [1.0, 0.0, 0.0]),
        "{:?}",
        set.pose(0)[1]
    );
    assert!(
        close(&set.pose(0)[2], [1.0, 1.0, 0.0]),
        "{:?}",
        set.pose(0)[2]
    );
    // t=0.5: joint 0 at x = 4·smoothstep(0.5) = 2; joint 1 still at its first STEP key.
    assert!(
        close(&set.pose(1)[1], [3.0, 0.0, 0.0]),
        "{:?}",
        set.pose(1)[1]
    );
    assert!(
        close(&set.pose(1)[2], [3.0, 1.0, 0.0]),
        "{:?}",
        set.pose(1)[2]
    );
    // t=1 and clamped t=7: joint 1 has stepped to (0,1,2).
    for p in [2, 3] {
        assert!(
            close(&set.pose(p)[2], [5.0, 1.0, 2.0]),
            "{:?}",
            set.pose(p)[2]
        );
        assert!(
            close(&set.pose(p)[0], [4.0, 0.0, 0.0]),
            "{:?}",
            set.pose(p)[0]
        );
    }
}

/// A skinned glTF uploaded alone with no sample times: one a second over its clip (both
/// ends), or the clip's own key times when there are fewer; the limit caps the count.
#[test]
fn a_skinned_glb_without_times_is_sampled_over_its_clip() {
    use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
    let c = Character::new(
        CharacterKind::Chain { parts: 3 },
        &CharacterParams {
            resolution: 16,
            ..CharacterParams::default()
        },
    );
    let range = PoseRange::default();
    let names = |key_times: &[f64], max_poses: usize| {
        let keys: Vec<JointPose> = (0..key_times.len())
            .map(|k| c.random_pose(k as u64 + 1, &range))
            .collect();
        let mut opts = ImportOptions::default();
        opts.limits.max_poses = max_poses;
        let set = import_one("walk.glb", c.skinned_glb(&keys, key_times), &opts)
            .unwrap_or_else(|e| panic!("{key_times:?}: {e}"));
        set.names().to_vec()
    };
    let at = |ts: &[&str]| {
        ts.iter()
            .map(|t| format!("walk.glb@t={t}"))
            .collect::<Vec<_>>()
    };
    // 13 keys over 6 s: one a second, 7 samples.
    let thirteen: Vec<f64> = (0..13).map(|k| k as f64 * 0.5).collect();
    assert_eq!(
        names(&thirteen, 256),
        at(&["0", "1", "2", "3", "4", "5", "6"])
    );
    // 3 keys over 10 s: the keys themselves (fewer than 11 a second).
    assert_eq!(names(&[0.0, 4.0, 10.0], 256), at(&["0", "4", "10"]));
    // Half a second: both ends.
    assert_eq!(names(&[0.25, 0.5, 0.75], 256), at(&["0.25", "0.75"]));
    // 13 keys over 6 s with at most 4 poses: 4 evenly spaced.
    assert_eq!(names(&thirteen, 4), at(&["0", "2", "4", "6"]));
}
