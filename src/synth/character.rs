//! A synthetic articulated character: surface, known part per triangle, smooth skin
//! weights near the joints, and posing by joint rotations (linear-blend skinning).

use super::rng::SplitMix64;
use super::skeleton::{CharacterKind, Part, Skeleton};
use super::surface::polygonize;
use crate::math::{Matrix4, Point, Rotation, Vector};
use crate::mesh::export::{glb_skinned, Correctives, Rig, RigJoint, RigKey};
use crate::mesh::{NamedMesh, PoseSet, PoseSetError, TriMesh};

/// [`CharacterParams::soft`] of a smooth-skinned character (`demo --skin smooth`, the
/// scale benchmark): each part still follows its neighbour across the nearest joint by
/// up to 3 %, fading along the part — a few degrees over a limb at the poses' bends,
/// inside the mean-shift radius, yet far above the bins' tolerance between
/// neighbouring triangles even at a million triangles.
pub const SMOOTH_SKIN: f64 = 0.03;

/// Knobs of [`Character::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CharacterParams {
    /// Grid cells along the longest side of the bounding box (more → more triangles;
    /// the triangle count grows with its square).
    pub resolution: usize,
    /// Width of the skin-weight blend near a joint, as a multiple of the part radius:
    /// a vertex whose distance to another part is within this of its nearest part's
    /// is blended between them (0 gives exactly piecewise-rigid parts). See
    /// `skin_weights` for the profile.
    pub blend: f64,
    /// Rounds of tangential relaxation after polygonization.
    pub relax: usize,
    /// Smooth skinning everywhere: beyond the joint blend, a vertex still follows the
    /// part across its nearest joint with a weight up to this, fading with distance
    /// from that joint and rippling over the surface (0: rigid interiors). A scanned or
    /// sculpted character's skin moves like this; with it no two triangles share a
    /// rotation sequence, so a scale test cannot collapse a part into one point.
    pub soft: f64,
}

impl Default for CharacterParams {
    fn default() -> Self {
        CharacterParams {
            resolution: 56,
            blend: 0.3,
            relax: 4,
            soft: 0.0,
        }
    }
}

/// A pose of the skeleton: each part's local rotation about its joint centre
/// (applied after its parent's motion), and a translation of the root.
#[derive(Clone, Debug, PartialEq)]
pub struct JointPose {
    pub local: Vec<Rotation>,
    pub root_offset: Vector,
}

impl JointPose {
    pub fn rest(parts: usize) -> JointPose {
        JointPose {
            local: vec![Rotation::identity(); parts],
            root_offset: Vector::zeros(),
        }
    }

    /// Ground-truth in-between: slerp of every local rotation, lerp of the root offset.
    pub fn interpolate(a: &JointPose, b: &JointPose, t: f64) -> JointPose {
        JointPose {
            local: a
                .local
                .iter()
                .zip(&b.local)
                .map(|(qa, qb)| {
                    qa.try_slerp(qb, t, 1e-12)
                        .unwrap_or(if t < 0.5 { *qa } else { *qb })
                })
                .collect(),
            root_offset: a.root_offset.lerp(&b.root_offset, t),
        }
    }
}

/// Knobs of [`Character::random_pose`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseRange {
    /// Largest bend of a non-root joint, radians.
    pub max_bend: f64,
    /// Largest turn of the root, radians.
    pub max_root_turn: f64,
    /// Largest root translation, as a fraction of the bounding-box diagonal.
    pub max_root_shift: f64,
}

impl Default for PoseRange {
    fn default() -> Self {
        PoseRange {
            max_bend: 80f64.to_radians(),
            max_root_turn: 30f64.to_radians(),
            max_root_shift: 0.1,
        }
    }
}

