use shapeshift::eval::adjusted_rand_index;
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{extract, ExtractParams, Method};
use shapeshift::synth::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map(String::as_str).unwrap_or("synth");
    let seed: u64 = std::env::var("SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(7);
    if what == "synth" {
        let kinds = [
            CharacterKind::Chain { parts: 3 },
            CharacterKind::Chain { parts: 8 },
            CharacterKind::Star { arms: 4 },
            CharacterKind::Star { arms: 6 },
            CharacterKind::Biped,
            CharacterKind::Star { arms: 9 },
        ];
        for kind in kinds {
            let c = Character::new(kind, &CharacterParams::default());
            for n in [2usize, 8] {
                let range = PoseRange::default();
                let mut keys = vec![JointPose::rest(c.part_count())];
                keys.extend((1..n as u64).map(|s| c.random_pose(s * seed + 1, &range)));
                let set = c.pose_set(&keys).unwrap();
                let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
                let ari = adjusted_rand_index(&cfg.labels, &c.labels);
                println!("{kind:?} n={n}: parts {} comps {} ARI {ari:.3} rigid {} flex {} total {:.0} ms", c.part_count(), cfg.components, cfg.rigid_clusters, cfg.flexible_clusters, cfg.timings_ms["total"]);
            }
        }
    } else {
        let files: Vec<String> = args[2..].to_vec();
        let set = import_files(&files, &ImportOptions::default()).unwrap();
        for m in [Method::Mms, Method::Ms] {
            let cfg = extract(
                &set,
                &ExtractParams {
                    method: m,
                    ..Default::default()
                },
                &|_, _| {},
            )
            .unwrap();
            let mut sizes = cfg.component_sizes();
            sizes.sort();
            sizes.reverse();
            sizes.truncate(30);
            println!(
                "{m:?}: comps {} rigid {} flex {} sizes {:?}\n  timings {:?}",
                cfg.components, cfg.rigid_clusters, cfg.flexible_clusters, sizes, cfg.timings_ms
            );
            for l in &cfg.levels {
                println!("  {:?}", l);
            }
        }
    }
}
