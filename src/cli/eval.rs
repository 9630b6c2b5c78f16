//! `shapeshift eval`: DESIGN's quality measures for each method, as JSON — for one pose
//! pair (`--from`, `--to`, optionally against true in-betweens), or for the reference
//! pose to every other pose with the mean and worst over the pairs.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Result};
use serde_json::{json, Map, Value};
use shapeshift::eval::{
    area_distortion, bending_deviation, boundary_error, edge_length_distortion, flipped_triangles,
    folded_triangles, inbetween_error, intersecting_pairs, inverted_triangles, volume_change,
    worst_edge_distortion,
};
use shapeshift::interp::{FrameScratch, InterpMethod, Interpolation, Interpolator};
use shapeshift::math::Point;
use shapeshift::mesh::import::import_files;
use shapeshift::mesh::PoseSet;

use super::extract::ExtractTuning;
use super::interpolate::configuration;
use super::ImportArgs;

/// Flags of `eval`.
#[derive(clap::Args, Clone, Debug)]
pub struct EvalArgs {
    /// The pair's first pose (with --to); without both, every pair reference → pose.
    #[arg(long, requires = "to")]
    pub from: Option<usize>,
    #[arg(long, requires = "from")]
    pub to: Option<usize>,
    /// Input poses that are the true in-betweens; pose k stands at δ = (k − from)/(to − from)
    /// (frames of one animation between the two).
    #[arg(long, value_delimiter = ',', requires = "from")]
    pub truth: Vec<usize>,
    /// Methods to measure: mms, linear, gradient, and refined (mms with --refine
    /// iterations of near-isometric refinement).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "mms,linear,gradient,refined"
    )]
    pub method: Vec<String>,
    /// Refinement iterations of the "refined" method (16: the cat's edge distortion
    /// within 0.4 % mean, 0.6 % worst, bending no more than mms's).
    #[arg(long, default_value_t = 16)]
    pub refine: usize,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// δ of the distortion measures.
const DELTAS: [f64; 3] = [0.25, 0.5, 0.75];

/// A method as measured: the interpolation method and refinement iterations.
type Measured = Interpolation;

fn measured(s: &str, refine: usize) -> Result<Measured> {
    let (method, refine) = match s {
        "mms" => (InterpMethod::Mms, 0),
        "linear" => (InterpMethod::Linear, 0),
        "gradient" => (InterpMethod::Gradient, 0),
        "refined" => (InterpMethod::Mms, refine),
        _ => bail!("unknown method '{s}': expected mms, linear, gradient or refined"),
    };
    Interpolation::new(Some(method), Some(refine)).map_err(|e| anyhow::anyhow!("--{e}"))
}

pub fn run(
    inputs: &[PathBuf],
    import: &ImportArgs,
    extract: &ExtractTuning,
    args: &EvalArgs,
) -> Result<()> {
    let methods: Vec<(String, Measured)> = args
        .method
        .iter()
        .map(|m| Ok((m.clone(), measured(m, args.refine)?)))
        .collect::<Result<_>>()?;
    let set = import_files(inputs, &import.options())?;
    let pairs: Vec<(usize, usize)> = match (args.from, args.to) {
        (Some(a), Some(b)) => vec![(a, b)],
        _ => {
            let r = set.reference();
            (0..set.pose_count())
                .filter(|&p| p != r)
                .map(|p| (r, p))
                .collect()
        }
    };
    for &k in args
        .truth
        .iter()
        .chain(pairs.iter().flat_map(|(a, b)| [a, b]))
    {
        if k >= set.pose_count() {
            bail!(
                "pose {k} does not exist: the inputs have {} poses",
                set.pose_count()
            );
        }
    }
    if pairs.is_empty() || pairs.iter().any(|(a, b)| a == b) {
        bail!("--from and --to must differ (or the inputs need two poses)");
    }
    let cfg = configuration(&set, args.config.as_deref(), extract)?;
    let interp = Interpolator::new(&set, &cfg)?;
    let mut e = Evaluator {
        set: &set,
        interp: &interp,
        scratch: interp.scratch(),
        out: Vec::new(),
    };
    let mut reports = Vec::new();
    for &(from, to) in &pairs {
        let mut report = Map::new();
        for (name, m) in &methods {
            report.insert(name.clone(), e.pair(from, to, *m, &args.truth)?);
        }
        reports.push(json!({"from": from, "to": to, "methods": report}));
    }
    let diag = set.bbox(set.reference()).diagonal();
    let out = if pairs.len() == 1 {
        let mut single = reports.remove(0);
        single["diagonal"] = json!(diag);
        single["components"] = json!(cfg.components);
        single["refine"] = json!(args.refine);
        single
    } else {
        let summary: Map<String, Value> = methods
            .iter()
            .map(|(name, _)| (name.clone(), summarize(&reports, name)))
            .collect();
        json!({"diagonal": diag, "components": cfg.components, "refine": args.refine, "pairs": reports, "summary": summary})
    };
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

struct Evaluator<'a> {
    set: &'a PoseSet,
    interp: &'a Interpolator,
    scratch: FrameScratch,
    out: Vec<Point>,
}

