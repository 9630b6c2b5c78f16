//! Shape interpolation (paper §5): boundary conditions for every method, and the
//! in-between error against ground truth on synthetic characters.

use shapeshift::eval::{
    bending_deviation, boundary_error, edge_length_distortion, flipped_triangles, inbetween_error,
};
use shapeshift::interp::{InterpMethod, Interpolation, Interpolator};
use shapeshift::math::Point;
use shapeshift::mms::{extract, ExtractParams};
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

const METHODS: [InterpMethod; 3] = [
    InterpMethod::Mms,
    InterpMethod::Linear,
    InterpMethod::Gradient,
];

#[test]
fn frames_at_0_and_1_equal_the_inputs_for_every_method_and_pair() {
    let (set, interp) = star_session(0);
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    for method in METHODS {
        for (i, j) in [(0, 1), (2, 3), (4, 1)] {
            for (delta, pose) in [(0.0, i), (1.0, j)] {
                interp
                    .frame(i, j, delta, method, &mut scratch, &mut out)
                    .unwrap();
                let e = boundary_error(&out, set.pose(pose));
                assert!(
                    e <= 1e-6,
                    "{method:?} {i}→{j} at δ={delta}: boundary error {e:e}"
                );
            }
        }
    }
    assert!(interp
        .frame(0, 9, 0.5, InterpMethod::Mms, &mut scratch, &mut out)
        .is_err());
    assert!(interp
        .frame(0, 1, f64::NAN, InterpMethod::Mms, &mut scratch, &mut out)
        .is_err());
}

/// Mean in-between error over δ = 0.25, 0.5, 0.75 and the edge distortion at 0.5.
fn quality(
    c: &Character,
    interp: &Interpolator,
    keys: &[JointPose],
    i: usize,
    j: usize,
    method: InterpMethod,
) -> (f64, f64) {
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let start = c.pose(&keys[i]);
    let end = c.pose(&keys[j]);
    let diag = shapeshift::math::Aabb::of(&start).unwrap().diagonal();
    let topo = shapeshift::mesh::Topology::new(c.rest.len(), c.triangles.clone());
    let mut err = 0.0;
    let mut dist = 0.0;
    for delta in [0.25, 0.5, 0.75] {
        interp
            .frame(i, j, delta, method, &mut scratch, &mut out)
            .unwrap();
        let truth: Vec<Point> = c.pose(&JointPose::interpolate(&keys[i], &keys[j], delta));
        err += inbetween_error(&out, &truth, diag) / 3.0;
        if delta == 0.5 {
            dist = edge_length_distortion(&topo, &start, &end, &out, delta);
        }
    }
    (err, dist)
}

/// MMS against the baselines on ground truth: poses 1 → 2 of a character whose limbs
/// bend up to 150° and, in the second case, whose root also turns 160°. Returns, per
/// case, (MMS error, linear, gradient) and the edge distortions at δ = ½ (MMS, linear,
/// gradient, ground truth).
fn ground_truth_cases(
    kind: CharacterKind,
    params: &CharacterParams,
) -> Vec<(String, [f64; 3], [f64; 4])> {
    let cases = [
        (
            "limbs bend up to 150°",
            PoseRange {
                max_bend: 150f64.to_radians(),
                max_root_turn: 20f64.to_radians(),
                ..Default::default()
            },
        ),
        (
            "root turns ≥ 150° too",
            PoseRange {
                max_bend: 120f64.to_radians(),
                max_root_turn: 180f64.to_radians(),
                ..Default::default()
            },
        ),
    ];
    let mut out = Vec::new();
    for (name, range) in cases {
        let c = Character::new(kind, params);
        let mut keys = vec![JointPose::rest(c.part_count())];
        keys.extend((1..6u64).map(|s| c.random_pose(s * 5 + 2, &range)));
        if range.max_root_turn > 3.0 {
            // Between poses 1 and 2 the root turns by 160° (about the vertical axis).
            let turn = shapeshift::math::Rotation::from_axis_angle(
                &shapeshift::math::Vector::y_axis(),
                160f64.to_radians(),
            );
            keys[2].local[0] = turn * keys[1].local[0];
            assert!(keys[1].local[0].angle_to(&keys[2].local[0]) >= 150f64.to_radians());
        }
        let set = c.pose_set(&keys).unwrap();
        let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
        let interp = Interpolator::new(&set, &cfg).unwrap();
        let (mms, mms_d) = quality(&c, &interp, &keys, 1, 2, InterpMethod::Mms);
        let (lin, lin_d) = quality(&c, &interp, &keys, 1, 2, InterpMethod::Linear);
        let (grad, grad_d) = quality(&c, &interp, &keys, 1, 2, InterpMethod::Gradient);
        let topo = shapeshift::mesh::Topology::new(c.rest.len(), c.triangles.clone());
        let truth = c.pose(&JointPose::interpolate(&keys[1], &keys[2], 0.5));
        let gt_d = edge_length_distortion(&topo, &c.pose(&keys[1]), &c.pose(&keys[2]), &truth, 0.5);
        eprintln!(
            "{kind:?}, {name}: error MMS {mms:.4} linear {lin:.4} gradient {grad:.4}; edge distortion at ½ MMS {mms_d:.4} linear {lin_d:.4} gradient {grad_d:.4} ground truth {gt_d:.4}"
        );
        out.push((
            name.to_string(),
            [mms, lin, grad],
            [mms_d, lin_d, grad_d, gt_d],
        ));
    }
    out
}

