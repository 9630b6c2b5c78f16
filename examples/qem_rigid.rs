use shapeshift::mms::*;
use shapeshift::synth::*;
fn main() {
    let c = Character::new(
        CharacterKind::Chain { parts: 3 },
        &CharacterParams {
            blend: 0.4,
            ..Default::default()
        },
    );
    let range = PoseRange::default();
    let mut keys = vec![JointPose::rest(3)];
    keys.extend((1..8u64).map(|s| c.random_pose(s * 7 + 1, &range)));
    let set = c.pose_set(&keys).unwrap();
    let targets = level_targets(set.topology().triangles().len(), 5, 3000);
    let h = simplify(set.topology(), set.poses(), &targets);
    for li in [4usize, 3, 2, 1, 0] {
        let l = &h.levels[li];
        let mut used = vec![false; c.rest.len()];
        for t in &l.corners {
            for &v in t {
                used[v as usize] = true;
            }
        }
        for part in 0..3u32 {
            let mut worst = 0f64;
            let mut n = 0;
            for v in 0..c.rest.len() {
                if !used[v] || c.influences[v].len() != 1 || c.influences[v][0].0 != part {
                    continue;
                }
                n += 1;
                for (a, k) in keys.iter().enumerate() {
                    let t = c.part_transforms(k)[part as usize];
                    let pred = t.transform_point(&l.positions[0][v]);
                    worst = worst.max((pred - l.positions[a][v]).norm());
                }
            }
            println!(
                "level {li} part {part}: {n} single-influence verts, worst rigid error {worst:.2e}"
            );
            let d = triangle_deformation(&l.corners, &l.positions, 0);
            let mut core = 0;
            let mut exact = 0;
            for (k, t) in l.corners.iter().enumerate() {
                if !t.iter().all(|&v| {
                    c.influences[v as usize].len() == 1 && c.influences[v as usize][0].0 == part
                }) {
                    continue;
                }
                core += 1;
                let ok = keys.iter().enumerate().all(|(a, kp)| {
                    let r = c.part_transforms(kp)[part as usize]
                        .fixed_view::<3, 3>(0, 0)
                        .into_owned();
                    let seq = &d.sequences.get(k)[a * 9..a * 9 + 9];
                    (0..9)
                        .map(|j| (seq[j] as f64 - r[(j / 3, j % 3)]).abs())
                        .sum::<f64>()
                        < 1e-3
                });
                if ok {
                    exact += 1;
                }
            }
            println!("   core triangles {core}, with the part's exact rotation {exact}");
        }
    }
}
#[allow(dead_code)]
fn core_check() {}
