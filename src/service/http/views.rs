//! Response bodies that are the HTTP layer's own (the session and job views are the
//! domain's: [`SessionView`], [`JobView`]). Each is a schema in api/openapi.yaml; the
//! service tests validate every body they receive against it.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::mesh::PoseSet;
use crate::mms::PoseConfiguration;
use crate::service::jobs::JobView;
use crate::service::sessions::SessionView;

/// `GET /healthz`.
#[derive(Serialize)]
pub struct Health {
    pub status: &'static str,
    /// This replica's name: the lease owner of the jobs it runs.
    pub replica: String,
}

/// `GET /readyz`.
#[derive(Serialize)]
pub struct Ready {
    pub status: &'static str,
}

/// `GET /v1/sessions`.
#[derive(Serialize)]
pub struct SessionList {
    pub sessions: Vec<SessionView>,
}

/// `GET /v1/jobs`.
#[derive(Serialize)]
pub struct JobList {
    pub jobs: Vec<JobView>,
}

/// `GET /v1/sessions/{id}/components` as JSON: the pose configuration's parts.
#[derive(Serialize)]
pub struct ComponentsView<'a> {
    pub components: usize,
    pub triangles: usize,
    pub labels: &'a [u32],
    pub parents: &'a [Option<u32>],
    pub roots: &'a [u32],
    pub joint_centres: &'a [[f64; 3]],
    pub timings_ms: &'a BTreeMap<String, f64>,
}

impl<'a> ComponentsView<'a> {
    pub fn of(c: &'a PoseConfiguration) -> ComponentsView<'a> {
        ComponentsView {
            components: c.components,
            triangles: c.triangles,
            labels: &c.labels,
            parents: &c.parents,
            roots: &c.roots,
            joint_centres: &c.joint_centres,
            timings_ms: &c.timings_ms,
        }
    }
}

/// `GET /v1/sessions/{id}/mesh`: what a client needs to draw the frames — the uploaded
/// index buffer (frames are in the uploaded vertex order) and each uploaded triangle's
/// component.
#[derive(Serialize)]
pub struct MeshView<'a> {
    /// Vertices of every frame.
    pub vertices: usize,
    pub triangles: &'a [[u32; 3]],
    /// Component of each uploaded triangle; `null` where welding collapsed it.
    pub parts: Vec<Option<u32>>,
    /// Pose names, in session order.
    pub poses: &'a [String],
    pub reference: usize,
}

impl<'a> MeshView<'a> {
    pub fn of(set: &'a PoseSet, c: &PoseConfiguration) -> MeshView<'a> {
        let parts = set
            .welded_triangle_of_uploaded()
            .iter()
            .map(|w| w.map(|w| c.labels[w as usize]))
            .collect();
        MeshView {
            vertices: set.layout().vertex_count,
            triangles: &set.layout().triangles,
            parts,
            poses: set.names(),
            reference: set.reference(),
        }
    }
}

/// Every error: `{"error": {"code", "message"}}`.
#[derive(Serialize)]
pub struct ErrorBody<'a> {
    pub error: ErrorDetail<'a>,
}

#[derive(Serialize)]
pub struct ErrorDetail<'a> {
    pub code: &'a str,
    pub message: &'a str,
}
