//! Counts and timings an extraction reports (config.json, `bench`).

/// One level of the MMS loop (or one round of plain MS).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LevelStats {
    pub level: usize,
    pub triangles: usize,
    /// Points given to mean shift (flexible + virtual flexible triangles).
    pub ms_points: usize,
    pub modes: usize,
    pub significant_modes: usize,
    /// Rigid clusters after the clustering conditions.
    pub rigid_clusters: usize,
    pub flexible_triangles: usize,
    pub mean_shift_ms: f64,
    pub split_ms: f64,
}
