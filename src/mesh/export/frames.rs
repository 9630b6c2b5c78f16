//! Frames as glb: one frame, a frame sequence as a morph-target animation, and a
//! per-triangle colouring (the component view). Always in the uploaded layout.

use serde_json::{json, Map, Value};

use super::glb_writer::{GlbBuilder, ARRAY_BUFFER};
use super::normals::vertex_normals;
use crate::math::{Point, Vector};
use crate::mesh::UploadLayout;

fn flat(v: impl Iterator<Item = [f64; 3]>) -> Vec<f32> {
    v.flat_map(|p| p.map(|c| c as f32)).collect()
}

fn points(p: &[Point]) -> Vec<f32> {
    flat(p.iter().map(|p| [p.x, p.y, p.z]))
}

fn vectors(v: &[Vector]) -> Vec<f32> {
    flat(v.iter().map(|p| [p.x, p.y, p.z]))
}

fn default_material() -> Value {
    json!([{"name": "shapeshift", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8}, "doubleSided": true}])
}

fn scene_of_one_node(root: &mut Map<String, Value>, node: Value) {
    root.insert("scene".into(), json!(0));
    root.insert("scenes".into(), json!([{"nodes": [0]}]));
    root.insert("nodes".into(), json!([node]));
}

fn all_indices(layout: &UploadLayout) -> Vec<u32> {
    layout.triangles.iter().flatten().copied().collect()
}

/// One frame (positions in uploaded layout) as a glb.
pub fn glb_frame(layout: &UploadLayout, positions: &[Point]) -> Vec<u8> {
    glb_animation(layout, std::slice::from_ref(&positions.to_vec()), 1.0)
}

/// A frame sequence as one glb: base = first frame, one morph target per later frame,
/// an animation on the weights playing the frames at `fps` (linear between frames).
pub fn glb_animation(layout: &UploadLayout, frames: &[Vec<Point>], fps: f64) -> Vec<u8> {
    let mut b = GlbBuilder::default();
    let base = &frames[0];
    let base_normals = vertex_normals(base, &layout.triangles);
    let pos = b.f32s(&points(base), "VEC3", Some(ARRAY_BUFFER), true);
    let nrm = b.f32s(&vectors(&base_normals), "VEC3", Some(ARRAY_BUFFER), false);
    let idx = b.indices(&all_indices(layout));
    let mut targets = Vec::new();
    for f in &frames[1..] {
        let n = vertex_normals(f, &layout.triangles);
        let dp: Vec<Vector> = f.iter().zip(base).map(|(p, q)| p - q).collect();
        let dn: Vec<Vector> = n.iter().zip(&base_normals).map(|(p, q)| p - q).collect();
        let tp = b.f32s(&vectors(&dp), "VEC3", Some(ARRAY_BUFFER), true);
        let tn = b.f32s(&vectors(&dn), "VEC3", Some(ARRAY_BUFFER), false);
        targets.push(json!({"POSITION": tp, "NORMAL": tn}));
    }
    let t = targets.len();
    let mut prim = json!({"attributes": {"POSITION": pos, "NORMAL": nrm}, "indices": idx, "material": 0, "mode": 4});
    let mut mesh = json!({"name": "shapeshift", "primitives": []});
    let mut root = Map::new();
    if t > 0 {
        prim["targets"] = Value::Array(targets);
        mesh["weights"] = json!(vec![0.0; t]);
        mesh["extras"] =
            json!({"targetNames": (1..=t).map(|k| format!("frame {k}")).collect::<Vec<_>>()});
        let animation = b.frames_animation(frames.len(), fps, &[0]);
        root.insert("animations".into(), json!([animation]));
    }
    mesh["primitives"] = json!([prim]);
    root.insert("meshes".into(), json!([mesh]));
    root.insert("materials".into(), default_material());
    scene_of_one_node(&mut root, json!({"name": "shapeshift", "mesh": 0}));
    b.finish(root)
}

/// A colour for label `l`: golden-angle hues, so neighbouring labels differ.
pub fn label_color(l: u32) -> [f32; 3] {
    let h = (l as f64 * 0.618_033_988_75).fract() * 6.0;
    let (s, v) = (0.65, 0.95);
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [(r + m) as f32, (g + m) as f32, (b + m) as f32]
}

/// Per-triangle colours (the component view): `labels[t]` for each uploaded triangle,
/// `None` drawn grey.
pub fn glb_labels(layout: &UploadLayout, positions: &[Point], labels: &[Option<u32>]) -> Vec<u8> {
    let colors: Vec<[f32; 3]> = (0..layout.triangles.len())
        .map(|t| {
            labels
                .get(t)
                .copied()
                .flatten()
                .map_or([0.5, 0.5, 0.5], label_color)
        })
        .collect();
    glb_triangle_colors(layout, positions, &colors, "components")
}

/// One colour per uploaded triangle (COLOR_0), as a mesh named `name`. Corners are
/// unshared so each triangle has its own colour.
pub fn glb_triangle_colors(
    layout: &UploadLayout,
    positions: &[Point],
    triangle_colors: &[[f32; 3]],
    name: &str,
) -> Vec<u8> {
    let mut corners = Vec::with_capacity(layout.triangles.len() * 3);
    let mut colors = Vec::with_capacity(layout.triangles.len() * 9);
    let mut normals = Vec::with_capacity(layout.triangles.len() * 3);
    for (tri, color) in layout.triangles.iter().zip(triangle_colors) {
        let [a, b, c] = tri.map(|v| positions[v as usize]);
        let n = (b - a).cross(&(c - a));
        let n = if n.norm() > 0.0 {
            n.normalize()
        } else {
            Vector::z()
        };
        for p in [a, b, c] {
            corners.push(p);
            normals.push(n);
            colors.extend_from_slice(color);
        }
    }
    let mut b = GlbBuilder::default();
    let pos = b.f32s(&points(&corners), "VEC3", Some(ARRAY_BUFFER), true);
    let nrm = b.f32s(&vectors(&normals), "VEC3", Some(ARRAY_BUFFER), false);
    let col = b.f32s(&colors, "VEC3", Some(ARRAY_BUFFER), false);
    let idx = b.indices(&(0..corners.len() as u32).collect::<Vec<_>>());
    let mut root = Map::new();
    root.insert(
        "meshes".into(),
        json!([{"name": name, "primitives": [{"attributes": {"POSITION": pos, "NORMAL": nrm, "COLOR_0": col}, "indices": idx, "material": 0, "mode": 4}]}]),
    );
    root.insert(
        "materials".into(),
        json!([{"name": name, "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.9}, "doubleSided": true}]),
    );
    scene_of_one_node(&mut root, json!({"name": name, "mesh": 0}));
    b.finish(root)
}

/// One frame as OBJ text (uploaded layout, 1-based faces, normals recomputed).
pub fn obj_frame(layout: &UploadLayout, positions: &[Point]) -> Vec<u8> {
    use std::fmt::Write;
    let normals = vertex_normals(positions, &layout.triangles);
    let mut s = String::with_capacity(positions.len() * 64 + layout.triangles.len() * 32);
    s.push_str("# written by shapeshift\n");
    for p in positions {
        let _ = writeln!(s, "v {} {} {}", p.x as f32, p.y as f32, p.z as f32);
    }
    for n in &normals {
        let _ = writeln!(s, "vn {} {} {}", n.x as f32, n.y as f32, n.z as f32);
    }
    for t in &layout.triangles {
        let [a, b, c] = t.map(|v| v + 1);
        let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
    }
    s.into_bytes()
}
