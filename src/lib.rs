//! # shapeshift
//!
//! Interpolation of articulated 3D shapes after Chu & Lee, "Multiresolution Mean
//! Shift Clustering Algorithm for Shape Interpolation" (IEEE TVCG 2009): several
//! poses of one character with one connectivity go in; near-rigid components and
//! their hierarchy are extracted; in-between shapes swing limbs on arcs.
//!
//! The pipeline, one module per stage (lower modules never import higher ones):
//!
//! ```text
//! mesh   PoseSet: poses in, welded topology, glb/OBJ out        (DESIGN "Welding")
//! synth  synthetic articulated characters with known parts (test fixtures, demo)
//! ```
//!
//! ## Glossary (term → type → paper)
//!
//! | term | type | paper |
//! |---|---|---|
//! | pose set: the n input shapes, one connectivity | [`mesh::PoseSet`] | §3 |
//! | reference pose R | [`mesh::PoseSet::reference`] | §4 |
//! | uploaded layout (vertex order/count as given) | [`mesh::UploadLayout`] | — |
//! | welding of split vertices | [`mesh::weld`] | — (DESIGN) |
//! | near-rigid part of a synthetic character | [`synth::Part`] | — |
//!
//! Conventions: column vectors, radians, rotations as unit quaternions mapping the
//! reference pose to a pose, `f64` geometry (files hold `f32`).

pub mod eval;
pub mod geom;
pub mod math;
pub mod mesh;
pub mod mms;
pub mod synth;