#[test]
fn mms_in_betweens_beat_linear_and_gradient_against_ground_truth() {
    // A slender chain (joints are ~6 % of its edges): every bar of the issue.
    let slender = CharacterParams {
        resolution: 120,
        ..CharacterParams::default()
    };
    for (name, [mms, lin, grad], [mms_d, ..]) in
        ground_truth_cases(CharacterKind::Slender { parts: 5 }, &slender)
    {
        assert!(mms <= 0.25 * lin, "{name}: MMS {mms:.4} vs linear {lin:.4}");
        assert!(
            mms <= 0.5 * grad,
            "{name}: MMS {mms:.4} vs gradient {grad:.4}"
        );
        assert!(
            mms_d < 0.01,
            "{name}: MMS edge distortion {mms_d:.4} not below 1 %"
        );
    }
    // The biped: the error bars hold; its joints are ~19 % of its edges and its own
    // ground truth (linear-blend skinning at 150° bends) distorts them by 2.2 %, so
    // MMS is only asked to stay near the ground truth and below the baselines there.
    for (name, [mms, lin, grad], [mms_d, lin_d, grad_d, gt_d]) in
        ground_truth_cases(CharacterKind::Biped, &CharacterParams::default())
    {
        assert!(mms <= 0.25 * lin, "{name}: MMS {mms:.4} vs linear {lin:.4}");
        assert!(
            mms <= 0.5 * grad,
            "{name}: MMS {mms:.4} vs gradient {grad:.4}"
        );
        assert!(
            mms_d < grad_d && mms_d < lin_d && mms_d < gt_d + 0.005,
            "{name}: MMS edge distortion {mms_d:.4} (ground truth {gt_d:.4})"
        );
    }
}

/// A 4-arm star in the rest pose and four random poses (seeds 3s + `offset`), extracted
/// and prepared.
fn star_session(offset: u64) -> (shapeshift::mesh::PoseSet, Interpolator) {
    let c = Character::new(
        CharacterKind::Star { arms: 4 },
        &CharacterParams {
            resolution: 40,
            ..Default::default()
        },
    );
    let mut keys = vec![JointPose::rest(c.part_count())];
    keys.extend((1..5u64).map(|s| c.random_pose(s * 3 + offset, &PoseRange::default())));
    let set = c.pose_set(&keys).unwrap();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let interp = Interpolator::new(&set, &cfg).unwrap();
    (set, interp)
}

