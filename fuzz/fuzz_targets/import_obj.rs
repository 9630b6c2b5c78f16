//! OBJ text → poses: the parser, then two poses of it through welding, validation and
//! topology, under the service's default limits. Any input: an error or a pose set,
//! never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shapeshift::mesh::import::{import_inputs, parse_obj_limited, ImportOptions, Input};

fuzz_target!(|data: &[u8]| {
    let limits = ImportOptions::default().limits;
    if parse_obj_limited("fuzz.obj", data, limits.max_polygon).is_err() {
        return;
    }
    let input = |name: &str| Input {
        name: name.into(),
        bytes: data.to_vec(),
    };
    let _ = import_inputs(&[input("a.obj"), input("b.obj")], &[], &ImportOptions::default());
});
