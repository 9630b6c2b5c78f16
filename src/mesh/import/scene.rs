//! The glTF node hierarchy: local transforms (TRS or matrix) and world matrices.

use crate::math::{Matrix4, Rotation, Vector};

/// A node's local transform as translation, rotation, scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Trs {
    pub translation: Vector,
    pub rotation: Rotation,
    pub scale: Vector,
}

impl Trs {
    pub fn matrix(&self) -> Matrix4 {
        Matrix4::new_translation(&self.translation)
            * self.rotation.to_homogeneous()
            * Matrix4::new_nonuniform_scaling(&self.scale)
    }
}

/// A node's local transform: decomposed (animatable) or a fixed matrix.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Local {
    Trs(Trs),
    Matrix(Matrix4),
}

impl Local {
    pub fn of(node: &gltf::Node) -> Local {
        match node.transform() {
            gltf::scene::Transform::Matrix { matrix } => {
                // glTF matrices are column-major: matrix[column][row].
                Local::Matrix(Matrix4::from_fn(|r, c| matrix[c][r] as f64))
            }
            gltf::scene::Transform::Decomposed {
                translation: t,
                rotation: q,
                scale: s,
            } => Local::Trs(Trs {
                translation: Vector::new(t[0] as f64, t[1] as f64, t[2] as f64),
                // glTF stores [x, y, z, w]; nalgebra's Quaternion::new is (w, i, j, k).
                rotation: Rotation::from_quaternion(nalgebra::Quaternion::new(
                    q[3] as f64,
                    q[0] as f64,
                    q[1] as f64,
                    q[2] as f64,
                )),
                scale: Vector::new(s[0] as f64, s[1] as f64, s[2] as f64),
            }),
        }
    }

    pub fn matrix(&self) -> Matrix4 {
        match self {
            Local::Trs(t) => t.matrix(),
            Local::Matrix(m) => *m,
        }
    }
}

/// World matrix of every node. Roots are nodes no other node lists as a child; a node
/// reached twice (an invalid DAG or cycle) keeps its first world matrix, so a
/// malformed hierarchy cannot loop forever.
pub(crate) fn world_matrices(doc: &gltf::Document, locals: &[Matrix4]) -> Vec<Matrix4> {
    let n = locals.len();
    let mut is_child = vec![false; n];
    for node in doc.nodes() {
        for c in node.children() {
            is_child[c.index()] = true;
        }
    }
    let mut world = vec![Matrix4::identity(); n];
    let mut seen = vec![false; n];
    let mut stack: Vec<(usize, Matrix4)> = (0..n)
        .rev()
        .filter(|&i| !is_child[i])
        .map(|i| (i, Matrix4::identity()))
        .collect();
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    while let Some((i, parent)) = stack.pop() {
        if seen[i] {
            continue;
        }
        seen[i] = true;
        world[i] = parent * locals[i];
        for c in nodes[i].children() {
            stack.push((c.index(), world[i]));
        }
    }
    // Nodes only reachable through a cycle: treat as roots.
    for i in 0..n {
        if !seen[i] {
            world[i] = locals[i];
        }
    }
    world
}