#[test]
fn blending_one_pose_reproduces_it_and_two_weights_equal_the_pairwise_in_between() {
    let (set, interp) = star_session(1);
    let mut scratch = interp.scratch();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let diag = shapeshift::math::Aabb::of(set.pose(0)).unwrap().diagonal();
    for method in METHODS {
        for p in [0, 3] {
            let mut w = vec![0.0; set.pose_count()];
            w[p] = 2.5; // normalized to 1
            interp.blend(&w, method, &mut scratch, &mut a).unwrap();
            let e = boundary_error(&a, set.pose(p));
            assert!(
                e <= 1e-6,
                "{method:?}: one-hot blend of pose {p} is off by {e:e}"
            );
        }
        for (i, j, delta) in [(1, 2, 0.3), (4, 2, 0.5), (2, 3, 0.8)] {
            let mut w = vec![0.0; set.pose_count()];
            w[i] = 1.0 - delta;
            w[j] = delta;
            interp.blend(&w, method, &mut scratch, &mut a).unwrap();
            interp
                .frame(i, j, delta, method, &mut scratch, &mut b)
                .unwrap();
            let e = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).norm())
                .fold(0.0, f64::max)
                / diag;
            assert!(
                e <= 1e-3,
                "{method:?} {i}→{j} at {delta}: blend differs from the in-between by {e:e}"
            );
        }
    }
    // A three-way blend is a valid shape (finite, about the size of the inputs).
    interp
        .blend(
            &[0.0, 0.2, 0.3, 0.5, 0.0],
            InterpMethod::Mms,
            &mut scratch,
            &mut a,
        )
        .unwrap();
    let size = shapeshift::math::Aabb::of(&a).unwrap().diagonal();
    assert!(
        a.iter().all(|p| p.coords.iter().all(|x| x.is_finite()))
            && size > 0.5 * diag
            && size < 2.0 * diag
    );
    assert!(interp
        .blend(
            &[1.0, -1.0, 0.0, 0.0, 0.0],
            InterpMethod::Mms,
            &mut scratch,
            &mut a
        )
        .is_err());
    assert!(interp
        .blend(&[1.0], InterpMethod::Mms, &mut scratch, &mut a)
        .is_err());
}

#[test]
fn keyframe_sequences_pass_through_every_key() {
    let (set, interp) = star_session(1);
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let keys = [1, 3, 0, 4];
    for (k, &key) in keys.iter().enumerate() {
        let delta = k as f64 / (keys.len() - 1) as f64;
        for method in METHODS {
            interp
                .keyframe(&keys, delta, method, &mut scratch, &mut out)
                .unwrap();
            let e = boundary_error(&out, set.pose(key));
            assert!(
                e <= 1e-6,
                "{method:?}: key {k} (pose {key}) at δ = {delta} is off by {e:e}"
            );
        }
    }
    assert!(interp
        .keyframe(&[2], 0.5, InterpMethod::Mms, &mut scratch, &mut out)
        .is_err());
}

/// mms with 16 refinement iterations.
const REFINED: Interpolation = Interpolation {
    method: InterpMethod::Mms,
    refine: 16,
};

#[test]
fn refinement_brings_edge_lengths_closer_bends_little_more_and_leaves_the_end_poses_alone() {
    let (set, interp) = star_session(2);
    let topo = set.topology();
    let mut scratch = interp.scratch();
    let (mut plain, mut refined, mut again) = (Vec::new(), Vec::new(), Vec::new());
    for (i, j) in [(0, 1), (2, 3), (4, 1)] {
        let (a, b) = (set.pose(i), set.pose(j));
        // The star is closed: the refinement holds the δ-blend of the end volumes.
        midway_holding_volume(
            &set,
            &interp,
            (i, j),
            &mut scratch,
            &mut plain,
            &mut refined,
        );
        interp
            .frame_refined(i, j, 0.5, REFINED, &mut scratch, &mut again)
            .unwrap();
        assert_eq!(refined, again, "{i}→{j}: refinement is deterministic");
        let before = edge_length_distortion(topo, a, b, &plain, 0.5);
        let after = edge_length_distortion(topo, a, b, &refined, 0.5);
        assert!(
            after < 0.8 * before,
            "{i}→{j}: edge distortion {:.3} % refined vs {:.3} %",
            after * 100.0,
            before * 100.0
        );
        let bent = bending_deviation(topo, a, b, &plain, 0.5);
        let bent_refined = bending_deviation(topo, a, b, &refined, 0.5);
        // The shell's bending term keeps the dihedral angles within a fifth of the solve's.
        assert!(
            bent_refined <= 1.2 * bent,
            "{i}→{j}: bending {bent_refined:.5} rad refined vs {bent:.5} rad"
        );
        for (delta, pose) in [(0.0, a), (1.0, b)] {
            interp
                .frame_refined(i, j, delta, REFINED, &mut scratch, &mut refined)
                .unwrap();
            interp
                .frame(i, j, delta, InterpMethod::Mms, &mut scratch, &mut plain)
                .unwrap();
            assert_eq!(refined, plain, "{i}→{j} at δ = {delta}: the pose as solved");
            assert!(boundary_error(&refined, pose) <= 1e-6);
        }
    }
    // A blend of two poses is refined towards their weighted lengths; one pose alone stays.
    let mut w = vec![0.0; set.pose_count()];
    w[1] = 1.0;
    w[3] = 1.0;
    interp
        .blend(&w, InterpMethod::Mms, &mut scratch, &mut plain)
        .unwrap();
    interp
        .blend_refined(&w, REFINED, &mut scratch, &mut refined)
        .unwrap();
    let (a, b) = (set.pose(1), set.pose(3));
    assert!(
        edge_length_distortion(topo, a, b, &refined, 0.5)
            < edge_length_distortion(topo, a, b, &plain, 0.5)
    );
}

