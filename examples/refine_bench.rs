//! Near-isometric refinement against the baselines, in one run: `cargo run --release
//! --example refine_bench -- [DATA] [ITERATIONS,…]` (run it with RAYON_NUM_THREADS=1:
//! the times are one thread's). For the shared cat and Horse.glb (reference → each
//! pose) and two synthetic characters (pose 1 → each later pose, ground truth known):
//! mean and worst over the pairs of the edge-length distortion, the bending (dihedral)
//! deviation and the volume change against the blend of the ends, the inverted and
//! the folded triangles, and for the synthetic characters the ground-truth error (mean
//! over δ = 0.25, 0.5, 0.75) and the true in-between's inverted triangles; at δ = 0.5 (a node of the refinement's grid) and at
//! δ = 5/12 (`mid_cell`, halfway between two). Times per frame at 5/12: `ms_first` the
//! pair's first frame (it builds two nodes), `ms` once they are built, `ms_sweep` a
//! 61-frame sweep of a pair from none built. Each measure also per pair (`per_pair`,
//! in the order of `pairs`). One JSON line per input and method: linear, gradient,
//! mms and mms refined with each of ITERATIONS (default 2,4,8,16).

#[path = "common/cat.rs"]
mod cat;

use std::path::Path;
use std::time::Instant;

use serde_json::json;
use shapeshift::eval::{
    bending_deviation, edge_length_distortion, flipped_triangles, folded_triangles,
    inbetween_error, inverted_triangles, volume_change,
};
use shapeshift::interp::{even_deltas, InterpMethod, Interpolation, Interpolator};
use shapeshift::math::{Aabb, Point};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mesh::{PoseSet, Topology};
use shapeshift::mms::{extract, ExtractParams};
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

/// The true in-between of pair k at δ.
type Truth = Box<dyn Fn(usize, f64) -> Vec<Point>>;

/// One input: its poses, the pairs measured and, for synthetic ones, the true
/// in-between of pair k at δ.
struct Input {
    name: String,
    set: PoseSet,
    pairs: Vec<(usize, usize)>,
    truth: Option<Truth>,
}

fn main() {
    let mut args = std::env::args().skip(1);
    let data = cat::data_dir(args.next());
    let iterations: Vec<usize> = args
        .next()
        .map(|s| {
            s.split(',')
                .map(|n| n.parse().expect("iterations"))
                .collect()
        })
        .unwrap_or_else(|| vec![2, 4, 8, 16]);
    let mut methods: Vec<(String, Interpolation)> = [
        ("linear", InterpMethod::Linear),
        ("gradient", InterpMethod::Gradient),
        ("mms", InterpMethod::Mms),
    ]
    .into_iter()
    .map(|(n, m)| (n.to_string(), Interpolation::from(m)))
    .collect();
    for &n in &iterations {
        let how = Interpolation::new(Some(InterpMethod::Mms), Some(n)).expect("iterations");
        methods.push((format!("mms+{n}"), how));
    }
    for input in inputs(&data) {
        measure(&input, &methods);
    }
}

fn inputs(data: &Path) -> Vec<Input> {
    let mut out = Vec::new();
    let cat = data.join("cat-poses");
    if cat.is_dir() {
        let files = cat::cat_files(data);
        let set = import_files(&files, &ImportOptions::default()).expect("the cat's poses");
        out.push(reference_pairs("cat", set));
    } else {
        eprintln!("{}: absent, the cat is skipped", cat.display());
    }
    let horse = data.join("three-horse/Horse.glb");
    if horse.is_file() {
        let set = import_files(&[horse], &ImportOptions::default()).expect("the horse");
        out.push(reference_pairs("horse", set));
    } else {
        eprintln!("{}: absent, the horse is skipped", horse.display());
    }
    for (name, kind) in [
        ("biped", CharacterKind::Biped),
        ("slender", CharacterKind::Slender { parts: 5 }),
    ] {
        let c = Character::new(kind, &CharacterParams::default());
        let range = PoseRange {
            max_bend: 120f64.to_radians(),
            ..Default::default()
        };
        let mut keys = vec![JointPose::rest(c.part_count())];
        keys.extend((1..6u64).map(|s| c.random_pose(s * 5 + 2, &range)));
        let set = c.pose_set(&keys).expect("synthetic poses");
        let pairs: Vec<(usize, usize)> = (2..keys.len()).map(|j| (1, j)).collect();
        let truth_pairs = pairs.clone();
        out.push(Input {
            name: name.into(),
            set,
            pairs,
            truth: Some(Box::new(move |k, d| {
                let (i, j) = truth_pairs[k];
                c.pose(&JointPose::interpolate(&keys[i], &keys[j], d))
            })),
        });
    }
    out
}

