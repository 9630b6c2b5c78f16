//! The rig beside Dem Bones: `cargo run --release --example rig_bench -- OUT_DIR [DATA]`.
//!
//! For the shared cat (10 poses; DATA defaults to ../shared/data) and the synthetic
//! biped: extracts the pose configuration, fits the rig (`Skin::fit`), samples it at the
//! key poses and prints one JSON line each — joints, the time to fit the rig (extraction
//! apart, and with it), and the reconstruction RMSE of the input poses, with the
//! correctives and of the skin alone (as Dem Bones', linear blend skinning only). It also writes
//! OUT_DIR/NAME.f32 (u32 poses, u32 vertices, poses × vertices × 3 f32 welded with the
//! reference first, then u32 triangles and triangles × 3 u32) for `examples/dem_bones_bench.py`, which runs Dem Bones on the same
//! poses with the same joint count.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use shapeshift::interp::{Interpolator, Skin};
use shapeshift::math::Point;
use shapeshift::mesh::export::Output;
use shapeshift::mesh::import::{import_files, import_files_with_asset, ImportOptions};
use shapeshift::mesh::{Asset, PoseSet};
use shapeshift::mms::{extract, ExtractParams};
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(args.first().map_or("target/rig-bench", String::as_str));
    let data = args
        .get(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    std::fs::create_dir_all(&out).expect("create the output folder");

    let c = Character::new(CharacterKind::Biped, &CharacterParams::default());
    let range = PoseRange::default();
    let poses: Vec<JointPose> = std::iter::once(JointPose::rest(c.part_count()))
        .chain((1..10).map(|s| c.random_pose(s, &range)))
        .collect();
    let set = c.pose_set(&poses).expect("the biped's poses");
    bench("biped", &set, None, &out);

    let cat = data.join("cat-poses");
    if cat.is_dir() {
        let mut files = vec![cat.join("cat-reference.obj")];
        files.extend((1..=9).map(|i| cat.join(format!("cat-{i:02}.obj"))));
        let (set, asset) =
            import_files_with_asset(&files, &ImportOptions::default()).expect("the cat's poses");
        bench("cat", &set, Some(&asset), &out);
    } else {
        eprintln!("NOTICE: {} not found: the cat is skipped", cat.display());
    }
}

fn bench(name: &str, set: &PoseSet, asset: Option<&Asset>, out: &Path) {
    let t = Instant::now();
    let cfg = extract(set, &ExtractParams::default(), &|_, _| {}).expect("extraction");
    let extract_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let interp = Interpolator::new(set, &cfg).expect("interpolator");
    let keys: Vec<usize> = (0..set.pose_count()).collect();
    let skin = Skin::fit(&interp, set, &cfg, &shapeshift::interp::Cancel::never()).expect("skin");
    let rk = skin
        .animation(&interp, set, &keys, (keys.len() - 1) as f64)
        .expect("keys");
    let glb = Output::new(set, asset).glb_rig(&skin.welded(&rk));
    let rig_s = t.elapsed().as_secs_f64();
    let rmse = replay_rmse(set, &out.join(format!("{name}-rig.glb")), &glb, keys.len());
    // The skin alone (no correctives): linear blend skinning as Dem Bones makes it.
    let bare = shapeshift::interp::RigAnimation {
        keys: rk.keys.clone(),
        correctives: Default::default(),
    };
    let skin_glb = Output::new(set, asset).glb_rig(&skin.welded(&bare));
    let skin_rmse = replay_rmse(
        set,
        &out.join(format!("{name}-skin.glb")),
        &skin_glb,
        keys.len(),
    );
    let diag = diagonal(set.pose(set.reference()));
    println!(
        "{}",
        serde_json::json!({
            "data": name, "poses": set.pose_count(), "vertices": set.topology().vertex_count(),
            "joints": cfg.components, "extract_s": extract_s, "rig_s": rig_s,
            "total_s": extract_s + rig_s, "rmse": rmse, "rmse_over_diagonal": rmse / diag,
            "skin_only_rmse": skin_rmse, "skin_only_rmse_over_diagonal": skin_rmse / diag,
            "correctives": rk.correctives.shapes.len(),
        })
    );
    let mut f = std::fs::File::create(out.join(format!("{name}.f32"))).expect("poses file");
    let v = set.topology().vertex_count();
    f.write_all(&(set.pose_count() as u32).to_le_bytes())
        .unwrap();
    f.write_all(&(v as u32).to_le_bytes()).unwrap();
    let order = std::iter::once(set.reference())
        .chain((0..set.pose_count()).filter(|&p| p != set.reference()));
    for p in order {
        for q in set.pose(p) {
            for c in [q.x, q.y, q.z] {
                f.write_all(&(c as f32).to_le_bytes()).unwrap();
            }
        }
    }
    let tris = set.topology().triangles();
    f.write_all(&(tris.len() as u32).to_le_bytes()).unwrap();
    for t in tris {
        for v in t {
            f.write_all(&v.to_le_bytes()).unwrap();
        }
    }
}

/// RMSE of the input poses against `glb` (written to `file`) read back at the key times.
fn replay_rmse(set: &PoseSet, file: &Path, glb: &[u8], keys: usize) -> f64 {
    std::fs::write(file, glb).expect("write the rig");
    let back = import_files(
        &[file],
        &ImportOptions {
            anim_times: Some((0..keys).map(|k| k as f64).collect()),
            ..Default::default()
        },
    )
    .expect("read the rig back");
    // The rig read back welds as the inputs do (copies of a vertex share influences).
    let mut sq = 0.0;
    let mut n = 0usize;
    for p in 0..set.pose_count() {
        for (a, b) in back.pose(p).iter().zip(set.pose(p)) {
            sq += (a - b).norm_squared();
            n += 1;
        }
    }
    (sq / n as f64).sqrt()
}

fn diagonal(p: &[Point]) -> f64 {
    shapeshift::math::Aabb::of(p).map_or(0.0, |b| b.diagonal())
}