#[test]
fn refinement_turns_no_more_triangles_over_than_the_solve() {
    // The refinement bench's slender chain: five parts bent up to 120°, pose 1 to each
    // later pose, where its true in-betweens flip 3 triangles in all (refine_bench).
    let c = Character::new(
        CharacterKind::Slender { parts: 5 },
        &CharacterParams::default(),
    );
    let range = PoseRange {
        max_bend: 120f64.to_radians(),
        ..Default::default()
    };
    let mut keys = vec![JointPose::rest(c.part_count())];
    keys.extend((1..6u64).map(|s| c.random_pose(s * 5 + 2, &range)));
    let set = c.pose_set(&keys).unwrap();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let interp = Interpolator::new(&set, &cfg).unwrap();
    let topo = set.topology();
    let mut scratch = interp.scratch();
    let (mut plain, mut refined) = (Vec::new(), Vec::new());
    let (mut solved, mut after) = (0, 0);
    for j in 2..keys.len() {
        let (a, b) = (set.pose(1), set.pose(j));
        interp
            .frame(1, j, 0.5, InterpMethod::Mms, &mut scratch, &mut plain)
            .unwrap();
        interp
            .frame_refined(1, j, 0.5, REFINED, &mut scratch, &mut refined)
            .unwrap();
        solved += flipped_triangles(topo, a, b, &plain);
        after += flipped_triangles(topo, a, b, &refined);
    }
    assert!(
        after <= solved,
        "{after} triangles flipped in the refined frames, {solved} as solved"
    );
}

#[test]
fn frames_between_the_grid_nodes_are_refined_too_whatever_was_refined_before() {
    let (set, interp) = star_session(2);
    let topo = set.topology();
    let (i, j) = (0, 1);
    let (a, b) = (set.pose(i), set.pose(j));
    let mid = 5.0 / 12.0;
    let mut scratch = interp.scratch();
    let mut cold = Vec::new();
    interp
        .frame_refined(i, j, mid, REFINED, &mut scratch, &mut cold)
        .unwrap();
    let mut x = Vec::new();
    let mut edge = |d: f64, how: Interpolation| {
        interp
            .frame_refined(i, j, d, how, &mut scratch, &mut x)
            .unwrap();
        edge_length_distortion(topo, a, b, &x, d)
    };
    // Midway between the nodes δ = 1/3 and 1/2: about as close as the nodes themselves.
    let (low, high) = (edge(1.0 / 3.0, REFINED), edge(0.5, REFINED));
    let between = edge(mid, REFINED);
    let plain = edge(mid, Interpolation::from(InterpMethod::Mms));
    assert!(
        between <= 1.15 * low.max(high),
        "between the nodes {:.3} %, at them {:.3} % and {:.3} %",
        between * 100.0,
        low * 100.0,
        high * 100.0
    );
    assert!(
        between < 0.8 * plain,
        "{:.3} % refined, {:.3} % solved",
        between * 100.0,
        plain * 100.0
    );
    let v = |x: &[Point]| shapeshift::eval::volume(topo, x).unwrap();
    let target = (1.0 - mid) * v(a) + mid * v(b);
    assert!((v(&cold) - target).abs() <= 1e-3 * target.abs());
    // More pairs' nodes than a session keeps, then the first frame again: the same bits.
    let mut other = Vec::new();
    for (p, q) in [(1, 2), (2, 3), (3, 4), (4, 0), (2, 0), (3, 1), (4, 2)] {
        for k in 1..7 {
            let d = k as f64 / 6.0 - 1.0 / 24.0;
            interp
                .frame_refined(p, q, d, REFINED, &mut scratch, &mut other)
                .unwrap();
        }
    }
    let mut again = Vec::new();
    interp
        .frame_refined(i, j, mid, REFINED, &mut scratch, &mut again)
        .unwrap();
    assert_eq!(again, cold, "a frame does not depend on the nodes kept");
    let (_, fresh) = star_session(2);
    let mut first = Vec::new();
    fresh
        .frame_refined(i, j, mid, REFINED, &mut fresh.scratch(), &mut first)
        .unwrap();
    assert_eq!(first, cold, "nor on the session");
}

