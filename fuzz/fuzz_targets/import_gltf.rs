//! glTF JSON or glb → poses, as one input: the base and morph targets, a chosen target,
//! or a skin sampled at animation times (the first byte picks), under the service's
//! default limits. Any input: an error or a pose set, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shapeshift::mesh::import::{import_inputs, ImportOptions, Input};

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let opts = match pick % 4 {
        0 => ImportOptions::default(),
        1 => ImportOptions {
            targets: Some(vec![0, 1]),
            ..ImportOptions::default()
        },
        2 => ImportOptions {
            anim_times: Some(vec![0.0, 0.5, 1.0]),
            ..ImportOptions::default()
        },
        _ => ImportOptions {
            mesh: Some("1".into()),
            reference: 1,
            ..ImportOptions::default()
        },
    };
    let name = if bytes.starts_with(b"glTF") { "f.glb" } else { "f.gltf" };
    let input = Input {
        name: name.into(),
        bytes: bytes.to_vec(),
    };
    let _ = import_inputs(&[input], &[], &opts);
});
