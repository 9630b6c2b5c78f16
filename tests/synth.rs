//! Synthetic characters: welded, watertight, labelled, smoothly skinned, posable at
//! interpolated joint angles.

use shapeshift::math::{Point, Rotation, Vector};
use shapeshift::mesh::PoseSetStats;
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

fn kinds() -> Vec<(CharacterKind, usize, CharacterParams)> {
    vec![
        (CharacterKind::Chain { parts: 3 }, 3, params()),
        (CharacterKind::Chain { parts: 8 }, 8, params()),
        (CharacterKind::Star { arms: 4 }, 9, params()),
        (CharacterKind::Biped, 13, params()),
        // Slender segments need a finer grid (cells along the longest side).
        (
            CharacterKind::Slender { parts: 4 },
            4,
            CharacterParams {
                resolution: 100,
                ..Default::default()
            },
        ),
    ]
}

fn params() -> CharacterParams {
    CharacterParams {
        resolution: 40,
        ..Default::default()
    }
}

#[test]
fn characters_are_welded_watertight_single_pieces_with_every_part_labelled() {
    for (kind, parts, params) in kinds() {
        let c = Character::new(kind, &params);
        assert_eq!(c.part_count(), parts, "{kind:?}");
        let set = c.pose_set(&[JointPose::rest(parts)]).unwrap();
        let s = PoseSetStats::of(&set);
        assert_eq!(
            (s.boundary_edges, s.non_manifold_edges),
            (0, 0),
            "{kind:?} must be closed and manifold"
        );
        assert_eq!(
            (s.pieces, s.pieces_before_weld),
            (1, 1),
            "{kind:?} is one welded piece"
        );
        assert_eq!(
            s.vertices_welded, s.vertices_uploaded,
            "{kind:?} has no split vertices"
        );
        assert_eq!(s.collapsed_triangles, 0);
        assert!(s.triangles > 1500, "{kind:?}: {} triangles", s.triangles);
        assert_eq!(c.labels.len(), c.triangles.len());
        let mut per_part = vec![0usize; parts];
        for &l in &c.labels {
            per_part[l as usize] += 1;
        }
        assert!(
            per_part.iter().all(|&n| n >= 50),
            "{kind:?}: every part has triangles: {per_part:?}"
        );
        // Closed surface, outward normals: positive enclosed volume.
        let vol: f64 = c
            .triangles
            .iter()
            .map(|t| {
                let [a, b, d] = t.map(|v| c.rest[v as usize].coords);
                a.dot(&b.cross(&d)) / 6.0
            })
            .sum();
        assert!(vol > 0.0, "{kind:?}: triangles face outward");
    }
}

#[test]
fn skin_weights_are_normalized_rigid_inside_parts_and_blended_near_joints() {
    for (kind, _, params) in kinds() {
        let c = Character::new(kind, &params);
        let mut blended = 0;
        for inf in &c.influences {
            assert!(!inf.is_empty() && inf.len() <= 4);
            let sum: f64 = inf.iter().map(|x| x.1).sum();
            assert!((sum - 1.0).abs() < 1e-12);
            if inf.len() > 1 {
                blended += 1;
            }
        }
        let share = blended as f64 / c.influences.len() as f64;
        assert!(
            share > 0.02 && share < 0.6,
            "{kind:?}: {share:.2} of vertices blended"
        );
    }
}

#[test]
fn posing_moves_part_interiors_rigidly_and_bends_joints_smoothly() {
    let c = Character::new(CharacterKind::Chain { parts: 3 }, &params());
    // Bend the joint between the root (middle segment) and its child 90°.
    let mut pose = JointPose::rest(3);
    let child = (0..3)
        .find(|&p| c.skeleton.parts[p].parent == Some(0))
        .unwrap();
    pose.local[child] = Rotation::from_axis_angle(&Vector::z_axis(), std::f64::consts::FRAC_PI_2);
    let posed = c.pose(&pose);
    let rest_err = c
        .pose(&JointPose::rest(3))
        .iter()
        .zip(&c.rest)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max);
    assert!(
        rest_err < 1e-12,
        "rest pose reproduces the rest surface: {rest_err}"
    );
    // Unblended vertices keep their pairwise distances within their part.
    let rigid: Vec<usize> = (0..c.rest.len())
        .filter(|&v| c.influences[v].len() == 1 && c.influences[v][0].0 == child as u32)
        .collect();
    assert!(rigid.len() > 100);
    for w in rigid.windows(2).step_by(7) {
        let (a, b) = (w[0], w[1]);
        let d0 = (c.rest[a] - c.rest[b]).norm();
        let d1 = (posed[a] - posed[b]).norm();
        assert!(
            (d0 - d1).abs() < 1e-9,
            "rigid part interior must not stretch"
        );
    }
    // Near the joint, edges do stretch/shrink: the character is not piecewise rigid.
    let mut max_strain: f64 = 0.0;
    for t in &c.triangles {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            let l0 = (c.rest[a] - c.rest[b]).norm();
            let l1 = (posed[a] - posed[b]).norm();
            max_strain = max_strain.max((l1 - l0).abs() / l0);
        }
    }
    assert!(
        max_strain > 0.05,
        "joint blending deforms edges: max strain {max_strain}"
    );
}

