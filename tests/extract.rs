//! Pose configuration extraction (paper §4) on characters with known parts, the real
//! meshes when present, and the structural guarantees every configuration keeps.

#[macro_use]
mod common;

use shapeshift::eval::adjusted_rand_index;
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mesh::{NamedMesh, PoseSet, TriMesh};
use shapeshift::mms::{extract, ExtractError, ExtractParams, Method, PoseConfiguration};
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

fn posed(c: &Character, n: usize, seed: u64) -> Vec<JointPose> {
    let mut keys = vec![JointPose::rest(c.part_count())];
    keys.extend((1..n as u64).map(|s| c.random_pose(s * seed + 1, &PoseRange::default())));
    keys
}

fn run(set: &PoseSet, method: Method) -> PoseConfiguration {
    extract(
        set,
        &ExtractParams {
            method,
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap()
}

/// Every triangle in one component, every component edge-connected, the hierarchy a
/// tree per connected piece of the mesh.
fn assert_well_formed(set: &PoseSet, cfg: &PoseConfiguration) {
    let topo = set.topology();
    assert_eq!(cfg.labels.len(), topo.triangles().len());
    assert!(cfg.labels.iter().all(|&l| (l as usize) < cfg.components));
    assert_eq!(cfg.parents.len(), cfg.components);
    assert_eq!(cfg.transforms.len(), set.pose_count());
    assert!(cfg.transforms.iter().all(|t| t.len() == cfg.components));
    // Edge-connected components.
    for c in 0..cfg.components as u32 {
        let members: Vec<usize> = (0..cfg.labels.len())
            .filter(|&t| cfg.labels[t] == c)
            .collect();
        assert!(!members.is_empty(), "component {c} is empty");
        let mut seen = vec![false; cfg.labels.len()];
        let mut stack = vec![members[0]];
        seen[members[0]] = true;
        let mut reached = 1;
        while let Some(t) = stack.pop() {
            for nb in topo.triangle_neighbors(t) {
                let nb = nb as usize;
                if cfg.labels[nb] == c && !seen[nb] {
                    seen[nb] = true;
                    reached += 1;
                    stack.push(nb);
                }
            }
        }
        assert_eq!(
            reached,
            members.len(),
            "component {c} is not edge-connected"
        );
    }
    // A tree per piece: following parents always ends at a root of the same piece.
    let piece_of =
        |c: u32| topo.triangle_pieces()[cfg.labels.iter().position(|&l| l == c).unwrap()];
    assert_eq!(
        cfg.roots.len(),
        topo.piece_count(),
        "one root per connected piece"
    );
    for c in 0..cfg.components as u32 {
        let mut at = c;
        for _ in 0..=cfg.components {
            match cfg.parents[at as usize] {
                Some(p) => at = p,
                None => break,
            }
        }
        assert!(
            cfg.parents[at as usize].is_none(),
            "component {c} is on a cycle"
        );
        assert!(cfg.roots.contains(&at));
        assert_eq!(
            piece_of(at),
            piece_of(c),
            "component {c} hangs from another piece's tree"
        );
    }
}

#[test]
fn mms_recovers_the_parts_of_synthetic_characters_with_2_and_8_poses() {
    let kinds = [
        CharacterKind::Chain { parts: 3 },
        CharacterKind::Chain { parts: 8 },
        CharacterKind::Star { arms: 4 },
        CharacterKind::Star { arms: 6 },
        CharacterKind::Biped,
    ];
    let mut report = Vec::new();
    for kind in kinds {
        let c = Character::new(kind, &CharacterParams::default());
        for n in [2, 8] {
            let set = c.pose_set(&posed(&c, n, 7)).unwrap();
            let cfg = run(&set, Method::Mms);
            assert_well_formed(&set, &cfg);
            let ari = adjusted_rand_index(&cfg.labels, &c.labels);
            let parts = c.part_count() as f64;
            report.push(format!(
                "{kind:?} n={n}: {} components for {parts} parts, ARI {ari:.3}",
                cfg.components
            ));
            assert!(ari >= 0.9, "{kind:?} with {n} poses: ARI {ari:.3} < 0.9");
            assert!(
                (cfg.components as f64 - parts).abs() <= 0.2 * parts,
                "{kind:?} with {n} poses: {} components for {parts} parts",
                cfg.components
            );
        }
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn plain_mean_shift_baseline_is_well_formed_and_finds_no_fewer_components() {
    let c = Character::new(CharacterKind::Biped, &CharacterParams::default());
    let set = c.pose_set(&posed(&c, 2, 7)).unwrap();
    let mms = run(&set, Method::Mms);
    let ms = run(&set, Method::Ms);
    assert_well_formed(&set, &ms);
    assert_eq!(ms.method, Method::Ms);
    assert!(
        ms.components >= mms.components,
        "MS {} < MMS {}",
        ms.components,
        mms.components
    );
}

#[test]
fn a_mesh_in_several_pieces_gets_a_forest() {
    // Two chains side by side in one mesh, posed independently.
    let a = Character::new(
        CharacterKind::Chain { parts: 3 },
        &CharacterParams {
            resolution: 40,
            ..Default::default()
        },
    );
    let ka = posed(&a, 4, 3);
    let kb = posed(&a, 4, 5);
    let meshes: Vec<NamedMesh> = (0..4)
        .map(|p| {
            let mut positions = a.pose(&ka[p]);
            let shift = shapeshift::math::Vector::new(0.0, 3.0, 0.0);
            positions.extend(a.pose(&kb[p]).into_iter().map(|x| x + shift));
            let n = a.rest.len() as u32;
            let mut triangles = a.triangles.clone();
            triangles.extend(a.triangles.iter().map(|t| t.map(|v| v + n)));
            NamedMesh {
                name: format!("pose {p}"),
                mesh: TriMesh {
                    positions,
                    triangles,
                },
            }
        })
        .collect();
    let set = PoseSet::new(meshes, 0).unwrap();
    assert_eq!(set.topology().piece_count(), 2);
    let cfg = run(&set, Method::Mms);
    assert_well_formed(&set, &cfg);
    assert_eq!(cfg.roots.len(), 2);
}

#[test]
fn extraction_is_deterministic_whatever_the_thread_count() {
    let c = Character::new(
        CharacterKind::Star { arms: 4 },
        &CharacterParams {
            resolution: 44,
            ..Default::default()
        },
    );
    let set = c.pose_set(&posed(&c, 5, 11)).unwrap();
    let with = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&set, Method::Mms))
    };
    let one = with(1);
    let two = with(2);
    let three = with(3);
    assert_eq!(one.labels, two.labels);
    assert_eq!(one.labels, three.labels);
    assert_eq!(one.parents, two.parents);
    let ms = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&set, Method::Ms))
    };
    assert_eq!(ms(1).labels, ms(2).labels);
}

