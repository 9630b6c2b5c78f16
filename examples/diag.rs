use shapeshift::eval::adjusted_rand_index;
use shapeshift::mms::{extract, ExtractParams, Method};
use shapeshift::synth::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8);
    let blend: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.6);
    let frac: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.005);
    let kind = match args.get(4).map(String::as_str) {
        Some("star") => CharacterKind::Star { arms: 4 }, Some("star9") => CharacterKind::Star { arms: 9 },
        Some("biped") => CharacterKind::Biped,
        Some("chain8") => CharacterKind::Chain { parts: 8 },
        _ => CharacterKind::Chain { parts: 3 },
    };
    let c = Character::new(
        kind,
        &CharacterParams {
            blend,
            ..Default::default()
        },
    );
    let range = PoseRange::default();
    let mut keys = vec![JointPose::rest(c.part_count())];
    keys.extend((1..n as u64).map(|s| c.random_pose(s * 7 + 1, &range)));
    let set = c.pose_set(&keys).unwrap();
    let cfg = extract(
        &set,
        &ExtractParams {
            method: Method::Mms,
            min_part_fraction: frac,
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    println!(
        "comps {} ARI {:.3} rigid {} flex {} {:?}",
        cfg.components,
        adjusted_rand_index(&cfg.labels, &c.labels),
        cfg.rigid_clusters,
        cfg.flexible_clusters,
        cfg.timings_ms
    );
    for l in &cfg.levels {
        println!(
            "  L{} tris {} pts {} modes {}/{} rigid {} flex {} ms {:.0}+{:.0}",
            l.level,
            l.triangles,
            l.ms_points,
            l.significant_modes,
            l.modes,
            l.rigid_clusters,
            l.flexible_triangles,
            l.mean_shift_ms,
            l.split_ms
        );
    }
    let mut conf = vec![vec![0; c.part_count()]; cfg.components];
    for (t, &l) in cfg.labels.iter().enumerate() {
        conf[l as usize][c.labels[t] as usize] += 1;
    }
    for (k, row) in conf.iter().enumerate() {
        println!("  comp {k:2} parent {:?}: {:?}", cfg.parents[k], row);
    }
}
