//! `shapeshift inspect`: counts per input and for the pose set they form.

use std::path::PathBuf;

use anyhow::Result;
use serde_json::json;
use shapeshift::mesh::import::{import_files, Format, ImportOptions};
use shapeshift::mesh::PoseSetStats;

use super::ImportArgs;

pub fn run(inputs: &[PathBuf], args: &ImportArgs) -> Result<()> {
    let opts = args.options();
    let mut per_input = Vec::new();
    for path in inputs {
        // Alone, a file yields all its poses (morph targets, animation samples).
        let alone = ImportOptions {
            reference: 0,
            ..opts.clone()
        };
        let set = import_files(std::slice::from_ref(path), &alone)?;
        let bytes_head = std::fs::read(path)
            .map(|b| b.into_iter().take(16).collect::<Vec<_>>())
            .unwrap_or_default();
        let mut v = serde_json::to_value(PoseSetStats::of(&set))?;
        v["file"] = json!(path.display().to_string());
        v["format"] = json!(Format::detect(&path.display().to_string(), &bytes_head));
        per_input.push(v);
    }
    let set = import_files(inputs, &opts)?;
    let out = json!({"inputs": per_input, "pose_set": PoseSetStats::of(&set)});
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
