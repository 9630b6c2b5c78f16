//! A skinned glb with a joint animation: the rig of a pose configuration (`shapeshift
//! rig`, without an input asset) and the synthetic characters' rigs.

use serde_json::{json, Map, Value};

use super::glb_writer::{GlbBuilder, ARRAY_BUFFER};
use super::normals::vertex_normals;
use crate::math::{Point, Rotation, Vector};

/// One joint of the rig. At rest every joint is unrotated, so its rest world matrix
/// is a translation to `rest_center`.
#[derive(Clone, Debug)]
pub struct RigJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub rest_center: Point,
}

/// A key of the animation: the time and each joint's local motion, a rotation about
/// its centre and a residual translation (x ↦ q(x − J) + J + t in the parent's frame).
#[derive(Clone, Debug)]
pub struct RigKey {
    pub time: f64,
    pub local_rotations: Vec<Rotation>,
    pub residuals: Vec<Vector>,
}

/// Corrective morph targets of a rig, applied before skinning, and their weights over
/// time (LINEAR keys).
#[derive(Clone, Debug, Default)]
pub struct Correctives {
    pub names: Vec<String>,
    /// Per target, the rest positions plus its displacement.
    pub shapes: Vec<Vec<Point>>,
    pub times: Vec<f64>,
    /// Per time, a weight per target.
    pub weights: Vec<Vec<f32>>,
}

/// A rigged mesh: rest positions, triangles, up to four (joint, weight) influences
/// per vertex (weights summing to 1), joints (parents before children), keys and
/// correctives (in the mesh's vertex order).
pub struct Rig<'a> {
    pub rest: &'a [Point],
    pub correctives: &'a Correctives,
    pub triangles: &'a [[u32; 3]],
    pub influences: &'a [Vec<(u32, f64)>],
    pub joints: &'a [RigJoint],
    pub keys: &'a [RigKey],
}

/// Writes the rig as a glb: node 0 the skinned mesh, nodes 1.. the joints, one
/// animation "pose" with LINEAR rotation channels per joint and translation of roots.
pub fn glb_skinned(rig: &Rig) -> Vec<u8> {
    let mut b = GlbBuilder::default();
    let pos: Vec<f32> = rig
        .rest
        .iter()
        .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let nrm: Vec<f32> = vertex_normals(rig.rest, rig.triangles)
        .iter()
        .flat_map(|n| [n.x as f32, n.y as f32, n.z as f32])
        .collect();
    let (joints, weights) = four_influences(rig.influences);
    let a_pos = b.f32s(&pos, "VEC3", Some(ARRAY_BUFFER), true);
    let a_nrm = b.f32s(&nrm, "VEC3", Some(ARRAY_BUFFER), false);
    let a_j = b.u16x4(&joints);
    let a_w = b.f32s(&weights, "VEC4", Some(ARRAY_BUFFER), false);
    let idx = b.indices(&rig.triangles.iter().flatten().copied().collect::<Vec<_>>());
    let targets = corrective_targets(&mut b, rig, &nrm);

    let ibm: Vec<f32> = rig
        .joints
        .iter()
        .flat_map(|j| {
            let m = crate::math::Matrix4::new_translation(&-j.rest_center.coords);
            m.as_slice().iter().map(|&x| x as f32).collect::<Vec<_>>() // column-major
        })
        .collect();
    let a_ibm = b.f32s(&ibm, "MAT4", None, false);

    let mut nodes = vec![json!({"name": "mesh", "mesh": 0, "skin": 0})];
    nodes.extend(joint_nodes(rig.joints, node_of));
    let roots: Vec<usize> = (0..rig.joints.len())
        .filter(|&j| rig.joints[j].parent.is_none())
        .collect();
    let (mut samplers, mut channels) = joint_animation(&mut b, rig.joints, rig.keys, node_of);
    corrective_weights(&mut b, rig.correctives, &[0], &mut samplers, &mut channels);

    let mut scene_nodes = vec![0];
    scene_nodes.extend(roots.iter().map(|&r| node_of(r)));
    let mut root = Map::new();
    root.insert("scene".into(), json!(0));
    root.insert("scenes".into(), json!([{"nodes": scene_nodes}]));
    root.insert("nodes".into(), Value::Array(nodes));
    let mut prim = json!({"attributes": {"POSITION": a_pos, "NORMAL": a_nrm, "JOINTS_0": a_j, "WEIGHTS_0": a_w}, "indices": idx, "mode": 4});
    let mut mesh = json!({"name": "character"});
    if !targets.is_empty() {
        mesh["weights"] = json!(vec![0.0; targets.len()]);
        mesh["extras"] = json!({"targetNames": rig.correctives.names});
        prim["targets"] = Value::Array(targets);
    }
    mesh["primitives"] = json!([prim]);
    root.insert("meshes".into(), json!([mesh]));
    root.insert(
        "skins".into(),
        json!([{"joints": (0..rig.joints.len()).map(node_of).collect::<Vec<_>>(), "inverseBindMatrices": a_ibm, "skeleton": node_of(roots[0])}]),
    );
    root.insert(
        "animations".into(),
        json!([{"name": "pose", "samplers": samplers, "channels": channels}]),
    );
    b.finish(root)
}

