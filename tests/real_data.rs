//! The real meshes of `../shared/data` (or `$SHAPESHIFT_DATA`): counts as the data
//! README states them. Skipped with a notice when the folder is absent.

#[macro_use]
mod common;

use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mesh::PoseSetStats;

#[test]
fn horse_welds_796_split_vertices_into_494_one_closed_piece() {
    let Some(dir) = common::data_dir("horse_welds") else {
        return;
    };
    let set = import_files(
        &[dir.join("three-horse/Horse.glb")],
        &ImportOptions::default(),
    )
    .unwrap();
    let s = PoseSetStats::of(&set);
    assert_eq!(s.poses, 16, "base + 15 morph targets");
    assert_eq!((s.vertices_uploaded, s.vertices_welded), (796, 494));
    assert_eq!((s.triangles_uploaded, s.triangles), (984, 984));
    assert_eq!((s.pieces_before_weld, s.pieces), (38, 1));
    assert_eq!(
        (s.boundary_edges, s.non_manifold_edges),
        (0, 0),
        "closed after welding"
    );
    assert_eq!(
        s.identical_poses,
        vec![vec![0, 1]],
        "the first target has zero displacement"
    );
    // Every output goes back in the uploaded layout.
    assert_eq!(set.uploaded_positions(set.pose(3)).len(), 796);
}

#[test]
fn cat_poses_share_one_connectivity() {
    let Some(dir) = common::data_dir("cat_poses") else {
        return;
    };
    let set = import_files(&common::cat_files(&dir), &ImportOptions::default()).unwrap();
    let s = PoseSetStats::of(&set);
    assert_eq!(s.poses, 10);
    assert_eq!((s.vertices_uploaded, s.vertices_welded), (7207, 7207));
    assert_eq!(s.triangles, 14410);
    assert_eq!(s.pieces, 1);
    assert!(s.identical_poses.is_empty());
    assert!(set.names()[0].ends_with("cat-reference.obj"));
}