/// The character: rest surface, part labels, skin weights.
#[derive(Clone, Debug)]
pub struct Character {
    pub kind: CharacterKind,
    pub skeleton: Skeleton,
    /// Rest-pose positions (welded, watertight).
    pub rest: Vec<Point>,
    pub triangles: Vec<[u32; 3]>,
    /// Known part of each triangle: the part with the largest skin weight over its
    /// corners (the part that dominates its motion).
    pub labels: Vec<u32>,
    /// Per vertex, up to four (part, weight) influences summing to 1.
    pub influences: Vec<Vec<(u32, f64)>>,
}

impl Character {
    /// `demo`'s biped at grid `resolution`, smooth-skinned: the character of
    /// `bench --synthetic` and `demo --skin smooth`.
    pub fn smooth_biped(resolution: usize) -> Character {
        Character::new(
            CharacterKind::Biped,
            &CharacterParams {
                resolution,
                soft: SMOOTH_SKIN,
                ..CharacterParams::default()
            },
        )
    }

    pub fn new(kind: CharacterKind, params: &CharacterParams) -> Character {
        let skeleton = Skeleton::new(kind);
        let (lo, hi) = skeleton.parts.iter().fold(
            (
                Vector::repeat(f64::INFINITY),
                Vector::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| {
                let r = Vector::repeat(p.radius);
                (
                    lo.inf(&(p.a.coords - r)).inf(&(p.b.coords - r)),
                    hi.sup(&(p.a.coords + r)).sup(&(p.b.coords + r)),
                )
            },
        );
        let cell = (hi - lo).max() / params.resolution.max(4) as f64;
        let (rest, triangles) = polygonize(&skeleton, cell, params.relax);
        let influences: Vec<Vec<(u32, f64)>> = rest
            .iter()
            .map(|p| skin_weights(&skeleton, p, params.blend, params.soft))
            .collect();
        // The known part of a triangle is the one that dominates its motion: the largest
        // summed skin weight of its corners (ties to the lower part index).
        let labels = triangles
            .iter()
            .map(|t| {
                let mut w = vec![0.0; skeleton.parts.len()];
                for &v in t {
                    for &(j, x) in &influences[v as usize] {
                        w[j as usize] += x;
                    }
                }
                (0..w.len()).fold(0, |best, j| if w[j] > w[best] { j } else { best }) as u32
            })
            .collect();
        Character {
            kind,
            skeleton,
            rest,
            triangles,
            labels,
            influences,
        }
    }

    pub fn part_count(&self) -> usize {
        self.skeleton.parts.len()
    }

    /// World transform of every part for `pose` (parents before children).
    pub fn part_transforms(&self, pose: &JointPose) -> Vec<Matrix4> {
        let parts = &self.skeleton.parts;
        let mut world: Vec<Matrix4> = Vec::with_capacity(parts.len());
        for (i, part) in parts.iter().enumerate() {
            let c = part.joint.coords;
            let about_joint = Matrix4::new_translation(&c)
                * pose.local[i].to_homogeneous()
                * Matrix4::new_translation(&-c);
            world.push(match part.parent {
                Some(p) => world[p] * about_joint,
                None => Matrix4::new_translation(&pose.root_offset) * about_joint,
            });
        }
        world
    }

    /// Positions of the character in `pose` (linear-blend skinning).
    pub fn pose(&self, pose: &JointPose) -> Vec<Point> {
        let t = self.part_transforms(pose);
        self.rest
            .iter()
            .zip(&self.influences)
            .map(|(p, inf)| {
                let mut acc = Vector::zeros();
                for &(j, w) in inf {
                    acc += t[j as usize].transform_point(p).coords * w;
                }
                Point::from(acc)
            })
            .collect()
    }

    /// A random pose: each joint bends up to `range.max_bend` about an axis across its
    /// bone; the root turns and shifts. Seeded, so the same seed gives the same pose.
    pub fn random_pose(&self, seed: u64, range: &PoseRange) -> JointPose {
        let mut rng = SplitMix64::new(seed);
        let diag = (self.bbox_hi() - self.bbox_lo()).norm();
        let local = self
            .skeleton
            .parts
            .iter()
            .map(|part| {
                if part.parent.is_none() {
                    let axis = random_unit(&mut rng);
                    Rotation::from_axis_angle(
                        &nalgebra::Unit::new_normalize(axis),
                        rng.range(-1.0, 1.0) * range.max_root_turn,
                    )
                } else {
                    let along = part.axis();
                    let r = random_unit(&mut rng);
                    let across = r - along * r.dot(&along);
                    let axis = if across.norm() > 1e-6 {
                        across
                    } else {
                        along.cross(&Vector::y()) + Vector::z() * 1e-3
                    };
                    Rotation::from_axis_angle(
                        &nalgebra::Unit::new_normalize(axis),
                        rng.range(0.3, 1.0) * range.max_bend,
                    )
                }
            })
            .collect();
        let root_offset = random_unit(&mut rng) * rng.unit() * range.max_root_shift * diag;
        JointPose { local, root_offset }
    }

    /// `shapeshift demo`'s poses: the rest pose, then `random_pose(1)`, `random_pose(2)`,
    /// … up to `count` poses in all.
    pub fn demo_keys(&self, count: usize, range: &PoseRange) -> Vec<JointPose> {
        let mut keys = vec![JointPose::rest(self.part_count())];
        keys.extend((1..count as u64).map(|s| self.random_pose(s, range)));
        keys
    }

    /// The character in `poses` as a [`PoseSet`] (names "pose 0", …; reference 0).
    pub fn pose_set(&self, poses: &[JointPose]) -> Result<PoseSet, PoseSetError> {
        let meshes = poses
            .iter()
            .enumerate()
            .map(|(i, p)| NamedMesh {
                name: format!("{:?} pose {i}", self.kind),
                mesh: TriMesh {
                    positions: self.pose(p),
                    triangles: self.triangles.clone(),
                },
            })
            .collect();
        PoseSet::new(meshes, 0)
    }

    /// The character as a skinned glb whose animation plays `keys` at `times`.
    pub fn skinned_glb(&self, keys: &[JointPose], times: &[f64]) -> Vec<u8> {
        let joints: Vec<RigJoint> = self
            .skeleton
            .parts
            .iter()
            .map(|p| RigJoint {
                name: p.name.clone(),
                parent: p.parent,
                rest_center: p.joint,
            })
            .collect();
        let rig_keys: Vec<RigKey> = keys
            .iter()
            .zip(times)
            .map(|(k, &time)| RigKey {
                time,
                local_rotations: k.local.clone(),
                residuals: self
                    .skeleton
                    .parts
                    .iter()
                    .map(|p| match p.parent {
                        None => k.root_offset,
                        Some(_) => Vector::zeros(),
                    })
                    .collect(),
            })
            .collect();
        glb_skinned(&Rig {
            rest: &self.rest,
            correctives: &Correctives::default(),
            triangles: &self.triangles,
            influences: &self.influences,
            joints: &joints,
            keys: &rig_keys,
        })
    }

    fn bbox_lo(&self) -> Vector {
        self.rest
            .iter()
            .fold(Vector::repeat(f64::INFINITY), |a, p| a.inf(&p.coords))
    }
    fn bbox_hi(&self) -> Vector {
        self.rest
            .iter()
            .fold(Vector::repeat(f64::NEG_INFINITY), |a, p| a.sup(&p.coords))
    }
}

fn random_unit(rng: &mut SplitMix64) -> Vector {
    loop {
        let v = Vector::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

fn nearest_part(sk: &Skeleton, p: &Point) -> u32 {
    let mut best = (0u32, f64::INFINITY);
    for (i, part) in sk.parts.iter().enumerate() {
        let d = part.distance(p);
        if d < best.1 {
            best = (i as u32, d);
        }
    }
    best.0
}

/// Skin weights of a rest position, blended across the joint plane.
///
/// With m the nearest part, the joint nearest to `p` among m's own joint and its
/// children's (child c, parent q, centre J, child axis a) blends c and q by the signed
/// axial coordinate s = (p − J)·a (a from J toward the child's middle): the child's weight rises from 0 at s = −W to 1 at
/// s = W along a logistic curve, W = `blend` × c's radius. Away from the joint (|p − J|
/// beyond 1.5 r_c + W, fading over another W) the vertex stays rigid on m.
///
/// The blend variable is linear through the joint on purpose: a capsule-distance blend
/// grows quadratically there (√(s² + r²) − r), so its weights have zero slope at the
/// joint, and the half-way rotation becomes a plateau — a fake part in every joint.
///
/// With `soft` > 0 the other part of that joint keeps at least
/// `soft` × e^(−|p − J| / ℓ) × (1 + ¼ sin(…)) everywhere (ℓ the part's length plus
/// radius, the ripple a fixed smooth field over the rest surface), so weights vary
/// smoothly over every part instead of going flat.
fn skin_weights(sk: &Skeleton, p: &Point, blend: f64, soft: f64) -> Vec<(u32, f64)> {
    let m = nearest_part(sk, p) as usize;
    let parts = &sk.parts;
    // Joints touching m: (child, parent).
    let mut joints: Vec<(usize, usize)> = Vec::new();
    if let Some(q) = parts[m].parent {
        joints.push((m, q));
    }
    joints.extend(sk.children(m).map(|c| (c, m)));
    let nearest = joints
        .into_iter()
        .map(|(c, q)| (c, q, (p - parts[c].joint).norm()))
        .min_by(|a, b| a.2.total_cmp(&b.2));
    let Some((c, q, dist)) = nearest else {
        return vec![(m as u32, 1.0)];
    };
    let w = joint_blend(parts, m, c, p, dist, blend);
    let w = soft_floor(parts, m, c, p, dist, soft, w);
    let mut out: Vec<(u32, f64)> = [(c as u32, w), (q as u32, 1.0 - w)]
        .into_iter()
        .filter(|x| x.1 > 0.0)
        .collect();
    out.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    out
}

/// The child's weight at joint c (`dist` from `p`): rigid on m, the part nearest to
/// `p` (1 when m is the child, 0 when the parent), moving to the logistic profile
/// within reach of the joint.
fn joint_blend(parts: &[Part], m: usize, c: usize, p: &Point, dist: f64, blend: f64) -> f64 {
    let rigid = if m == c { 1.0 } else { 0.0 };
    let width = blend * parts[c].radius;
    if width <= 0.0 {
        return rigid;
    }
    let near = 1.5 * parts[c].radius + width;
    let reach = ((near + width - dist) / width).clamp(0.0, 1.0);
    if reach <= 0.0 {
        return rigid;
    }
    // From the joint into the child (a chain segment left of the root has its joint at
    // its far end).
    let into_child = Point::from((parts[c].a.coords + parts[c].b.coords) * 0.5) - parts[c].joint;
    let axis = if into_child.norm() > 0.0 {
        into_child.normalize()
    } else {
        parts[c].axis()
    };
    let s = (p - parts[c].joint).dot(&axis);
    let tau = width / 3.0;
    let logistic = |x: f64| 1.0 / (1.0 + (-x / tau).exp());
    let (lo, hi) = (logistic(-width), logistic(width));
    let t = ((logistic(s.clamp(-width, width)) - lo) / (hi - lo)).clamp(0.0, 1.0);
    rigid + (t - rigid) * reach
}

/// The child's weight `w` at joint c with the soft floor of [`skin_weights`]: the part
/// `p` is not on (m's other side of the joint) keeps at least the floor.
fn soft_floor(parts: &[Part], m: usize, c: usize, p: &Point, dist: f64, soft: f64, w: f64) -> f64 {
    if soft <= 0.0 {
        return w;
    }
    let part = &parts[m];
    let reach = (part.b - part.a).norm() + part.radius;
    let ripple = 1.0 + 0.25 * (3.1 * p.x / reach + 1.7 * p.y / reach - 2.3 * p.z / reach).sin();
    let floor = soft * (-dist / reach).exp() * ripple;
    if m == c {
        w.min(1.0 - floor)
    } else {
        w.max(floor)
    }
}
