//! `shapeshift extract`: pose configuration → config.json (and a colored glb).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result};
use shapeshift::mesh::export::write_atomic;
use shapeshift::mesh::import::import_files;
use shapeshift::mesh::PoseSet;
use shapeshift::mms::{extract, ErosionPriority, ExtractParams, Method, PoseConfiguration};

use super::ImportArgs;

/// Extraction flags (they fill [`ExtractParams`]).
#[derive(clap::Args, Clone, Debug)]
pub struct ExtractArgs {
    /// mms (multiresolution mean shift) or ms (plain mean shift, the baseline).
    #[arg(long, default_value = "mms", value_parser = str::parse::<Method>)]
    pub method: Method,
    #[command(flatten)]
    pub tuning: ExtractTuning,
}

/// The extraction knobs besides the method (shared with `interpolate`).
#[derive(clap::Args, Clone, Debug)]
pub struct ExtractTuning {
    /// Levels of the QEM hierarchy.
    #[arg(long, default_value_t = ExtractParams::default().levels)]
    pub levels: usize,
    /// Triangles of the coarsest level.
    #[arg(long, default_value_t = ExtractParams::default().coarsest)]
    pub coarsest: usize,
    /// ε of the mean-shift radius h = 9nε/4.
    #[arg(long, default_value_t = ExtractParams::default().epsilon)]
    pub epsilon: f64,
    /// Erosion order: similarity (to the cluster's rotations, default) or rigidity
    /// (the paper's eq. 3 edge rigidity).
    #[arg(long, default_value = "similarity", value_parser = str::parse::<ErosionPriority>)]
    pub erosion: ErosionPriority,
    /// Core radius (× h) of a significant mode's basin.
    #[arg(long, default_value_t = ExtractParams::default().core_radius)]
    pub core_radius: f64,
}

impl ExtractTuning {
    pub fn params(&self, method: Method) -> ExtractParams {
        ExtractParams {
            method,
            levels: self.levels,
            coarsest: self.coarsest,
            epsilon: self.epsilon,
            core_radius: self.core_radius,
            erosion: self.erosion,
            ..ExtractParams::default()
        }
    }
}

impl ExtractArgs {
    pub fn params(&self) -> ExtractParams {
        self.tuning.params(self.method)
    }
}

/// Runs extraction with a progress bar on a TTY.
pub fn run_extraction(set: &PoseSet, params: &ExtractParams) -> Result<PoseConfiguration> {
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(100);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg:<18} [{bar:30}] {percent}%")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let bar = Mutex::new(bar);
    let report = |stage: &str, fraction: f64| {
        if let Ok(guard) = bar.lock() {
            if let Some(b) = guard.as_ref() {
                b.set_message(stage.to_string());
                b.set_position((fraction * 100.0) as u64);
            }
        }
    };
    let cfg = extract(set, params, &report)?;
    if let Ok(guard) = bar.lock() {
        if let Some(b) = guard.as_ref() {
            b.finish_and_clear();
        }
    }
    Ok(cfg)
}

pub fn run(
    inputs: &[PathBuf],
    import: &ImportArgs,
    args: &ExtractArgs,
    out: &Path,
    colors: Option<&Path>,
) -> Result<()> {
    let set = import_files(inputs, &import.options())?;
    let cfg = run_extraction(&set, &args.params())?;
    let json = serde_json::to_vec_pretty(&cfg).context("serializing the pose configuration")?;
    write_atomic(out, &json)?;
    if let Some(path) = colors {
        write_atomic(path, &cfg.colors_glb(&set))?;
    }
    eprintln!(
        "{} components ({} rigid clusters, {} flexible clusters before erosion) in {:.0} ms",
        cfg.components,
        cfg.rigid_clusters,
        cfg.flexible_clusters,
        cfg.timings_ms.get("total").copied().unwrap_or(0.0)
    );
    Ok(())
}