fn reference_pairs(name: &str, set: PoseSet) -> Input {
    let r = set.reference();
    let pairs = (0..set.pose_count())
        .filter(|&p| p != r)
        .map(|p| (r, p))
        .collect();
    Input {
        name: name.into(),
        set,
        pairs,
        truth: None,
    }
}

/// δ halfway between two of the refinement's grid nodes (1/3 and 1/2): the grid's
/// worst case.
const MID_CELL: f64 = 5.0 / 12.0;

/// Frames in the slider sweep (δ = 0, 1/60, …, 1).
const SWEEP: usize = 61;

/// Edge, bending, volume, inverted and folded of frame `x` against the blend of `a`
/// and `b` at `d`.
fn measures(topo: &Topology, a: &[Point], b: &[Point], x: &[Point], d: f64) -> [f64; 6] {
    [
        edge_length_distortion(topo, a, b, x, d) * 100.0,
        bending_deviation(topo, a, b, x, d),
        volume_change(topo, a, b, x, d) * 100.0,
        inverted_triangles(topo, a, b, x) as f64,
        folded_triangles(topo, a, b, x) as f64,
        flipped_triangles(topo, a, b, x) as f64,
    ]
}

fn measure(input: &Input, methods: &[(String, Interpolation)]) {
    let set = &input.set;
    let t = Instant::now();
    let cfg = extract(set, &ExtractParams::default(), &|_, _| {}).expect("extraction");
    let interp = Interpolator::new(set, &cfg).expect("interpolator");
    // The sweeps' own session, so that no node of theirs is built before them (a pair
    // and its reverse share nodes); its shell built up front by one refined blend.
    let sweeper = Interpolator::new(set, &cfg).expect("interpolator");
    let mut sweep_scratch = sweeper.scratch();
    let warm = Interpolation::new(Some(InterpMethod::Mms), Some(1)).expect("one iteration");
    let mut swept = Vec::new();
    let even = vec![1.0; set.pose_count()];
    sweeper
        .blend_refined(&even, warm, &mut sweep_scratch, &mut swept)
        .expect("blend");
    eprintln!(
        "{}: {} triangles, {} components, prepared in {:.2} s",
        input.name,
        set.topology().triangles().len(),
        cfg.components,
        t.elapsed().as_secs_f64()
    );
    let topo = set.topology();
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let mut frame = |i, j, d, how: &Interpolation, out: &mut Vec<Point>| {
        let t = Instant::now();
        interp
            .frame_refined(i, j, d, *how, &mut scratch, out)
            .expect("frame");
        t.elapsed().as_secs_f64() * 1e3
    };
    for (name, how) in methods {
        let mut rows = Rows::default();
        for (k, &(i, j)) in input.pairs.iter().enumerate() {
            let (a, b) = (set.pose(i), set.pose(j));
            // The pair's first frame builds the two grid nodes around it.
            rows.first.push(frame(i, j, MID_CELL, how, &mut out));
            rows.mid.push(measures(topo, a, b, &out, MID_CELL));
            // One thread's time per frame once they are built: the median of 5.
            let mut times: Vec<f64> = (0..5)
                .map(|_| frame(i, j, MID_CELL, how, &mut out))
                .collect();
            times.sort_by(f64::total_cmp);
            rows.ms.push(times[2]);
            frame(i, j, 0.5, how, &mut out);
            rows.half.push(measures(topo, a, b, &out, 0.5));
            // A slider's sweep from no node built.
            let total: f64 = even_deltas(SWEEP)
                .into_iter()
                .map(|d| {
                    let t = Instant::now();
                    sweeper
                        .frame_refined(i, j, d, *how, &mut sweep_scratch, &mut swept)
                        .expect("frame");
                    t.elapsed().as_secs_f64() * 1e3
                })
                .sum();
            rows.sweep.push(total / SWEEP as f64);
            if let Some(truth) = &input.truth {
                let diag = Aabb::of(a).expect("a pose").diagonal();
                let mut error = |d| {
                    frame(i, j, d, how, &mut out);
                    inbetween_error(&out, &truth(k, d), diag) * 100.0
                };
                let at = [0.25, 0.5, 0.75].map(&mut error);
                rows.truth.push(at.iter().sum::<f64>() / 3.0);
                rows.truth_mid.push(error(MID_CELL));
                // The true in-between's own count: articulated motion turns some
                // triangles away from both ends' normals.
                let inverted = inverted_triangles(topo, a, b, &truth(k, 0.5));
                rows.truth_inverted.push(inverted as f64);
                let flipped = flipped_triangles(topo, a, b, &truth(k, 0.5));
                rows.truth_flipped.push(flipped as f64);
            }
        }
        rows.print(input, name);
    }
}

