//! The pose transformation of §5.1: each near-rigid component's motion relative to its
//! parent, as a rotation about their joint centre and a residual translation, so that
//! interpolating the local motions and composing them down the hierarchy swings a limb
//! on an arc about its joint.

use crate::geom::{slerp, RigidTransform};
use crate::math::{Point, Rotation, Vector};
use crate::mms::PoseConfiguration;

use super::detail::blend_rotations;

/// A rigid motion about a joint centre J: x ↦ q(x − J) + J + t.
#[derive(Clone, Copy, Debug)]
pub(super) struct JointMotion {
    pub rotation: Rotation,
    pub residual: Vector,
}

/// The part hierarchy and every pose's local motions.
pub(super) struct Hierarchy {
    /// Components parents-first.
    order: Vec<usize>,
    parents: Vec<Option<u32>>,
    joints: Vec<Point>,
    /// local[pose][component]: motion relative to the parent after the parent's.
    local: Vec<Vec<JointMotion>>,
}

impl Hierarchy {
    /// The hierarchy of `config`, with `global[pose][component]` its components' motions
    /// from the reference pose.
    pub fn new(config: &PoseConfiguration, global: &[Vec<RigidTransform>]) -> Hierarchy {
        let joints: Vec<Point> = (0..config.components)
            .map(|c| config.joint_centre(c))
            .collect();
        let local = global
            .iter()
            .map(|g| local_motions(g, &config.parents, &joints))
            .collect();
        Hierarchy {
            order: parents_first(&config.parents),
            parents: config.parents.clone(),
            joints,
            local,
        }
    }

    /// The global rigid motion of every component at δ between poses `i` and `j`:
    /// the local rotations slerped, the residuals lerped, composed down the tree.
    pub fn between(&self, i: usize, j: usize, delta: f64) -> Vec<RigidTransform> {
        self.compose(|c| {
            let (a, b) = (&self.local[i][c], &self.local[j][c]);
            (
                slerp(&a.rotation, &b.rotation, delta),
                a.residual.lerp(&b.residual, delta),
            )
        })
    }

    /// The global motions of the blend `weights` (pose, normalized weight): local
    /// rotations through the exponential map around pose `base`'s, residuals linearly.
    pub fn blended(&self, weights: &[(usize, f64)], base: usize) -> Vec<RigidTransform> {
        self.compose(|c| {
            let q = blend_rotations(
                &self.local[base][c].rotation,
                weights
                    .iter()
                    .map(|&(p, x)| (&self.local[p][c].rotation, x)),
            );
            let t = weights
                .iter()
                .map(|&(p, x)| self.local[p][c].residual * x)
                .sum();
            (q, t)
        })
    }

    /// Composes per-component local motions (rotation q about the joint centre J and
    /// residual t: x ↦ q(x − J) + J + t) down the tree into global motions.
    fn compose(&self, local: impl Fn(usize) -> (Rotation, Vector)) -> Vec<RigidTransform> {
        let mut out = vec![RigidTransform::identity(); self.joints.len()];
        for &c in &self.order {
            let (q, t) = local(c);
            let jc = self.joints[c].coords;
            let l = RigidTransform {
                rotation: q,
                translation: jc - q * jc + t,
            };
            out[c] = match self.parents[c] {
                Some(p) => {
                    let m = out[p as usize];
                    RigidTransform {
                        rotation: m.rotation * l.rotation,
                        translation: m.rotation * l.translation + m.translation,
                    }
                }
                None => l,
            };
        }
        out
    }

    pub fn pose_count(&self) -> usize {
        self.local.len()
    }

    /// Pose `p`'s motion of every component relative to its parent.
    pub fn local_motions_of(&self, p: usize) -> &[JointMotion] {
        &self.local[p]
    }

    /// Each component's joint centre in the reference pose.
    pub fn joints(&self) -> &[Point] {
        &self.joints
    }

    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.local
            .iter()
            .map(|l| l.capacity() * size_of::<JointMotion>())
            .sum::<usize>()
            + std::mem::size_of_val(&self.local[..])
            + self.order.capacity() * size_of::<usize>()
            + self.parents.capacity() * size_of::<Option<u32>>()
            + self.joints.capacity() * size_of::<Point>()
    }
}