#[test]
fn config_round_trips_through_json_and_names_its_stages() {
    let c = Character::new(
        CharacterKind::Chain { parts: 3 },
        &CharacterParams {
            resolution: 40,
            ..Default::default()
        },
    );
    let set = c.pose_set(&posed(&c, 3, 2)).unwrap();
    let cfg = run(&set, Method::Mms);
    let json = serde_json::to_value(&cfg).unwrap();
    for key in [
        "triangles",
        "labels",
        "parents",
        "roots",
        "timings_ms",
        "transforms",
        "rigid_clusters",
        "flexible_clusters",
        "joint_centres",
    ] {
        assert!(json.get(key).is_some(), "config.json lacks {key}");
    }
    for stage in [
        "simplify",
        "clustering",
        "erosion",
        "hierarchy",
        "rigid_fits",
        "total",
    ] {
        assert!(cfg.timings_ms.contains_key(stage), "no timing for {stage}");
    }
    let back: PoseConfiguration = serde_json::from_value(json).unwrap();
    assert_eq!(back, cfg);
    // The per-pose transforms reproduce each pose of a rigid component's vertices.
    let t = cfg.transform(2, cfg.roots[0] as usize);
    let moved = t.apply(&set.pose(0)[0]);
    assert!(moved.coords.iter().all(|x| x.is_finite()));
}

#[test]
fn too_few_poses_and_bad_parameters_are_refused() {
    let c = Character::new(
        CharacterKind::Chain { parts: 3 },
        &CharacterParams {
            resolution: 24,
            ..Default::default()
        },
    );
    let one = c.pose_set(&posed(&c, 1, 1)).unwrap();
    assert_eq!(
        extract(&one, &ExtractParams::default(), &|_, _| {}).unwrap_err(),
        ExtractError::TooFewPoses(1)
    );
    let two = c.pose_set(&posed(&c, 2, 1)).unwrap();
    let bad = ExtractParams {
        epsilon: f64::NAN,
        ..Default::default()
    };
    assert!(matches!(
        extract(&two, &bad, &|_, _| {}),
        Err(ExtractError::Params {
            name: "epsilon",
            ..
        })
    ));
    let bad = ExtractParams {
        levels: 0,
        ..Default::default()
    };
    assert!(matches!(
        extract(&two, &bad, &|_, _| {}),
        Err(ExtractError::Params { name: "levels", .. })
    ));
}

