//! The asset comes back whole. A textured glTF (the synthetic biped with UVs, tangents, a
//! material with an embedded PNG texture, a second mesh, a camera, names and extras; its
//! poses as morph targets) goes through `interpolate`, `animate`, `blend`,
//! `/frames?format=glb`, `/animation`, `/blend` and a job: every output has every input
//! node, mesh, material, texture, sampler, camera and image, the deformed primitives keep
//! TEXCOORD_0 byte for byte with NORMAL and TANGENT recomputed, and each file passes the
//! Khronos validator. OBJ frames keep `vt`, the face layout and the material statements.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use harness::*;
use serde_json::{json, Value};
use shapeshift::synth::textured_glb;

/// A parsed glb: its JSON and BIN chunk.
struct Glb {
    json: Value,
    bin: Vec<u8>,
}

fn parse_glb(bytes: &[u8]) -> Glb {
    assert_eq!(&bytes[0..4], b"glTF", "not a glb");
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
    let n = u32_at(12);
    let json = serde_json::from_slice(&bytes[20..20 + n]).unwrap();
    let bin = if bytes.len() > 20 + n {
        let m = u32_at(20 + n);
        bytes[28 + n..28 + n + m].to_vec()
    } else {
        Vec::new()
    };
    Glb { json, bin }
}

impl Glb {
    fn view(&self, v: usize) -> &[u8] {
        let view = &self.json["bufferViews"][v];
        let o = view["byteOffset"].as_u64().unwrap_or(0) as usize;
        &self.bin[o..o + view["byteLength"].as_u64().unwrap() as usize]
    }

    /// An accessor's elements as bytes (tightly packed views, as both writers make).
    fn accessor(&self, a: usize) -> Vec<u8> {
        let acc = &self.json["accessors"][a];
        let size = match acc["componentType"].as_u64().unwrap() {
            5126 | 5125 => 4,
            5123 | 5122 => 2,
            _ => 1,
        } * match acc["type"].as_str().unwrap() {
            "SCALAR" => 1,
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            "MAT4" => 16,
            t => panic!("accessor type {t}"),
        };
        let view = self.view(acc["bufferView"].as_u64().unwrap() as usize);
        let o = acc["byteOffset"].as_u64().unwrap_or(0) as usize;
        view[o..o + size * acc["count"].as_u64().unwrap() as usize].to_vec()
    }

