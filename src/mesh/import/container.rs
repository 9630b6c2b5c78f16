//! The glTF container: glb chunks or JSON text, and buffer data (BIN chunk, data URIs,
//! side-by-side files). Every length is checked against the bytes actually present
//! before anything is allocated from it.

use base64::Engine;

use super::ImportError;

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

/// A parsed glTF document with its buffers loaded.
pub(crate) struct GltfData {
    pub doc: gltf::Document,
    pub buffers: Vec<Vec<u8>>,
}

/// Finds a buffer referenced by URI (a side-by-side `.bin`, or an upload part).
pub trait BufferResolver {
    fn resolve(&self, uri: &str) -> Option<Vec<u8>>;
}

/// No external buffers (a glb, or a `.gltf` with data URIs only).
pub struct NoExternalBuffers;
impl BufferResolver for NoExternalBuffers {
    fn resolve(&self, _uri: &str) -> Option<Vec<u8>> {
        None
    }
}

/// Splits a glb into its JSON chunk and optional BIN chunk.
fn split_glb<'a>(file: &str, bytes: &'a [u8]) -> Result<(&'a [u8], Option<&'a [u8]>), ImportError> {
    let err = |what: String| ImportError::Glb {
        file: file.to_string(),
        what,
    };
    if bytes.len() < 12 {
        return Err(err(format!(
            "{} bytes is shorter than the 12-byte header",
            bytes.len()
        )));
    }
    if &bytes[0..4] != GLB_MAGIC {
        return Err(err(format!(
            "wrong magic {:?}, expected \"glTF\"",
            &bytes[0..4]
        )));
    }
    let u32_at =
        |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let version = u32_at(4);
    if version != 2 {
        return Err(err(format!(
            "container version {version}, only 2 is supported"
        )));
    }
    let length = u32_at(8) as usize;
    if length > bytes.len() {
        return Err(err(format!(
            "header says the file has {length} bytes but it has {} (truncated?)",
            bytes.len()
        )));
    }
    let bytes = &bytes[..length];
    let mut offset = 12;
    let mut json = None;
    let mut bin = None;
    let mut chunk = 0;
    while offset < bytes.len() {
        if bytes.len() - offset < 8 {
            return Err(err(format!(
                "chunk {chunk} header at byte {offset} is truncated"
            )));
        }
        let chunk_len = u32_at(offset) as usize;
        let chunk_type = u32_at(offset + 4);
        let start = offset + 8;
        if chunk_len > bytes.len() - start {
            return Err(err(format!(
                "chunk {chunk} claims {chunk_len} bytes but only {} remain",
                bytes.len() - start
            )));
        }
        let data = &bytes[start..start + chunk_len];
        match (chunk, chunk_type) {
            (0, CHUNK_JSON) => json = Some(data),
            (0, t) => {
                return Err(err(format!(
                    "first chunk has type {t:#010x}, expected JSON"
                )))
            }
            (_, CHUNK_BIN) if bin.is_none() => bin = Some(data),
            _ => {} // unknown chunks are skipped, as the spec asks
        }
        offset = start + chunk_len;
        chunk += 1;
    }
    let json = json.ok_or_else(|| err("no JSON chunk".into()))?;
    Ok((json, bin))
}

/// The JSON text of a glb or glTF input.
pub(crate) fn json_chunk<'a>(file: &str, bytes: &'a [u8]) -> Result<&'a [u8], ImportError> {
    if bytes.starts_with(GLB_MAGIC) {
        Ok(split_glb(file, bytes)?.0)
    } else {
        Ok(bytes)
    }
}

/// Parses glb (`is_glb`, or the glb magic) or glTF-JSON bytes and loads every buffer.
pub(crate) fn load_gltf(
    file: &str,
    bytes: &[u8],
    is_glb: bool,
    resolver: &dyn BufferResolver,
) -> Result<GltfData, ImportError> {
    let (json, bin) = if is_glb || bytes.starts_with(GLB_MAGIC) {
        split_glb(file, bytes)?
    } else {
        (bytes, None)
    };
    let json_err = |source: gltf::Error| ImportError::GltfJson {
        file: file.to_string(),
        prefix: match source {
            gltf::Error::Validation(_) => "",
            _ => "invalid glTF JSON: ",
        },
        source,
    };
    let root: gltf::json::Root = gltf::json::deserialize::from_slice(json)
        .map_err(|e| json_err(gltf::Error::Deserialize(e)))?;
    check_unvalidated_fields(file, &root)?;
    check_node_forest(file, &root)?;
    let doc = gltf::Document::from_json(root).map_err(json_err)?;
    let mut buffers = Vec::new();
    for buffer in doc.buffers() {
        let berr = |what: String| ImportError::Buffer {
            file: file.to_string(),
            buffer: buffer.index(),
            what,
        };
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => bin
                .ok_or_else(|| berr("refers to the BIN chunk but the file has none".into()))?
                .to_vec(),
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let (_, payload) = rest
                        .split_once(";base64,")
                        .ok_or_else(|| berr("data URI is not base64".into()))?;
                    base64::engine::general_purpose::STANDARD
                        .decode(payload)
                        .map_err(|e| berr(format!("data URI does not decode: {e}")))?
                } else {
                    let decoded = percent_decode(uri);
                    resolver
                        .resolve(&decoded)
                        .ok_or_else(|| berr(format!("external buffer '{uri}' was not found")))?
                }
            }
        };
        if data.len() < buffer.length() {
            return Err(berr(format!(
                "byteLength is {} but only {} bytes are present",
                buffer.length(),
                data.len()
            )));
        }
        buffers.push(data);
    }
    Ok(GltfData { doc, buffers })
}

