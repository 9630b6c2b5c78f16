//! Every bad input of the foundation issue gets a clear error naming the file and
//! the element; none panics.

#[macro_use]
mod common;

use common::{glb, import_one, quad};
use serde_json::json;
use shapeshift::mesh::import::{import_files, import_inputs, ImportError, ImportOptions};

fn err_of(name: &str, bytes: Vec<u8>) -> String {
    match import_one(name, bytes, &ImportOptions::default()) {
        Ok(_) => panic!("{name}: expected an error"),
        Err(e) => e.to_string(),
    }
}

fn assert_mentions(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "message {msg:?} should mention {p:?}");
    }
}

#[test]
fn valid_quad_imports() {
    let (j, b) = quad();
    let set = import_one("quad.glb", glb(&j, &b), &ImportOptions::default()).unwrap();
    assert_eq!(set.topology().triangles().len(), 2);
}

#[test]
fn truncated_glb_is_refused() {
    let (j, b) = quad();
    let full = glb(&j, &b);
    for cut in [5, 12, 19, 40, full.len() - 3] {
        let msg = err_of("cut.glb", full[..cut].to_vec());
        assert_mentions(&msg, &["cut.glb"]);
    }
    let msg = err_of("cut.glb", full[..full.len() - 3].to_vec());
    assert_mentions(&msg, &["header says the file has"]);
}

