//! `shapeshift rig`: the pose configuration as a skinned glb (one joint per near-rigid
//! component) animated over key poses.

use std::path::PathBuf;

use anyhow::{bail, Result};
use shapeshift::interp::{Interpolator, Skin};
use shapeshift::mesh::export::{write_atomic, Output};

use super::animate::AnimateArgs;
use super::extract::ExtractTuning;
use super::interpolate::configuration;
use super::ImportArgs;

pub fn run(
    inputs: &[PathBuf],
    import: &ImportArgs,
    extract: &ExtractTuning,
    args: &AnimateArgs,
) -> Result<()> {
    if args.frames < 2 {
        bail!("--frames must be at least 2");
    }
    if !(args.fps.is_finite() && args.fps > 0.0) {
        bail!("--fps must be a positive number");
    }
    let (set, asset) = import.import(inputs)?;
    let cfg = configuration(&set, args.config.as_deref(), extract)?;
    let interp = Interpolator::new(&set, &cfg)?;
    let skin = Skin::fit(&interp, &set, &cfg, &shapeshift::interp::Cancel::never())?;
    let anim = skin.animation(
        &interp,
        &set,
        &args.keys,
        (args.frames - 1) as f64 / args.fps,
    )?;
    write_atomic(
        &args.out,
        &Output::new(&set, Some(&asset)).glb_rig(&skin.welded(&anim)),
    )?;
    eprintln!(
        "{} joints, {} of {} vertices in the bands between components, {} keys and {} correctives over {:.3} s",
        skin.joints.len(),
        skin.band_vertices,
        set.topology().vertex_count(),
        anim.keys.len(),
        anim.correctives.shapes.len(),
        (args.frames - 1) as f64 / args.fps
    );
    Ok(())
}
