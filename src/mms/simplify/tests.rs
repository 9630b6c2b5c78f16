use super::*;
use crate::math::Vector;
use crate::synth::{Character, CharacterKind, CharacterParams, PoseRange};

/// The scalar cost: each pose's summed quadric at its optimum, in pose order.
fn scalar_cost(qu: &[Quadric], qv: &[Quadric], pu: &[Point], pv: &[Point]) -> (f64, Vec<Point>) {
    let mut total = 0.0;
    let mut at = Vec::new();
    for p in 0..qu.len() {
        let q = Quadric::sum(&qu[p], &qv[p]);
        let x = q.optimum(&pu[p], &pv[p]);
        total += q.error(&x).max(0.0);
        at.push(x);
    }
    (total, at)
}

#[test]
fn the_lanes_give_the_scalar_costs_bits() {
    // Planes of a triangle fan in 1 to 11 poses, a degenerate quadric (zero: no μ,
    // the midpoint) and a huge one (its solve overflows to the midpoint).
    let mut seed = 7u64;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for poses in 1..=11 {
        for case in 0..40 {
            let mut qu = Vec::new();
            let mut qv = Vec::new();
            let (mut pu, mut pv) = (Vec::new(), Vec::new());
            for p in 0..poses {
                let mut quad = |q: &mut Quadric| {
                    for _ in 0..3 {
                        let n = Vector::new(next(), next(), next()).normalize();
                        q.add(&Quadric::plane(&n, next(), next().abs() + 0.1));
                    }
                };
                let (mut a, mut b) = (Quadric::default(), Quadric::default());
                match (case % 5, p % 3) {
                    (0, 0) => {}
                    (1, 1) => {
                        a.0 = [1e300; 10];
                        b.0 = [1e300; 10];
                    }
                    _ => {
                        quad(&mut a);
                        quad(&mut b);
                    }
                }
                qu.push(a);
                qv.push(b);
                pu.push(Point::new(next(), next(), next()));
                pv.push(Point::new(next(), next(), next()));
            }
            let (want, at) = scalar_cost(&qu, &qv, &pu, &pv);
            let ends = lanes::Ends {
                qu: &qu,
                qv: &qv,
                pu: &pu,
                pv: &pv,
            };
            for avx2 in [false, lanes::has_avx2()] {
                let got = lanes::cost(avx2, &ends);
                assert_eq!(got.to_bits(), want.to_bits(), "{poses} poses, case {case}");
                let mut out = Vec::new();
                lanes::optima(avx2, &ends, &mut out);
                for (x, y) in out.iter().zip(&at) {
                    for c in 0..3 {
                        assert_eq!(x[c].to_bits(), y[c].to_bits(), "{poses} poses, case {case}");
                    }
                }
            }
        }
    }
}

#[test]
fn level_schedule_follows_the_paper() {
    assert_eq!(
        level_targets(14410, 5, 3000),
        vec![3000, 5852, 8705, 11557, 14410]
    );
    assert_eq!(level_targets(2000, 5, 3000), vec![2000]);
}

pub(super) fn star() -> (Character, Vec<Vec<Point>>, Topology) {
    let c = Character::new(
        CharacterKind::Star { arms: 3 },
        &CharacterParams {
            resolution: 36,
            ..Default::default()
        },
    );
    let poses: Vec<Vec<Point>> = (0..3)
        .map(|s| c.pose(&c.random_pose(s, &PoseRange::default())))
        .collect();
    let topo = Topology::new(c.rest.len(), c.triangles.clone());
    (c, poses, topo)
}

#[test]
fn hierarchy_reaches_targets_keeps_manifold_and_splits_restore_every_triangle() {
    let (c, poses, topo) = star();
    let targets = level_targets(c.triangles.len(), 4, 800);
    let h = simplify(&topo, &poses, &targets, &Stop::never()).unwrap();
    check_hierarchy(&c, &targets, &h);
}