/// The correctives as morph targets: POSITION and NORMAL deltas from the rest
/// positions and their normals `nrm` (flattened).
fn corrective_targets(b: &mut GlbBuilder, rig: &Rig, nrm: &[f32]) -> Vec<Value> {
    rig.correctives
        .shapes
        .iter()
        .map(|shape| {
            let dp: Vec<f32> = shape
                .iter()
                .zip(rig.rest)
                .flat_map(|(a, r)| {
                    let d = a - r;
                    [d.x as f32, d.y as f32, d.z as f32]
                })
                .collect();
            let dn: Vec<f32> = vertex_normals(shape, rig.triangles)
                .iter()
                .zip(nrm.chunks_exact(3))
                .flat_map(|(n, r)| [n.x as f32 - r[0], n.y as f32 - r[1], n.z as f32 - r[2]])
                .collect();
            json!({"POSITION": b.f32s(&dp, "VEC3", Some(ARRAY_BUFFER), true), "NORMAL": b.f32s(&dn, "VEC3", Some(ARRAY_BUFFER), false)})
        })
        .collect()
}

/// A LINEAR "weights" channel on each of `nodes` for the correctives; nothing when
/// there are none.
pub(crate) fn corrective_weights(
    b: &mut GlbBuilder,
    c: &Correctives,
    nodes: &[usize],
    samplers: &mut Vec<Value>,
    channels: &mut Vec<Value>,
) {
    if c.shapes.is_empty() {
        return;
    }
    let times: Vec<f32> = c.times.iter().map(|&t| t as f32).collect();
    let weights: Vec<f32> = c.weights.iter().flatten().copied().collect();
    let input = b.f32s(&times, "SCALAR", None, true);
    let output = b.f32s(&weights, "SCALAR", None, false);
    samplers.push(json!({"input": input, "output": output, "interpolation": "LINEAR"}));
    for &n in nodes {
        channels
            .push(json!({"sampler": samplers.len() - 1, "target": {"node": n, "path": "weights"}}));
    }
}

/// Joint j is node j + 1 (node 0 is the mesh).
fn node_of(j: usize) -> usize {
    j + 1
}

/// Each vertex's four largest influences, normalized (JOINTS_0, WEIGHTS_0).
pub(crate) fn four_influences(influences: &[Vec<(u32, f64)>]) -> (Vec<u16>, Vec<f32>) {
    let mut joints = Vec::with_capacity(influences.len() * 4);
    let mut weights = Vec::with_capacity(influences.len() * 4);
    for inf in influences {
        let mut top: Vec<(u32, f64)> = inf.clone();
        top.sort_by(|a, b| b.1.total_cmp(&a.1));
        top.truncate(4);
        let sum: f64 = top.iter().map(|x| x.1).sum();
        let mut w = [0f32; 4];
        let mut j = [0u16; 4];
        for (k, &(joint, weight)) in top.iter().enumerate() {
            j[k] = joint as u16;
            w[k] = (weight / sum) as f32;
        }
        // Put the f32 rounding on the largest weight so the sum is 1 as the validator checks.
        let rest: f32 = w[1..].iter().sum();
        w[0] = 1.0 - rest;
        joints.extend_from_slice(&j);
        weights.extend_from_slice(&w);
    }
    (joints, weights)
}

/// The joints' nodes (joint j is node `node_of(j)`): rest translation from the parent's
/// joint centre, and children.
pub(crate) fn joint_nodes(joints: &[RigJoint], node_of: impl Fn(usize) -> usize) -> Vec<Value> {
    joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            let local = rest_local(joints, j);
            let children: Vec<usize> = (0..joints.len())
                .filter(|&c| joints[c].parent == Some(j))
                .map(&node_of)
                .collect();
            let mut n = json!({"name": joint.name, "translation": [local.x as f32, local.y as f32, local.z as f32]});
            if !children.is_empty() {
                n["children"] = json!(children);
            }
            n
        })
        .collect()
}

/// Joint j's rest translation in its parent's frame (a root's: from the origin).
fn rest_local(joints: &[RigJoint], j: usize) -> Vector {
    match joints[j].parent {
        Some(p) => joints[j].rest_center - joints[p].rest_center,
        None => joints[j].rest_center.coords,
    }
}

/// The animation's samplers and channels, LINEAR at the keys' times: every joint's
/// rotation (signs chosen so consecutive keys take the short way, as slerp does), and the
/// translation of every joint whose residual is not zero throughout.
pub(crate) fn joint_animation(
    b: &mut GlbBuilder,
    joints: &[RigJoint],
    keys: &[RigKey],
    node_of: impl Fn(usize) -> usize,
) -> (Vec<Value>, Vec<Value>) {
    let times: Vec<f32> = keys.iter().map(|k| k.time as f32).collect();
    let input = b.f32s(&times, "SCALAR", None, true);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for j in 0..joints.len() {
        let mut previous: Option<nalgebra::Quaternion<f64>> = None;
        let q: Vec<f32> = keys
            .iter()
            .flat_map(|k| {
                let mut q = *k.local_rotations[j].quaternion();
                if previous.is_some_and(|p| p.coords.dot(&q.coords) < 0.0) {
                    q = -q;
                }
                previous = Some(q);
                [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
            })
            .collect();
        let out = b.f32s(&q, "VEC4", None, false);
        samplers.push(json!({"input": input, "output": out, "interpolation": "LINEAR"}));
        channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": node_of(j), "path": "rotation"}}));
        if keys.iter().all(|k| k.residuals[j] == Vector::zeros()) {
            continue;
        }
        let rest = rest_local(joints, j);
        let t: Vec<f32> = keys
            .iter()
            .flat_map(|k| {
                let p = rest + k.residuals[j];
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect();
        let out = b.f32s(&t, "VEC3", None, false);
        samplers.push(json!({"input": input, "output": out, "interpolation": "LINEAR"}));
        channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": node_of(j), "path": "translation"}}));
    }
    (samplers, channels)
}
