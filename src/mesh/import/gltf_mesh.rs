//! Reading one glTF mesh: all triangle primitives merged into one index buffer,
//! strips and fans converted, morph target displacements and skin influences kept.

use gltf::accessor::Dimensions;
use gltf::mesh::{Mode, Semantic};

use super::accessor::{read_f64, read_indices};
use super::container::GltfData;
use super::ImportError;
use crate::math::{Point, Vector};

/// One mesh with its primitives merged, in the mesh's local space.
pub(crate) struct RawMesh {
    pub name: String,
    pub positions: Vec<Point>,
    pub triangles: Vec<[u32; 3]>,
    /// Per morph target, a displacement per vertex.
    pub targets: Vec<Vec<Vector>>,
    pub target_names: Vec<String>,
    /// Per vertex, its (joint, weight) influences from `JOINTS_n`/`WEIGHTS_n`
    /// (empty when not asked for).
    pub influences: Vec<Vec<(u32, f64)>>,
}

/// Picks the mesh: by name (or index) when given, else the only or first one.
pub(crate) fn choose_mesh<'a>(
    file: &str,
    doc: &'a gltf::Document,
    wanted: Option<&str>,
) -> Result<gltf::Mesh<'a>, ImportError> {
    let mut meshes = doc.meshes();
    match wanted {
        None => meshes
            .next()
            .ok_or_else(|| ImportError::content(file, "the file has no mesh")),
        Some(w) => doc
            .meshes()
            .find(|m| m.name() == Some(w))
            .or_else(|| w.parse::<usize>().ok().and_then(|i| doc.meshes().nth(i)))
            .ok_or_else(|| {
                let names: Vec<String> = doc
                    .meshes()
                    .map(|m| m.name().map_or(format!("#{}", m.index()), str::to_string))
                    .collect();
                ImportError::Options {
                    file: file.to_string(),
                    what: format!("no mesh named '{w}'; the file has {names:?}"),
                }
            }),
    }
}

fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Points => "POINTS",
        Mode::Lines => "LINES",
        Mode::LineLoop => "LINE_LOOP",
        Mode::LineStrip => "LINE_STRIP",
        Mode::Triangles => "TRIANGLES",
        Mode::TriangleStrip => "TRIANGLE_STRIP",
        Mode::TriangleFan => "TRIANGLE_FAN",
    }
}

/// Reads `mesh`. With `with_influences`, reads `JOINTS_0/1` and `WEIGHTS_0/1`.
pub(crate) fn read_mesh(
    file: &str,
    data: &GltfData,
    mesh: &gltf::Mesh,
    with_influences: bool,
) -> Result<RawMesh, ImportError> {
    let mesh_name = mesh
        .name()
        .map_or(format!("#{}", mesh.index()), str::to_string);
    let mut out = RawMesh {
        name: mesh_name.clone(),
        positions: Vec::new(),
        triangles: Vec::new(),
        targets: Vec::new(),
        target_names: target_names(mesh),
        influences: Vec::new(),
    };
    let mut target_count: Option<usize> = None;
    for prim in mesh.primitives() {
        let pname = format!("mesh '{mesh_name}' primitive {}", prim.index());
        let mode = prim.mode();
        if !matches!(
            mode,
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            let what = format!(
                "{pname} has mode {}; only triangles, strips and fans are supported",
                mode_name(mode)
            );
            return Err(ImportError::content(file, what));
        }
        let base = out.positions.len();
        let count = read_positions(file, data, &prim, &pname, &mut out.positions)?;
        let indices: Vec<u32> = match prim.indices() {
            Some(acc) => read_indices(file, data, &acc)?,
            None => (0..count as u32).collect(),
        };
        if let Some((k, &i)) = indices
            .iter()
            .enumerate()
            .find(|(_, &i)| i as usize >= count)
        {
            return Err(ImportError::IndexOutOfRange {
                file: file.to_string(),
                triangle: out.triangles.len() + k / 3,
                index: i as u64,
                count,
            });
        }
        out.triangles.extend(
            triangulate(mode, &indices, base as u32)
                .map_err(|what| ImportError::content(file, format!("{pname}: {what}")))?,
        );

        let targets: Vec<_> = prim.morph_targets().collect();
        // Every primitive has as many targets as the first.
        let n = *target_count.get_or_insert(targets.len());
        if n != targets.len() {
            let what = format!(
                "{pname} has {} morph targets but primitive 0 has {n}",
                targets.len()
            );
            return Err(ImportError::content(file, what));
        }
        out.targets.resize(n, Vec::new());
        for (k, t) in targets.iter().enumerate() {
            read_target(file, data, t, k, base, count, &mut out.targets[k])?;
        }
        if with_influences {
            read_influences(file, data, &prim, &pname, count, &mut out.influences)?;
        }
    }
    if out.triangles.is_empty() {
        return Err(ImportError::content(
            file,
            format!("mesh '{mesh_name}' has no triangles"),
        ));
    }
    Ok(out)
}

/// Appends a primitive's POSITIONs (finite, the total under 2^32); returns its count.
fn read_positions(
    file: &str,
    data: &GltfData,
    prim: &gltf::Primitive,
    pname: &str,
    positions: &mut Vec<Point>,
) -> Result<usize, ImportError> {
    let pos_acc = prim
        .get(&Semantic::Positions)
        .ok_or_else(|| ImportError::content(file, format!("{pname} has no POSITION attribute")))?;
    let pos = read_f64(file, data, &pos_acc, &[Dimensions::Vec3], "POSITION")?;
    let count = pos_acc.count();
    let base = positions.len();
    if base + count > u32::MAX as usize {
        return Err(ImportError::content(
            file,
            format!("{pname}: more than 2^32-1 vertices"),
        ));
    }
    let pose = format!("{pname} POSITION");
    for p in finite_triples(file, &pose, base, &pos)? {
        positions.push(Point::from(p));
    }
    Ok(count)
}

