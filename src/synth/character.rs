//! A synthetic articulated character: surface, known part per triangle, smooth skin
//! weights near the joints, and posing by joint rotations (linear-blend skinning).

use super::rng::SplitMix64;
use super::skeleton::{CharacterKind, Skeleton};
use super::surface::polygonize;
use crate::math::{Matrix4, Point, Rotation, Vector};
use crate::mesh::export::{glb_skinned, Rig, RigJoint, RigKey};
use crate::mesh::{NamedMesh, PoseSet, PoseSetError, TriMesh};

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
}

impl Default for CharacterParams {
    fn default() -> Self {
        CharacterParams {
            resolution: 56,
            blend: 0.4,
            relax: 4,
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
    /// Known part of each triangle (the part whose capsule is nearest its centroid).
    pub labels: Vec<u32>,
    /// Per vertex, up to four (part, weight) influences summing to 1.
    pub influences: Vec<Vec<(u32, f64)>>,
}

impl Character {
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
        let labels = triangles
            .iter()
            .map(|t| {
                let c =
                    Point::from(t.iter().map(|&v| rest[v as usize].coords).sum::<Vector>() / 3.0);
                nearest_part(&skeleton, &c)
            })
            .collect();
        let influences = rest
            .iter()
            .map(|p| skin_weights(&skeleton, p, params.blend))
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
                root_offset: k.root_offset,
            })
            .collect();
        glb_skinned(&Rig {
            rest: &self.rest,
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

/// Skin weights of a rest position: parts whose capsule distance is within
/// `blend × radius` (W) of the nearest one share the vertex, with raw weights
/// exp(−Δ/τ) − exp(−W/τ), Δ the distance beyond the nearest, τ = W/3; at most four,
/// normalized. Between two parts this is a logistic blend in d_a − d_b: strictly
/// monotone through the joint, so the joint band has no plateau of half rotation
/// (which a smoothstep blend would make, a fake part in the middle of every joint).
fn skin_weights(sk: &Skeleton, p: &Point, blend: f64) -> Vec<(u32, f64)> {
    let d: Vec<f64> = sk.parts.iter().map(|part| part.distance(p)).collect();
    let m = nearest_part(sk, p) as usize;
    let width = blend * sk.parts[m].radius;
    if width <= 0.0 {
        return vec![(m as u32, 1.0)];
    }
    let tau = width / 3.0;
    let floor = (-width / tau).exp();
    let mut w: Vec<(u32, f64)> = d
        .iter()
        .enumerate()
        .filter_map(|(i, &di)| {
            let g = (-(di - d[m]) / tau).exp() - floor;
            (g > 0.0).then_some((i as u32, g))
        })
        .collect();
    w.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    w.truncate(4);
    let sum: f64 = w.iter().map(|x| x.1).sum();
    w.iter_mut().for_each(|x| x.1 /= sum);
    w
}
