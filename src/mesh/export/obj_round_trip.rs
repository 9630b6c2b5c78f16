//! Frames written back into an OBJ input: its statements in order with each `v` line's
//! position replaced and a `vn` after it (the frame's normal, shared at UV seams), faces
//! as given with the normal index of their vertex; and a glb with TEXCOORD_0 from `vt`.

use std::fmt::Write;

use serde_json::{json, Map};

use super::glb_writer::{GlbBuilder, ARRAY_BUFFER};
use super::normals::group_normals;
use crate::math::{Point, Vector};
use crate::mesh::asset::{ObjAsset, ObjLine};
use crate::mesh::Asset;

/// One frame as the input OBJ: positions in its `v` order.
pub(crate) fn obj(o: &ObjAsset, asset: &Asset, positions: &[Point]) -> Vec<u8> {
    let triangles = face_triangles(o);
    let normals = group_normals(asset, positions, &triangles, |v| asset.groups[v] as usize);
    let mut s = String::with_capacity(positions.len() * 80 + o.lines.len() * 24);
    let mut v = 0usize;
    for line in &o.lines {
        match line {
            ObjLine::Vertex { extra } => {
                let (p, n) = (positions[v], normals[v]);
                let _ = writeln!(
                    s,
                    "v {} {} {}{extra}\nvn {} {} {}",
                    p.x as f32, p.y as f32, p.z as f32, n.x as f32, n.y as f32, n.z as f32
                );
                v += 1;
            }
            ObjLine::Face { corners } => {
                s.push('f');
                for (vertex, vt) in corners {
                    let i = vertex + 1;
                    let _ = write!(s, " {i}/{}/{i}", vt.as_deref().unwrap_or(""));
                }
                s.push('\n');
            }
            ObjLine::Verbatim(text) => {
                s.push_str(text);
                s.push('\n');
            }
        }
    }
    s.into_bytes()
}

/// The faces fanned into triangles over `v` indices (as the importer does).
fn face_triangles(o: &ObjAsset) -> Vec<[u32; 3]> {
    let mut out = Vec::new();
    for line in &o.lines {
        if let ObjLine::Face { corners } = line {
            for k in 1..corners.len().saturating_sub(1) {
                out.push([corners[0].0, corners[k].0, corners[k + 1].0]);
            }
        }
    }
    out
}

/// Frames as a glb with one vertex per distinct (vertex, vt) corner and TEXCOORD_0
/// (glTF's v runs down, OBJ's up); more than one frame plays as morph targets.
pub(crate) fn glb_with_uvs(
    o: &ObjAsset,
    asset: &Asset,
    frames: &[Vec<Point>],
    fps: f64,
) -> Vec<u8> {
    let corner_positions =
        |f: &[Point]| -> Vec<Point> { o.corners.iter().map(|&(v, _)| f[v as usize]).collect() };
    let normals_of = |p: &[Point]| {
        group_normals(asset, p, &o.corner_triangles, |c| {
            asset.groups[o.corners[c].0 as usize] as usize
        })
    };
    let flat = |v: &[Vector]| -> Vec<f32> {
        v.iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect()
    };
    let mut b = GlbBuilder::default();
    let base = corner_positions(&frames[0]);
    let base_n = normals_of(&base);
    let coords: Vec<Vector> = base.iter().map(|p| p.coords).collect();
    let uv: Vec<f32> = o
        .corners
        .iter()
        .flat_map(|&(_, t)| {
            let [u, v] = t
                .and_then(|t| o.uvs.get(t as usize).copied())
                .unwrap_or([0.0; 2]);
            [u, 1.0 - v]
        })
        .collect();
    let pos = b.f32s(&flat(&coords), "VEC3", Some(ARRAY_BUFFER), true);
    let nrm = b.f32s(&flat(&base_n), "VEC3", Some(ARRAY_BUFFER), false);
    let tex = b.f32s(&uv, "VEC2", Some(ARRAY_BUFFER), false);
    let idx = b.indices(
        &o.corner_triangles
            .iter()
            .flatten()
            .copied()
            .collect::<Vec<_>>(),
    );
    let mut targets = Vec::new();
    for f in &frames[1..] {
        let p = corner_positions(f);
        let n = normals_of(&p);
        let dp: Vec<Vector> = p.iter().zip(&base).map(|(a, b)| a - b).collect();
        let dn: Vec<Vector> = n.iter().zip(&base_n).map(|(a, b)| a - b).collect();
        let tp = b.f32s(&flat(&dp), "VEC3", Some(ARRAY_BUFFER), true);
        let tn = b.f32s(&flat(&dn), "VEC3", Some(ARRAY_BUFFER), false);
        targets.push(json!({"POSITION": tp, "NORMAL": tn}));
    }
    let mut prim = json!({"attributes": {"POSITION": pos, "NORMAL": nrm, "TEXCOORD_0": tex}, "indices": idx, "material": 0, "mode": 4});
    let mut mesh = json!({"name": "shapeshift"});
    let mut root = Map::new();
    let later = targets.len();
    if later > 0 {
        prim["targets"] = json!(targets);
        mesh["weights"] = json!(vec![0.0; later]);
        mesh["extras"] =
            json!({"targetNames": (1..=later).map(|k| format!("frame {k}")).collect::<Vec<_>>()});
        let animation = b.frames_animation(frames.len(), fps, &[0]);
        root.insert("animations".into(), json!([animation]));
    }
    mesh["primitives"] = json!([prim]);
    root.insert("meshes".into(), json!([mesh]));
    root.insert("materials".into(), json!([{"name": "shapeshift", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8}, "doubleSided": true}]));
    root.insert("scene".into(), json!(0));
    root.insert("scenes".into(), json!([{"nodes": [0]}]));
    root.insert("nodes".into(), json!([{"name": "shapeshift", "mesh": 0}]));
    b.finish(root)
}