/// Triangles of a primitive's (checked) indices by its mode, offset by `base`.
fn triangulate(mode: Mode, indices: &[u32], base: u32) -> Result<Vec<[u32; 3]>, String> {
    let b = base;
    Ok(match mode {
        Mode::Triangles => {
            if indices.len() % 3 != 0 {
                return Err(format!("{} indices is not a multiple of 3", indices.len()));
            }
            indices
                .chunks_exact(3)
                .map(|t| [t[0] + b, t[1] + b, t[2] + b])
                .collect()
        }
        // Spec: triangle i is (p_i, p_{i+1+i%2}, p_{i+2-i%2}), keeping the winding.
        Mode::TriangleStrip => (0..indices.len().saturating_sub(2))
            .map(|i| {
                let o = i % 2;
                [
                    indices[i] + b,
                    indices[i + 1 + o] + b,
                    indices[i + 2 - o] + b,
                ]
            })
            .collect(),
        _ => (1..indices.len().saturating_sub(1))
            .map(|i| [indices[i] + b, indices[i + 1] + b, indices[0] + b])
            .collect(),
    })
}

/// Appends morph target `k`'s POSITION displacements of a primitive of `count`
/// vertices (zeros where the target has none).
fn read_target(
    file: &str,
    data: &GltfData,
    target: &gltf::mesh::MorphTarget,
    k: usize,
    base: usize,
    count: usize,
    out: &mut Vec<Vector>,
) -> Result<(), ImportError> {
    let Some(acc) = target.positions() else {
        out.extend(std::iter::repeat_n(Vector::zeros(), count));
        return Ok(());
    };
    if acc.count() != count {
        return Err(ImportError::Accessor {
            file: file.to_string(),
            accessor: acc.index(),
            what: format!(
                "morph target {k} POSITION has {} elements but the primitive has {count} vertices",
                acc.count()
            ),
        });
    }
    let d = read_f64(
        file,
        data,
        &acc,
        &[Dimensions::Vec3],
        "morph target POSITION",
    )?;
    out.extend(finite_triples(
        file,
        &format!("morph target {k}"),
        base,
        &d,
    )?);
    Ok(())
}

/// `values` as xyz triples, or the first non-finite one as an error naming `pose` and
/// the vertex (numbered from `base`).
fn finite_triples<'v>(
    file: &str,
    pose: &str,
    base: usize,
    values: &'v [f64],
) -> Result<impl Iterator<Item = Vector> + 'v, ImportError> {
    if let Some(i) = values.iter().position(|c| !c.is_finite()) {
        return Err(ImportError::NonFinite {
            file: file.to_string(),
            pose: pose.to_string(),
            vertex: base + i / 3,
            value: values[i],
        });
    }
    Ok(values
        .chunks_exact(3)
        .map(|p| Vector::new(p[0], p[1], p[2])))
}

fn read_influences(
    file: &str,
    data: &GltfData,
    prim: &gltf::Primitive,
    pname: &str,
    count: usize,
    out: &mut Vec<Vec<(u32, f64)>>,
) -> Result<(), ImportError> {
    let start = out.len();
    out.extend(std::iter::repeat_n(Vec::new(), count));
    let mut any = false;
    for set in 0..2 {
        let (Some(j), Some(w)) = (
            prim.get(&Semantic::Joints(set)),
            prim.get(&Semantic::Weights(set)),
        ) else {
            continue;
        };
        any = true;
        for acc in [&j, &w] {
            if acc.count() != count {
                return Err(ImportError::Accessor {
                    file: file.to_string(),
                    accessor: acc.index(),
                    what: format!(
                        "{pname}: skin attribute set {set} has {} elements for {count} vertices",
                        acc.count()
                    ),
                });
            }
        }
        let jv = read_f64(file, data, &j, &[Dimensions::Vec4], "JOINTS")?;
        let wv = read_f64(file, data, &w, &[Dimensions::Vec4], "WEIGHTS")?;
        for v in 0..count {
            for k in 0..4 {
                let weight = wv[v * 4 + k];
                if !weight.is_finite() {
                    return Err(ImportError::Accessor {
                        file: file.to_string(),
                        accessor: w.index(),
                        what: format!("{pname}: vertex {v} has a non-finite weight"),
                    });
                }
                if weight != 0.0 {
                    out[start + v].push((jv[v * 4 + k] as u32, weight));
                }
            }
        }
    }
    if !any {
        return Err(ImportError::content(
            file,
            format!("{pname} has no JOINTS_0/WEIGHTS_0: it is not skinned"),
        ));
    }
    Ok(())
}

/// three.js (and Blender) keep morph target names in `mesh.extras.targetNames`.
fn target_names(mesh: &gltf::Mesh) -> Vec<String> {
    mesh.extras()
        .as_ref()
        .and_then(|raw| serde_json::from_str::<serde_json::Value>(raw.get()).ok())
        .and_then(|v| {
            v.get("targetNames")?.as_array().map(|a| {
                a.iter()
                    .map(|n| n.as_str().unwrap_or("").to_string())
                    .collect()
            })
        })
        .unwrap_or_default()
}
