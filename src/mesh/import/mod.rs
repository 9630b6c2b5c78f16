//! Reading poses: several OBJ/glTF files (one pose each), one glTF with morph
//! targets (base + each target), or one skinned glTF sampled at animation times.
//! glTF types stay inside this module.

mod accessor;
mod asset;
mod container;
mod error;
mod gltf_mesh;
mod obj;
mod scene;
mod skin;

use std::path::{Path, PathBuf};

pub use asset::read_asset;
pub use container::{BufferResolver, NoExternalBuffers};
pub use error::ImportError;
pub use obj::{parse_obj, parse_obj_limited};

use super::{NamedMesh, PoseSet, TriMesh, WeldParams};
use crate::math::{Matrix4, Point};

/// Options of an import (the CLI flags and the service's fields deserialize into it).
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default)]
pub struct ImportOptions {
    /// glTF: the mesh to read, by name or index; default the only/first mesh.
    pub mesh: Option<String>,
    /// One glTF with morph targets: which targets (0-based) become poses after the
    /// base; default all.
    pub targets: Option<Vec<usize>>,
    /// One skinned glTF: sample poses at these animation times (seconds; clamped to
    /// the animation's range). None for a skinned mesh without morph targets: one a
    /// second over the clip, or its own key times when fewer (`skin::default_times`).
    pub anim_times: Option<Vec<f64>>,
    /// A skinned glTF's animation to sample, by name or index; default the first.
    pub animation: Option<String>,
    /// Index of the reference pose R; default 0 (the first pose).
    pub reference: usize,
    #[serde(skip)]
    pub weld: WeldParams,
    /// Sizes refused before the memory they would take is allocated.
    #[serde(skip)]
    pub limits: ImportLimits,
}

/// What an import may grow to. Inputs are sized against these before anything that
/// depends on them is allocated: extraction's memory grows with poses × vertices (QEM
/// keeps a quadric per vertex and pose) and with poses² (the mean-shift index's
/// principal directions of 9·poses dimensions).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImportLimits {
    /// Most poses (files, morph targets + base, or animation samples).
    pub max_poses: usize,
    /// Most poses × vertices (every morph target of a glTF counts, chosen or not:
    /// all are read).
    pub max_pose_vertices: usize,
    /// Most corners of one OBJ polygon.
    pub max_polygon: usize,
}

impl ImportLimits {
    pub const DEFAULT: ImportLimits = ImportLimits {
        max_poses: 256,
        max_pose_vertices: 16_000_000,
        max_polygon: 256,
    };
}

impl Default for ImportLimits {
    fn default() -> Self {
        ImportLimits::DEFAULT
    }
}

/// A surface of V vertices has about 2V triangles (a closed one: 2V − 4 + 4·genus);
/// more than this many per used vertex is not a surface but a pile of repeats, which
/// only costs extraction time.
pub const MAX_TRIANGLES_PER_VERTEX: usize = 4;

impl ImportLimits {
    fn check_poses(&self, file: &str, poses: usize, vertices: usize) -> Result<(), ImportError> {
        self.check_poses_of(file, poses, vertices, "")
    }

    /// `of` says where the vertex count comes from (" (POSITION accessor 0: N elements)").
    fn check_poses_of(
        &self,
        file: &str,
        poses: usize,
        vertices: usize,
        of: &str,
    ) -> Result<(), ImportError> {
        if poses > self.max_poses {
            return Err(ImportError::Limit {
                file: file.to_string(),
                what: format!("{poses} poses; at most {} (--max-poses)", self.max_poses),
            });
        }
        if poses.saturating_mul(vertices) > self.max_pose_vertices {
            return Err(ImportError::Limit {
                file: file.to_string(),
                what: format!(
                    "{poses} poses × {vertices} vertices{of} = {} pose vertices; at most {} (--max-pose-vertices)",
                    poses.saturating_mul(vertices),
                    self.max_pose_vertices
                ),
            });
        }
        Ok(())
    }
}

/// One input: a name for messages (the file name) and its bytes.
#[derive(Clone, Debug)]
pub struct Input {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// The format of an input, from its extension or, failing that, its content.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Obj,
    Gltf,
    Glb,
}

impl Format {
    pub fn detect(name: &str, bytes: &[u8]) -> Option<Format> {
        let lower = name.to_ascii_lowercase();
        if lower.ends_with(".obj") {
            return Some(Format::Obj);
        }
        if lower.ends_with(".glb") || bytes.starts_with(b"glTF") {
            return Some(Format::Glb);
        }
        if lower.ends_with(".gltf") {
            return Some(Format::Gltf);
        }
        let first = bytes.iter().find(|b| !b.is_ascii_whitespace());
        match first {
            Some(b'{') => Some(Format::Gltf),
            Some(b'v' | b'#' | b'o' | b'g' | b'f' | b'm' | b's' | b'u') => Some(Format::Obj),
            _ => None,
        }
    }
}

