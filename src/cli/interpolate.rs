//! `shapeshift interpolate`: in-betweens of two poses as a glb animation or as files.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use shapeshift::interp::{InterpMethod, Interpolator, BATCH_FRAMES};
use shapeshift::math::Point;
use shapeshift::mesh::export::{write_atomic, Output};
use shapeshift::mesh::PoseSet;
use shapeshift::mms::PoseConfiguration;

use super::extract::{run_extraction, ExtractTuning};
use super::ImportArgs;

/// Flags of `interpolate`.
#[derive(clap::Args, Clone, Debug)]
#[command(group(clap::ArgGroup::new("when").required(true).args(["frames", "deltas"])))]
#[command(group(clap::ArgGroup::new("dest").required(true).args(["out", "out_dir"])))]
pub struct InterpolateArgs {
    /// Pose at δ = 0.
    #[arg(long)]
    pub from: usize,
    /// Pose at δ = 1.
    #[arg(long)]
    pub to: usize,
    /// N frames evenly spaced from δ = 0 to δ = 1 (both included).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Explicit δ values, comma separated.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub deltas: Option<Vec<f64>>,
    /// mms (the paper), linear or gradient (Xu et al. 2005).
    #[arg(long, default_value = "mms", value_parser = str::parse::<InterpMethod>)]
    pub method: InterpMethod,
    #[command(flatten)]
    pub refine: super::RefineArg,
    /// A pose configuration from `shapeshift extract` (else it is extracted now).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// One glb with the frames as a morph-target animation.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A folder for one file per frame (frame-0000.obj, …).
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// File format with --out-dir: obj or glb.
    #[arg(long, default_value = "obj")]
    pub format: String,
    /// Frames per second of the glb animation.
    #[arg(long, default_value_t = 24.0)]
    pub fps: f64,
}

/// The pose configuration: read from `path` (checked against the pose set) or extracted.
pub fn configuration(
    set: &PoseSet,
    path: Option<&Path>,
    extract: &ExtractTuning,
) -> Result<PoseConfiguration> {
    match path {
        Some(p) => {
            let bytes =
                std::fs::read(p).with_context(|| format!("{}: cannot read", p.display()))?;
            let cfg: PoseConfiguration = serde_json::from_slice(&bytes)
                .with_context(|| format!("{}: not a pose configuration", p.display()))?;
            if cfg.triangles != set.topology().triangles().len() || cfg.poses != set.pose_count() {
                bail!(
                    "{}: made for {} triangles and {} poses, but the inputs have {} triangles and {} poses",
                    p.display(),
                    cfg.triangles,
                    cfg.poses,
                    set.topology().triangles().len(),
                    set.pose_count()
                );
            }
            Ok(cfg)
        }
        None => run_extraction(set, &extract.params(shapeshift::mms::Method::Mms)),
    }
}

pub fn run(
    inputs: &[PathBuf],
    import: &ImportArgs,
    extract: &ExtractTuning,
    args: &InterpolateArgs,
) -> Result<()> {
    let deltas: Vec<f64> = match (&args.deltas, args.frames) {
        (Some(d), _) => d.clone(),
        (None, Some(0)) => bail!("--frames must be at least 1"),
        (None, Some(n)) => shapeshift::interp::even_deltas(n),
        (None, None) => bail!("give --frames or --deltas"),
    };
    if let Some(d) = deltas.iter().find(|d| !d.is_finite()) {
        bail!("δ = {d} is not a finite number");
    }
    if args.out_dir.is_some() && !matches!(args.format.as_str(), "obj" | "glb") {
        bail!("unknown --format '{}': expected obj or glb", args.format);
    }
    let (set, asset) = import.import(inputs)?;
    let output = Output::new(&set, Some(&asset));
    let how = args.refine.with(args.method)?;
    let cfg = configuration(&set, args.config.as_deref(), extract)?;
    let interp = Interpolator::new(&set, &cfg)?;
    let mut scratch = interp.scratch();
    let mut frames: Vec<Vec<Point>> = Vec::with_capacity(deltas.len());
    // Several frames per pass of the solve where that pays (large meshes).
    let step = if interp.batches() { BATCH_FRAMES } else { 1 };
    let mut batch = interp.batch_scratch(step);
    let mut welded = vec![Vec::new(); step];
    for ds in deltas.chunks(step) {
        interp.frames_batch(
            args.from,
            args.to,
            ds,
            how,
            &mut batch,
            &mut scratch,
            &mut welded,
        )?;
        frames.extend(welded[..ds.len()].iter().map(|w| set.uploaded_positions(w)));
    }
    match (&args.out, &args.out_dir) {
        (Some(out), _) => write_atomic(out, &output.glb_animation(&frames, args.fps))?,
        (None, Some(dir)) => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
            for (k, f) in frames.iter().enumerate() {
                let (name, bytes) = match args.format.as_str() {
                    "glb" => (format!("frame-{k:04}.glb"), output.glb_frame(f)),
                    _ => (format!("frame-{k:04}.obj"), output.obj_frame(f)),
                };
                write_atomic(&dir.join(name), &bytes)?;
            }
        }
        (None, None) => bail!("give --out or --out-dir"),
    }
    eprintln!(
        "{} frames, pose {} → {}, method {:?}",
        frames.len(),
        args.from,
        args.to,
        args.method
    );
    Ok(())
}
