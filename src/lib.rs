//! # shapeshift
//!
//! Interpolation of articulated 3D shapes after Chu & Lee, "Multiresolution Mean
//! Shift Clustering Algorithm for Shape Interpolation" (IEEE TVCG 2009): several
//! poses of one character with one connectivity go in; near-rigid components and
//! their hierarchy are extracted; in-between shapes swing limbs on arcs.
//!
//! The pipeline, one module per stage, and the service over it. An arrow is an
//! import: a module uses only those below it, and no file of `src/` imports one that
//! imports it back (`tests/module_circles.rs`).
//!
//! ```text
//! service  HTTP, sessions, jobs, storage        ──▶ interp, mms, mesh, synth, process
//! interp   in-betweens, blends, refinement, rig ──▶ mms, mesh, geom        (paper §5–6)
//! eval     quality measures                      ──▶ mesh, geom
//! synth    synthetic characters with known parts ──▶ mesh      (test fixtures, demo)
//! mms      PoseConfiguration by multiresolution  ──▶ mesh, geom            (paper §4)
//!          mean shift
//! mesh     PoseSet: poses in, welded topology,   ──▶ process       (DESIGN "Welding")
//!          glb/OBJ out
//! geom     polar decomposition, deformation gradients, rigid fits, volume, crossings
//! math, union_find, process   vectors and rotations; disjoint sets; this process as
//!                             shared storage sees it (host, pid)
//! ```
//!
//! (Every module may also use `math` and `union_find`.)
//!
//! ## Glossary (term → type → paper)
//!
//! | term | type | paper |
//! |---|---|---|
//! | pose set: the n input shapes, one connectivity | [`mesh::PoseSet`] | §3 |
//! | reference pose R | [`mesh::PoseSet::reference`] | §4 |
//! | uploaded layout (vertex order/count as given) | [`mesh::UploadLayout`] | — |
//! | welding of split vertices | [`mesh::weld`] | — (DESIGN) |
//! | deformation gradient G | [`geom::deformation_gradient`] | §4.2 |
//! | rotation sequence (9n numbers) | [`mms::RotationSequences`] | §4.1 |
//! | least-squares rigid transform | [`geom::rigid_fit`] | eq. (1) |
//! | mesh hierarchy (multi-pose QEM) | [`mms::MeshHierarchy`] | §4.2 |
//! | vertex split | [`mms::VertexSplit`] | §4.2 step 2 |
//! | mean shift, significant modes | [`mms::mean_shift`] | §4.1 |
//! | similarity distance | [`mms::similarity_distance`] | eq. (2) |
//! | edge rigidity | [`mms::edge_rigidity`] | eq. (3) |
//! | flexible triangle erosion | [`mms::erode`] | §4.3 |
//! | hierarchy of components | [`mms::Hierarchy`] | §4.3 |
//! | pose configuration | [`mms::PoseConfiguration`] | §4 |
//! | near-rigid part of a synthetic character | [`synth::Part`] | — |
//!
//! Conventions: column vectors, radians, rotations as unit quaternions mapping the
//! reference pose to a pose, `f64` geometry (files hold `f32`).

pub mod eval;
pub mod geom;
pub mod interp;
pub mod math;
pub mod mesh;
pub mod mms;
pub mod process;
pub mod service;
pub mod synth;
pub mod union_find;
