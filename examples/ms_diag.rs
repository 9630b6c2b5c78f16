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
    let l1 = &h.levels[std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0)];
    let d = triangle_deformation(&l1.corners, &l1.positions, 0);
    // group by true part label
    let mut by_part = vec![Vec::new(); 3];
    for (k, &t) in l1.triangles.iter().enumerate() {
        by_part[c.labels[t as usize] as usize].push(k);
    }
    let l1d = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>();
    for p in 0..3 {
        // how many triangles of part p lie within h/10 of the part's most common sequence (first interior)?
        let members = &by_part[p];
        let mut best = (0, 0);
        for &a in members.iter().step_by(17) {
            let cnt = members
                .iter()
                .filter(|&&b| l1d(d.sequences.get(a), d.sequences.get(b)) < 0.05)
                .count();
            if cnt > best.0 {
                best = (cnt, a);
            }
        }
        println!(
            "part {p}: {} tris at level 1, densest tight group {} (h = {})",
            members.len(),
            best.0,
            ExtractParams::default().bandwidth(8)
        );
    }
    let w: Vec<f64> = d.areas.clone();
    let ones = vec![1.0; w.len()];
    let r = mean_shift(
        &d.sequences,
        &w,
        &ones,
        &MeanShiftParams {
            bandwidth: 0.9,
            min_mode_count: 30.0,
            max_iterations: 100,
        },
    );
    println!("modes {} / {}", r.modes.len(), r.all_modes);
    for m in 0..r.modes.len() {
        let mut per = [0; 3];
        for (k, a) in r.assignment.iter().enumerate() {
            if *a == Some(m as u32) {
                per[c.labels[l1.triangles[k] as usize] as usize] += 1;
            }
        }
        println!(" mode {m}: {per:?}");
    }
}
#[allow(dead_code)]
fn unused() {}