/// Refuses a node graph that is not a forest (glTF 2.0 §3.5.3: a node has at most
/// one parent and is not its own ancestor); outputs copy the graph, so a cycle would
/// be written into every glb.
fn check_node_forest(file: &str, root: &gltf::json::Root) -> Result<(), ImportError> {
    let n = root.nodes.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (p, node) in root.nodes.iter().enumerate() {
        for c in node.children.iter().flatten() {
            let c = c.value();
            if c >= n {
                return Err(ImportError::content(
                    file,
                    format!("nodes[{p}].children lists node {c} but there are {n}"),
                ));
            }
            if let Some(q) = parent[c] {
                return Err(ImportError::content(
                    file,
                    format!("node {c} is a child of both node {q} and node {p}: the node hierarchy must be a forest"),
                ));
            }
            parent[c] = Some(p);
        }
    }
    // With one parent each, a node that never reaches a root sits on a cycle. Each
    // walk stops at a node already known to reach one, so this is linear.
    let mut rooted = vec![false; n];
    let mut walk = Vec::new();
    for start in 0..n {
        let mut at = start;
        walk.clear();
        while !rooted[at] {
            walk.push(at);
            match parent[at] {
                Some(p) if p == start || walk.len() > n => {
                    return Err(ImportError::content(
                        file,
                        format!("node {start} has a cycle among its ancestors (node {at} is its own ancestor): the node hierarchy must be a forest"),
                    ));
                }
                Some(p) => at = p,
                None => break,
            }
        }
        for &w in &walk {
            rooted[w] = true;
        }
    }
    Ok(())
}

/// Checks what gltf-json 1.4's validation gets wrong: it indexes
/// `accessors[POSITION]` before checking the index, and never checks animation channel
/// targets (node index, path), which the `gltf` accessors later unwrap. Both would
/// panic on a hostile file.
fn check_unvalidated_fields(file: &str, root: &gltf::json::Root) -> Result<(), ImportError> {
    for (a, anim) in root.animations.iter().enumerate() {
        for (c, ch) in anim.channels.iter().enumerate() {
            if ch.target.node.value() >= root.nodes.len() {
                return Err(ImportError::content(
                    file,
                    format!(
                        "animations[{a}].channels[{c}] targets node {} but there are {}",
                        ch.target.node.value(),
                        root.nodes.len()
                    ),
                ));
            }
            if let gltf::json::validation::Checked::Invalid = ch.target.path {
                return Err(ImportError::content(
                    file,
                    format!("animations[{a}].channels[{c}].target.path is not a glTF property"),
                ));
            }
        }
    }
    let position = gltf::json::validation::Checked::Valid(gltf::json::mesh::Semantic::Positions);
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(i) = prim.attributes.get(&position) {
                if i.value() >= root.accessors.len() {
                    return Err(ImportError::content(
                        file,
                        format!(
                            "meshes[{m}].primitives[{p}].attributes.POSITION refers to accessor {} but there are {}",
                            i.value(),
                            root.accessors.len()
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// URIs in glTF are percent-encoded (`my%20mesh.bin`).
pub(crate) fn percent_decode(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glb(json: &[u8], declared_json_len: u32, total: Option<u32>) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend_from_slice(b"glTF");
        v.extend_from_slice(&2u32.to_le_bytes());
        let len = total.unwrap_or(12 + 8 + json.len() as u32);
        v.extend_from_slice(&len.to_le_bytes());
        v.extend_from_slice(&declared_json_len.to_le_bytes());
        v.extend_from_slice(&CHUNK_JSON.to_le_bytes());
        v.extend_from_slice(json);
        v
    }

    #[test]
    fn container_lies_are_caught_with_a_reason() {
        let json = br#"{"asset":{"version":"2.0"}}   "#;
        assert!(split_glb("a.glb", &glb(json, json.len() as u32, None)).is_ok());
        let e = split_glb("a.glb", &glb(json, 5000, None))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("a.glb") && e.contains("claims 5000 bytes"),
            "{e}"
        );
        let e = split_glb("a.glb", &glb(json, json.len() as u32, Some(2_000_000_000)))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("header says the file has 2000000000 bytes"),
            "{e}"
        );
        let e = split_glb("a.glb", b"glTF\x02\x00").unwrap_err().to_string();
        assert!(e.contains("shorter than the 12-byte header"), "{e}");
        let e = split_glb("a.glb", b"GLTF\x02\x00\x00\x00\x0c\x00\x00\x00")
            .unwrap_err()
            .to_string();
        assert!(e.contains("wrong magic"), "{e}");
    }

    #[test]
    fn percent_decoding_of_uris() {
        assert_eq!(percent_decode("my%20mesh.bin"), "my mesh.bin");
        assert_eq!(percent_decode("a%2"), "a%2");
        assert_eq!(percent_decode("plain.bin"), "plain.bin");
        assert_eq!(percent_decode("%é"), "%é");
    }
}
