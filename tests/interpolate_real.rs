//! Interpolation on the real cat poses (skipped when ../shared/data is absent):
//! reference → each of the 9 poses at δ = 0.5, edge-length distortion per method.

#[macro_use]
mod common;

use shapeshift::eval::edge_length_distortion;
use shapeshift::interp::{InterpMethod, Interpolator};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mms::{extract, ExtractParams};

#[test]
fn cat_in_betweens_keep_edge_lengths_and_beat_gradient_where_the_body_turns() {
    let Some(dir) = common::data_dir("cat_in_betweens_keep_edge_lengths") else {
        return;
    };
    let set = import_files(&common::cat_files(&dir), &ImportOptions::default()).unwrap();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
    let interp = Interpolator::new(&set, &cfg).unwrap();
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let topo = set.topology();
    let mut rows = Vec::new();
    for k in 1..set.pose_count() {
        let mut d = [0.0; 3];
        for (slot, m) in [
            InterpMethod::Mms,
            InterpMethod::Gradient,
            InterpMethod::Linear,
        ]
        .into_iter()
        .enumerate()
        {
            interp.frame(0, k, 0.5, m, &mut scratch, &mut out).unwrap();
            d[slot] = edge_length_distortion(topo, set.pose(0), set.pose(k), &out, 0.5);
        }
        // How far the body (the largest component) turns from the reference.
        let sizes = cfg.component_sizes();
        let body = (0..cfg.components).max_by_key(|&c| sizes[c]).unwrap();
        let turn = cfg.transform(k, body).rotation.angle();
        rows.push((k, d, turn));
    }
    for (k, d, turn) in &rows {
        eprintln!("pose {k}: body turns {:.0}°, edge distortion at ½: MMS {:.4} gradient {:.4} linear {:.4}", turn.to_degrees(), d[0], d[1], d[2]);
    }
    let mean = rows.iter().map(|r| r.1[0]).sum::<f64>() / rows.len() as f64;
    eprintln!("mean MMS edge distortion over the poses {mean:.4}");
    assert!(mean <= 0.01, "mean MMS edge distortion {mean:.4} > 1 %");
    for (k, d, _) in &rows {
        assert!(
            d[0] <= 0.02,
            "pose {k}: MMS edge distortion {:.4} > 2 %",
            d[0]
        );
    }
    let mut by_turn = rows.clone();
    by_turn.sort_by(|a, b| b.2.total_cmp(&a.2));
    for (k, d, turn) in &by_turn[..2] {
        assert!(
            d[0] <= 0.5 * d[1],
            "pose {k} (body turns {:.0}°): MMS {:.4} not at most half of gradient {:.4}",
            turn.to_degrees(),
            d[0],
            d[1]
        );
    }
}
