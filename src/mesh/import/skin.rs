//! Sampling poses of a skinned glTF mesh from an animation: node TRS channels
//! evaluated at given times (STEP, LINEAR with quaternion slerp, CUBICSPLINE), world
//! matrices through the hierarchy, the mesh's morph targets at the skinned node's
//! weights, then linear-blend skinning with the inverse bind matrices. The skinned
//! node's own transform is ignored, as the spec says.

use gltf::accessor::Dimensions;
use gltf::animation::{Interpolation, Property};

use super::accessor::read_f64;
use super::container::GltfData;
use super::gltf_mesh::RawMesh;
use super::scene::{world_matrices, Local, Trs};
use super::ImportError;
use crate::math::{Matrix4, Point, Rotation, Vector};

/// One sampler of one channel, read and checked.
struct Track {
    node: usize,
    property: Property,
    interpolation: Interpolation,
    times: Vec<f64>,
    /// Flattened output values (3 or 4 per key; ×3 for CUBICSPLINE: in, value, out).
    values: Vec<f64>,
    width: usize,
}

impl Track {
    /// Value at `t` (clamped to the track's time range).
    fn sample(&self, t: f64) -> Vec<f64> {
        let n = self.times.len();
        let w = self.width;
        let stride = if self.interpolation == Interpolation::CubicSpline {
            3
        } else {
            1
        };
        let value = |k: usize, part: usize| -> &[f64] {
            let base = (k * stride + part) * w;
            &self.values[base..base + w]
        };
        let vpart = if stride == 3 { 1 } else { 0 };
        if n == 1 || t <= self.times[0] {
            return value(0, vpart).to_vec();
        }
        if t >= self.times[n - 1] {
            return value(n - 1, vpart).to_vec();
        }
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let s = if dt > 0.0 { (t - t0) / dt } else { 0.0 };
        let rotation = self.property == Property::Rotation;
        match self.interpolation {
            Interpolation::Step => value(k, 0).to_vec(),
            Interpolation::Linear if rotation => {
                let (a, b) = (quat(value(k, 0)), quat(value(k + 1, 0)));
                // slerp along the shorter arc; try_slerp fails only for opposite quaternions
                let q = a
                    .try_slerp(&b, s, 1e-12)
                    .unwrap_or(if s < 0.5 { a } else { b });
                let q = q.quaternion();
                vec![q.i, q.j, q.k, q.w]
            }
            Interpolation::Linear => (0..w)
                .map(|c| value(k, 0)[c] * (1.0 - s) + value(k + 1, 0)[c] * s)
                .collect(),
            Interpolation::CubicSpline => {
                let (s2, s3) = (s * s, s * s * s);
                let (h00, h10, h01, h11) = (
                    2.0 * s3 - 3.0 * s2 + 1.0,
                    s3 - 2.0 * s2 + s,
                    -2.0 * s3 + 3.0 * s2,
                    s3 - s2,
                );
                let (v0, b0, v1, a1) = (value(k, 1), value(k, 2), value(k + 1, 1), value(k + 1, 0));
                let mut r: Vec<f64> = (0..w)
                    .map(|c| h00 * v0[c] + h10 * dt * b0[c] + h01 * v1[c] + h11 * dt * a1[c])
                    .collect();
                if rotation {
                    let norm = r.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if norm > 0.0 {
                        r.iter_mut().for_each(|x| *x /= norm);
                    }
                }
                r
            }
        }
    }
}

/// `[x, y, z, w]` as a unit quaternion (a zero quaternion becomes identity).
fn quat(v: &[f64]) -> Rotation {
    let q = nalgebra::Quaternion::new(v[3], v[0], v[1], v[2]);
    if q.norm() > 0.0 {
        Rotation::from_quaternion(q)
    } else {
        Rotation::identity()
    }
}

