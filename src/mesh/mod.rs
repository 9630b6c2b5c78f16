//! Meshes: the pose set, its welded topology, and reading/writing files.
//!
//! `import` and `export` are the only modules of the library that touch files or
//! glTF types.

mod asset;
pub mod export;
pub mod import;
mod pose_set;
mod stats;
mod subdivide;
mod topology;
mod trimesh;
mod weld;

pub use asset::Asset;
pub use pose_set::{NamedMesh, PoseSet, PoseSetError, UploadLayout};
pub use stats::PoseSetStats;
pub use subdivide::subdivide;
pub use topology::Topology;
pub use trimesh::TriMesh;
pub use weld::{weld, WeldMap, WeldParams};