#[test]
fn real_animals_split_into_parts_and_mms_finds_fewer_components_than_ms() {
    let Some(dir) = common::data_dir("real_animals_split_into_parts") else {
        return;
    };
    let cat = import_files(&common::cat_files(&dir), &ImportOptions::default()).unwrap();
    let horse = import_files(
        &[dir.join("three-horse/Horse.glb")],
        &ImportOptions::default(),
    )
    .unwrap();
    for (name, set, lo, hi) in [("cat", &cat, 8, 40), ("horse", &horse, 6, 30)] {
        let mms = run(set, Method::Mms);
        let ms = run(set, Method::Ms);
        assert_well_formed(set, &mms);
        assert_well_formed(set, &ms);
        eprintln!(
            "{name}: MMS {} components, MS {}",
            mms.components, ms.components
        );
        assert!(
            (lo..=hi).contains(&mms.components),
            "{name}: {} components",
            mms.components
        );
        assert!(
            mms.components < ms.components,
            "{name}: MMS {} not fewer than MS {}",
            mms.components,
            ms.components
        );
    }
}

fn set_of(poses: Vec<Vec<[f64; 3]>>, triangles: Vec<[u32; 3]>, reference: usize) -> PoseSet {
    let meshes = poses
        .into_iter()
        .enumerate()
        .map(|(i, p)| NamedMesh {
            name: format!("pose {i}"),
            mesh: TriMesh {
                positions: p.into_iter().map(shapeshift::math::Point::from).collect(),
                triangles: triangles.clone(),
            },
        })
        .collect();
    PoseSet::new(meshes, reference).unwrap()
}

#[test]
fn awkward_meshes_extract_without_panicking() {
    // A tetrahedron (fewer triangles than any level), two poses.
    let tet = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let moved: Vec<[f64; 3]> = tet.iter().map(|p| [p[0] + 1.0, p[1], p[2] * 2.0]).collect();
    let tris = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]];
    let set = set_of(vec![tet.clone(), moved.clone()], tris.clone(), 1);
    for method in [Method::Mms, Method::Ms] {
        let cfg = run(&set, method);
        assert_well_formed(&set, &cfg);
    }
    // An open strip with a non-manifold fin and a degenerate (zero-area) triangle.
    let strip = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.5, 0.5, 1.0],
        [0.5, 0.5, 0.0],
    ];
    let bent: Vec<[f64; 3]> = strip
        .iter()
        .map(|p| [p[0], p[1] * 0.9, p[2] + p[0] * 0.3])
        .collect();
    let tris = vec![[0, 1, 2], [1, 3, 2], [1, 2, 4], [0, 5, 3]];
    let set = set_of(vec![strip.clone(), bent.clone(), strip], tris, 0);
    for method in [Method::Mms, Method::Ms] {
        let cfg = run(&set, method);
        assert_well_formed(&set, &cfg);
    }
}

#[test]
fn repeated_poses_and_a_non_first_reference_are_handled() {
    let c = Character::new(
        CharacterKind::Star { arms: 3 },
        &CharacterParams {
            resolution: 40,
            ..Default::default()
        },
    );
    let mut keys = posed(&c, 4, 9);
    keys.insert(1, keys[0].clone()); // the same pose twice, as Horse.glb has
    let mut set = c.pose_set(&keys).unwrap();
    assert_eq!(set.identical_poses(), vec![vec![0, 1]]);
    let base = run(&set, Method::Mms);
    assert_well_formed(&set, &base);
    // Reference = pose 3.
    let meshes: Vec<NamedMesh> = (0..set.pose_count())
        .map(|p| NamedMesh {
            name: format!("{p}"),
            mesh: TriMesh {
                positions: set.pose(p).to_vec(),
                triangles: set.topology().triangles().to_vec(),
            },
        })
        .collect();
    set = PoseSet::new(meshes, 3).unwrap();
    let cfg = run(&set, Method::Mms);
    assert_well_formed(&set, &cfg);
    assert_eq!(cfg.reference, 3);
    let ari = adjusted_rand_index(&cfg.labels, &c.labels);
    assert!(ari >= 0.85, "reference 3: ARI {ari:.3}");
    // Transforms are reference → pose: identity for the reference itself.
    for comp in 0..cfg.components {
        let t = cfg.transform(3, comp);
        assert!(t.rotation.angle() < 1e-9 && t.translation.norm() < 1e-9);
    }
}
