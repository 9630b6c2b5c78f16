use super::*;
use std::cell::Cell;

use super::substitute::{sub_dots_scalar, sub_products_scalar};
use crate::synth::{Character, CharacterKind, CharacterParams, PoseRange};

/// Also on a system large enough that its right-hand side is built in two halves.
#[test]
fn exact_gradients_reproduce_every_pose_with_one_factorization() {
    for (resolution, split) in [(30, false), (RESOLUTION_SPLIT, true)] {
        reproduces_poses(resolution, split);
    }
}

/// A star of this resolution has over [`SPLIT_TERMS`] triangles.
const RESOLUTION_SPLIT: usize = 160;

fn reproduces_poses(resolution: usize, split: bool) {
    let c = Character::new(
        CharacterKind::Star { arms: 3 },
        &CharacterParams {
            resolution,
            ..Default::default()
        },
    );
    let topo = Topology::new(c.rest.len(), c.triangles.clone());
    let sys = PoissonSystem::new(&topo, &c.rest, &[]).unwrap();
    assert_eq!(sys.pins().len(), 1);
    assert_eq!(
        sys.rhs.terms.len() >= SPLIT_TERMS,
        split,
        "{} terms",
        sys.rhs.terms.len()
    );
    let mut scratch = sys.scratch();
    let mut out = Vec::new();
    for seed in 0..3 {
        let pose = c.pose(&c.random_pose(seed, &PoseRange::default()));
        let g = pose_gradients(&topo, &c.rest, &pose);
        let pinned: Vec<Point> = sys.pins().iter().map(|&p| pose[p as usize]).collect();
        sys.solve(
            |t| g[t],
            &pinned,
            |v| pose[v as usize],
            &mut scratch,
            &mut out,
        );
        let err = out
            .iter()
            .zip(&pose)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "pose {seed}: max error {err}");
    }
}

/// The synthetic biped at `resolution` and its topology.
fn biped(resolution: usize) -> (Character, Topology) {
    let c = Character::new(
        CharacterKind::Biped,
        &CharacterParams {
            resolution,
            ..Default::default()
        },
    );
    let topo = Topology::new(c.rest.len(), c.triangles.clone());
    (c, topo)
}

#[test]
fn a_batch_solves_each_frame_as_alone_on_every_factor() {
    let (c, topo) = biped(20);
    for (supernodal, faer_solve) in [
        (SupernodalThreshold::FORCE_SIMPLICIAL, false),
        (SupernodalThreshold::FORCE_SUPERNODAL, false),
        (SupernodalThreshold::FORCE_SUPERNODAL, true),
    ] {
        let sys = PoissonSystem::build(&topo, &c.rest, &[], None, supernodal, faer_solve).unwrap();
        assert!(sys.batches());
        let poses: Vec<Vec<Point>> = (0..3)
            .map(|s| c.pose(&c.random_pose(s, &PoseRange::default())))
            .collect();
        let grads: Vec<Vec<Matrix3>> = poses
            .iter()
            .map(|p| pose_gradients(&topo, &c.rest, p))
            .collect();
        let mut batch = sys.batch_scratch(3);
        let pinned: Vec<Vec<Point>> = poses
            .iter()
            .map(|p| sys.pins().iter().map(|&v| p[v as usize]).collect())
            .collect();
        let products = |term: usize, t: usize, lanes: &mut [[[f64; BATCH_FRAMES]; 3]; 2]| {
            for (k, g) in grads.iter().enumerate() {
                for (lane, w) in lanes.iter_mut().zip(sys.rhs.term_grads[term]) {
                    let p = g[t] * w;
                    for c in 0..3 {
                        lane[c][k] = p[c];
                    }
                }
            }
        };
        sys.batch_rhs(products, &pinned, &mut batch);
        sys.solve_columns(&mut batch);
        let mut outs = vec![Vec::new(); 3];
        sys.batch_positions(|k, v| poses[k][v as usize], &batch, &mut outs);
        for (k, ((p, g), batched)) in poses.iter().zip(&grads).zip(&outs).enumerate() {
            let alone = solve_pose(&sys, g, p);
            let diff = alone
                .iter()
                .zip(batched)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            let err = batched
                .iter()
                .zip(p)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            // Our substitution does each column's arithmetic alike whatever the width.
            let same = if faer_solve { 1e-12 } else { 0.0 };
            assert!(
                diff <= same && err < 1e-9,
                "pose {k}: {diff} from alone, {err} from the pose"
            );
        }
    }
}

#[test]
fn our_solve_of_either_factorization_matches_faers() {
    let (c, topo) = biped(28);
    let build = |supernodal, faer_solve| {
        PoissonSystem::build(&topo, &c.rest, &[], None, supernodal, faer_solve).unwrap()
    };
    let systems = [
        build(SupernodalThreshold::FORCE_SIMPLICIAL, false),
        build(SupernodalThreshold::FORCE_SUPERNODAL, false),
        build(SupernodalThreshold::FORCE_SUPERNODAL, true),
    ];
    assert!(matches!(
        systems[0].factor,
        Factor::Own(Own::Columns { .. })
    ));
    assert!(matches!(systems[1].factor, Factor::Own(Own::Supernodes(_))));
    assert!(matches!(systems[2].factor, Factor::Faer { .. }));
    let pose = c.pose(&c.random_pose(7, &PoseRange::default()));
    // Gradients of a pose, perturbed so the solution is a least-squares compromise.
    let g: Vec<Matrix3> = pose_gradients(&topo, &c.rest, &pose)
        .iter()
        .enumerate()
        .map(|(t, m)| m * (1.0 + 0.1 * ((t as f64) * 0.7).sin()))
        .collect();
    let solutions: Vec<Vec<Point>> = systems
        .iter()
        .map(|sys| solve_pose(sys, &g, &pose))
        .collect();
    for other in &solutions[1..] {
        let diff = solutions[0]
            .iter()
            .zip(other)
            .map(|(p, q)| (p - q).norm())
            .fold(0.0, f64::max);
        assert!(diff < 1e-10, "solutions differ by {diff}");
    }
}

