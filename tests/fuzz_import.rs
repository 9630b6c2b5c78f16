//! Property tests of the importers: mutated glb bytes, glTF JSON with numbers
//! replaced by hostile values, and random OBJ text. Each input must give `Ok` or a
//! clear `Err` — never a panic, a hang or a huge allocation.

#[macro_use]
mod common;

use common::{glb, import_one, quad};
use proptest::prelude::*;
use serde_json::Value;
use shapeshift::mesh::import::ImportOptions;
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

fn rig_glb() -> Vec<u8> {
    let c = Character::new(
        CharacterKind::Chain { parts: 3 },
        &CharacterParams {
            resolution: 8,
            relax: 1,
            ..Default::default()
        },
    );
    let keys = [JointPose::rest(3), c.random_pose(1, &PoseRange::default())];
    c.skinned_glb(&keys, &[0.0, 1.0])
}

fn opts_all() -> Vec<ImportOptions> {
    vec![
        ImportOptions::default(),
        ImportOptions {
            anim_times: Some(vec![0.0, 0.5, 9.0]),
            ..Default::default()
        },
        ImportOptions {
            targets: Some(vec![0]),
            ..Default::default()
        },
    ]
}

/// Every number in a JSON document, by path.
fn number_paths(v: &Value, path: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    match v {
        Value::Number(_) => out.push(path.clone()),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(Value::from(i));
                number_paths(x, path, out);
                path.pop();
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                path.push(Value::from(k.clone()));
                number_paths(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match k {
        Value::Number(i) => &mut v[i.as_u64().unwrap() as usize],
        Value::String(s) => &mut v[s.as_str()],
        _ => unreachable!(),
    })
}

const HOSTILE: [f64; 12] = [
    0.0,
    1.0,
    -1.0,
    2.0,
    3.0,
    4.0,
    255.0,
    65535.0,
    2147483648.0,
    4294967295.0,
    1e300,
    0.5,
];

fn split_json(bytes: &[u8]) -> (Value, Vec<u8>) {
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let json: Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    let bin = if bytes.len() > 28 + json_len {
        bytes[28 + json_len..].to_vec()
    } else {
        Vec::new()
    };
    (json, bin)
}

proptest! {
    // PROPTEST_CASES raises the count for a long campaign.
    #![proptest_config(ProptestConfig { cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(600), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_glb_bytes_never_panic(which in 0usize..2, edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8), cut in any::<prop::sample::Index>(), truncate in any::<bool>()) {
        let mut bytes = if which == 0 { let (j, b) = quad(); glb(&j, &b) } else { rig_glb() };
        for (i, v) in edits {
            let i = i.index(bytes.len());
            bytes[i] = v;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        for opts in opts_all() {
            let _ = import_one("fuzz.glb", bytes.clone(), &opts);
        }
    }

    #[test]
    fn hostile_numbers_in_gltf_json_never_panic(which in 0usize..2, picks in proptest::collection::vec((any::<prop::sample::Index>(), 0usize..HOSTILE.len()), 1..4)) {
        let base = if which == 0 { let (j, b) = quad(); glb(&j, &b) } else { rig_glb() };
        let (mut json, bin) = split_json(&base);
        let mut paths = Vec::new();
        number_paths(&json, &mut Vec::new(), &mut paths);
        for (p, h) in picks {
            let path = &paths[p.index(paths.len())];
            let v = HOSTILE[h];
            *at(&mut json, path) = if v.fract() == 0.0 && v.abs() < 1e19 { Value::from(v as i64) } else { Value::from(v) };
        }
        for opts in opts_all() {
            let _ = import_one("fuzz.glb", glb(&json, &bin), &opts);
        }
    }

    #[test]
    fn random_obj_text_never_panics(lines in proptest::collection::vec(
        prop_oneof![
            "v( -?[0-9]{1,3}(\\.[0-9]{0,3})?){0,4}",
            "v (nan|inf|-inf|1e999|x) 0 0",
            "f( -?[0-9]{1,2}(/[0-9]{0,2}){0,2}){0,5}",
            "(vn|vt|g|o|s|usemtl|#)[ a-z0-9]{0,10}",
            "[ -~]{0,20}",
        ], 0..40)) {
        let text = lines.join("\n");
        let _ = import_one("fuzz.obj", text.into_bytes(), &ImportOptions::default());
    }
}
