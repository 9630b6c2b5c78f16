//! The character as a textured glTF asset, for round-trip tests: what a real pipeline
//! hands over (UVs, tangents, a material with an embedded PNG texture, a second mesh, a
//! camera, names and extras), with the poses as morph targets.

use serde_json::{json, Map};

use super::character::{Character, JointPose};
use super::png::png_rgb;
use crate::math::{Point, Rotation, Vector};
use crate::mesh::export::{tangents, vertex_normals, GlbBuilder, ARRAY_BUFFER};

/// The texture's two colours (a checker), for checking a render shows the texture.
pub const CHECKER: [[u8; 3]; 2] = [[220, 40, 40], [40, 70, 220]];

/// Where the character's node puts it: turned 30° about +Y and moved, so a writer
/// that ignores the node's transform is caught.
pub const NODE_TRANSLATION: [f64; 3] = [0.5, 0.0, -0.25];
pub const NODE_TURN_DEGREES: f64 = 30.0;

/// A glb of `c`: node 0 "character" (mesh 0 in two primitives split by part, with
/// TEXCOORD_0, TANGENT and the poses after the first as morph targets, positions in the
/// node's local space), node 1 "ground" (mesh 1, a quad with its own material), node 2
/// a camera. `poses[0]` is the base.
pub fn textured_glb(c: &Character, poses: &[JointPose]) -> Vec<u8> {
    let turn = Rotation::from_axis_angle(&Vector::y_axis(), NODE_TURN_DEGREES.to_radians());
    let posed: Vec<Vec<Point>> = poses.iter().map(|p| c.pose(p)).collect();
    let normals = vertex_normals(&posed[0], &c.triangles);
    let (lo, hi) = bounds(&posed[0]);
    let half = (c.part_count() as u32).div_ceil(2);
    let mut b = GlbBuilder::default();
    let mut prims = Vec::new();
    for side in 0..2 {
        let tris: Vec<[u32; 3]> = c
            .triangles
            .iter()
            .zip(&c.labels)
            .filter(|(_, &l)| (l >= half) == (side == 1))
            .map(|(t, _)| *t)
            .collect();
        prims.push(primitive(&mut b, &posed, &normals, &tris, (lo, hi)));
    }
    let ground = [
        [-1.0, 0.0, -1.0],
        [1.0, 0.0, -1.0],
        [1.0, 0.0, 1.0],
        [-1.0, 0.0, 1.0],
    ]
    .map(|p: [f32; 3]| [p[0] * 2.0, lo.y as f32 - 0.05, p[2] * 2.0]);
    let g_pos = b.f32s(&ground.concat(), "VEC3", Some(ARRAY_BUFFER), true);
    let g_nrm = b.f32s(
        &[0.0, 1.0, 0.0].repeat(4),
        "VEC3",
        Some(ARRAY_BUFFER),
        false,
    );
    let g_idx = b.indices(&[0, 2, 1, 0, 3, 2]);
    let png = png_rgb(64, 64, |x, y| CHECKER[((x / 8 + y / 8) % 2) as usize]);
    let image_view = b.raw_view(&png);

    let q = turn.quaternion();
    let targets = poses.len().saturating_sub(1);
    let mut root = Map::new();
    root.insert(
        "asset".into(),
        json!({"version": "2.0", "copyright": "shapeshift test fixture"}),
    );
    root.insert("scene".into(), json!(0));
    root.insert(
        "scenes".into(),
        json!([{"name": "stage", "nodes": [0, 1, 2]}]),
    );
    root.insert("nodes".into(), json!([
        {"name": "character", "mesh": 0, "translation": NODE_TRANSLATION, "rotation": [q.i, q.j, q.k, q.w], "extras": {"role": "actor"}},
        {"name": "ground", "mesh": 1},
        {"name": "camera", "camera": 0, "translation": [0.0, 0.5, 4.0]},
    ]));
    root.insert("cameras".into(), json!([{"name": "front", "type": "perspective", "perspective": {"yfov": 0.7, "znear": 0.01, "zfar": 100.0}}]));
    root.insert("meshes".into(), json!([
        {"name": "character", "primitives": prims, "weights": vec![0.0; targets],
         "extras": {"targetNames": (1..poses.len()).map(|k| format!("pose {k}")).collect::<Vec<_>>()}},
        {"name": "ground", "primitives": [{"attributes": {"POSITION": g_pos, "NORMAL": g_nrm}, "indices": g_idx, "material": 1}]},
    ]));
    root.insert("materials".into(), json!([
        {"name": "checker", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0, "roughnessFactor": 0.9}},
        {"name": "floor", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.6, 0.55, 1.0], "metallicFactor": 0.0}},
    ]));
    root.insert(
        "textures".into(),
        json!([{"name": "checker", "source": 0, "sampler": 0}]),
    );
    root.insert(
        "samplers".into(),
        json!([{"magFilter": 9728, "minFilter": 9728, "wrapS": 33071, "wrapT": 33071}]),
    );
    root.insert(
        "images".into(),
        json!([{"name": "checker", "bufferView": image_view, "mimeType": "image/png"}]),
    );
    b.finish(root)
}

