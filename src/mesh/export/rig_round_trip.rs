//! The rig written back into a glTF asset: the deformed mesh at the reference pose with
//! JOINTS_0/WEIGHTS_0 and the key poses' correctives as morph targets, one joint node
//! per component (appended, scene roots for the hierarchy's roots), a skin on the
//! instancing nodes and the animation "rig" (joints and corrective weights).

use serde_json::{json, Map, Value};

use super::glb_writer::{GlbBuilder, ARRAY_BUFFER};
use super::round_trip::{
    base_attributes, open_asset, prim_frames, set_mesh, target_attributes, unskin_instances,
    PrimFrame,
};
use super::skinned::{corrective_weights, four_influences, joint_animation, joint_nodes};
use super::Rig;
use crate::math::Matrix4;
use crate::mesh::asset::GltfAsset;
use crate::mesh::{Asset, PoseSet};

pub(crate) fn gltf_rig(g: &GltfAsset, asset: &Asset, set: &PoseSet, rig: &Rig) -> Vec<u8> {
    let (mut root, mut b) = open_asset(g);
    let triangles = &set.layout().triangles;
    let base = prim_frames(g, asset, triangles, rig.rest);
    let (joints, weights) = four_influences(rig.influences);
    let attributes: Vec<Value> = base
        .iter()
        .zip(&g.prims)
        .map(|(p, prim)| {
            let mut a = base_attributes(&mut b, p);
            let r = prim.start..prim.start + prim.count;
            a["JOINTS_0"] = json!(b.u16x4(&joints[4 * r.start..4 * r.end]));
            a["WEIGHTS_0"] = json!(b.f32s(
                &weights[4 * r.start..4 * r.end],
                "VEC4",
                Some(ARRAY_BUFFER),
                false
            ));
            a
        })
        .collect();
    let targets = corrective_targets(&mut b, g, asset, triangles, rig, &base);
    set_mesh(
        &mut root,
        g,
        attributes,
        targets,
        rig.correctives.names.clone(),
    );
    let mut animations = unskin_instances(&mut root, g);

    let nodes = root
        .entry("nodes")
        .or_insert_with(|| json!([]))
        .as_array_mut()
        .expect("nodes is an array");
    let first = nodes.len();
    let node_of = |j: usize| first + j;
    nodes.extend(joint_nodes(rig.joints, node_of));
    let roots: Vec<usize> = (0..rig.joints.len())
        .filter(|&j| rig.joints[j].parent.is_none())
        .map(node_of)
        .collect();
    add_to_scene(&mut root, &roots);

    let a_ibm = inverse_binds(&mut b, g, rig);
    let skins = root
        .entry("skins")
        .or_insert_with(|| json!([]))
        .as_array_mut()
        .expect("skins is an array");
    skins.push(json!({"name": "shapeshift", "joints": (0..rig.joints.len()).map(node_of).collect::<Vec<_>>(), "inverseBindMatrices": a_ibm, "skeleton": roots.first().copied().unwrap_or(first)}));
    let skin_index = skins.len() - 1;
    for &n in &g.instances {
        if let Some(node) = root
            .get_mut("nodes")
            .and_then(|v| v.get_mut(n))
            .and_then(Value::as_object_mut)
        {
            node.insert("skin".into(), json!(skin_index));
        }
    }
    let (mut samplers, mut channels) = joint_animation(&mut b, rig.joints, rig.keys, node_of);
    corrective_weights(
        &mut b,
        rig.correctives,
        &g.instances,
        &mut samplers,
        &mut channels,
    );
    animations.push(json!({"name": "rig", "samplers": samplers, "channels": channels}));
    root.insert("animations".into(), Value::Array(animations));
    b.finish(root)
}

/// The inverse bind matrices' accessor. Joint j's rest world matrix is a translation to
/// its centre; the mesh's positions are in its node's space, placed in the world by
/// that node (DESIGN: poses are read placed), so the inverse bind matrix takes mesh
/// space to the joint's.
fn inverse_binds(b: &mut GlbBuilder, g: &GltfAsset, rig: &Rig) -> usize {
    let world = g.to_local.try_inverse().unwrap_or_else(Matrix4::identity);
    let ibm: Vec<f32> = rig
        .joints
        .iter()
        .flat_map(|j| {
            let m = Matrix4::new_translation(&-j.rest_center.coords) * world;
            m.as_slice().iter().map(|&x| x as f32).collect::<Vec<_>>()
        })
        .collect();
    b.f32s(&ibm, "MAT4", None, false)
}

/// Per primitive, the correctives as morph targets, in the mesh's local space like
/// the frames' (`base`: the primitives at rest).
fn corrective_targets(
    b: &mut GlbBuilder,
    g: &GltfAsset,
    asset: &Asset,
    triangles: &[[u32; 3]],
    rig: &Rig,
    base: &[PrimFrame],
) -> Vec<Vec<Value>> {
    let mut targets: Vec<Vec<Value>> = vec![Vec::new(); base.len()];
    for shape in &rig.correctives.shapes {
        for (i, (p, q)) in prim_frames(g, asset, triangles, shape)
            .iter()
            .zip(base)
            .enumerate()
        {
            targets[i].push(target_attributes(b, p, q));
        }
    }
    targets
}

/// The joints' roots join the default scene (or a new one).
fn add_to_scene(root: &mut Map<String, Value>, roots: &[usize]) {
    let empty = root
        .get("scenes")
        .and_then(Value::as_array)
        .is_none_or(Vec::is_empty);
    if empty {
        root.insert("scenes".into(), json!([{"nodes": []}]));
        root.insert("scene".into(), json!(0));
    }
    let scene = root.get("scene").and_then(Value::as_u64).unwrap_or(0) as usize;
    let Some(Value::Object(s)) = root.get_mut("scenes").and_then(|s| s.get_mut(scene)) else {
        return;
    };
    let list = s
        .entry("nodes")
        .or_insert_with(|| json!([]))
        .as_array_mut()
        .expect("scene nodes is an array");
    list.extend(roots.iter().map(|&r| json!(r)));
}
