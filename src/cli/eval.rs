//! `shapeshift eval`: DESIGN's quality measures for each method, as JSON.

use std::path::PathBuf;

use anyhow::{bail, Result};
use serde_json::{json, Value};
use shapeshift::eval::{area_distortion, boundary_error, edge_length_distortion, inbetween_error};
use shapeshift::interp::{InterpMethod, Interpolator};
use shapeshift::mesh::import::import_files;

use super::extract::ExtractTuning;
use super::interpolate::configuration;
use super::ImportArgs;

/// Flags of `eval`.
#[derive(clap::Args, Clone, Debug)]
pub struct EvalArgs {
    #[arg(long)]
    pub from: usize,
    #[arg(long)]
    pub to: usize,
    /// Input poses that are the true in-betweens; pose k stands at δ = (k − from)/(to − from)
    /// (frames of one animation between the two).
    #[arg(long, value_delimiter = ',')]
    pub truth: Vec<usize>,
    /// Methods to measure (default all three).
    #[arg(long, value_delimiter = ',', default_value = "mms,linear,gradient")]
    pub method: Vec<String>,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

fn method(s: &str) -> Result<InterpMethod> {
    Ok(match s {
        "mms" => InterpMethod::Mms,
        "linear" => InterpMethod::Linear,
        "gradient" => InterpMethod::Gradient,
        _ => bail!("unknown method '{s}': expected mms, linear or gradient"),
    })
}

pub fn run(
    inputs: &[PathBuf],
    import: &ImportArgs,
    extract: &ExtractTuning,
    args: &EvalArgs,
) -> Result<()> {
    if args.from == args.to {
        bail!("--from and --to must differ");
    }
    let methods: Vec<(String, InterpMethod)> = args
        .method
        .iter()
        .map(|m| Ok((m.clone(), method(m)?)))
        .collect::<Result<_>>()?;
    let set = import_files(inputs, &import.options())?;
    for &k in args.truth.iter().chain([&args.from, &args.to]) {
        if k >= set.pose_count() {
            bail!(
                "pose {k} does not exist: the inputs have {} poses",
                set.pose_count()
            );
        }
    }
    let cfg = configuration(&set, args.config.as_deref(), extract)?;
    let interp = Interpolator::new(&set, &cfg)?;
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let (a, b) = (set.pose(args.from), set.pose(args.to));
    let diag = set.bbox(args.from).diagonal();
    let span = args.to as f64 - args.from as f64;
    let topo = set.topology();
    let mut report = serde_json::Map::new();
    for (name, m) in methods {
        let mut errors = Vec::new();
        for &k in &args.truth {
            let delta = (k as f64 - args.from as f64) / span;
            interp.frame(args.from, args.to, delta, m, &mut scratch, &mut out)?;
            errors.push(json!({"pose": k, "delta": delta, "error": inbetween_error(&out, set.pose(k), diag)}));
        }
        let values: Vec<f64> = errors.iter().filter_map(|e| e["error"].as_f64()).collect();
        let mut distortion = serde_json::Map::new();
        for delta in [0.25, 0.5, 0.75] {
            interp.frame(args.from, args.to, delta, m, &mut scratch, &mut out)?;
            distortion.insert(format!("{delta}"), json!({"edge_length": edge_length_distortion(topo, a, b, &out, delta), "area": area_distortion(topo, a, b, &out, delta)}));
        }
        let mut boundary = 0f64;
        for (delta, pose) in [(0.0, a), (1.0, b)] {
            interp.frame(args.from, args.to, delta, m, &mut scratch, &mut out)?;
            boundary = boundary.max(boundary_error(&out, pose));
        }
        let mean = if values.is_empty() {
            Value::Null
        } else {
            json!(values.iter().sum::<f64>() / values.len() as f64)
        };
        let max = values.iter().copied().fold(None, |acc: Option<f64>, x| {
            Some(acc.map_or(x, |a| a.max(x)))
        });
        report.insert(name, json!({"inbetween_error": {"mean": mean, "max": max, "frames": errors}, "distortion": distortion, "boundary_error": boundary}));
    }
    let out = json!({"from": args.from, "to": args.to, "diagonal": diag, "components": cfg.components, "methods": report});
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