#[test]
fn garbage_and_wrong_magic_are_refused() {
    let msg = err_of(
        "noise.glb",
        (0..997u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect(),
    );
    assert_mentions(&msg, &["noise.glb"]);
    let (j, b) = quad();
    let mut bytes = glb(&j, &b);
    bytes[0..4].copy_from_slice(b"glTf");
    let msg = err_of("magic.glb", bytes);
    assert_mentions(&msg, &["magic.glb", "wrong magic"]);
}

#[test]
fn json_chunk_lying_about_its_length_is_refused() {
    let (j, b) = quad();
    let mut bytes = glb(&j, &b);
    bytes[12..16].copy_from_slice(&100_000u32.to_le_bytes());
    let msg = err_of("lie.glb", bytes);
    assert_mentions(&msg, &["lie.glb", "chunk 0 claims 100000 bytes"]);
}

#[test]
fn two_gigabyte_counts_are_refused_without_allocating() {
    let (j, b) = quad();
    let mut bytes = glb(&j, &b);
    bytes[8..12].copy_from_slice(&2_000_000_000u32.to_le_bytes());
    assert_mentions(&err_of("huge.glb", bytes), &["huge.glb", "2000000000"]);
    // An accessor claiming 2^31 elements.
    let (mut j, b) = quad();
    j["accessors"][0]["count"] = json!(2_147_483_648u64);
    assert_mentions(
        &err_of("count.glb", glb(&j, &b)),
        &["count.glb", "accessor 0", "2147483648 elements"],
    );
    // A buffer claiming 2 GB.
    let (mut j, b) = quad();
    j["buffers"][0]["byteLength"] = json!(2_000_000_000u64);
    assert_mentions(
        &err_of("buf.glb", glb(&j, &b)),
        &["buf.glb", "buffer 0", "2000000000"],
    );
}

#[test]
fn accessor_out_of_buffer_bounds_is_refused() {
    let (mut j, b) = quad();
    j["accessors"][0]["byteOffset"] = json!(40);
    assert_mentions(
        &err_of("oob.glb", glb(&j, &b)),
        &["oob.glb", "accessor 0", "POSITION"],
    );
    let (mut j, b) = quad();
    j["bufferViews"][1]["byteLength"] = json!(400);
    assert_mentions(
        &err_of("view.glb", glb(&j, &b)),
        &["view.glb", "buffer view 1"],
    );
}

#[test]
fn index_past_the_vertices_is_refused() {
    let (j, mut b) = quad();
    b[48 + 10..48 + 12].copy_from_slice(&7u16.to_le_bytes());
    assert_mentions(
        &err_of("idx.glb", glb(&j, &b)),
        &["idx.glb", "triangle 1", "vertex 7", "4 vertices"],
    );
}

#[test]
fn non_finite_positions_are_refused() {
    let (j, mut b) = quad();
    b[16..20].copy_from_slice(&f32::NAN.to_le_bytes());
    let e = import_one("nan.glb", glb(&j, &b), &ImportOptions::default()).unwrap_err();
    assert!(
        matches!(&e, ImportError::NonFinite { vertex: 1, .. }),
        "{e}"
    );
    assert_mentions(&e.to_string(), &["nan.glb", "vertex 1"]);
    let (j, mut b) = quad();
    b[0..4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    assert_mentions(
        &err_of("inf.glb", glb(&j, &b)),
        &["inf.glb", "vertex 0", "inf"],
    );
    assert_mentions(
        &err_of(
            "inf.obj",
            b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
        ),
        &["inf.obj", "vertex 0"],
    );
}

#[test]
fn missing_position_and_empty_meshes_are_refused() {
    let (mut j, b) = quad();
    j["meshes"][0]["primitives"][0]["attributes"] = json!({"NORMAL": 0});
    assert_mentions(
        &err_of("nopos.glb", glb(&j, &b)),
        &["nopos.glb", "POSITION"],
    );
    let (mut j, b) = quad();
    j["accessors"][1]["count"] = json!(0);
    assert_mentions(
        &err_of("empty.glb", glb(&j, &b)),
        &["empty.glb", "no triangles"],
    );
    let (mut j, b) = quad();
    j["meshes"] = json!([]);
    j["nodes"] = json!([{}]);
    assert_mentions(
        &err_of("nomesh.glb", glb(&j, &b)),
        &["nomesh.glb", "no mesh"],
    );
    assert_mentions(
        &err_of("empty.obj", b"# nothing here\n".to_vec()),
        &["empty.obj", "no triangles"],
    );
    let e = import_inputs(&[], &[], &ImportOptions::default()).unwrap_err();
    assert!(matches!(e, ImportError::NoInputs));
}

#[test]
fn non_triangle_modes_are_refused() {
    let (mut j, b) = quad();
    j["meshes"][0]["primitives"][0]["mode"] = json!(1);
    assert_mentions(
        &err_of("lines.glb", glb(&j, &b)),
        &["lines.glb", "primitive 0", "LINES"],
    );
}

#[test]
fn poses_that_disagree_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.obj");
    let b = dir.path().join("b.obj");
    let c = dir.path().join("c.obj");
    std::fs::write(&a, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n").unwrap();
    std::fs::write(&b, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    std::fs::write(&c, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 3 4\n").unwrap();
    let e = import_files(&[&a, &b], &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert_mentions(&e, &["b.obj", "3 vertices", "a.obj", "4"]);
    let e = import_files(&[&a, &c], &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert_mentions(&e, &["c.obj", "triangle 1", "a.obj"]);
}

#[test]
fn obj_face_with_missing_vertex_is_refused() {
    let msg = err_of(
        "missing.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n".to_vec(),
    );
    assert_mentions(&msg, &["missing.obj", "line 4", "vertex 4", "3 vertices"]);
    let msg = err_of("rel.obj", b"v 0 0 0\nf -1 -2 -3\n".to_vec());
    assert_mentions(&msg, &["rel.obj", "line 2", "-2"]);
}

#[test]
fn unreadable_and_unknown_files_are_refused() {
    let e = import_files(&["/nonexistent/x.obj"], &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert_mentions(&e, &["/nonexistent/x.obj", "cannot read"]);
    let msg = err_of("blob.bin", vec![0xff, 0x00, 0x13]);
    assert_mentions(&msg, &["blob.bin", "unknown format"]);
}

#[test]
fn bad_options_are_refused() {
    let (j, b) = quad();
    let opts = ImportOptions {
        targets: Some(vec![0]),
        ..Default::default()
    };
    assert_mentions(
        &import_one("q.glb", glb(&j, &b), &opts)
            .unwrap_err()
            .to_string(),
        &["q.glb", "no morph targets"],
    );
    let opts = ImportOptions {
        anim_times: Some(vec![0.0]),
        ..Default::default()
    };
    assert_mentions(
        &import_one("q.glb", glb(&j, &b), &opts)
            .unwrap_err()
            .to_string(),
        &["q.glb", "skinned"],
    );
    let opts = ImportOptions {
        mesh: Some("horse".into()),
        ..Default::default()
    };
    assert_mentions(
        &import_one("q.glb", glb(&j, &b), &opts)
            .unwrap_err()
            .to_string(),
        &["q.glb", "horse", "quad"],
    );
    let opts = ImportOptions {
        reference: 3,
        ..Default::default()
    };
    assert_mentions(
        &import_one("q.glb", glb(&j, &b), &opts)
            .unwrap_err()
            .to_string(),
        &["reference pose 3"],
    );
}

/// Found by tests/fuzz_import.rs: gltf-json's own validation would panic on these.
#[test]
fn references_the_gltf_crate_does_not_check_are_refused() {
    let (mut j, b) = quad();
    j["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(9);
    assert_mentions(
        &err_of("pos.glb", glb(&j, &b)),
        &["pos.glb", "POSITION refers to accessor 9"],
    );
    let (mut j, b) = quad();
    j["accessors"]
        .as_array_mut()
        .unwrap()
        .push(json!({"bufferView": 0, "componentType": 5126, "count": 1, "type": "SCALAR"}));
    j["animations"] = json!([{"samplers": [{"input": 2, "output": 2}], "channels": [{"sampler": 0, "target": {"node": 7, "path": "rotation"}}]}]);
    assert_mentions(
        &err_of("node.glb", glb(&j, &b)),
        &["node.glb", "animations[0].channels[0] targets node 7"],
    );
    j["animations"][0]["channels"][0]["target"] = json!({"node": 0, "path": "wobble"});
    assert_mentions(
        &err_of("path.glb", glb(&j, &b)),
        &["path.glb", "target.path"],
    );
}

#[test]
fn coordinates_past_f32_and_node_cycles_are_refused() {
    // Issue 33 F5: 1e39 is finite as f64 but infinite as the f32 frames are written in.
    assert_mentions(
        &err_of(
            "big.obj",
            b"v 0 0 0\nv 1e39 1e39 1e39\nv 0 1 0\nf 1 2 3\n".to_vec(),
        ),
        &["big.obj", "line 2", "vertex 1", "1e39", "32-bit float"],
    );
    // F7: a node graph with a cycle (outputs would copy it) or a node with two parents.
    let (mut j, b) = quad();
    j["nodes"] = json!([{"children": [1]}, {"children": [0], "mesh": 0}]);
    j["scenes"] = json!([{"nodes": [0]}]);
    assert_mentions(
        &err_of("cycle.glb", glb(&j, &b)),
        &["cycle.glb", "cycle", "forest"],
    );
    let (mut j, b) = quad();
    j["nodes"] = json!([{"children": [2]}, {"children": [2]}, {"mesh": 0}]);
    j["scenes"] = json!([{"nodes": [0, 1]}]);
    assert_mentions(
        &err_of("dag.glb", glb(&j, &b)),
        &["dag.glb", "node 2 is a child of both node 0 and node 1"],
    );
    // A forest still imports.
    let (mut j, b) = quad();
    j["nodes"] = json!([{"children": [1]}, {"mesh": 0}]);
    j["scenes"] = json!([{"nodes": [0]}]);
    import_one("tree.glb", glb(&j, &b), &ImportOptions::default()).unwrap();
}
