//! Horse.glb, every frame i, gaps k = 4 and 8: in-between error of each method against
//! the real frames between i and i + k. A report, not a bar (the real gallop stretches
//! edges, so it is not the near-rigid in-between MMS makes); the numbers are pinned so a
//! change in any of the three methods shows up. Skipped when the data is absent.

#[macro_use]
mod common;

use shapeshift::eval::{edge_length_distortion, inbetween_error};
use shapeshift::interp::{InterpMethod, Interpolator};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{extract, ExtractParams};

#[test]
fn horse_gallop_in_between_errors_are_pinned() {
    let Some(dir) = common::data_dir("horse_gallop_in_between_errors_are_pinned") else {
        return;
    };
    let set = import_files(
        &[dir.join("three-horse/Horse.glb")],
        &ImportOptions::default(),
    )
    .unwrap();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let interp = Interpolator::new(&set, &cfg).unwrap();
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    // (k, MMS, linear, gradient, real frames' own edge distortion at the middle)
    let pinned = [
        (4usize, 0.01836, 0.01864, 0.01831, 0.0248),
        (8, 0.04107, 0.04046, 0.04097, 0.0511),
    ];
    for (k, want_mms, want_lin, want_grad, want_stretch) in pinned {
        let mut sums = [0.0; 3];
        let mut stretch = 0.0;
        let count = set.pose_count() - k;
        for i in 0..count {
            let diag = set.bbox(i).diagonal();
            for (slot, m) in [
                InterpMethod::Mms,
                InterpMethod::Linear,
                InterpMethod::Gradient,
            ]
            .into_iter()
            .enumerate()
            {
                for j in 1..k {
                    interp
                        .frame(i, i + k, j as f64 / k as f64, m, &mut scratch, &mut out)
                        .unwrap();
                    sums[slot] += inbetween_error(&out, set.pose(i + j), diag)
                        / (k - 1) as f64
                        / count as f64;
                }
            }
            stretch += edge_length_distortion(
                set.topology(),
                set.pose(i),
                set.pose(i + k),
                set.pose(i + k / 2),
                0.5,
            ) / count as f64;
        }
        eprintln!(
            "k = {k}: MMS {:.5} linear {:.5} gradient {:.5}; real frames stretch edges {:.4}",
            sums[0], sums[1], sums[2], stretch
        );
        for (name, got, want) in [
            ("MMS", sums[0], want_mms),
            ("linear", sums[1], want_lin),
            ("gradient", sums[2], want_grad),
            ("real stretch", stretch, want_stretch),
        ] {
            assert!(
                (got - want).abs() <= 0.01 * want + 5e-6,
                "k = {k}, {name}: {got:.5}, pinned {want:.5}"
            );
        }
    }
}