/// Resolves external glTF buffers next to the file that refers to them.
pub struct FileResolver {
    dir: PathBuf,
}

impl BufferResolver for FileResolver {
    fn resolve(&self, uri: &str) -> Option<Vec<u8>> {
        std::fs::read(self.dir.join(uri)).ok()
    }
}

/// Reads files into a [`PoseSet`].
pub fn import_files<P: AsRef<Path>>(
    paths: &[P],
    opts: &ImportOptions,
) -> Result<PoseSet, ImportError> {
    let (inputs, resolvers) = read_files(paths)?;
    let refs: Vec<&dyn BufferResolver> =
        resolvers.iter().map(|r| r as &dyn BufferResolver).collect();
    import_inputs(&inputs, &refs, opts)
}

/// [`import_files`] and the asset outputs are written back into ([`read_asset`]).
pub fn import_files_with_asset<P: AsRef<Path>>(
    paths: &[P],
    opts: &ImportOptions,
) -> Result<(PoseSet, crate::mesh::Asset), ImportError> {
    let (inputs, resolvers) = read_files(paths)?;
    let refs: Vec<&dyn BufferResolver> =
        resolvers.iter().map(|r| r as &dyn BufferResolver).collect();
    let set = import_inputs(&inputs, &refs, opts)?;
    let asset = read_asset(&inputs, &refs, opts, &set)?;
    Ok((set, asset))
}

/// The files' bytes, each with a resolver of the files beside it.
fn read_files<P: AsRef<Path>>(paths: &[P]) -> Result<(Vec<Input>, Vec<FileResolver>), ImportError> {
    let mut inputs = Vec::with_capacity(paths.len());
    let mut resolvers = Vec::with_capacity(paths.len());
    for p in paths {
        let p = p.as_ref();
        let bytes = std::fs::read(p).map_err(|source| ImportError::Io {
            file: p.to_path_buf(),
            source,
        })?;
        inputs.push(Input {
            name: p.display().to_string(),
            bytes,
        });
        resolvers.push(FileResolver {
            dir: p.parent().map(Path::to_path_buf).unwrap_or_default(),
        });
    }
    Ok((inputs, resolvers))
}

/// Reads in-memory inputs into a [`PoseSet`]; `resolvers[i]` finds the external
/// buffers of `inputs[i]` (a missing entry means none).
pub fn import_inputs(
    inputs: &[Input],
    resolvers: &[&dyn BufferResolver],
    opts: &ImportOptions,
) -> Result<PoseSet, ImportError> {
    let meshes = read_poses(inputs, resolvers, opts)?;
    check_compatible(&meshes)?;
    if let Some((file, m)) = meshes.first() {
        opts.limits
            .check_poses(file, meshes.len(), m.mesh.positions.len())?;
        check_surface(file, &m.mesh)?;
    }
    let named = meshes.into_iter().map(|(_, m)| m).collect();
    Ok(PoseSet::with_params(named, opts.reference, &opts.weld)?)
}

/// The poses of every input, each with the name of the file it came from.
pub fn read_poses(
    inputs: &[Input],
    resolvers: &[&dyn BufferResolver],
    opts: &ImportOptions,
) -> Result<Vec<(String, NamedMesh)>, ImportError> {
    if inputs.is_empty() {
        return Err(ImportError::NoInputs);
    }
    let single = inputs.len() == 1;
    opts.limits.check_poses(&inputs[0].name, inputs.len(), 0)?;
    if !single && (opts.targets.is_some() || opts.anim_times.is_some()) {
        return Err(ImportError::Options {
            file: inputs[0].name.clone(),
            what: "--targets and --anim-times apply to a single glTF input, but several files were given".into(),
        });
    }
    let mut out = Vec::new();
    for (i, input) in inputs.iter().enumerate() {
        let resolver: &dyn BufferResolver = resolvers.get(i).copied().unwrap_or(&NoExternalBuffers);
        let poses = read_input(input, resolver, opts, single)?;
        out.extend(poses.into_iter().map(|m| (input.name.clone(), m)));
    }
    Ok(out)
}