impl Evaluator<'_> {
    fn frame(&mut self, from: usize, to: usize, delta: f64, m: Measured) -> Result<()> {
        let (s, o) = (&mut self.scratch, &mut self.out);
        self.interp.frame_refined(from, to, delta, m, s, o)?;
        Ok(())
    }

    /// Every measure of method `m` between poses `from` and `to`.
    fn pair(&mut self, from: usize, to: usize, m: Measured, truth: &[usize]) -> Result<Value> {
        let set = self.set;
        let (a, b) = (set.pose(from), set.pose(to));
        let topo = set.topology();
        let diag = set.bbox(from).diagonal();
        let span = to as f64 - from as f64;
        let mut errors = Vec::new();
        for &k in truth {
            let delta = (k as f64 - from as f64) / span;
            self.frame(from, to, delta, m)?;
            errors.push(json!({"pose": k, "delta": delta, "error": inbetween_error(&self.out, set.pose(k), diag)}));
        }
        let values: Vec<f64> = errors.iter().filter_map(|e| e["error"].as_f64()).collect();
        let mut distortion = Map::new();
        for delta in DELTAS {
            self.frame(from, to, delta, m)?;
            let x = &self.out;
            distortion.insert(
                format!("{delta}"),
                json!({
                    "edge_length": edge_length_distortion(topo, a, b, x, delta),
                    "area": area_distortion(topo, a, b, x, delta),
                    "bending_rad": bending_deviation(topo, a, b, x, delta),
                    "volume": volume_change(topo, a, b, x, delta),
                    "folded_triangles": folded_triangles(topo, a, b, x),
                    "inverted_triangles": inverted_triangles(topo, a, b, x),
                    "flipped_triangles": flipped_triangles(topo, a, b, x),
                    "worst_edge": worst_edge_distortion(topo, a, b, x, delta),
                    "intersecting_pairs": intersecting_pairs(topo, x),
                }),
            );
        }
        let mut boundary = 0f64;
        for (delta, pose) in [(0.0, a), (1.0, b)] {
            self.frame(from, to, delta, m)?;
            boundary = boundary.max(boundary_error(&self.out, pose));
        }
        // One thread's time per frame at δ = 0.5 (the median of 11).
        let mut times = Vec::new();
        for _ in 0..11 {
            let t = Instant::now();
            self.frame(from, to, 0.5, m)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        let mean = if values.is_empty() {
            Value::Null
        } else {
            json!(values.iter().sum::<f64>() / values.len() as f64)
        };
        let max = values.iter().copied().fold(None, |acc: Option<f64>, x| {
            Some(acc.map_or(x, |a| a.max(x)))
        });
        Ok(
            json!({"inbetween_error": {"mean": mean, "max": max, "frames": errors}, "distortion": distortion, "boundary_error": boundary, "frame_ms": times[5]}),
        )
    }
}

/// Mean and worst over the pairs of method `name`'s measures at δ = 0.5.
fn summarize(reports: &[Value], name: &str) -> Value {
    let at = |r: &Value, k: &str| r["methods"][name]["distortion"]["0.5"][k].as_f64();
    let mut out = Map::new();
    for k in [
        "edge_length",
        "area",
        "bending_rad",
        "volume",
        "folded_triangles",
        "inverted_triangles",
        "flipped_triangles",
        "worst_edge",
        "intersecting_pairs",
    ] {
        let v: Vec<f64> = reports.iter().filter_map(|r| at(r, k)).collect();
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let worst = v.iter().copied().fold(0.0, f64::max);
        out.insert(k.into(), json!({"mean": mean, "worst": worst}));
    }
    let ms: Vec<f64> = reports
        .iter()
        .filter_map(|r| r["methods"][name]["frame_ms"].as_f64())
        .collect();
    out.insert(
        "frame_ms".into(),
        json!(ms.iter().sum::<f64>() / ms.len().max(1) as f64),
    );
    if name != "mms" && reports.iter().all(|r| r["methods"].get("mms").is_some()) {
        out.insert("worse_than_mms".into(), worse_than_mms(reports, name));
    }
    Value::Object(out)
}

/// Of every pair's frames at [`DELTAS`], how many are worse under method `name` than
/// under mms on the measures a refinement must not worsen (volume beyond rounding;
/// flipped triangles: no more than the unrefined frame's).
fn worse_than_mms(reports: &[Value], name: &str) -> Value {
    let mut out = Map::new();
    let frames = reports.len() * DELTAS.len();
    for (k, slack) in [
        ("worst_edge", 0.0),
        ("intersecting_pairs", 0.0),
        ("volume", 1e-9),
        ("flipped_triangles", 0.0),
    ] {
        let worse = reports
            .iter()
            .flat_map(|r| DELTAS.map(|d| (r, format!("{d}"))))
            .filter(|(r, d)| {
                let at = |m: &str| r["methods"][m]["distortion"][d.as_str()][k].as_f64();
                matches!((at(name), at("mms")), (Some(a), Some(b)) if a > b + slack)
            })
            .count();
        out.insert(k.into(), json!(worse));
    }
    out.insert("frames".into(), json!(frames));
    Value::Object(out)
}