/// One primitive over `tris` (vertices renumbered in order of first use): positions,
/// normals, planar front-view UVs within `bounds`, tangents, and a target per later pose.
fn primitive(
    b: &mut GlbBuilder,
    posed: &[Vec<Point>],
    normals: &[Vector],
    tris: &[[u32; 3]],
    (lo, hi): (Vector, Vector),
) -> serde_json::Value {
    let mut local = std::collections::HashMap::new();
    let mut order = Vec::new();
    let indices: Vec<u32> = tris
        .iter()
        .flatten()
        .map(|&v| {
            *local.entry(v).or_insert_with(|| {
                order.push(v as usize);
                order.len() as u32 - 1
            })
        })
        .collect();
    let of = |f: &[Point]| -> Vec<Point> { order.iter().map(|&v| f[v]).collect() };
    let base = of(&posed[0]);
    let n: Vec<Vector> = order.iter().map(|&v| normals[v]).collect();
    let size = (hi - lo).map(|c| c.max(1e-9));
    let uv: Vec<[f32; 2]> = base
        .iter()
        .map(|p| {
            [
                ((p.x - lo.x) / size.x) as f32,
                (1.0 - (p.y - lo.y) / size.y) as f32,
            ]
        })
        .collect();
    let local_tris: Vec<[u32; 3]> = indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    let tan = tangents(&base, &n, &uv, &local_tris, 0);
    let flat = |v: &[Vector]| -> Vec<f32> {
        v.iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect()
    };
    let coords = |v: &[Point]| -> Vec<Vector> { v.iter().map(|p| p.coords).collect() };
    let pos = b.f32s(&flat(&coords(&base)), "VEC3", Some(ARRAY_BUFFER), true);
    let nrm = b.f32s(&flat(&n), "VEC3", Some(ARRAY_BUFFER), false);
    let tex = b.f32s(&uv.concat(), "VEC2", Some(ARRAY_BUFFER), false);
    let tng = b.f32s(&tan.concat(), "VEC4", Some(ARRAY_BUFFER), false);
    let idx = b.indices(&indices);
    let targets: Vec<serde_json::Value> = posed[1..]
        .iter()
        .map(|f| {
            let d: Vec<Vector> = of(f).iter().zip(&base).map(|(p, q)| p - q).collect();
            json!({"POSITION": b.f32s(&flat(&d), "VEC3", Some(ARRAY_BUFFER), true)})
        })
        .collect();
    json!({"attributes": {"POSITION": pos, "NORMAL": nrm, "TEXCOORD_0": tex, "TANGENT": tng},
           "indices": idx, "material": 0, "targets": targets, "extras": {"part": "character"}})
}

fn bounds(p: &[Point]) -> (Vector, Vector) {
    p.iter().fold(
        (
            Vector::repeat(f64::INFINITY),
            Vector::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), q| (lo.inf(&q.coords), hi.sup(&q.coords)),
    )
}
