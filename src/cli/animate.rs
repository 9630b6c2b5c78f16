//! `shapeshift animate` (keyframes → glb) and `shapeshift blend` (weights → glb).

use std::path::PathBuf;

use anyhow::{bail, Result};
use shapeshift::interp::{InterpMethod, Interpolator};
use shapeshift::mesh::export::{write_atomic, Output};

use super::extract::ExtractTuning;
use super::interpolate::configuration;
use super::ImportArgs;

/// Flags of `animate`.
#[derive(clap::Args, Clone, Debug)]
pub struct AnimateArgs {
    /// Key poses in order, e.g. 0,3,5.
    #[arg(long, value_delimiter = ',', required = true)]
    pub keys: Vec<usize>,
    /// Frames over the whole sequence (the first is key 0, the last the last key).
    #[arg(long)]
    pub frames: usize,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, default_value_t = 24.0)]
    pub fps: f64,
    #[command(flatten)]
    pub refine: super::RefineArg,
}

/// Flags of `blend`.
#[derive(clap::Args, Clone, Debug)]
pub struct BlendArgs {
    /// One weight per pose (normalized to sum 1), e.g. 0.2,0.3,0.5.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        required = true
    )]
    pub weights: Vec<f64>,
    /// The blended frame: a name ending in .obj writes an OBJ, any other a glb.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub refine: super::RefineArg,
}

pub fn animate(
    inputs: &[PathBuf],
    import: &ImportArgs,
    extract: &ExtractTuning,
    args: &AnimateArgs,
) -> Result<()> {
    if args.frames < 2 {
        bail!("--frames must be at least 2");
    }
    let how = args.refine.with(InterpMethod::Mms)?;
    let (set, asset) = import.import(inputs)?;
    let output = Output::new(&set, Some(&asset));
    if let Some(&k) = args.keys.iter().find(|&&k| k >= set.pose_count()) {
        bail!(
            "key pose {k} does not exist: the inputs have {} poses",
            set.pose_count()
        );
    }
    let cfg = configuration(&set, args.config.as_deref(), extract)?;
    let interp = Interpolator::new(&set, &cfg)?;
    let mut scratch = interp.scratch();
    let mut welded = Vec::new();
    let mut frames = Vec::with_capacity(args.frames);
    for f in 0..args.frames {
        let delta = f as f64 / (args.frames - 1) as f64;
        interp.keyframe_refined(&args.keys, delta, how, &mut scratch, &mut welded)?;
        frames.push(set.uploaded_positions(&welded));
    }
    write_atomic(&args.out, &output.glb_animation(&frames, args.fps))?;
    eprintln!("{} frames over keys {:?}", frames.len(), args.keys);
    Ok(())
}

pub fn blend(
    inputs: &[PathBuf],
    import: &ImportArgs,
    extract: &ExtractTuning,
    args: &BlendArgs,
) -> Result<()> {
    let how = args.refine.with(InterpMethod::Mms)?;
    let (set, asset) = import.import(inputs)?;
    let output = Output::new(&set, Some(&asset));
    let cfg = configuration(&set, args.config.as_deref(), extract)?;
    let interp = Interpolator::new(&set, &cfg)?;
    let mut scratch = interp.scratch();
    let mut welded = Vec::new();
    interp.blend_refined(&args.weights, how, &mut scratch, &mut welded)?;
    let frame = set.uploaded_positions(&welded);
    let obj = args
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    let bytes = if obj {
        output.obj_frame(&frame)
    } else {
        output.glb_frame(&frame)
    };
    write_atomic(&args.out, &bytes)?;
    Ok(())
}
