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
    let cfg = extract(
        &set,
        &ExtractParams {
            min_part_fraction: 0.01,
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    let topo0 = set.topology();
    let at_joint = (0..topo0.triangles().len())
        .min_by(|&a, &b| {
            let x = |t: usize| {
                (topo0.triangles()[t]
                    .iter()
                    .map(|&v| c.rest[v as usize].x)
                    .sum::<f64>()
                    / 3.0
                    - 1.0)
                    .abs()
            };
            x(a).total_cmp(&x(b))
        })
        .unwrap();
    let flex = cfg.labels[at_joint];
    let pre: Vec<Option<u32>> = cfg
        .labels
        .iter()
        .map(|&l| (l != flex).then_some(l))
        .collect();
    let topo = set.topology();
    let d = triangle_deformation(topo.triangles(), set.poses(), 0);
    let er = erode(topo, &pre, &d.gradients, 8);
    // profile along x in [0.6, 1.4] (joint between part 2 = segment 0 and root = segment 1 at x = 1)
    let cx = |t: usize| {
        topo.triangles()[t]
            .iter()
            .map(|&v| c.rest[v as usize].x)
            .sum::<f64>()
            / 3.0
    };
    let mut bins = vec![(0usize, [0usize; 4], 0f64, 0usize); 16];
    for t in 0..topo.triangles().len() {
        let x = cx(t);
        if !(0.6..1.4).contains(&x) {
            continue;
        }
        let b = ((x - 0.6) / 0.05) as usize;
        bins[b].0 += 1;
        bins[b].1[er.labels[t] as usize % 4] += 1;
        for nb in topo.triangle_neighbors(t) {
            bins[b].2 += edge_rigidity(&d.gradients, 8, t, nb as usize);
            bins[b].3 += 1;
        }
    }
    for (k, b) in bins.iter().enumerate() {
        println!(
            "x {:.2}: n {:4} labels {:?} mean rigidity {:.4}",
            0.6 + 0.05 * k as f64,
            b.0,
            b.1,
            b.2 / b.3.max(1) as f64
        );
    }
    println!(
        "pre labels: {:?}",
        (0..4)
            .map(|l| pre.iter().filter(|&&p| p == Some(l)).count())
            .collect::<Vec<_>>()
    );
}