/// One method's measures per pair: at δ = 0.5 and [`MID_CELL`], the ground-truth
/// errors, and the times.
#[derive(Default)]
struct Rows {
    half: Vec<[f64; 6]>,
    mid: Vec<[f64; 6]>,
    truth: Vec<f64>,
    truth_mid: Vec<f64>,
    truth_inverted: Vec<f64>,
    truth_flipped: Vec<f64>,
    first: Vec<f64>,
    ms: Vec<f64>,
    sweep: Vec<f64>,
}

impl Rows {
    fn print(&self, input: &Input, name: &str) {
        let column = |v: &[[f64; 6]], m: usize| v.iter().map(|x| x[m]).collect::<Vec<_>>();
        let stat = |v: &[f64]| {
            if v.is_empty() {
                return serde_json::Value::Null;
            }
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let worst = v.iter().copied().fold(f64::MIN, f64::max);
            json!([round(mean), round(worst)])
        };
        let each = |v: &[f64]| v.iter().map(|&x| round(x)).collect::<Vec<_>>();
        let (half, mid) = (&self.half, &self.mid);
        println!(
            "{}",
            json!({
                "input": input.name, "method": name,
                "edge_pct": stat(&column(half, 0)), "bending_rad": stat(&column(half, 1)),
                "volume_pct": stat(&column(half, 2)), "inverted": stat(&column(half, 3)),
                "folded": stat(&column(half, 4)), "truth_error_pct": stat(&self.truth),
                "flipped": stat(&column(half, 5)), "truth_inverted": stat(&self.truth_inverted),
                "truth_flipped": stat(&self.truth_flipped),
                "mid_cell": {
                    "delta": MID_CELL,
                    "edge_pct": stat(&column(mid, 0)), "bending_rad": stat(&column(mid, 1)),
                    "volume_pct": stat(&column(mid, 2)), "inverted": stat(&column(mid, 3)),
                    "folded": stat(&column(mid, 4)), "flipped": stat(&column(mid, 5)),
                    "truth_error_pct": stat(&self.truth_mid),
                },
                "ms": stat(&self.ms), "ms_first": stat(&self.first), "ms_sweep": stat(&self.sweep),
                "pairs": input.pairs, "per_pair": {
                    "edge_pct": each(&column(half, 0)), "bending_rad": each(&column(half, 1)),
                    "volume_pct": each(&column(half, 2)), "inverted": each(&column(half, 3)),
                    "folded": each(&column(half, 4)), "flipped": each(&column(half, 5)),
                    "truth_error_pct": each(&self.truth),
                    "mid_cell_edge_pct": each(&column(mid, 0)),
                },
            })
        );
    }
}

/// Four significant digits, for a readable line.
fn round(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(3 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}