/// The split simplification (forced here at any size) keeps every promise of the
/// sequential one.
#[test]
fn split_hierarchy_reaches_targets_keeps_manifold_and_splits_restore_every_triangle() {
    let (c, poses, topo) = star();
    let targets = level_targets(c.triangles.len(), 4, 800);
    let h = simplify_with(&topo, &poses, &targets, &Stop::never(), 0, None).unwrap();
    check_hierarchy(&c, &targets, &h);
}

/// An observer is handed every level as it is made, the input's first and then finer
/// to coarser, whole or in halves: the very levels the hierarchy holds.
#[test]
fn the_observer_is_handed_every_level_finest_first() {
    let (c, poses, topo) = star();
    let targets = level_targets(c.triangles.len(), 4, 800);
    for split_from in [usize::MAX, 0] {
        let handed = std::sync::Mutex::new(Vec::new());
        let observe = |l: &Arc<Level>| handed.lock().unwrap().push(Arc::clone(l));
        let h = simplify_with(
            &topo,
            &poses,
            &targets,
            &Stop::never(),
            split_from,
            Some(&observe),
        )
        .unwrap();
        let handed = handed.into_inner().unwrap();
        assert_eq!(handed.len(), h.levels.len(), "split from {split_from}");
        for (a, b) in handed.iter().zip(h.levels.iter().rev()) {
            assert!(Arc::ptr_eq(a, b), "split from {split_from}");
        }
        assert_eq!(handed[0].triangles.len(), c.triangles.len());
    }
}

/// The cut depends on the mesh alone: one thread or two build the same hierarchy.
#[test]
fn split_hierarchy_is_the_same_on_one_thread_and_two() {
    let (c, poses, topo) = star();
    let targets = level_targets(c.triangles.len(), 4, 800);
    let build = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| simplify_with(&topo, &poses, &targets, &Stop::never(), 0, None).unwrap())
    };
    let (one, two) = (build(1), build(2));
    for (a, b) in one.levels.iter().zip(&two.levels) {
        assert_eq!(a.triangles, b.triangles);
        assert_eq!(a.corners, b.corners);
        assert_eq!(a.positions, b.positions);
    }
    for (a, b) in one.splits.iter().zip(&two.splits) {
        let key = |s: &VertexSplit| (s.kept, s.removed, s.restored.clone());
        assert_eq!(
            a.iter().map(key).collect::<Vec<_>>(),
            b.iter().map(key).collect::<Vec<_>>()
        );
    }
}

fn check_hierarchy(c: &Character, targets: &[usize], h: &MeshHierarchy) {
    assert_eq!(h.levels.len(), 4);
    assert_eq!(h.splits.len(), 3);
    assert_eq!(h.levels[3].triangles.len(), c.triangles.len());
    for (l, level) in h.levels.iter().enumerate() {
        assert!(
            level.triangles.len() <= targets[l] + 1,
            "level {l}: {} > {}",
            level.triangles.len(),
            targets[l]
        );
        let t = Topology::new(c.rest.len(), level.corners.clone());
        assert_eq!(
            (
                t.boundary_edge_count(),
                t.non_manifold_edge_count(),
                t.piece_count()
            ),
            (0, 0, 1),
            "level {l} stays closed"
        );
        // No triangle flipped in any pose relative to the input's orientation of the surface.
        for p in 0..3 {
            let x = &level.positions[p];
            let vol: f64 = level
                .corners
                .iter()
                .map(|tr| {
                    let [a, b, d] = tr.map(|v| x[v as usize].coords);
                    a.dot(&b.cross(&d))
                })
                .sum();
            assert!(vol > 0.0);
        }
    }
    // Undoing level i's splits brings back exactly level i+1's triangles.
    for l in 0..3 {
        let mut alive: std::collections::BTreeSet<u32> =
            h.levels[l].triangles.iter().copied().collect();
        for s in &h.splits[l] {
            for (t, _) in &s.restored {
                assert!(alive.insert(*t));
            }
        }
        assert_eq!(
            alive.into_iter().collect::<Vec<_>>(),
            h.levels[l + 1].triangles
        );
    }
}
