//! Reading the asset outputs are written back into: the reference pose's input file,
//! kept whole (glTF) or as its statements (OBJ).

use std::collections::HashMap;

use gltf::accessor::Dimensions;
use gltf::mesh::Semantic;
use serde_json::{json, Map, Value};

use super::accessor::read_f64;
use super::container::{self, BufferResolver, GltfData};
use super::{gltf_mesh, scene, Format, ImportError, ImportOptions, Input, NoExternalBuffers};
use crate::math::{Matrix4, Vector};
use crate::mesh::asset::{Asset, AssetKind, GltfAsset, GltfPrim, ObjAsset, ObjLine};
use crate::mesh::PoseSet;

/// The asset of `inputs` as imported into `set` (the same inputs and options): the
/// reference pose's file when there are several, else the one file.
pub fn read_asset(
    inputs: &[Input],
    resolvers: &[&dyn BufferResolver],
    opts: &ImportOptions,
    set: &PoseSet,
) -> Result<Asset, ImportError> {
    let k = if inputs.len() == 1 {
        0
    } else {
        opts.reference.min(inputs.len().saturating_sub(1))
    };
    let input = inputs.get(k).ok_or(ImportError::NoInputs)?;
    let resolver: &dyn BufferResolver = resolvers.get(k).copied().unwrap_or(&NoExternalBuffers);
    let file = input.name.as_str();
    let welded = &set.weld_map().welded_of_uploaded;
    match Format::detect(file, &input.bytes) {
        Some(Format::Obj) => {
            let obj = read_obj(file, &input.bytes)?;
            Ok(Asset::new(AssetKind::Obj(obj), welded, &[], Vec::new()))
        }
        Some(format) => {
            let data = container::load_gltf(file, &input.bytes, format == Format::Glb, resolver)?;
            let json = container::json_chunk(file, &input.bytes)?;
            let mut warnings = Vec::new();
            let (asset, normals) = read_gltf(
                file,
                &data,
                json,
                resolver,
                opts.mesh.as_deref(),
                &mut warnings,
            )?;
            if normals.len() != welded.len() {
                return Err(ImportError::content(
                    file,
                    format!(
                        "the mesh has {} vertices but {} were imported",
                        normals.len(),
                        welded.len()
                    ),
                ));
            }
            Ok(Asset::new(
                AssetKind::Gltf(asset),
                welded,
                &normals,
                warnings,
            ))
        }
        None => Err(ImportError::UnknownFormat {
            file: file.to_string(),
        }),
    }
}

/// The document with its buffers merged, the deformed mesh located, and per uploaded
/// vertex its input normal (for telling hard edges from seams).
fn read_gltf(
    file: &str,
    data: &GltfData,
    json: &[u8],
    resolver: &dyn BufferResolver,
    wanted: Option<&str>,
    warnings: &mut Vec<String>,
) -> Result<(GltfAsset, Vec<Option<Vector>>), ImportError> {
    let doc = &data.doc;
    let mesh = gltf_mesh::choose_mesh(file, doc, wanted)?;
    let mut root: Map<String, Value> = match serde_json::from_slice(json) {
        Ok(Value::Object(m)) => m,
        _ => return Err(ImportError::content(file, "the glTF JSON is not an object")),
    };
    let bin = merge_buffers(&mut root, &data.buffers);
    let bin = embed_images(file, &mut root, bin, resolver, warnings);

    let (prims, normals) = read_prims(file, data, &mesh, warnings)?;
    let instances: Vec<usize> = doc
        .nodes()
        .filter(|n| n.mesh().is_some_and(|m| m.index() == mesh.index()))
        .map(|n| n.index())
        .collect();
    let locals: Vec<Matrix4> = doc.nodes().map(|n| scene::Local::of(&n).matrix()).collect();
    let world = scene::world_matrices(doc, &locals);
    let to_local = match instances.first() {
        Some(&i) => world[i].try_inverse().ok_or_else(|| {
            ImportError::content(file, format!("node {i}'s world matrix is singular"))
        })?,
        None => Matrix4::identity(),
    };
    let frozen = frozen_nodes(doc, &instances);
    Ok((
        GltfAsset {
            root,
            bin,
            json_bytes: json.len(),
            mesh: mesh.index(),
            prims,
            instances,
            frozen,
            to_local,
        },
        normals,
    ))
}

