//! The rig (`shapeshift rig`, `Output::glb_rig`): a skinned glb with one joint per
//! near-rigid component. Read back by our own skinned importer at the key times it
//! reproduces the input poses; between keys it stays near the product's in-betweens in
//! edge-length distortion; it is far smaller than the same animation as morph targets;
//! it passes the Khronos validator, also written back into a textured asset.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::path::{Path, PathBuf};

use shapeshift::eval::edge_length_distortion;
use shapeshift::interp::{Cancel, InterpMethod, Interpolator, Skin};
use shapeshift::math::Point;
use shapeshift::mesh::export::{write_atomic, Output};
use shapeshift::mesh::import::{import_files, import_files_with_asset, ImportOptions};
use shapeshift::mesh::{Asset, PoseSet};
use shapeshift::mms::{extract, ExtractParams, PoseConfiguration};
use shapeshift::synth::textured_glb;

/// The key poses' correctives make the rig replay them to f32 precision (the issue
/// asks for 1 % of the diagonal; the skin alone gives 0.2–0.9 %).
const KEY_EXACT: f64 = 1e-6;
/// In-betweens of keys 0 and 1 where the rig is compared with the product's.
const DELTAS: [f64; 3] = [0.25, 0.5, 0.75];

/// What a rig of `keys` gives back: RMSE / bbox diagonal of each key pose as sampled by
/// the skinned importer, and the edge distortion between keys 0 and 1 at [`DELTAS`] of
/// the rig and of the mms in-between.
struct RigCheck {
    key_rmse: Vec<f64>,
    rig_edge: Vec<f64>,
    mms_edge: Vec<f64>,
    rig_bytes: usize,
    components: usize,
    file: PathBuf,
}

fn check_rig(
    set: &PoseSet,
    asset: Option<&Asset>,
    cfg: &PoseConfiguration,
    keys: &[usize],
    dir: &Path,
) -> RigCheck {
    let interp = Interpolator::new(set, cfg).unwrap();
    let seconds = (keys.len() - 1) as f64;
    let skin = Skin::fit(&interp, set, cfg, &Cancel::never()).unwrap();
    let anim = skin.animation(&interp, set, keys, seconds).unwrap();
    let glb = Output::new(set, asset).glb_rig(&skin.welded(&anim));
    let file = dir.join("rig.glb");
    write_atomic(&file, &glb).unwrap();
    let mut times: Vec<f64> = (0..keys.len()).map(|k| k as f64).collect();
    times.extend(DELTAS);
    let back = import_files(
        &[&file],
        &ImportOptions {
            anim_times: Some(times),
            ..Default::default()
        },
    )
    .unwrap();
    let diag = diagonal(set.pose(set.reference()));
    let key_rmse = keys
        .iter()
        .enumerate()
        .map(|(k, &p)| rmse(back.pose(k), set.pose(p)) / diag)
        .collect();
    let topo = set.topology();
    let (a, b) = (set.pose(keys[0]), set.pose(keys[1]));
    let mut scratch = interp.scratch();
    let mut mid = Vec::new();
    let (mut rig_edge, mut mms_edge) = (Vec::new(), Vec::new());
    for (i, d) in DELTAS.into_iter().enumerate() {
        rig_edge.push(edge_length_distortion(
            topo,
            a,
            b,
            back.pose(keys.len() + i),
            d,
        ));
        interp
            .frame(
                keys[0],
                keys[1],
                d,
                InterpMethod::Mms,
                &mut scratch,
                &mut mid,
            )
            .unwrap();
        mms_edge.push(edge_length_distortion(topo, a, b, &mid, d));
    }
    RigCheck {
        key_rmse,
        rig_edge,
        mms_edge,
        rig_bytes: glb.len(),
        components: cfg.components,
        file,
    }
}

fn rmse(a: &[Point], b: &[Point]) -> f64 {
    (a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm_squared())
        .sum::<f64>()
        / a.len() as f64)
        .sqrt()
}

fn diagonal(p: &[Point]) -> f64 {
    shapeshift::math::Aabb::of(p).map_or(0.0, |b| b.diagonal())
}

