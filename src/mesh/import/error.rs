//! Errors of [`import`](super): every message names the file and the element.

use std::path::PathBuf;

use crate::mesh::PoseSetError;

/// Why an input could not be read as poses.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("no input files were given")]
    NoInputs,
    #[error("{file}: unknown format (expected .obj, .gltf or .glb)")]
    UnknownFormat { file: String },
    #[error("{file}: line {line}: {what}")]
    Obj {
        file: String,
        line: usize,
        what: String,
    },
    #[error("{file}: not a valid glb container: {what}")]
    Glb { file: String, what: String },
    /// `prefix` is empty when the glTF crate's message already says "invalid glTF".
    #[error("{file}: {prefix}{source}")]
    GltfJson {
        file: String,
        prefix: &'static str,
        #[source]
        source: gltf::Error,
    },
    #[error("{file}: buffer {buffer}: {what}")]
    Buffer {
        file: String,
        buffer: usize,
        what: String,
    },
    #[error("{file}: accessor {accessor}: {what}")]
    Accessor {
        file: String,
        accessor: usize,
        what: String,
    },
    /// The file's structure does not give what shapeshift needs (no mesh, no POSITION,
    /// a points/lines primitive, no skin, …).
    #[error("{file}: {what}")]
    Content { file: String, what: String },
    #[error("{file}: {what}")]
    Options { file: String, what: String },
    /// The input is larger than a configured limit allows.
    #[error("{file}: too large: {what}")]
    Limit { file: String, what: String },
    #[error("{file}: pose {pose} vertex {vertex} has a non-finite coordinate {value}")]
    NonFinite {
        file: String,
        pose: String,
        vertex: usize,
        value: f64,
    },
    #[error(
        "{file}: triangle {triangle} refers to vertex {index} but the mesh has {count} vertices"
    )]
    IndexOutOfRange {
        file: String,
        triangle: usize,
        index: u64,
        count: usize,
    },
    #[error("{file}: {found} vertices, but {first} has {expected}: every pose must have the same vertices")]
    VertexCountMismatch {
        file: String,
        first: String,
        found: usize,
        expected: usize,
    },
    #[error("{file}: triangle {triangle} is {found:?} but in {first} it is {expected:?}: every pose must share one index buffer")]
    ConnectivityMismatch {
        file: String,
        first: String,
        triangle: usize,
        found: Option<[u32; 3]>,
        expected: Option<[u32; 3]>,
    },
    #[error(transparent)]
    Poses(#[from] PoseSetError),
}

impl ImportError {
    pub(crate) fn content(file: &str, what: impl Into<String>) -> Self {
        ImportError::Content {
            file: file.to_string(),
            what: what.into(),
        }
    }
}