/// Reads one input: one pose, or (alone) all its morph targets / animation samples.
fn read_input(
    input: &Input,
    resolver: &dyn BufferResolver,
    opts: &ImportOptions,
    single: bool,
) -> Result<Vec<NamedMesh>, ImportError> {
    let file = input.name.as_str();
    let format = Format::detect(file, &input.bytes).ok_or_else(|| ImportError::UnknownFormat {
        file: file.to_string(),
    })?;
    if format == Format::Obj {
        if opts.targets.is_some() || opts.anim_times.is_some() {
            return Err(ImportError::Options {
                file: file.to_string(),
                what: "--targets and --anim-times need a glTF input".into(),
            });
        }
        return Ok(vec![NamedMesh {
            name: file.to_string(),
            mesh: obj::parse_obj_limited(file, &input.bytes, opts.limits.max_polygon)?,
        }]);
    }
    let data = container::load_gltf(file, &input.bytes, format == Format::Glb, resolver)?;
    let mesh = gltf_mesh::choose_mesh(file, &data.doc, opts.mesh.as_deref())?;
    // A skinned mesh alone, with no times given: samples spread over its clip.
    let defaulted;
    let opts = if single && opts.anim_times.is_none() && samples_by_default(&data.doc, &mesh, opts)
    {
        let times = skin::default_times(
            file,
            &data,
            opts.animation.as_deref(),
            opts.limits.max_poses,
        )?;
        defaulted = ImportOptions {
            anim_times: Some(times),
            ..opts.clone()
        };
        &defaulted
    } else {
        opts
    };
    check_gltf_size(file, &mesh, opts, single)?;
    match opts.anim_times.as_ref().filter(|_| single) {
        Some(times) => read_animation_samples(file, &data, &mesh, times, opts),
        None => read_morph_poses(file, &data, &mesh, opts, single),
    }
}

/// Whether a lone glTF's poses are samples of its animation though no times were given:
/// its mesh is skinned, has no morph targets to be poses instead, none were asked for,
/// and the file has an animation.
fn samples_by_default(doc: &gltf::Document, mesh: &gltf::Mesh, opts: &ImportOptions) -> bool {
    let skinned = doc
        .nodes()
        .any(|n| n.skin().is_some() && n.mesh().is_some_and(|m| m.index() == mesh.index()));
    let morphs = mesh.primitives().any(|p| p.morph_targets().len() > 0);
    skinned && !morphs && opts.targets.is_none() && doc.animations().next().is_some()
}

