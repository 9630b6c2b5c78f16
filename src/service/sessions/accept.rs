//! Accepting an upload: formats detected, every pose imported at once (so bad input is
//! answered before anything is stored), the stored files laid out; the demo session.

use std::collections::HashMap;
use std::time::Instant;

use super::now_ms;
use crate::mesh::import::read_asset;
use crate::mesh::import::{
    import_inputs, BufferResolver, Format, ImportError, ImportOptions, Input,
};
use crate::mesh::{Asset, PoseSet};
use crate::mms::ExtractParams;
use crate::service::error::ServiceError;
use crate::service::storage::{SessionMeta, SessionStats, Status, StoredInput};

/// A new session's accepted inputs, already imported (so bad input is answered at once).
pub struct NewSession {
    pub files: Vec<(String, Vec<u8>)>,
    pub meta: SessionMeta,
    pub set: PoseSet,
    /// What outputs are written back into.
    pub asset: Asset,
}

/// An uploaded file: the client's name and its bytes.
pub struct Upload {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// External glTF buffers brought as parts, by URI.
struct MemoryBuffers(HashMap<String, Vec<u8>>);

impl BufferResolver for MemoryBuffers {
    fn resolve(&self, uri: &str) -> Option<Vec<u8>> {
        self.0.get(uri).cloned()
    }
}

/// A buffer's URI must be a plain file name: it becomes a file in the store.
pub fn check_buffer_name(name: &str) -> Result<(), ServiceError> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && !name.starts_with("pose-")
        && name
            .bytes()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'_' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(ServiceError::bad_request(format!(
            "buffer part '{}': its file name must be the plain name the glTF refers to (letters, digits, '.', '_', '-')",
            name.chars().take(60).collect::<String>()
        )))
    }
}

/// Imports the uploads (errors name the client's file) and lays out the stored files.
pub fn accept(
    poses: Vec<Upload>,
    buffers: HashMap<String, Vec<u8>>,
    import: ImportOptions,
    extract: ExtractParams,
) -> Result<NewSession, ServiceError> {
    let (mut files, stored) = stored_files(&poses)?;
    let inputs: Vec<Input> = poses
        .into_iter()
        .map(|u| Input {
            name: u.name,
            bytes: u.bytes,
        })
        .collect();
    let resolver = MemoryBuffers(buffers);
    let resolvers: Vec<&dyn BufferResolver> = inputs.iter().map(|_| &resolver as _).collect();
    let t = Instant::now();
    let set = import_inputs(&inputs, &resolvers, &import).map_err(|e| match e {
        ImportError::Limit { .. } => ServiceError::TooLarge(e.to_string()),
        e => ServiceError::bad_input(e.to_string()),
    })?;
    let asset = read_asset(&inputs, &resolvers, &import, &set)
        .map_err(|e| ServiceError::bad_input(e.to_string()))?;
    let import_ms = t.elapsed().as_secs_f64() * 1e3;
    check_two_poses(&inputs, &set)?;
    let mut names: Vec<String> = resolver.0.keys().cloned().collect();
    names.sort();
    for n in &names {
        files.push((n.clone(), resolver.0[n].clone()));
    }
    let now = now_ms();
    let meta = SessionMeta {
        status: Status::Queued,
        error: None,
        created_ms: now,
        last_used_ms: now,
        inputs: stored,
        buffers: names,
        import,
        extract,
        stats: SessionStats {
            poses: set.pose_count(),
            vertices: set.topology().vertex_count(),
            triangles: set.topology().triangles().len(),
            uploaded_vertices: set.layout().vertex_count,
            components: None,
        },
        timings_ms: [("import".to_string(), import_ms)].into(),
        requeued: 0,
        warnings: repeated_poses(&set)
            .into_iter()
            .chain(asset.warnings.clone())
            .collect(),
    };
    for w in &meta.warnings {
        tracing::warn!(warning = %w, "upload");
    }
    Ok(NewSession {
        files,
        meta,
        set,
        asset,
    })
}

/// Files for the store: (name in the store, bytes).
type StoreFiles = Vec<(String, Vec<u8>)>;

/// The uploads as the store keeps them (`pose-000.obj`, …) with the client's names.
fn stored_files(poses: &[Upload]) -> Result<(StoreFiles, Vec<StoredInput>), ServiceError> {
    let mut files = Vec::new();
    let mut stored = Vec::new();
    for (k, u) in poses.iter().enumerate() {
        let format = Format::detect(&u.name, &u.bytes).ok_or_else(|| {
            ServiceError::Unsupported(format!("{}: not an OBJ, glTF or glb file", u.name))
        })?;
        let ext = match format {
            Format::Obj => "obj",
            Format::Gltf => "gltf",
            Format::Glb => "glb",
        };
        let file = format!("pose-{k:03}.{ext}");
        stored.push(StoredInput {
            file: file.clone(),
            name: u.name.clone(),
        });
        files.push((file, u.bytes.clone()));
    }
    Ok((files, stored))
}

/// Interpolation needs two poses at least.
fn check_two_poses(inputs: &[Input], set: &PoseSet) -> Result<(), ServiceError> {
    if set.pose_count() >= 2 {
        return Ok(());
    }
    let names: Vec<&str> = inputs.iter().map(|i| i.name.as_str()).collect();
    Err(ServiceError::bad_input(format!(
        "{}: {} pose: interpolation needs at least 2 (several files, or one glTF with morph targets or a skinned animation)",
        names.join(", "),
        set.pose_count()
    )))
}

/// A warning per pose that repeats an earlier one exactly (Horse.glb's base is its
/// target 0): it adds nothing to extraction, and interpolating between the two is still.
fn repeated_poses(set: &PoseSet) -> Vec<String> {
    use std::hash::{Hash, Hasher};
    let key = |p: usize| {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for v in set.pose(p) {
            [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()].hash(&mut h);
        }
        h.finish()
    };
    let mut first: HashMap<u64, usize> = HashMap::new();
    let names = set.names();
    let mut out = Vec::new();
    for p in 0..set.pose_count() {
        let q = *first.entry(key(p)).or_insert(p);
        if q != p && set.pose(q) == set.pose(p) {
            out.push(format!(
                "pose {p} ({}) equals pose {q} ({}): it adds nothing to extraction, and frames between the two do not move",
                names[p], names[q]
            ));
        }
    }
    out
}

/// The demo session: the synthetic biped in its rest pose and two random poses, as
/// OBJ uploads (it goes through the same path as a client's upload).
pub fn demo_session() -> Result<NewSession, ServiceError> {
    use crate::mesh::export::obj_frame;
    use crate::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
    let c = Character::new(CharacterKind::Biped, &CharacterParams::default());
    let range = PoseRange::default();
    let keys = [
        JointPose::rest(c.part_count()),
        c.random_pose(1, &range),
        c.random_pose(2, &range),
    ];
    let set = c
        .pose_set(&keys)
        .map_err(|e| ServiceError::internal(format!("demo character: {e}")))?;
    let uploads = (0..keys.len())
        .map(|i| Upload {
            name: format!("biped-pose-{i}.obj"),
            bytes: obj_frame(set.layout(), &set.uploaded_positions(set.pose(i))),
        })
        .collect();
    accept(
        uploads,
        HashMap::new(),
        ImportOptions::default(),
        ExtractParams::default(),
    )
}
