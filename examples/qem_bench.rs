//! Times the multi-pose QEM hierarchy: `cargo run --release --example qem_bench [RUNS
//! [POSE FILES… | synthetic RESOLUTION POSES]]`, by default the cat's 10 poses, 15 runs;
//! `synthetic` is the smooth-skinned biped of `bench --synthetic`, built in memory.
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mesh::PoseSet;
use shapeshift::mms::{level_targets, simplify};
use shapeshift::synth::{Character, PoseRange};

fn synthetic(resolution: usize, poses: usize) -> PoseSet {
    let c = Character::smooth_biped(resolution);
    c.pose_set(&c.demo_keys(poses, &PoseRange::default()))
        .expect("the biped's poses")
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs: usize = args
        .first()
        .map_or(15, |r| r.parse().expect("RUNS: a count"));
    let files: Vec<String> = if args.len() > 1 {
        args[1..].to_vec()
    } else {
        let d = std::env::var("SHAPESHIFT_DATA").unwrap_or_else(|_| "../shared/data".into());
        let mut cat = vec![format!("{d}/cat-poses/cat-reference.obj")];
        cat.extend((1..=9).map(|i| format!("{d}/cat-poses/cat-{i:02}.obj")));
        cat
    };
    let set = if files[0] == "synthetic" {
        let arg = |i: usize| -> usize {
            files
                .get(i)
                .and_then(|a| a.parse().ok())
                .expect("synthetic RESOLUTION POSES")
        };
        synthetic(arg(1), arg(2))
    } else {
        import_files(&files, &ImportOptions::default()).expect("the poses")
    };
    let targets = level_targets(set.topology().triangles().len(), 5, 3000);
    let mut times: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let t0 = std::time::Instant::now();
            let h = simplify(
                set.topology(),
                set.poses(),
                &targets,
                &shapeshift::mms::Stop::never(),
            )
            .expect("never stopped");
            std::hint::black_box(&h);
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    println!(
        "multi-pose QEM, {} poses, levels {targets:?}: median {:.1} ms, min {:.1} ms",
        set.pose_count(),
        times[times.len() / 2],
        times[0]
    );
}