#[test]
fn interpolated_poses_are_ground_truth_in_betweens() {
    let c = Character::new(CharacterKind::Star { arms: 3 }, &params());
    let range = PoseRange {
        max_bend: 150f64.to_radians(),
        ..Default::default()
    };
    let (a, b) = (c.random_pose(11, &range), c.random_pose(12, &range));
    assert_eq!(c.random_pose(11, &range), a, "seeded: same seed, same pose");
    assert_ne!(a, b);
    let close = |x: &[Point], y: &[Point]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (p - q).norm())
            .fold(0.0, f64::max)
    };
    assert!(close(&c.pose(&JointPose::interpolate(&a, &b, 0.0)), &c.pose(&a)) < 1e-12);
    assert!(close(&c.pose(&JointPose::interpolate(&a, &b, 1.0)), &c.pose(&b)) < 1e-9);
    // Halfway, every local rotation is halfway along the arc between the keys.
    let mid = JointPose::interpolate(&a, &b, 0.5);
    for p in 0..c.part_count() {
        let whole = a.local[p].angle_to(&b.local[p]);
        let half = a.local[p].angle_to(&mid.local[p]);
        assert!(
            (half - whole / 2.0).abs() < 1e-9,
            "part {p}: {half} vs {whole}/2"
        );
    }
    // A bent limb keeps its length at the in-between (it swings, it does not shrink).
    let lower = (0..c.part_count())
        .find(|&p| c.skeleton.parts[p].name.ends_with(".lower"))
        .unwrap();
    let part = &c.skeleton.parts[lower];
    let ends = |pose: &JointPose| {
        let t = &c.part_transforms(pose)[lower];
        (t.transform_point(&part.a) - t.transform_point(&part.b)).norm()
    };
    assert!((ends(&mid) - (part.b - part.a).norm()).abs() < 1e-9);
}

#[test]
fn character_generation_is_deterministic() {
    let a = Character::new(CharacterKind::Biped, &params());
    let b = Character::new(CharacterKind::Biped, &params());
    assert_eq!(a.rest, b.rest);
    assert_eq!(a.triangles, b.triangles);
    assert_eq!(a.labels, b.labels);
}

/// Rotation sequences of `c` in `keys` rounded to 1e-5 (the mean shift's bins): how many
/// distinct ones there are.
fn distinct_sequences(c: &Character, keys: &[JointPose]) -> usize {
    let set = c.pose_set(keys).unwrap();
    let d = shapeshift::mms::triangle_deformation(set.topology().triangles(), set.poses(), 0);
    let mut seen = std::collections::HashSet::new();
    for t in 0..d.sequences.len() {
        let cells: Vec<i32> = d
            .sequences
            .get(t)
            .iter()
            .map(|x| (x / 1e-5).round() as i32)
            .collect();
        seen.insert(cells);
    }
    seen.len()
}

#[test]
fn smooth_skin_gives_every_triangle_its_own_rotations_and_keeps_the_parts() {
    let params = |soft| CharacterParams {
        resolution: 48,
        soft,
        ..Default::default()
    };
    let rigid = Character::new(CharacterKind::Biped, &params(0.0));
    let smooth = Character::new(
        CharacterKind::Biped,
        &params(shapeshift::synth::SMOOTH_SKIN),
    );
    let keys = smooth.demo_keys(3, &PoseRange::default());
    let n = smooth.triangles.len();
    // Rigid interiors rotate as one; a smooth skin leaves nearly no two alike (99.4 %
    // distinct here: the rest are cells of the rounding that two close sequences share).
    assert!(distinct_sequences(&rigid, &keys) < n / 2);
    let distinct = distinct_sequences(&smooth, &keys);
    assert!(distinct * 100 >= n * 99, "{distinct} distinct of {n}");
    // The same 13 parts come out of it.
    let set = smooth.pose_set(&keys).unwrap();
    let config =
        shapeshift::mms::extract(&set, &shapeshift::mms::ExtractParams::default(), &|_, _| {})
            .unwrap();
    assert_eq!(config.components, 13);
    let ari = shapeshift::eval::adjusted_rand_index(&smooth.labels, &config.labels);
    assert!(ari > 0.9, "ARI {ari}");
}