/// Prints the figures and checks the key poses within `key_max` of the diagonal and the
/// in-betweens' edge distortion within twice mms's.
fn report(what: &str, r: &RigCheck, key_max: f64) {
    let worst = r.key_rmse.iter().copied().fold(0.0, f64::max);
    let edges: Vec<String> = DELTAS
        .iter()
        .zip(r.rig_edge.iter().zip(&r.mms_edge))
        .map(|(d, (rig, mms))| {
            format!(
                "δ = {d}: rig {:.3} % vs mms {:.3} %",
                rig * 100.0,
                mms * 100.0
            )
        })
        .collect();
    notice!(
        "{what}: {} components; key poses RMSE/diagonal worst {:.4} % (mean {:.4} %); edge distortion {}; {} bytes",
        r.components,
        worst * 100.0,
        r.key_rmse.iter().sum::<f64>() / r.key_rmse.len() as f64 * 100.0,
        edges.join(", "),
        r.rig_bytes
    );
    assert!(
        worst <= key_max,
        "{what}: a key pose is off by {:.3} % of the diagonal",
        worst * 100.0
    );
    for ((d, rig), mms) in DELTAS.iter().zip(&r.rig_edge).zip(&r.mms_edge) {
        assert!(
            *rig <= 2.0 * mms,
            "{what}: at δ = {d} the rig's in-between distorts edges {:.3} % against mms {:.3} %",
            rig * 100.0,
            mms * 100.0
        );
    }
}

#[test]
fn the_rig_of_a_textured_biped_replays_its_poses_and_keeps_the_asset() {
    let (c, poses) = common::biped(40, &[1, 2]);
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("textured.glb");
    std::fs::write(&src, textured_glb(&c, &poses)).unwrap();
    let (set, asset) = import_files_with_asset(&[&src], &ImportOptions::default()).unwrap();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let r = check_rig(&set, Some(&asset), &cfg, &[0, 1, 2, 0], dir.path());
    report("textured biped", &r, KEY_EXACT);
    // The asset is kept: its second mesh, materials, texture and image are there.
    let bytes = std::fs::read(&r.file).unwrap();
    let n = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let json: serde_json::Value = serde_json::from_slice(&bytes[20..20 + n]).unwrap();
    assert_eq!(json["meshes"].as_array().unwrap().len(), 2);
    assert_eq!(json["images"].as_array().unwrap().len(), 1);
    assert_eq!(
        json["skins"][0]["joints"].as_array().unwrap().len(),
        cfg.components
    );
    assert!(json["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"].is_number());
    common::validate_glb("rig of a textured biped", std::slice::from_ref(&r.file));
}

#[test]
fn the_rig_of_the_cat_and_the_horse_replays_their_poses() {
    let Some(data) = common::data_dir("rig of the cat") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let cat = common::cat_files(&data);
    let (set, asset) = import_files_with_asset(&cat, &ImportOptions::default()).unwrap();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let keys: Vec<usize> = (0..set.pose_count()).collect();
    let r = check_rig(&set, Some(&asset), &cfg, &keys, dir.path());
    report("cat (10 poses)", &r, KEY_EXACT);
    let mut files = vec![r.file.clone()];

    // 240 frames over the ten poses: the rig against the same animation as morph targets.
    let interp = Interpolator::new(&set, &cfg).unwrap();
    let skin = Skin::fit(&interp, &set, &cfg, &Cancel::never()).unwrap();
    let output = Output::new(&set, Some(&asset));
    let anim = skin.animation(&interp, &set, &keys, 239.0 / 24.0).unwrap();
    let rig = output.glb_rig(&skin.welded(&anim));
    let mut scratch = interp.scratch();
    let mut welded = Vec::new();
    let frames: Vec<Vec<Point>> = (0..240)
        .map(|f| {
            interp
                .keyframe(
                    &keys,
                    f as f64 / 239.0,
                    InterpMethod::Mms,
                    &mut scratch,
                    &mut welded,
                )
                .unwrap();
            set.uploaded_positions(&welded)
        })
        .collect();
    let morph = output.glb_animation(&frames, 24.0);
    notice!(
        "cat, 240 frames: rig {} bytes, morph targets {} bytes",
        rig.len(),
        morph.len()
    );
    assert!(
        rig.len() * 10 <= morph.len(),
        "rig {} vs morph {}",
        rig.len(),
        morph.len()
    );

    let horse_dir = dir.path().join("horse");
    std::fs::create_dir_all(&horse_dir).unwrap();
    let horse = data.join("three-horse/Horse.glb");
    let (set, asset) = import_files_with_asset(&[&horse], &ImportOptions::default()).unwrap();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    // The horse's base equals its target 0: keys from target 0 on.
    let keys: Vec<usize> = (1..set.pose_count()).collect();
    let r = check_rig(&set, Some(&asset), &cfg, &keys, &horse_dir);
    report("Horse.glb", &r, KEY_EXACT);
    files.push(r.file.clone());
    common::validate_glb("rig of the cat and the horse", &files);
}