/// The animation's TRS tracks, and the morph weights of node `weights_of.0` (with
/// `weights_of.1` targets); weights of other nodes do not move the skinned mesh.
fn read_tracks(
    file: &str,
    data: &GltfData,
    anim: &gltf::Animation,
    weights_of: (usize, usize),
) -> Result<Vec<Track>, ImportError> {
    let mut tracks = Vec::new();
    for ch in anim.channels() {
        let property = ch.target().property();
        let width = match property {
            Property::Translation | Property::Scale => 3,
            Property::Rotation => 4,
            Property::MorphTargetWeights => {
                if ch.target().node().index() != weights_of.0 || weights_of.1 == 0 {
                    continue;
                }
                weights_of.1
            }
        };
        let sampler = ch.sampler();
        let input = sampler.input();
        let times = read_f64(file, data, &input, &[Dimensions::Scalar], "animation input")?;
        if times.is_empty()
            || times.iter().any(|t| !t.is_finite())
            || times.windows(2).any(|w| w[1] < w[0])
        {
            return Err(ImportError::Accessor {
                file: file.to_string(),
                accessor: input.index(),
                what: "animation times must be finite, non-empty and non-decreasing".into(),
            });
        }
        let output = sampler.output();
        let (dims, per_value) = match property {
            Property::MorphTargetWeights => (Dimensions::Scalar, width),
            _ if width == 3 => (Dimensions::Vec3, 1),
            _ => (Dimensions::Vec4, 1),
        };
        let values = read_f64(file, data, &output, &[dims], "animation output")?;
        let interpolation = sampler.interpolation();
        let per_key = if interpolation == Interpolation::CubicSpline {
            3
        } else {
            1
        };
        if output.count() != times.len() * per_key * per_value
            || values.iter().any(|v| !v.is_finite())
        {
            return Err(ImportError::Accessor {
                file: file.to_string(),
                accessor: output.index(),
                what: format!(
                    "animation output has {} finite-checked values for {} keys ({interpolation:?} needs {} per key)",
                    output.count(),
                    times.len(),
                    per_key * per_value
                ),
            });
        }
        tracks.push(Track {
            node: ch.target().node().index(),
            property,
            interpolation,
            times,
            values,
            width,
        });
    }
    Ok(tracks)
}

/// The sample times of a skinned upload that names none: spread over the clip
/// (`animation`, else the first), one a second from its first key to its last, both
/// ends included (at least 2), or the clip's own key times when there are fewer; at
/// most `max_poses` (then evenly spaced).
pub(crate) fn default_times(
    file: &str,
    data: &GltfData,
    animation: Option<&str>,
    max_poses: usize,
) -> Result<Vec<f64>, ImportError> {
    let anim = choose_animation(file, &data.doc, animation)?;
    let mut keys = Vec::new();
    let mut inputs: Vec<gltf::Accessor> = anim.channels().map(|c| c.sampler().input()).collect();
    inputs.sort_by_key(|a| a.index());
    inputs.dedup_by_key(|a| a.index()); // channels usually share one time accessor
    for input in inputs {
        keys.extend(read_f64(
            file,
            data,
            &input,
            &[Dimensions::Scalar],
            "animation input",
        )?);
    }
    keys.retain(|t| t.is_finite());
    keys.sort_by(f64::total_cmp);
    keys.dedup_by(|a, b| (*a - *b).abs() <= 1e-6);
    let (Some(&start), Some(&end)) = (keys.first(), keys.last()) else {
        return Err(ImportError::content(
            file,
            format!(
                "animation '{}' has no key times",
                anim.name().unwrap_or("#0")
            ),
        ));
    };
    let cap = max_poses.max(2);
    let per_second = (((end - start).floor() as usize).saturating_add(1)).clamp(2, cap);
    if keys.len() >= 2 && keys.len() < per_second {
        return Ok(keys);
    }
    let n = per_second;
    Ok((0..n)
        .map(|k| start + (end - start) * k as f64 / (n - 1) as f64)
        .collect())
}

/// Picks an animation by name or index, else the first.
fn choose_animation<'a>(
    file: &str,
    doc: &'a gltf::Document,
    wanted: Option<&str>,
) -> Result<gltf::Animation<'a>, ImportError> {
    match wanted {
        None => doc.animations().next().ok_or_else(|| {
            ImportError::content(
                file,
                "--anim-times needs an animation but the file has none",
            )
        }),
        Some(w) => doc
            .animations()
            .find(|a| a.name() == Some(w))
            .or_else(|| {
                w.parse::<usize>()
                    .ok()
                    .and_then(|i| doc.animations().nth(i))
            })
            .ok_or_else(|| ImportError::Options {
                file: file.to_string(),
                what: format!("no animation named '{w}'"),
            }),
    }
}