/// The mesh's primitives (vertex ranges, the UVs of those with a TANGENT) and per
/// vertex its input NORMAL.
fn read_prims(
    file: &str,
    data: &GltfData,
    mesh: &gltf::Mesh,
    warnings: &mut Vec<String>,
) -> Result<(Vec<GltfPrim>, Vec<Option<Vector>>), ImportError> {
    let mut prims = Vec::new();
    let mut normals = Vec::new();
    let mut start = 0;
    for prim in mesh.primitives() {
        let count = prim.get(&Semantic::Positions).map_or(0, |a| a.count());
        match prim.get(&Semantic::Normals) {
            Some(acc) => {
                let n = read_f64(file, data, &acc, &[Dimensions::Vec3], "NORMAL")?;
                normals.extend(
                    n.chunks_exact(3)
                        .map(|c| Some(Vector::new(c[0], c[1], c[2])))
                        .take(count),
                );
                normals.resize(start + count, None);
            }
            None => normals.resize(start + count, None),
        }
        let tangent_uv = match (
            prim.get(&Semantic::Tangents),
            prim.get(&Semantic::TexCoords(0)),
        ) {
            (Some(_), Some(uv)) => {
                let v = read_f64(file, data, &uv, &[Dimensions::Vec2], "TEXCOORD_0")?;
                Some(
                    v.chunks_exact(2)
                        .map(|c| [c[0] as f32, c[1] as f32])
                        .collect(),
                )
            }
            (Some(_), None) => {
                warnings.push(format!(
                    "{file}: mesh {} primitive {} has TANGENT but no TEXCOORD_0 to recompute it from: the written primitive has no TANGENT",
                    mesh.index(),
                    prim.index()
                ));
                None
            }
            _ => None,
        };
        prims.push(GltfPrim {
            start,
            count,
            tangent_uv,
        });
        start += count;
    }
    Ok((prims, normals))
}

/// Every buffer appended into one (8-byte aligned starts), buffer views pointed at it.
fn merge_buffers(root: &mut Map<String, Value>, buffers: &[Vec<u8>]) -> Vec<u8> {
    let lengths: Vec<usize> = root
        .get("buffers")
        .and_then(Value::as_array)
        .map(|b| {
            b.iter()
                .map(|b| b["byteLength"].as_u64().unwrap_or(0) as usize)
                .collect()
        })
        .unwrap_or_default();
    let mut bin = Vec::new();
    let mut base = Vec::with_capacity(buffers.len());
    for (k, data) in buffers.iter().enumerate() {
        while bin.len() % 8 != 0 {
            bin.push(0);
        }
        base.push(bin.len());
        let n = lengths
            .get(k)
            .copied()
            .unwrap_or(data.len())
            .min(data.len());
        bin.extend_from_slice(&data[..n]);
    }
    if let Some(views) = root.get_mut("bufferViews").and_then(Value::as_array_mut) {
        for v in views {
            let b = v["buffer"].as_u64().unwrap_or(0) as usize;
            let offset = v.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) as usize;
            v["buffer"] = json!(0);
            v["byteOffset"] = json!(base.get(b).copied().unwrap_or(0) + offset);
        }
    }
    root.remove("buffers");
    bin
}

/// Images given by a relative URI that the resolver finds are embedded (a glb carries
/// its textures); others keep their URI, with a warning.
fn embed_images(
    file: &str,
    root: &mut Map<String, Value>,
    mut bin: Vec<u8>,
    resolver: &dyn BufferResolver,
    warnings: &mut Vec<String>,
) -> Vec<u8> {
    let mut new_views = Vec::new();
    let first_view = root
        .get("bufferViews")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    if let Some(images) = root.get_mut("images").and_then(Value::as_array_mut) {
        for (i, image) in images.iter_mut().enumerate() {
            let Some(uri) = image.get("uri").and_then(Value::as_str).map(str::to_string) else {
                continue;
            };
            if uri.starts_with("data:") {
                continue;
            }
            let found = resolver.resolve(&container::percent_decode(&uri));
            let mime = found.as_deref().and_then(|b| {
                image
                    .get("mimeType")
                    .and_then(Value::as_str)
                    .map(str::to_string)
                    .or_else(|| sniff_image(b).map(str::to_string))
            });
            match (found, mime) {
                (Some(bytes), Some(mime)) => {
                    while bin.len() % 8 != 0 {
                        bin.push(0);
                    }
                    new_views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
                    bin.extend_from_slice(&bytes);
                    let m = image.as_object_mut().expect("an image is an object");
                    m.remove("uri");
                    m.insert("bufferView".into(), json!(first_view + new_views.len() - 1));
                    m.insert("mimeType".into(), json!(mime));
                }
                (Some(_), None) => warnings.push(format!(
                    "{file}: image {i} '{uri}' is not PNG, JPEG, WebP or KTX2 and has no mimeType: outputs refer to it by its URI"
                )),
                (None, _) => warnings.push(format!(
                    "{file}: image {i} '{uri}' was not given with the file: outputs refer to it by its URI"
                )),
            }
        }
    }
    if !new_views.is_empty() {
        let views = root
            .entry("bufferViews")
            .or_insert_with(|| json!([]))
            .as_array_mut()
            .expect("bufferViews is an array");
        views.extend(new_views);
    }
    bin
}