#[test]
fn an_open_surface_is_refined_to_its_capped_volume_and_counted_by_eval() {
    use shapeshift::mesh::{NamedMesh, PoseSet, TriMesh};
    // The star with the tip of one arm cut off: a surface with a boundary loop, whose
    // plain signed volume would depend on where the origin is.
    let (closed, _) = star_session(2);
    let r = closed.pose(0);
    let far = r.iter().map(|p| p.x).fold(f64::MIN, f64::max);
    let kept: Vec<[u32; 3]> = closed
        .topology()
        .triangles()
        .iter()
        .copied()
        .filter(|t| t.iter().any(|&v| r[v as usize].x < 0.9 * far))
        .collect();
    assert!(kept.len() < closed.topology().triangles().len());
    let meshes = (0..closed.pose_count())
        .map(|p| NamedMesh {
            name: format!("pose {p}"),
            mesh: TriMesh {
                positions: closed.pose(p).to_vec(),
                triangles: kept.clone(),
            },
        })
        .collect();
    let set = PoseSet::new(meshes, 0).unwrap();
    let topo = set.topology();
    assert!(topo.boundary_edge_count() > 0, "the cut leaves a boundary");
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let interp = Interpolator::new(&set, &cfg).unwrap();
    let mut scratch = interp.scratch();
    let (mut plain, mut refined) = (Vec::new(), Vec::new());
    let v = |x: &[Point]| shapeshift::eval::volume(topo, x).unwrap();
    for (i, j) in [(0, 1), (2, 3)] {
        midway_holding_volume(
            &set,
            &interp,
            (i, j),
            &mut scratch,
            &mut plain,
            &mut refined,
        );
        let target = v(&refined);
        // The capped volume is the shape's: moving the frame does not change it.
        let moved: Vec<Point> = refined
            .iter()
            .map(|p| p + shapeshift::math::Vector::new(5.0, -3.0, 2.0))
            .collect();
        assert!((v(&moved) - target).abs() <= 1e-9 * target.abs());
        let (a, b) = (set.pose(i), set.pose(j));
        assert!(
            shapeshift::eval::worst_edge_distortion(topo, a, b, &refined, 0.5)
                >= edge_length_distortion(topo, a, b, &refined, 0.5),
            "the worst edge is at least the mean"
        );
    }
    assert_eq!(
        shapeshift::eval::intersecting_pairs(topo, set.pose(0)),
        0,
        "the star's rest pose does not pass through itself"
    );
}

/// The pair's mms and refined frames at δ = ½ into `plain` and `refined`, checking that
/// the refined one holds the δ-blend of the end poses' (capped) volumes within 0.1 %.
fn midway_holding_volume(
    set: &shapeshift::mesh::PoseSet,
    interp: &Interpolator,
    (i, j): (usize, usize),
    scratch: &mut shapeshift::interp::FrameScratch,
    plain: &mut Vec<Point>,
    refined: &mut Vec<Point>,
) {
    interp
        .frame(i, j, 0.5, InterpMethod::Mms, scratch, plain)
        .unwrap();
    interp
        .frame_refined(i, j, 0.5, REFINED, scratch, refined)
        .unwrap();
    let v = |x: &[Point]| shapeshift::eval::volume(set.topology(), x).unwrap();
    let target = 0.5 * (v(set.pose(i)) + v(set.pose(j)));
    assert!(
        (v(refined) - target).abs() <= 1e-3 * target.abs(),
        "{i}→{j}: volume {} against {target} (mms {})",
        v(refined),
        v(plain)
    );
}