/// A skinned mesh: its vertices (with influences and morph targets), the skin, and the
/// node that instances it.
pub(crate) struct Skinned<'a> {
    pub mesh: &'a RawMesh,
    pub skin: &'a gltf::Skin<'a>,
    pub node: &'a gltf::Node<'a>,
}

/// Samples the skinned mesh at `times` (seconds, clamped to the animation's range).
/// Returns world-space positions per time.
pub(crate) fn sample_skinned(
    file: &str,
    data: &GltfData,
    skinned: &Skinned,
    animation: Option<&str>,
    times: &[f64],
) -> Result<Vec<Vec<Point>>, ImportError> {
    let (mesh, skin) = (skinned.mesh, skinned.skin);
    let doc = &data.doc;
    let anim = choose_animation(file, doc, animation)?;
    let node = skinned.node.index();
    let tracks = read_tracks(file, data, &anim, (node, mesh.targets.len()))?;
    let rest: Vec<Local> = doc.nodes().map(|n| Local::of(&n)).collect();
    for tr in &tracks {
        if let Local::Matrix(_) = rest[tr.node] {
            if tr.property != Property::MorphTargetWeights {
                return Err(ImportError::content(
                    file,
                    format!("node {} has a matrix transform but animation '{}' animates it (the spec requires TRS)", tr.node, anim.name().unwrap_or("#0")),
                ));
            }
        }
    }
    // The node's weights, else the mesh's, else 0 (the spec's defaults).
    let default_weights: Vec<f64> = skinned
        .node
        .weights()
        .or_else(|| skinned.node.mesh().and_then(|m| m.weights()))
        .map(|w| w.iter().map(|&x| x as f64).collect())
        .unwrap_or_default();
    let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
    let ibm = inverse_bind_matrices(file, data, skin, joints.len())?;
    check_influences(file, mesh, skin, joints.len())?;
    let (start, end) = tracks
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
            (a.min(t.times[0]), b.max(*t.times.last().unwrap_or(&0.0)))
        });
    let mut poses = Vec::with_capacity(times.len());
    for &t in times {
        let t = if start.is_finite() {
            t.clamp(start, end)
        } else {
            t
        };
        let mut locals = rest.clone();
        let mut weights = default_weights.clone();
        for tr in &tracks {
            let v = tr.sample(t);
            if tr.property == Property::MorphTargetWeights {
                weights = v;
            } else if let Local::Trs(trs) = &mut locals[tr.node] {
                apply(trs, tr.property, &v);
            }
        }
        let mats: Vec<Matrix4> = locals.iter().map(Local::matrix).collect();
        let world = world_matrices(doc, &mats);
        let joint_mats: Vec<Matrix4> = joints
            .iter()
            .zip(&ibm)
            .map(|(&j, b)| world[j] * b)
            .collect();
        poses.push(skin_positions(
            &morphed(mesh, &weights),
            &mesh.influences,
            &joint_mats,
        ));
    }
    Ok(poses)
}

/// Refuses a vertex bound to a joint the skin does not have.
fn check_influences(
    file: &str,
    mesh: &RawMesh,
    skin: &gltf::Skin,
    joints: usize,
) -> Result<(), ImportError> {
    for (v, inf) in mesh.influences.iter().enumerate() {
        if let Some(&(j, _)) = inf.iter().find(|(j, _)| *j as usize >= joints) {
            return Err(ImportError::content(
                file,
                format!(
                    "vertex {v} is bound to joint {j} but skin {} has {joints} joints",
                    skin.index()
                ),
            ));
        }
    }
    Ok(())
}

/// The skin's inverse bind matrices (identity when it has none).
fn inverse_bind_matrices(
    file: &str,
    data: &GltfData,
    skin: &gltf::Skin,
    joints: usize,
) -> Result<Vec<Matrix4>, ImportError> {
    let Some(acc) = skin.inverse_bind_matrices() else {
        return Ok(vec![Matrix4::identity(); joints]);
    };
    let m = read_f64(file, data, &acc, &[Dimensions::Mat4], "inverseBindMatrices")?;
    if acc.count() < joints {
        return Err(ImportError::Accessor {
            file: file.to_string(),
            accessor: acc.index(),
            what: format!("{} inverse bind matrices for {joints} joints", acc.count()),
        });
    }
    Ok(m.chunks_exact(16).map(Matrix4::from_column_slice).collect())
}