/// Components ordered parents before children. A cycle (a hand-edited configuration)
/// leaves its members to be treated as roots.
fn parents_first(parents: &[Option<u32>]) -> Vec<usize> {
    let k = parents.len();
    let mut order = Vec::with_capacity(k);
    let mut placed = vec![false; k];
    while order.len() < k {
        let before = order.len();
        for c in 0..k {
            if !placed[c] && parents[c].is_none_or(|p| placed[p as usize]) {
                placed[c] = true;
                order.push(c);
            }
        }
        if order.len() == before {
            for (c, done) in placed.iter_mut().enumerate() {
                if !*done {
                    *done = true;
                    order.push(c);
                }
            }
        }
    }
    order
}

/// One pose's motions relative to the parents, about the joint centres.
fn local_motions(
    global: &[RigidTransform],
    parents: &[Option<u32>],
    joints: &[Point],
) -> Vec<JointMotion> {
    (0..global.len())
        .map(|c| {
            let (r, t) = match parents[c] {
                Some(p) => {
                    let parent = &global[p as usize];
                    let rp_inv = parent.rotation.inverse();
                    (
                        rp_inv * global[c].rotation,
                        rp_inv * (global[c].translation - parent.translation),
                    )
                }
                None => (global[c].rotation, global[c].translation),
            };
            let j = joints[c];
            JointMotion {
                rotation: r,
                residual: (r * j + t) - j,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// A two-part arm: component 0 (root) still, component 1 turning about the joint
    /// at (1, 0, 0) by `angle[pose]` around z.
    fn arm(angles: &[f64]) -> Hierarchy {
        let joint = Point::new(1.0, 0.0, 0.0);
        let global: Vec<Vec<RigidTransform>> = angles
            .iter()
            .map(|&a| {
                let q = Rotation::from_axis_angle(&Vector::z_axis(), a);
                vec![
                    RigidTransform::identity(),
                    RigidTransform {
                        rotation: q,
                        translation: joint.coords - q * joint.coords,
                    },
                ]
            })
            .collect();
        let local = global
            .iter()
            .map(|g| local_motions(g, &[None, Some(0)], &[Point::origin(), joint]))
            .collect();
        Hierarchy {
            order: vec![0, 1],
            parents: vec![None, Some(0)],
            joints: vec![Point::origin(), joint],
            local,
        }
    }

    #[test]
    fn parents_come_first_and_a_cycle_does_not_hang() {
        assert_eq!(parents_first(&[Some(2), None, Some(1)]), vec![1, 2, 0]);
        let order = parents_first(&[Some(1), Some(0), None]);
        assert_eq!(order[0], 2);
        assert_eq!(order.len(), 3);
    }

    #[test]
    fn the_end_poses_are_reproduced() {
        let h = arm(&[0.0, FRAC_PI_2]);
        let tip = Point::new(2.0, 0.0, 0.0);
        let at0 = h.between(0, 1, 0.0)[1].apply(&tip);
        let at1 = h.between(0, 1, 1.0)[1].apply(&tip);
        assert!((at0 - tip).norm() < 1e-12);
        assert!((at1 - Point::new(1.0, 1.0, 0.0)).norm() < 1e-12, "{at1}");
    }

    #[test]
    fn a_limb_swings_on_an_arc_about_its_joint() {
        // Vertex blending would put the tip at (1.5, 0.5): 0.707 from the joint.
        let h = arm(&[0.0, FRAC_PI_2]);
        let (joint, tip) = (Point::new(1.0, 0.0, 0.0), Point::new(2.0, 0.0, 0.0));
        for k in 0..=10 {
            let m = h.between(0, 1, k as f64 / 10.0);
            let p = m[1].apply(&tip);
            assert!(((p - joint).norm() - 1.0).abs() < 1e-9, "δ {k}/10: {p}");
            assert!((m[1].apply(&joint) - joint).norm() < 1e-12);
        }
        let half = h.between(0, 1, 0.5)[1].apply(&tip);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((half - Point::new(1.0 + s, s, 0.0)).norm() < 1e-9, "{half}");
    }

    #[test]
    fn a_blend_of_one_pose_is_that_pose_and_two_halves_are_the_midpoint() {
        let h = arm(&[0.0, FRAC_PI_2]);
        let tip = Point::new(2.0, 0.0, 0.0);
        let one = h.blended(&[(1, 1.0)], 1)[1].apply(&tip);
        assert!((one - Point::new(1.0, 1.0, 0.0)).norm() < 1e-12);
        let mid = h.blended(&[(0, 0.5), (1, 0.5)], 0)[1].apply(&tip);
        let between = h.between(0, 1, 0.5)[1].apply(&tip);
        assert!((mid - between).norm() < 1e-9, "{mid} vs {between}");
    }
}