fn sniff_image(b: &[u8]) -> Option<&'static str> {
    if b.starts_with(b"\x89PNG\r\n\x1a\n") {
        Some("image/png")
    } else if b.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some("image/jpeg")
    } else if b.len() >= 12 && &b[0..4] == b"RIFF" && &b[8..12] == b"WEBP" {
        Some("image/webp")
    } else if b.starts_with(b"\xABKTX 20\xBB") {
        Some("image/ktx2")
    } else {
        None
    }
}

/// Nodes whose input animation the frames replace: the instances, their ancestors
/// (they place the mesh) and the joints of the instances' skins.
fn frozen_nodes(doc: &gltf::Document, instances: &[usize]) -> Vec<bool> {
    let n = doc.nodes().len();
    let mut parent: HashMap<usize, usize> = HashMap::new();
    for node in doc.nodes() {
        for c in node.children() {
            parent.entry(c.index()).or_insert(node.index());
        }
    }
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut frozen = vec![false; n];
    for &i in instances {
        let mut at = Some(i);
        while let Some(k) = at.filter(|&k| !frozen[k]) {
            frozen[k] = true;
            at = parent.get(&k).copied();
        }
        if let Some(skin) = nodes[i].skin() {
            for j in skin.joints() {
                frozen[j.index()] = true;
            }
        }
    }
    frozen
}

/// An OBJ's statements, and its glb vertices when it has `vt`.
fn read_obj(file: &str, bytes: &[u8]) -> Result<ObjAsset, ImportError> {
    let text = String::from_utf8_lossy(bytes);
    let mut lines = Vec::new();
    let mut uvs = Vec::new();
    let mut vertices = 0i64;
    let mut corners = Vec::new();
    let mut corner_of: HashMap<(u32, Option<u32>), u32> = HashMap::new();
    let mut corner_triangles = Vec::new();
    let mut any_vt = false;
    for (n, raw) in text.lines().enumerate() {
        let body = raw.split('#').next().unwrap_or("").trim();
        let mut tokens = body.split_ascii_whitespace();
        match tokens.next() {
            Some("v") => {
                let extra: Vec<&str> = tokens.skip(3).collect();
                let extra = if extra.is_empty() {
                    String::new()
                } else {
                    format!(" {}", extra.join(" "))
                };
                lines.push(ObjLine::Vertex { extra });
                vertices += 1;
            }
            Some("vn") => {}
            Some("vt") => {
                let mut c = tokens.map(|t| t.parse::<f32>().unwrap_or(0.0));
                uvs.push([c.next().unwrap_or(0.0), c.next().unwrap_or(0.0)]);
                lines.push(ObjLine::Verbatim(raw.trim_end().to_string()));
            }
            Some("f") => {
                let mut face = Vec::new();
                let mut ids = Vec::new();
                for tok in tokens {
                    let mut parts = tok.split('/');
                    let v = absolute(parts.next().unwrap_or(""), vertices);
                    let vt_text = parts.next().filter(|s| !s.is_empty());
                    let vt = vt_text.and_then(|t| absolute(t, uvs.len() as i64));
                    any_vt |= vt.is_some();
                    let Some(v) = v else {
                        return Err(ImportError::Obj {
                            file: file.to_string(),
                            line: n + 1,
                            what: format!("face corner '{tok}' has no vertex index"),
                        });
                    };
                    face.push((v, vt_text.map(str::to_string)));
                    let next = corners.len() as u32;
                    let id = *corner_of.entry((v, vt)).or_insert_with(|| {
                        corners.push((v, vt));
                        next
                    });
                    ids.push(id);
                }
                for k in 1..ids.len().saturating_sub(1) {
                    corner_triangles.push([ids[0], ids[k], ids[k + 1]]);
                }
                lines.push(ObjLine::Face { corners: face });
            }
            _ => lines.push(ObjLine::Verbatim(raw.trim_end().to_string())),
        }
    }
    if !any_vt {
        corners.clear();
        corner_triangles.clear();
    }
    Ok(ObjAsset {
        lines,
        uvs,
        corners,
        corner_triangles,
    })
}

/// A 1-based (or negative, relative to `count` so far) OBJ index as 0-based.
fn absolute(tok: &str, count: i64) -> Option<u32> {
    let i: i64 = tok.parse().ok()?;
    let a = if i > 0 { i - 1 } else { count + i };
    (i != 0 && a >= 0 && a < u32::MAX as i64).then_some(a as u32)
}