/// The mesh's positions with its morph targets added at `weights` (missing ones 0).
fn morphed(mesh: &RawMesh, weights: &[f64]) -> Vec<Point> {
    let mut out = mesh.positions.clone();
    for (target, &w) in mesh.targets.iter().zip(weights) {
        if w != 0.0 {
            for (p, d) in out.iter_mut().zip(target) {
                *p += d * w;
            }
        }
    }
    out
}

/// Linear blend skinning of `positions` by the joints' matrices.
fn skin_positions(
    positions: &[Point],
    influences: &[Vec<(u32, f64)>],
    joint_mats: &[Matrix4],
) -> Vec<Point> {
    positions
        .iter()
        .zip(influences)
        .map(|(p, inf)| {
            let h = p.to_homogeneous();
            let mut acc = nalgebra::Vector4::zeros();
            for &(j, w) in inf {
                acc += joint_mats[j as usize] * h * w;
            }
            Point::new(acc.x, acc.y, acc.z)
        })
        .collect()
}

fn apply(trs: &mut Trs, property: Property, v: &[f64]) {
    match property {
        Property::Translation => trs.translation = Vector::new(v[0], v[1], v[2]),
        Property::Scale => trs.scale = Vector::new(v[0], v[1], v[2]),
        Property::Rotation => trs.rotation = quat(v),
        Property::MorphTargetWeights => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(
        interp: Interpolation,
        property: Property,
        times: Vec<f64>,
        values: Vec<f64>,
        width: usize,
    ) -> Track {
        Track {
            node: 0,
            property,
            interpolation: interp,
            times,
            values,
            width,
        }
    }

    #[test]
    fn linear_step_and_clamping() {
        let t = track(
            Interpolation::Linear,
            Property::Translation,
            vec![1.0, 3.0],
            vec![0., 0., 0., 2., 4., 6.],
            3,
        );
        assert_eq!(t.sample(2.0), vec![1.0, 2.0, 3.0]);
        assert_eq!(
            t.sample(0.0),
            vec![0.0, 0.0, 0.0],
            "clamped before the first key"
        );
        assert_eq!(
            t.sample(9.0),
            vec![2.0, 4.0, 6.0],
            "clamped after the last key"
        );
        let s = track(
            Interpolation::Step,
            Property::Translation,
            vec![1.0, 3.0],
            vec![0., 0., 0., 2., 4., 6.],
            3,
        );
        assert_eq!(s.sample(2.9), vec![0.0, 0.0, 0.0]);
    }

    #[test]
    fn rotation_is_slerped_not_lerped() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // identity → 90° about z; halfway must be 45° about z.
        let t = track(
            Interpolation::Linear,
            Property::Rotation,
            vec![0.0, 1.0],
            vec![0., 0., 0., 1., 0., 0., h, h],
            4,
        );
        let q = quat(&t.sample(0.5));
        assert!((q.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        let q = quat(&t.sample(0.25));
        assert!(
            (q.angle() - std::f64::consts::FRAC_PI_8).abs() < 1e-9,
            "slerp is uniform in angle"
        );
    }

    #[test]
    fn cubic_spline_hits_keys_and_uses_tangents() {
        // in-tangent, value, out-tangent per key; zero tangents → smoothstep between values.
        let vals = vec![
            0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 1., 1., 1., 0., 0., 0.,
        ];
        let t = track(
            Interpolation::CubicSpline,
            Property::Translation,
            vec![0.0, 1.0],
            vals,
            3,
        );
        assert_eq!(t.sample(0.0), vec![0.0; 3]);
        assert_eq!(t.sample(1.0), vec![1.0; 3]);
        let mid = t.sample(0.25)[0];
        assert!(
            (mid - (3.0 * 0.0625 - 2.0 * 0.015625)).abs() < 1e-12,
            "{mid}"
        );
    }
}