#[test]
fn the_service_answers_a_rig_and_a_job_makes_the_same() {
    use serde_json::json;
    let tmp = tempfile::tempdir().unwrap();
    let s = harness::Server::start(&tmp.path().join("data"), &[]);
    let c = harness::client();
    let (ch, poses) = common::biped(32, &[3, 4]);
    let id = harness::upload(
        &c,
        &s,
        &[("textured.glb".into(), textured_glb(&ch, &poses))],
    );
    harness::wait_ready(&c, &s, &id, std::time::Duration::from_secs(120));
    let rig = harness::get_bytes(
        &c,
        &s,
        &format!("/v1/sessions/{id}/rig?keys=0,1,2,0&frames=48"),
    );
    let (status, code) = {
        let r = c
            .get(s.url(&format!("/v1/sessions/{id}/rig?keys=0,7&frames=48")))
            .send()
            .unwrap();
        let st = r.status().as_u16();
        (st, harness::json(r)["error"]["code"].clone())
    };
    assert_eq!(
        (status, code.as_str()),
        (400, Some("bad_request")),
        "a key past the poses"
    );
    let r = c
        .post(s.url("/v1/jobs"))
        .json(&json!({"session": id, "requests": [{"type": "rig", "keys": [0, 1, 2, 0], "frames": 48}]}))
        .send()
        .unwrap();
    assert_eq!(r.status(), 202, "{}", r.text().unwrap());
    let job = harness::json(r)["id"].as_str().unwrap().to_string();
    let t = std::time::Instant::now();
    loop {
        let v = harness::json(c.get(s.url(&format!("/v1/jobs/{job}"))).send().unwrap());
        if v["status"] == "done" {
            break;
        }
        assert!(v["status"] != "failed", "{v}");
        assert!(t.elapsed().as_secs() < 120, "job not done: {v}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let files = harness::untar(&harness::get_bytes(
        &c,
        &s,
        &format!("/v1/jobs/{job}/result"),
    ));
    assert_eq!(
        files["000-rig.glb"], rig,
        "the job's rig is the route's, byte for byte"
    );
    let path = tmp.path().join("rig.glb");
    std::fs::write(&path, &rig).unwrap();
    // The rig replays its key poses through the skinned importer.
    let back = import_files(
        std::slice::from_ref(&path),
        &ImportOptions {
            anim_times: Some(vec![0.0, 47.0 / 24.0 / 3.0, 2.0 * 47.0 / 24.0 / 3.0]),
            ..Default::default()
        },
    )
    .unwrap();
    let src = tmp.path().join("textured.glb");
    std::fs::write(&src, textured_glb(&ch, &poses)).unwrap();
    let input = import_files(&[&src], &ImportOptions::default()).unwrap();
    let diag = diagonal(input.pose(0));
    for k in 0..3 {
        let e = rmse(back.pose(k), input.pose(k)) / diag;
        assert!(e < 0.01, "key {k}: {:.3} % of the diagonal", e * 100.0);
    }
    common::validate_glb("the_service_answers_a_rig", &[path]);
}
