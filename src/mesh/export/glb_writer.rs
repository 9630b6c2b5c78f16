//! A minimal glb writer: one binary buffer, 4-byte aligned buffer views, accessors
//! with the min/max the validator requires.

use serde_json::{json, Map, Value};

pub(crate) const ARRAY_BUFFER: u32 = 34962;
pub(crate) const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const UNSIGNED_SHORT: u32 = 5123;
pub(crate) const GENERATOR: &str = concat!("shapeshift ", env!("CARGO_PKG_VERSION"));

#[derive(Default)]
pub(crate) struct GlbBuilder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

fn components(kind: &str) -> usize {
    match kind {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT4" => 16,
        _ => unreachable!("accessor type {kind} is not written"),
    }
}

impl GlbBuilder {
    /// Appends to an existing document's buffer, views and accessors.
    pub fn resume(bin: Vec<u8>, views: Vec<Value>, accessors: Vec<Value>) -> GlbBuilder {
        GlbBuilder {
            bin,
            views,
            accessors,
        }
    }

    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    /// A buffer view of `bytes` (an image), no accessor.
    pub fn raw_view(&mut self, bytes: &[u8]) -> usize {
        self.view(bytes, None)
    }

    /// f32 accessor of `kind` ("SCALAR", "VEC3", …); `min_max` adds the bounds.
    pub fn f32s(&mut self, data: &[f32], kind: &str, target: Option<u32>, min_max: bool) -> usize {
        let n = components(kind);
        debug_assert_eq!(data.len() % n, 0);
        let bytes: Vec<u8> = data.iter().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": data.len() / n, "type": kind});
        if min_max {
            let mut min = vec![f32::INFINITY; n];
            let mut max = vec![f32::NEG_INFINITY; n];
            for e in data.chunks_exact(n) {
                for c in 0..n {
                    min[c] = min[c].min(e[c]);
                    max[c] = max[c].max(e[c]);
                }
            }
            // As f64: the exact value of each f32, so the validator's comparison is exact.
            let wide = |v: Vec<f32>| v.into_iter().map(f64::from).collect::<Vec<f64>>();
            a["min"] = json!(wide(min));
            a["max"] = json!(wide(max));
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// u32 index accessor.
    pub fn indices(&mut self, data: &[u32]) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({"bufferView": view, "componentType": UNSIGNED_INT, "count": data.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }

    /// u16 VEC4 accessor (skin joints).
    pub fn u16x4(&mut self, data: &[u16]) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        self.accessors.push(json!({"bufferView": view, "componentType": UNSIGNED_SHORT, "count": data.len() / 4, "type": "VEC4"}));
        self.accessors.len() - 1
    }

    /// An animation "frames" showing frame k at time k / fps on the `nodes`' morph
    /// weights (target k − 1 for frame k, none for frame 0), linear in between.
    pub fn frames_animation(&mut self, frames: usize, fps: f64, nodes: &[usize]) -> Value {
        let later = frames.saturating_sub(1);
        let times: Vec<f32> = (0..frames).map(|k| (k as f64 / fps) as f32).collect();
        let mut weights = vec![0f32; frames * later];
        for k in 1..frames {
            weights[k * later + (k - 1)] = 1.0;
        }
        let input = self.f32s(&times, "SCALAR", None, true);
        let output = self.f32s(&weights, "SCALAR", None, false);
        let channels: Vec<Value> = nodes
            .iter()
            .map(|&n| json!({"sampler": 0, "target": {"node": n, "path": "weights"}}))
            .collect();
        json!({"name": "frames", "samplers": [{"input": input, "output": output, "interpolation": "LINEAR"}], "channels": channels})
    }

    /// The glb bytes of `root` (asset, scenes, nodes, meshes, …) plus the buffer.
    pub fn finish(mut self, root: Map<String, Value>) -> Vec<u8> {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        let mut root = root;
        root.entry("asset")
            .or_insert_with(|| json!({"version": "2.0"}))
            .as_object_mut()
            .map(|a| a.insert("generator".into(), json!(GENERATOR)));
        root.insert("buffers".into(), json!([{"byteLength": self.bin.len()}]));
        root.insert("bufferViews".into(), Value::Array(self.views));
        root.insert("accessors".into(), Value::Array(self.accessors));
        let mut text =
            serde_json::to_vec(&Value::Object(root)).expect("JSON of plain values serializes");
        while text.len() % 4 != 0 {
            text.push(b' ');
        }
        let total = 12 + 8 + text.len() + 8 + self.bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        out
    }
}