/// The two threads' substitution by the tree does each row's operations in the order
/// of one pass: the same bits, on one thread and on two, and a frame solved on two
/// threads equals the frame on one.
#[test]
fn the_tree_split_substitution_equals_one_pass() {
    let (c, topo) = biped(80);
    let sys = PoissonSystem::build(
        &topo,
        &c.rest,
        &[],
        None,
        SupernodalThreshold::FORCE_SUPERNODAL,
        false,
    )
    .unwrap();
    let Factor::Own(own @ Own::Supernodes(sn)) = &sys.factor else {
        panic!("a supernodal factor")
    };
    // Large enough that a frame on two threads takes the split.
    assert!(
        sn.values.len() >= TREE_ENTRIES,
        "{} entries",
        sn.values.len()
    );
    let split = sys.tree.as_ref().expect("the biped's tree splits");
    assert!(split.shares.iter().all(|s| !s.is_empty()));
    let b: Vec<[f64; 3]> = (0..sys.free_count)
        .map(|r| std::array::from_fn(|c| ((r * 3 + c) as f64 * 0.37).sin()))
        .collect();
    let mut one = b.clone();
    own.substitute(&mut one);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut x = b.clone();
        pool.install(|| split.substitute(sn, &mut x));
        assert!(
            x.iter()
                .flatten()
                .zip(one.iter().flatten())
                .all(|(p, q)| p.to_bits() == q.to_bits()),
            "{threads} threads"
        );
    }
    // It solves the system: K x = b to the factor's rounding.
    let pose = c.pose(&c.random_pose(3, &PoseRange::default()));
    let g = pose_gradients(&topo, &c.rest, &pose);
    let frame = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| solve_pose(&sys, &g, &pose))
    };
    let (two, single) = (frame(2), frame(1));
    assert_eq!(two, single);
    let err = two
        .iter()
        .zip(&pose)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(err < 1e-9, "{err} from the pose");
}

/// The frame of target gradients `g`, pinned and floating vertices where `pose` has
/// them.
fn solve_pose(sys: &PoissonSystem, g: &[Matrix3], pose: &[Point]) -> Vec<Point> {
    let pinned: Vec<Point> = sys.pins().iter().map(|&p| pose[p as usize]).collect();
    let mut out = Vec::new();
    sys.solve(
        |t| g[t],
        &pinned,
        |v| pose[v as usize],
        &mut sys.scratch(),
        &mut out,
    );
    out
}

/// Numbers of every sign and size, from a fixed seed.
fn numbers(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi((s % 7) as i32 - 3)
        })
        .collect()
}

fn cells(v: &[f64]) -> Vec<Cell<[f64; 3]>> {
    v.chunks_exact(3)
        .map(|c| Cell::new([c[0], c[1], c[2]]))
        .collect()
}

fn bits(c: &[Cell<[f64; 3]>]) -> Vec<[u64; 3]> {
    c.iter().map(|c| c.get().map(f64::to_bits)).collect()
}

#[cfg(target_arch = "x86_64")]
#[test]
fn the_lanes_give_the_scalar_loops_bits() {
    if !lanes3::available() {
        eprintln!("no AVX2 on this CPU: the lanes are not used, nothing to compare");
        return;
    }
    // Every remainder of four columns, rows longer than the columns (as a block's
    // rows are), lengths from the smallest the lanes take.
    for n in lanes3::MIN_COLUMNS..=19 {
        let rows = numbers(lanes3::ROWS * (n + 3), n as u64);
        let l: [&[f64]; lanes3::ROWS] =
            std::array::from_fn(|j| &rows[j * (n + 3)..(j + 1) * (n + 3)]);
        let y = cells(&numbers(3 * n, 100 + n as u64));
        let start = numbers(3 * lanes3::ROWS, 200 + n as u64);
        let acc0: [[f64; 3]; lanes3::ROWS] =
            std::array::from_fn(|j| [start[3 * j], start[3 * j + 1], start[3 * j + 2]]);
        let (mut lanes, mut scalar) = (acc0, acc0);
        // SAFETY: AVX2 checked above; every row holds n + 3 ≥ n entries.
        unsafe { lanes3::sub_dots(&mut lanes, l, &y) };
        sub_dots_scalar(&mut scalar, l, &y);
        assert_eq!(
            lanes.map(|a| a.map(f64::to_bits)),
            scalar.map(|a| a.map(f64::to_bits)),
            "forward, {n} columns"
        );
        let (a, b) = (
            cells(&numbers(3 * n, 300 + n as u64)),
            cells(&numbers(3 * n, 300 + n as u64)),
        );
        // SAFETY: as above.
        unsafe { lanes3::sub_products(&a, l, acc0) };
        sub_products_scalar(&b, l, acc0);
        assert_eq!(bits(&a), bits(&b), "backward, {n} columns");
        assert_ne!(
            bits(&a),
            bits(&cells(&numbers(3 * n, 300 + n as u64))),
            "backward changed nothing"
        );
    }
}