/// Refuses a glTF mesh whose poses × vertices are over the limits, sized from the JSON
/// before any target or sample is read.
fn check_gltf_size(
    file: &str,
    mesh: &gltf::Mesh,
    opts: &ImportOptions,
    single: bool,
) -> Result<(), ImportError> {
    let positions: Vec<gltf::Accessor> = mesh
        .primitives()
        .filter_map(|p| p.get(&gltf::Semantic::Positions))
        .collect();
    let vertices = positions
        .iter()
        .map(|a| a.count())
        .fold(0usize, usize::saturating_add);
    let of = format!(
        " (POSITION {})",
        positions
            .iter()
            .map(|a| format!("accessor {}: {} elements", a.index(), a.count()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let stored_targets = mesh
        .primitives()
        .map(|p| p.morph_targets().len())
        .max()
        .unwrap_or(0);
    let poses = match (&opts.anim_times, &opts.targets) {
        (Some(times), _) if single => times.len(),
        _ if !single => 1,
        (_, Some(chosen)) => 1 + chosen.len(),
        (_, None) => 1 + stored_targets,
    };
    opts.limits.check_poses_of(file, poses, vertices, &of)?;
    if single && opts.anim_times.is_none() {
        let all = vertices.saturating_mul(1 + stored_targets);
        opts.limits.check_poses_of(file, 1, all, &of)?;
    }
    Ok(())
}

/// A skinned mesh sampled at the animation `times`, one pose each.
fn read_animation_samples(
    file: &str,
    data: &container::GltfData,
    mesh: &gltf::Mesh,
    times: &[f64],
    opts: &ImportOptions,
) -> Result<Vec<NamedMesh>, ImportError> {
    let node = data
        .doc
        .nodes()
        .find(|n| n.skin().is_some() && n.mesh().is_some_and(|m| m.index() == mesh.index()))
        .ok_or_else(|| {
            ImportError::content(
                file,
                format!(
                    "--anim-times needs a skinned mesh, but no node skins mesh '{}'",
                    mesh.name().unwrap_or("#0")
                ),
            )
        })?;
    let skin = node
        .skin()
        .ok_or_else(|| ImportError::content(file, "no skin"))?;
    let raw = gltf_mesh::read_mesh(file, data, mesh, true)?;
    if times.is_empty() || times.iter().any(|t| !t.is_finite()) {
        return Err(ImportError::Options {
            file: file.to_string(),
            what: "--anim-times must list finite times".into(),
        });
    }
    let skinned = skin::Skinned {
        mesh: &raw,
        skin: &skin,
        node: &node,
    };
    let poses = skin::sample_skinned(file, data, &skinned, opts.animation.as_deref(), times)?;
    Ok(poses
        .into_iter()
        .zip(times)
        .map(|(positions, t)| NamedMesh {
            name: format!("{file}@t={t}"),
            mesh: TriMesh {
                positions,
                triangles: raw.triangles.clone(),
            },
        })
        .collect())
}

/// The mesh placed in the scene (its node's world matrix), and, when the file is the
/// only input, its morph targets (the chosen ones, or all) as further poses.
fn read_morph_poses(
    file: &str,
    data: &container::GltfData,
    mesh: &gltf::Mesh,
    opts: &ImportOptions,
    single: bool,
) -> Result<Vec<NamedMesh>, ImportError> {
    let doc = &data.doc;
    let raw = gltf_mesh::read_mesh(file, data, mesh, false)?;
    let instance = doc
        .nodes()
        .find(|n| n.mesh().is_some_and(|m| m.index() == mesh.index()));
    let world = match instance {
        Some(node) => {
            let locals: Vec<Matrix4> = doc.nodes().map(|n| scene::Local::of(&n).matrix()).collect();
            scene::world_matrices(doc, &locals)[node.index()]
        }
        None => Matrix4::identity(),
    };
    let place = |p: &Point| world.transform_point(p);
    let base = NamedMesh {
        name: if single && !raw.targets.is_empty() {
            format!("{file}#base")
        } else {
            file.to_string()
        },
        mesh: TriMesh {
            positions: raw.positions.iter().map(place).collect(),
            triangles: raw.triangles.clone(),
        },
    };
    if !single || raw.targets.is_empty() {
        if opts.targets.is_some() && raw.targets.is_empty() {
            return Err(ImportError::Options {
                file: file.to_string(),
                what: format!(
                    "--targets given but mesh '{}' has no morph targets",
                    raw.name
                ),
            });
        }
        return Ok(vec![base]);
    }
    let chosen: Vec<usize> = match &opts.targets {
        Some(t) => t.clone(),
        None => (0..raw.targets.len()).collect(),
    };
    let mut poses = vec![base];
    for k in chosen {
        let d = raw.targets.get(k).ok_or_else(|| ImportError::Options {
            file: file.to_string(),
            what: format!(
                "morph target {k} does not exist: mesh '{}' has {}",
                raw.name,
                raw.targets.len()
            ),
        })?;
        let label = raw
            .target_names
            .get(k)
            .filter(|n| !n.is_empty())
            .map_or(String::new(), |n| format!(" ({n})"));
        poses.push(NamedMesh {
            name: format!("{file}#target {k}{label}"),
            mesh: TriMesh {
                positions: raw
                    .positions
                    .iter()
                    .zip(d)
                    .map(|(p, d)| place(&(p + d)))
                    .collect(),
                triangles: raw.triangles.clone(),
            },
        });
    }
    Ok(poses)
}

/// Refuses a triangle list that no surface of its vertices can have (see
/// [`MAX_TRIANGLES_PER_VERTEX`]).
fn check_surface(file: &str, mesh: &TriMesh) -> Result<(), ImportError> {
    let mut used = vec![false; mesh.positions.len()];
    for t in &mesh.triangles {
        for &v in t {
            if let Some(u) = used.get_mut(v as usize) {
                *u = true;
            }
        }
    }
    let used = used.iter().filter(|&&u| u).count();
    if mesh.triangles.len() > MAX_TRIANGLES_PER_VERTEX * used.max(1) {
        return Err(ImportError::Content {
            file: file.to_string(),
            what: format!(
                "{} triangles over {used} used vertices: a surface has about 2 per vertex, at most {MAX_TRIANGLES_PER_VERTEX} are accepted (repeated faces?)",
                mesh.triangles.len()
            ),
        });
    }
    Ok(())
}

/// Poses from different files must agree; the message names the file that differs.
fn check_compatible(meshes: &[(String, NamedMesh)]) -> Result<(), ImportError> {
    let Some((first_file, first)) = meshes.first() else {
        return Ok(());
    };
    for (file, m) in &meshes[1..] {
        if m.mesh.positions.len() != first.mesh.positions.len() {
            return Err(ImportError::VertexCountMismatch {
                file: file.clone(),
                first: first_file.clone(),
                found: m.mesh.positions.len(),
                expected: first.mesh.positions.len(),
            });
        }
        if m.mesh.triangles != first.mesh.triangles {
            let t = (0..m.mesh.triangles.len().max(first.mesh.triangles.len()))
                .find(|&t| m.mesh.triangles.get(t) != first.mesh.triangles.get(t))
                .unwrap_or(0);
            return Err(ImportError::ConnectivityMismatch {
                file: file.clone(),
                first: first_file.clone(),
                triangle: t,
                found: m.mesh.triangles.get(t).copied(),
                expected: first.mesh.triangles.get(t).copied(),
            });
        }
    }
    Ok(())
}
