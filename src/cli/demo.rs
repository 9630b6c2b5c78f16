//! `shapeshift demo`: the embedded default job, no inputs needed.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::json;
use shapeshift::mesh::export::{glb_animation, glb_frame, glb_labels, write_atomic};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mesh::PoseSetStats;
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

pub fn run(
    out_dir: &Path,
    character: &str,
    resolution: usize,
    poses: usize,
    skin: &str,
) -> Result<()> {
    let kind = match character {
        "chain" => CharacterKind::Chain { parts: 5 },
        "star" => CharacterKind::Star { arms: 5 },
        "biped" => CharacterKind::Biped,
        "slender" => CharacterKind::Slender { parts: 5 },
        other => bail!("unknown character '{other}': expected chain, star, biped or slender"),
    };
    let soft = skin_softness(skin)?;
    if poses < 3 {
        bail!("--poses {poses}: the demo writes at least 3 (an in-between of poses 1 and 2)");
    }
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("{}: cannot create", out_dir.display()))?;
    let c = Character::new(
        kind,
        &CharacterParams {
            resolution,
            soft,
            ..CharacterParams::default()
        },
    );
    let keys = c.demo_keys(poses, &PoseRange::default());
    let set = c.pose_set(&keys)?;
    let layout = set.layout();

    let mut pose_files = Vec::new();
    for (i, _) in keys.iter().enumerate() {
        let path = out_dir.join(format!("pose-{i}.glb"));
        write_atomic(
            &path,
            &glb_frame(layout, &set.uploaded_positions(set.pose(i))),
        )?;
        pose_files.push(path);
    }
    let labels: Vec<Option<u32>> = c.labels.iter().map(|&l| Some(l)).collect();
    write_atomic(
        &out_dir.join("parts.glb"),
        &glb_labels(layout, &c.rest, &labels),
    )?;
    let truth: Vec<_> = (0..=24)
        .map(|k| c.pose(&JointPose::interpolate(&keys[1], &keys[2], k as f64 / 24.0)))
        .collect();
    write_atomic(
        &out_dir.join("ground-truth.glb"),
        &glb_animation(layout, &truth, 24.0),
    )?;
    write_atomic(
        &out_dir.join("rig.glb"),
        &c.skinned_glb(
            &keys,
            &(0..keys.len()).map(|k| k as f64).collect::<Vec<_>>(),
        ),
    )?;

    write_atomic(
        &out_dir.join("textured.glb"),
        &shapeshift::synth::textured_glb(&c, &keys),
    )?;

    // Read the written poses back through the importer, as a user's files would be.
    let back = import_files(&pose_files, &ImportOptions::default())?;
    let out = json!({
        "character": character,
        "parts": c.part_count(),
        "skin": skin,
        "out_dir": out_dir.display().to_string(),
        "files": file_names(keys.len()),
        "pose_set": PoseSetStats::of(&back),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

/// `CharacterParams::soft` of a `--skin` name.
fn skin_softness(skin: &str) -> Result<f64> {
    match skin {
        "rigid" => Ok(0.0),
        "smooth" => Ok(shapeshift::synth::SMOOTH_SKIN),
        other => bail!("unknown skin '{other}': expected rigid or smooth"),
    }
}

/// The files the demo writes for `poses` poses.
fn file_names(poses: usize) -> Vec<String> {
    let mut files: Vec<String> = (0..poses).map(|i| format!("pose-{i}.glb")).collect();
    files.extend(["parts.glb", "ground-truth.glb", "rig.glb", "textured.glb"].map(String::from));
    files
}