    fn floats(&self, a: usize) -> Vec<f32> {
        self.accessor(a)
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    fn image(&self, i: usize) -> Vec<u8> {
        let v = self.json["images"][i]["bufferView"].as_u64().unwrap() as usize;
        self.view(v).to_vec()
    }
}

fn fixture() -> Vec<u8> {
    let (c, keys) = common::biped(40, &[1, 2]);
    textured_glb(&c, &keys)
}

/// `out` is `input` with mesh 0 animated over `frames` frames: everything else equal.
fn assert_round_trip(what: &str, input: &Glb, out: &Glb, frames: usize) {
    let (i, o) = (&input.json, &out.json);
    for key in [
        "materials",
        "textures",
        "samplers",
        "cameras",
        "scenes",
        "scene",
    ] {
        assert_eq!(i[key], o[key], "{what}: {key} pass through");
    }
    assert_eq!(i["asset"]["copyright"], o["asset"]["copyright"], "{what}");
    assert_eq!(
        i["images"].as_array().unwrap().len(),
        o["images"].as_array().unwrap().len()
    );
    for k in 0..i["images"].as_array().unwrap().len() {
        for f in ["name", "mimeType"] {
            assert_eq!(
                i["images"][k][f], o["images"][k][f],
                "{what}: image {k} {f}"
            );
        }
        assert_eq!(input.image(k), out.image(k), "{what}: image {k} bytes");
    }
    let nodes = i["nodes"].as_array().unwrap();
    assert_eq!(
        nodes.len(),
        o["nodes"].as_array().unwrap().len(),
        "{what}: nodes"
    );
    for (k, n) in nodes.iter().enumerate() {
        let mut n = n.clone();
        if n["mesh"] == 0 {
            n.as_object_mut().unwrap().remove("weights");
        }
        assert_eq!(n, o["nodes"][k], "{what}: node {k}");
    }
    let meshes = i["meshes"].as_array().unwrap();
    assert_eq!(
        meshes.len(),
        o["meshes"].as_array().unwrap().len(),
        "{what}: meshes"
    );
    for (m, mesh) in meshes.iter().enumerate() {
        let om = &o["meshes"][m];
        assert_eq!(mesh["name"], om["name"], "{what}: mesh {m} name");
        let prims = mesh["primitives"].as_array().unwrap();
        assert_eq!(
            prims.len(),
            om["primitives"].as_array().unwrap().len(),
            "{what}: mesh {m} primitives"
        );
        for (p, prim) in prims.iter().enumerate() {
            let op = &om["primitives"][p];
            let acc = |g: &Glb, v: &Value| g.accessor(v.as_u64().unwrap() as usize);
            for f in ["material", "extras", "mode"] {
                assert_eq!(prim[f], op[f], "{what}: mesh {m} primitive {p} {f}");
            }
            assert_eq!(
                acc(input, &prim["indices"]),
                acc(out, &op["indices"]),
                "{what}: indices"
            );
            let attrs = prim["attributes"].as_object().unwrap();
            if m != 0 {
                for (name, a) in attrs {
                    assert_eq!(
                        acc(input, a),
                        acc(out, &op["attributes"][name]),
                        "{what}: mesh {m} {name}"
                    );
                }
                continue;
            }
            assert_eq!(
                acc(input, &prim["attributes"]["TEXCOORD_0"]),
                acc(out, &op["attributes"]["TEXCOORD_0"]),
                "{what}: primitive {p} TEXCOORD_0 byte-equal"
            );
            let count = |g: &Glb, a: &Value| {
                g.json["accessors"][a.as_u64().unwrap() as usize]["count"].clone()
            };
            for f in ["POSITION", "NORMAL", "TANGENT"] {
                assert_eq!(
                    count(input, &prim["attributes"][f]),
                    count(out, &op["attributes"][f]),
                    "{what}: primitive {p} {f} written for every vertex"
                );
            }
            let t = out.floats(op["attributes"]["TANGENT"].as_u64().unwrap() as usize);
            assert!(
                t.chunks_exact(4)
                    .all(
                        |t| ((t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt() - 1.0).abs() < 1e-3
                            && t[3].abs() == 1.0
                    ),
                "{what}: tangents are unit with a ±1 sign"
            );
            let targets = op["targets"].as_array().map_or(0, Vec::len);
            assert_eq!(
                targets,
                frames - 1,
                "{what}: one morph target per later frame"
            );
        }
    }
    let animations = o["animations"].as_array().cloned().unwrap_or_default();
    if frames > 1 {
        assert_eq!(
            animations.len(),
            1,
            "{what}: the frames replace the input's animation"
        );
        assert_eq!(
            animations[0]["channels"][0]["target"],
            json!({"node": 0, "path": "weights"})
        );
    } else {
        assert!(animations.is_empty(), "{what}: one frame has no animation");
    }
}

fn shapeshift(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn the_cli_writes_the_asset_back_whole() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = fixture();
    let input = parse_glb(&bytes);
    let src = write(dir.path(), "textured.glb", &bytes);
    let src = src.to_str().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    shapeshift(&[
        "interpolate",
        src,
        "--from",
        "0",
        "--to",
        "2",
        "--frames",
        "5",
        "--out",
        &p("interp.glb"),
    ]);
    shapeshift(&[
        "interpolate",
        src,
        "--from",
        "0",
        "--to",
        "2",
        "--deltas",
        "0",
        "--out-dir",
        &p("f"),
        "--format",
        "glb",
    ]);
    shapeshift(&[
        "animate",
        src,
        "--keys",
        "0,1,2,0",
        "--frames",
        "7",
        "--out",
        &p("anim.glb"),
    ]);
    shapeshift(&[
        "blend",
        src,
        "--weights",
        "0.2,0.3,0.5",
        "--out",
        &p("blend.glb"),
    ]);
    let read = |n: &str| parse_glb(&std::fs::read(p(n)).unwrap());
    assert_round_trip("interpolate --out", &input, &read("interp.glb"), 5);
    assert_round_trip("animate", &input, &read("anim.glb"), 7);
    assert_round_trip("blend", &input, &read("blend.glb"), 1);
    let frame = read("f/frame-0000.glb");
    assert_round_trip("interpolate --out-dir", &input, &frame, 1);

    // δ = 0 is pose 0, the base: written back in the node's local space it is the
    // input's own POSITION (the node turns and moves the character).
    for p in 0..2 {
        let a = |g: &Glb| {
            g.floats(
                g.json["meshes"][0]["primitives"][p]["attributes"]["POSITION"]
                    .as_u64()
                    .unwrap() as usize,
            )
        };
        let (want, got) = (a(&input), a(&frame));
        let diff = want
            .iter()
            .zip(&got)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        assert!(
            diff < 1e-5,
            "primitive {p}: δ = 0 differs from the input by {diff}"
        );
    }
    let files: Vec<PathBuf> = ["interp.glb", "anim.glb", "blend.glb", "f/frame-0000.glb"]
        .iter()
        .map(|n| PathBuf::from(p(n)))
        .collect();
    common::validate_glb("the_cli_writes_the_asset_back_whole", &files);
    let mut with_input = vec![PathBuf::from(src)];
    with_input.extend(files);
    assert_renders_textured("the_cli_writes_the_asset_back_whole", &with_input);
}

/// Each file renders in three.js with the checker texture: both of its colours show, as
/// they do for the input (the first file).
fn assert_renders_textured(test: &str, files: &[PathBuf]) {
    let shots = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/round-trip");
    let Some(results) = common::render_glb(test, files, &shots) else {
        return;
    };
    notice!(
        "{test}: rendered {} files into {}",
        files.len(),
        shots.display()
    );
    for r in &results {
        let share = |k: &str| r[k].as_f64().unwrap();
        assert!(
            share("red") > 0.002 && share("blue") > 0.002,
            "the texture's colours do not show: {r}"
        );
        assert_eq!(r["meshes"], results[0]["meshes"], "every node renders: {r}");
    }
}

#[test]
fn the_service_writes_the_asset_back_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::start(&tmp.path().join("data"), &[]);
    let c = client();
    let bytes = fixture();
    let input = parse_glb(&bytes);
    let id = upload(&c, &s, &[("textured.glb".to_string(), bytes)]);
    wait_ready(&c, &s, &id, Duration::from_secs(180));
    let frame = get_bytes(
        &c,
        &s,
        &format!("/v1/sessions/{id}/frames?from=0&to=2&deltas=0.5&format=glb"),
    );
    let post = |path: &str, body: Value| {
        let r = c
            .post(s.url(&format!("/v1/sessions/{id}/{path}")))
            .json(&body)
            .send()
            .unwrap();
        assert_eq!(r.status(), 200);
        r.bytes().unwrap().to_vec()
    };
    let anim = post("animation", json!({"keys": [0, 1, 2], "frames": 6}));
    let blend = post(
        "blend",
        json!({"weights": [0.2, 0.3, 0.5], "format": "glb"}),
    );
    let r = c
        .post(s.url("/v1/jobs"))
        .json(&json!({"session": id, "requests": [
            {"type": "frames", "from": 0, "to": 1, "deltas": [0.25], "format": "glb"},
            {"type": "animation", "keys": [2, 0], "frames": 4}
        ]}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 202, "{}", r.text().unwrap());
    let job = json(r)["id"].as_str().unwrap().to_string();
    let t = std::time::Instant::now();
    while json(c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap())["status"] != "done" {
        assert!(t.elapsed() < Duration::from_secs(120), "job not done");
        std::thread::sleep(Duration::from_millis(50));
    }
    let files = untar(&get_bytes(&c, &s, &format!("/v1/jobs/{job}/result")));
    let outputs = [
        ("/frames?format=glb", frame, 1),
        ("/animation", anim, 6),
        ("/blend glb", blend, 1),
        ("job frames", files["000-frames.glb"].clone(), 1),
        ("job animation", files["001-animation.glb"].clone(), 4),
    ];
    let mut paths = Vec::new();
    for (k, (what, bytes, frames)) in outputs.iter().enumerate() {
        assert_round_trip(what, &input, &parse_glb(bytes), *frames);
        paths.push(write(tmp.path(), &format!("out-{k}.glb"), bytes));
    }
    common::validate_glb("the_service_writes_the_asset_back_whole", &paths);
    assert_renders_textured("the_service_writes_the_asset_back_whole", &paths);
}

#[test]
fn obj_frames_keep_uvs_faces_and_materials() {
    let dir = tempfile::tempdir().unwrap();
    // A quad strip of 3 quads with UVs, per-corner normals, a material library and
    // two groups: two poses, the second bent.
    let obj = |bend: f64| {
        let mut s = String::from("# strip\nmtllib strip.mtl\no strip\n");
        for i in 0..4 {
            let x = i as f64;
            let z = if i >= 2 { bend * (x - 1.0) } else { 0.0 };
            s += &format!("v {x} 0 {z}\nv {x} 1 {z}\n");
        }
        for i in 0..4 {
            s += &format!("vt {} 0\nvt {} 1\n", i as f64 / 3.0, i as f64 / 3.0);
        }
        s += "vn 0 0 1\ng left\nusemtl red\ns 1\n";
        s += "f 1/1/1 3/3/1 4/4/1 2/2/1\ng right\nusemtl blue\nf 3/3/1 5/5/1 6/6/1 4/4/1\nf -4/-4/1 -2/-2/1 -1/-1/1 -3/-3/1\n";
        s
    };
    let a = write(dir.path(), "strip-0.obj", obj(0.0).as_bytes());
    let b = write(dir.path(), "strip-1.obj", obj(0.6).as_bytes());
    let out = dir.path().join("f");
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    let interpolate = |deltas: &str, dir: &Path, format: &str| {
        let dir = dir.to_str().unwrap();
        shapeshift(&[
            "interpolate",
            a,
            b,
            "--from",
            "0",
            "--to",
            "1",
            "--deltas",
            deltas,
            "--out-dir",
            dir,
            "--format",
            format,
        ])
    };
    interpolate("0,0.5", &out, "obj");
    let text = std::fs::read_to_string(out.join("frame-0000.obj")).unwrap();
    let statements = |t: &str, keep: &[&str]| -> Vec<String> {
        t.lines()
            .filter(|l| keep.iter().any(|k| l.starts_with(k)))
            .map(str::to_string)
            .collect()
    };
    let src = obj(0.0);
    assert_eq!(
        statements(&text, &["vt ", "mtllib ", "usemtl ", "g ", "o ", "s "]),
        statements(&src, &["vt ", "mtllib ", "usemtl ", "g ", "o ", "s "]),
        "vt, materials and groups are kept in order"
    );
    let faces: Vec<&str> = text.lines().filter(|l| l.starts_with("f ")).collect();
    assert_eq!(
        faces,
        [
            "f 1/1/1 3/3/3 4/4/4 2/2/2",
            "f 3/3/3 5/5/5 6/6/6 4/4/4",
            "f 5/-4/5 7/-2/7 8/-1/8 6/-3/6"
        ],
        "the face layout with a normal per vertex"
    );
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 8);
    assert_eq!(text.lines().filter(|l| l.starts_with("vn ")).count(), 8);
    // δ = 0 is pose 0.
    assert!(max_diff(&obj_positions(&text), &obj_positions(&src)) < 1e-5);

    // A glb from the OBJ carries TEXCOORD_0 (v flipped to glTF's downward axis).
    let glb_dir = dir.path().join("g");
    interpolate("0", &glb_dir, "glb");
    let g = parse_glb(&std::fs::read(glb_dir.join("frame-0000.glb")).unwrap());
    let prim = &g.json["meshes"][0]["primitives"][0];
    let uv = g.floats(prim["attributes"]["TEXCOORD_0"].as_u64().unwrap() as usize);
    let pos = g.floats(prim["attributes"]["POSITION"].as_u64().unwrap() as usize);
    assert_eq!(uv.len() / 2, pos.len() / 3);
    for (p, t) in pos.chunks_exact(3).zip(uv.chunks_exact(2)) {
        assert!(
            (t[0] - p[0] / 3.0).abs() < 1e-6 && (t[1] - (1.0 - p[1])).abs() < 1e-6,
            "uv {t:?} at {p:?}"
        );
    }
    common::validate_glb(
        "obj_frames_keep_uvs_faces_and_materials",
        &[glb_dir.join("frame-0000.glb")],
    );
}

#[test]
fn a_skinned_input_comes_back_with_the_frames_in_place_of_its_skin() {
    let dir = tempfile::tempdir().unwrap();
    let (c, keys) = common::biped(32, &[5, 6]);
    let bytes = c.skinned_glb(&keys, &[0.0, 1.0, 2.0]);
    let input = parse_glb(&bytes);
    let src = write(dir.path(), "rig.glb", &bytes);
    let out = dir.path().join("out.glb");
    shapeshift(&[
        "interpolate",
        src.to_str().unwrap(),
        "--anim-times",
        "0,1,2",
        "--from",
        "0",
        "--to",
        "2",
        "--frames",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let o = parse_glb(&std::fs::read(&out).unwrap()).json;
    let i = &input.json;
    assert_eq!(
        o["nodes"].as_array().unwrap().len(),
        i["nodes"].as_array().unwrap().len(),
        "every joint node stays"
    );
    assert!(
        o["nodes"][0].get("skin").is_none(),
        "the mesh's node is no longer skinned"
    );
    let attrs = o["meshes"][0]["primitives"][0]["attributes"]
        .as_object()
        .unwrap();
    assert!(
        attrs
            .keys()
            .all(|k| !k.starts_with("JOINTS_") && !k.starts_with("WEIGHTS_")),
        "{attrs:?}"
    );
    let names: Vec<&str> = o["animations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["frames"],
        "the input's joint animation is replaced by the frames"
    );
    assert_eq!(
        o["meshes"][0]["primitives"][0]["targets"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    common::validate_glb("a_skinned_input_comes_back", &[out]);
}
