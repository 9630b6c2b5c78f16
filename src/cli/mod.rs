//! Subcommands. Each parses its flags into the library's option structs and calls it.

pub mod animate;
pub mod bench;
pub mod client;
pub mod demo;
pub mod eval;
pub mod extract;
pub mod inspect;
pub mod interpolate;
pub mod rig;
pub mod scale;
pub mod scale_synth;
pub mod serve;

use shapeshift::interp::{InterpMethod, Interpolation};
use shapeshift::mesh::import::ImportOptions;

/// `--refine`, on every command that makes frames.
#[derive(clap::Args, Clone, Debug)]
pub struct RefineArg {
    /// Near-isometric refinement iterations after each frame's solve (default 0; at
    /// most 64; docs/decisions.md, "Near-isometric refinement").
    #[arg(long)]
    pub refine: Option<usize>,
}

impl RefineArg {
    /// `method` with these refinement iterations.
    pub fn with(&self, method: InterpMethod) -> anyhow::Result<Interpolation> {
        Interpolation::new(Some(method), self.refine).map_err(|e| anyhow::anyhow!("--{e}"))
    }
}

/// Import flags shared by every command that reads poses.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ImportArgs {
    /// Index of the reference pose (default: the first).
    #[arg(long, default_value_t = 0)]
    pub reference: usize,
    /// glTF: the mesh to read, by name or index.
    #[arg(long)]
    pub mesh: Option<String>,
    /// One glTF with morph targets: the targets (0-based) to use after the base.
    #[arg(long, value_delimiter = ',')]
    pub targets: Option<Vec<usize>>,
    /// One skinned glTF: sample poses at these animation times (seconds).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub anim_times: Option<Vec<f64>>,
    /// With --anim-times: the animation by name or index (default: the first).
    #[arg(long)]
    pub animation: Option<String>,
}

impl ImportArgs {
    pub fn options(&self) -> ImportOptions {
        ImportOptions {
            mesh: self.mesh.clone(),
            targets: self.targets.clone(),
            anim_times: self.anim_times.clone(),
            animation: self.animation.clone(),
            reference: self.reference,
            ..ImportOptions::default()
        }
    }

    /// The pose set of `inputs` and the asset outputs are written back into; what the
    /// asset cannot pass through is said on stderr.
    pub fn import(
        &self,
        inputs: &[std::path::PathBuf],
    ) -> anyhow::Result<(shapeshift::mesh::PoseSet, shapeshift::mesh::Asset)> {
        let (set, asset) =
            shapeshift::mesh::import::import_files_with_asset(inputs, &self.options())?;
        for w in &asset.warnings {
            eprintln!("warning: {w}");
        }
        Ok((set, asset))
    }
}
