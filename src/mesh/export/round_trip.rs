//! Frames written back into the input asset (DESIGN "Round trip"): a glTF input comes
//! back whole with the deformed mesh's positions, normals and tangents replaced (one
//! frame) or animated as morph targets (several); an OBJ keeps its statements.

use serde_json::{json, Map, Value};

use super::glb_writer::{GlbBuilder, ARRAY_BUFFER};
use super::normals::group_normals;
use super::tangents::tangents;
use super::{frames, obj_round_trip};
use crate::math::{Point, Vector};
use crate::mesh::asset::{AssetKind, GltfAsset};
use crate::mesh::{Asset, PoseSet};

/// Where frames are written: the pose set's uploaded layout, and the input asset when
/// there is one (a synthetic pose set has none).
#[derive(Clone, Copy)]
pub struct Output<'a> {
    pub set: &'a PoseSet,
    pub asset: Option<&'a Asset>,
}

impl<'a> Output<'a> {
    pub fn new(set: &'a PoseSet, asset: Option<&'a Asset>) -> Output<'a> {
        Output { set, asset }
    }

    /// One frame (positions in the uploaded layout) as a glb.
    pub fn glb_frame(&self, positions: &[Point]) -> Vec<u8> {
        self.glb_animation(std::slice::from_ref(&positions.to_vec()), 1.0)
    }

    /// A frame sequence as a glb whose deformed mesh plays the frames at `fps`.
    pub fn glb_animation(&self, frames: &[Vec<Point>], fps: f64) -> Vec<u8> {
        let layout = self.set.layout();
        match self.asset.map(|a| (a, &a.kind)) {
            Some((a, AssetKind::Gltf(g))) => gltf_frames(g, a, &layout.triangles, frames, fps),
            Some((a, AssetKind::Obj(o))) if !o.corners.is_empty() => {
                obj_round_trip::glb_with_uvs(o, a, frames, fps)
            }
            _ => frames::glb_animation(layout, frames, fps),
        }
    }

    /// The rig (skin and correctives over the welded vertices, keys) as a glb: the
    /// asset with the deformed mesh skinned, or the bare mesh in the uploaded layout.
    pub fn glb_rig(&self, welded: &WeldedRig) -> Vec<u8> {
        let set = self.set;
        let weld = &set.weld_map().welded_of_uploaded;
        let influences: Vec<Vec<(u32, f64)>> = weld
            .iter()
            .map(|&w| welded.influences[w as usize].clone())
            .collect();
        let rest = set.uploaded_positions(set.pose(set.reference()));
        let c = welded.correctives;
        let correctives = super::Correctives {
            names: c.names.clone(),
            shapes: c.shapes.iter().map(|s| set.uploaded_positions(s)).collect(),
            times: c.times.clone(),
            weights: c.weights.clone(),
        };
        let rig = super::Rig {
            rest: &rest,
            correctives: &correctives,
            triangles: &set.layout().triangles,
            influences: &influences,
            joints: welded.joints,
            keys: welded.keys,
        };
        match self.asset.map(|a| (a, &a.kind)) {
            Some((a, AssetKind::Gltf(g))) => super::rig_round_trip::gltf_rig(g, a, set, &rig),
            _ => super::glb_skinned(&rig),
        }
    }

    /// One frame as OBJ text: the input OBJ's statements with new `v` and `vn`, or the
    /// bare layout.
    pub fn obj_frame(&self, positions: &[Point]) -> Vec<u8> {
        match self.asset.map(|a| (a, &a.kind)) {
            Some((a, AssetKind::Obj(o))) => obj_round_trip::obj(o, a, positions),
            _ => frames::obj_frame(self.set.layout(), positions),
        }
    }
}

fn f32s3<'v>(v: impl Iterator<Item = &'v Vector>) -> Vec<f32> {
    v.flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect()
}

/// One frame's attributes of one primitive.
pub(super) struct PrimFrame {
    pub positions: Vec<Point>,
    pub normals: Vec<Vector>,
    pub tangents: Option<Vec<[f32; 4]>>,
}

