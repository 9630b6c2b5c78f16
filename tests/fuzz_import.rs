//! Property tests of the importers: mutated glb bytes, glTF JSON with numbers
//! replaced by hostile values, and random OBJ text. Each input must give `Ok` or a
//! clear `Err` — never a panic, a hang or a huge allocation. Inputs come from a seeded
//! generator (a failure names its case, which reproduces it); `FUZZ_CASES` raises the
//! count for a long campaign (cargo-fuzz, `fuzz/`, is the coverage-guided one).

#[macro_use]
mod common;

use common::{glb, import_one, quad};
use serde_json::Value;
use shapeshift::mesh::import::ImportOptions;
use shapeshift::synth::{
    Character, CharacterKind, CharacterParams, JointPose, PoseRange, SplitMix64,
};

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

/// Cases per property (600 unless `FUZZ_CASES` says otherwise).
fn cases() -> u64 {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(600)
}

/// A uniform index below `n` (≥ 1).
fn below(r: &mut SplitMix64, n: usize) -> usize {
    (r.next_u64() % n as u64) as usize
}

/// Runs `property` over `cases()` seeded generators; a panic names the case.
fn for_cases(name: &str, property: impl Fn(&mut SplitMix64)) {
    for case in 0..cases() {
        let mut r = SplitMix64::new(case.wrapping_mul(0x9e37_79b9) ^ name.len() as u64);
        let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| property(&mut r)));
        if let Err(e) = run {
            panic!("{name}: case {case} panicked: {e:?}");
        }
    }
}

fn base_glb(r: &mut SplitMix64, rig: &[u8]) -> Vec<u8> {
    if below(r, 2) == 0 {
        let (j, b) = quad();
        glb(&j, &b)
    } else {
        rig.to_vec()
    }
}

#[test]
fn mutated_glb_bytes_never_panic() {
    let rig = rig_glb();
    for_cases("mutated glb", |r| {
        let mut bytes = base_glb(r, &rig);
        for _ in 0..1 + below(r, 7) {
            let i = below(r, bytes.len());
            bytes[i] = r.next_u64() as u8;
        }
        if below(r, 2) == 0 {
            let cut = below(r, bytes.len());
            bytes.truncate(cut);
        }
        for opts in opts_all() {
            let _ = import_one("fuzz.glb", bytes.clone(), &opts);
        }
    });
}

#[test]
fn hostile_numbers_in_gltf_json_never_panic() {
    let rig = rig_glb();
    for_cases("hostile numbers", |r| {
        let base = base_glb(r, &rig);
        let (mut json, bin) = split_json(&base);
        let mut paths = Vec::new();
        number_paths(&json, &mut Vec::new(), &mut paths);
        for _ in 0..1 + below(r, 3) {
            let path = &paths[below(r, paths.len())];
            let v = HOSTILE[below(r, HOSTILE.len())];
            *at(&mut json, path) = if v.fract() == 0.0 && v.abs() < 1e19 {
                Value::from(v as i64)
            } else {
                Value::from(v)
            };
        }
        for opts in opts_all() {
            let _ = import_one("fuzz.glb", glb(&json, &bin), &opts);
        }
    });
}

/// One line of OBJ-like text: vertices (some not numbers), faces with slashes and
/// negative or out-of-range indices, other statements, and printable noise.
fn obj_line(r: &mut SplitMix64) -> String {
    let mut s = String::new();
    let digits = |r: &mut SplitMix64, n: usize| -> String {
        (0..1 + below(r, n))
            .map(|_| char::from(b'0' + below(r, 10) as u8))
            .collect()
    };
    match below(r, 5) {
        0 => {
            s.push('v');
            for _ in 0..below(r, 5) {
                s.push(' ');
                if below(r, 2) == 0 {
                    s.push('-');
                }
                s += &digits(r, 3);
                if below(r, 2) == 0 {
                    s.push('.');
                    s += &digits(r, 3);
                }
            }
        }
        1 => {
            let bad = ["nan", "inf", "-inf", "1e999", "x"][below(r, 5)];
            s = format!("v {bad} 0 0");
        }
        2 => {
            s.push('f');
            for _ in 0..below(r, 6) {
                s.push(' ');
                if below(r, 3) == 0 {
                    s.push('-');
                }
                s += &digits(r, 2);
                for _ in 0..below(r, 3) {
                    s.push('/');
                    if below(r, 2) == 0 {
                        s += &digits(r, 2);
                    }
                }
            }
        }
        3 => {
            s += ["vn", "vt", "g", "o", "s", "usemtl", "#"][below(r, 7)];
            for _ in 0..below(r, 11) {
                s.push(b" abcxyz0123456789"[below(r, 17)] as char);
            }
        }
        _ => {
            for _ in 0..below(r, 21) {
                s.push(char::from(b' ' + below(r, 95) as u8));
            }
        }
    }
    s
}

#[test]
fn random_obj_text_never_panics() {
    for_cases("random obj", |r| {
        let lines: Vec<String> = (0..below(r, 40)).map(|_| obj_line(r)).collect();
        let text = lines.join("\n");
        let _ = import_one("fuzz.obj", text.into_bytes(), &ImportOptions::default());
    });
}