/// Per primitive, the frame in the mesh's local space with its normals and tangents.
pub(super) fn prim_frames(
    g: &GltfAsset,
    asset: &Asset,
    triangles: &[[u32; 3]],
    frame: &[Point],
) -> Vec<PrimFrame> {
    let local: Vec<Point> = frame
        .iter()
        .map(|p| g.to_local.transform_point(p))
        .collect();
    let normals = group_normals(asset, &local, triangles, |v| asset.groups[v] as usize);
    g.prims
        .iter()
        .map(|p| {
            let range = p.start..p.start + p.count;
            let tangents = p.tangent_uv.as_ref().map(|uv| {
                let tris: Vec<[u32; 3]> = triangles
                    .iter()
                    .filter(|t| range.contains(&(t[0] as usize)))
                    .copied()
                    .collect();
                tangents(
                    &local[range.clone()],
                    &normals[range.clone()],
                    uv,
                    &tris,
                    p.start as u32,
                )
            });
            PrimFrame {
                positions: local[range.clone()].to_vec(),
                normals: normals[range].to_vec(),
                tangents,
            }
        })
        .collect()
}

/// The asset with the mesh's primitives set to frame 0 and, with more frames, one
/// morph target per later frame and an animation "frames" on the mesh's nodes.
fn gltf_frames(
    g: &GltfAsset,
    asset: &Asset,
    triangles: &[[u32; 3]],
    frames: &[Vec<Point>],
    fps: f64,
) -> Vec<u8> {
    let (mut root, mut b) = open_asset(g);

    let base = prim_frames(g, asset, triangles, &frames[0]);
    let attributes: Vec<Value> = base.iter().map(|p| base_attributes(&mut b, p)).collect();
    let mut targets: Vec<Vec<Value>> = vec![Vec::new(); base.len()];
    for f in &frames[1..] {
        for (i, (p, q)) in prim_frames(g, asset, triangles, f)
            .iter()
            .zip(&base)
            .enumerate()
        {
            targets[i].push(target_attributes(&mut b, p, q));
        }
    }
    let later = frames.len() - 1;
    let names = (1..=later).map(|k| format!("frame {k}")).collect();
    set_mesh(&mut root, g, attributes, targets, names);
    let mut animations = unskin_instances(&mut root, g);
    if later > 0 {
        animations.push(b.frames_animation(frames.len(), fps, &g.instances));
    }
    if !animations.is_empty() {
        root.insert("animations".into(), Value::Array(animations));
    }
    b.finish(root)
}

/// The asset's JSON and a builder appending to its buffer.
pub(super) fn open_asset(g: &GltfAsset) -> (Map<String, Value>, GlbBuilder) {
    let mut root = g.root.clone();
    let take = |root: &mut Map<String, Value>, key: &str| match root.remove(key) {
        Some(Value::Array(a)) => a,
        _ => Vec::new(),
    };
    let views = take(&mut root, "bufferViews");
    let accessors = take(&mut root, "accessors");
    let b = GlbBuilder::resume(g.bin.clone(), views, accessors);
    (root, b)
}

/// The instancing nodes without their skin and morph weights; the input's animations
/// that are kept (see [`kept_animations`]).
pub(super) fn unskin_instances(root: &mut Map<String, Value>, g: &GltfAsset) -> Vec<Value> {
    for &n in &g.instances {
        if let Some(node) = root
            .get_mut("nodes")
            .and_then(|v| v.get_mut(n))
            .and_then(Value::as_object_mut)
        {
            node.remove("skin");
            node.remove("weights");
        }
    }
    kept_animations(root, &g.frozen)
}

/// A primitive's frame-0 attributes.
pub(super) fn base_attributes(b: &mut GlbBuilder, p: &PrimFrame) -> Value {
    let pos: Vec<f32> = p
        .positions
        .iter()
        .flat_map(|q| [q.x as f32, q.y as f32, q.z as f32])
        .collect();
    let mut a = json!({
        "POSITION": b.f32s(&pos, "VEC3", Some(ARRAY_BUFFER), true),
        "NORMAL": b.f32s(&f32s3(p.normals.iter()), "VEC3", Some(ARRAY_BUFFER), false),
    });
    if let Some(t) = &p.tangents {
        let flat: Vec<f32> = t.iter().flatten().copied().collect();
        a["TANGENT"] = json!(b.f32s(&flat, "VEC4", Some(ARRAY_BUFFER), false));
    }
    a
}

/// A primitive's morph target: frame `p` less frame 0 `q`.
pub(super) fn target_attributes(b: &mut GlbBuilder, p: &PrimFrame, q: &PrimFrame) -> Value {
    let dp: Vec<Vector> = p
        .positions
        .iter()
        .zip(&q.positions)
        .map(|(a, b)| a - b)
        .collect();
    let dn: Vec<Vector> = p
        .normals
        .iter()
        .zip(&q.normals)
        .map(|(a, b)| a - b)
        .collect();
    let mut t = json!({
        "POSITION": b.f32s(&f32s3(dp.iter()), "VEC3", Some(ARRAY_BUFFER), true),
        "NORMAL": b.f32s(&f32s3(dn.iter()), "VEC3", Some(ARRAY_BUFFER), false),
    });
    if let (Some(a), Some(c)) = (&p.tangents, &q.tangents) {
        let dt: Vec<f32> = a
            .iter()
            .zip(c)
            .flat_map(|(a, c)| [a[0] - c[0], a[1] - c[1], a[2] - c[2]])
            .collect();
        t["TANGENT"] = json!(b.f32s(&dt, "VEC3", Some(ARRAY_BUFFER), false));
    }
    t
}

/// The deformed mesh's primitives get the written attributes (skin attributes and old
/// targets removed) and the new targets, named `names`; its weights follow.
pub(super) fn set_mesh(
    root: &mut Map<String, Value>,
    g: &GltfAsset,
    attributes: Vec<Value>,
    targets: Vec<Vec<Value>>,
    names: Vec<String>,
) {
    let later = names.len();
    let Some(mesh) = root
        .get_mut("meshes")
        .and_then(|m| m.get_mut(g.mesh))
        .and_then(Value::as_object_mut)
    else {
        return;
    };
    if let Some(prims) = mesh.get_mut("primitives").and_then(Value::as_array_mut) {
        for ((prim, written), t) in prims.iter_mut().zip(attributes).zip(targets) {
            let Some(prim) = prim.as_object_mut() else {
                continue;
            };
            if let Some(attrs) = prim.get_mut("attributes").and_then(Value::as_object_mut) {
                attrs.retain(|k, _| {
                    !(k.starts_with("JOINTS_") || k.starts_with("WEIGHTS_") || k == "TANGENT")
                });
                if let Value::Object(w) = written {
                    attrs.extend(w);
                }
            }
            prim.remove("targets");
            if later > 0 {
                prim.insert("targets".into(), Value::Array(t));
            }
        }
    }
    mesh.remove("weights");
    if let Some(Value::Object(extras)) = mesh.get_mut("extras") {
        extras.remove("targetNames");
    }
    if later > 0 {
        mesh.insert("weights".into(), json!(vec![0.0; later]));
        // Extras of another shape are the asset's own: left as they are.
        if let Value::Object(extras) = mesh.entry("extras").or_insert_with(|| json!({})) {
            extras.insert("targetNames".into(), json!(names));
        }
    }
}

/// The input's animations without the channels the frames replace (those on frozen
/// nodes), their samplers renumbered; animations left with no channel are dropped.
fn kept_animations(root: &mut Map<String, Value>, frozen: &[bool]) -> Vec<Value> {
    let Some(Value::Array(animations)) = root.remove("animations") else {
        return Vec::new();
    };
    let mut kept = Vec::new();
    for mut a in animations {
        let Some(obj) = a.as_object_mut() else {
            continue;
        };
        let channels = match obj.remove("channels") {
            Some(Value::Array(c)) => c,
            _ => Vec::new(),
        };
        let samplers = match obj.remove("samplers") {
            Some(Value::Array(s)) => s,
            _ => Vec::new(),
        };
        let channels: Vec<Value> = channels
            .into_iter()
            .filter(|c| {
                let node = c["target"]["node"].as_u64().map(|n| n as usize);
                !node.is_some_and(|n| frozen.get(n).copied().unwrap_or(false))
            })
            .collect();
        if channels.is_empty() {
            continue;
        }
        let mut renumber = std::collections::BTreeMap::new();
        for c in &channels {
            if let Some(s) = c["sampler"].as_u64() {
                let next = renumber.len();
                renumber.entry(s as usize).or_insert(next);
            }
        }
        let mut new_samplers = vec![Value::Null; renumber.len()];
        for (&old, &new) in &renumber {
            new_samplers[new] = samplers.get(old).cloned().unwrap_or(Value::Null);
        }
        let channels: Vec<Value> = channels
            .into_iter()
            .map(|mut c| {
                if let Some(s) = c["sampler"].as_u64() {
                    c["sampler"] = json!(renumber[&(s as usize)]);
                }
                c
            })
            .collect();
        obj.insert("samplers".into(), Value::Array(new_samplers));
        obj.insert("channels".into(), Value::Array(channels));
        kept.push(a);
    }
    kept
}

/// A rig over the welded vertices, as `interp::rig` fits it: the joints, each vertex's
/// influences, the keys and the corrective shapes.
pub struct WeldedRig<'a> {
    pub joints: &'a [super::RigJoint],
    pub influences: &'a [Vec<(u32, f64)>],
    pub keys: &'a [super::RigKey],
    pub correctives: &'a super::Correctives,
}
