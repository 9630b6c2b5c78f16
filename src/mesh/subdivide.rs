//! Midpoint subdivision of a pose set (every triangle into four, the same way in every
//! pose): large inputs with one connectivity, for scale benchmarks.

use super::{NamedMesh, PoseSet, PoseSetError, TriMesh};

/// `set` with every triangle split into four at its edge midpoints, `rounds` times
/// (4^rounds times the triangles). Poses keep their names and the reference.
pub fn subdivide(set: &PoseSet, rounds: usize) -> Result<PoseSet, PoseSetError> {
    let mut triangles = set.topology().triangles().to_vec();
    let mut poses: Vec<Vec<_>> = set.poses().to_vec();
    for _ in 0..rounds {
        let topo = super::Topology::new(poses[0].len(), triangles);
        let base = poses[0].len() as u32;
        // Vertex base + e is the midpoint of edge e.
        for pose in &mut poses {
            let mids: Vec<_> = topo
                .edges()
                .iter()
                .map(|&[a, b]| nalgebra::center(&pose[a as usize], &pose[b as usize]))
                .collect();
            pose.extend(mids);
        }
        triangles = topo
            .triangles()
            .iter()
            .enumerate()
            .flat_map(|(t, &[a, b, c])| {
                // Edge k lies opposite corner k.
                let [mbc, mca, mab] = topo.triangle_edges(t).map(|e| base + e);
                [[a, mab, mca], [mab, b, mbc], [mca, mbc, c], [mab, mbc, mca]]
            })
            .collect();
    }
    let meshes = poses
        .into_iter()
        .zip(set.names())
        .map(|(positions, name)| NamedMesh {
            name: name.clone(),
            mesh: TriMesh {
                positions,
                triangles: triangles.clone(),
            },
        })
        .collect();
    PoseSet::new(meshes, set.reference())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Character, CharacterKind, CharacterParams, JointPose};

    /// Four times the triangles per round, one connectivity, the same surface area and
    /// the same closed pieces.
    #[test]
    fn quadruples_triangles_and_keeps_the_surface() {
        let c = Character::new(
            CharacterKind::Chain { parts: 3 },
            &CharacterParams::default(),
        );
        let keys = vec![
            JointPose::rest(c.part_count()),
            c.random_pose(3, &Default::default()),
        ];
        let set = c.pose_set(&keys).unwrap();
        let area = |s: &PoseSet, p: usize| -> f64 {
            let x = s.pose(p);
            s.topology()
                .triangles()
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|v| x[v as usize]);
                    crate::geom::triangle_area(&a, &b, &c)
                })
                .sum()
        };
        let fine = subdivide(&set, 2).unwrap();
        let n = set.topology().triangles().len();
        assert_eq!(fine.topology().triangles().len(), 16 * n);
        assert_eq!(fine.pose_count(), 2);
        assert_eq!(fine.topology().piece_count(), set.topology().piece_count());
        assert_eq!(
            fine.topology().boundary_edge_count(),
            4 * set.topology().boundary_edge_count()
        );
        for p in 0..2 {
            let (a0, a1) = (area(&set, p), area(&fine, p));
            assert!((a0 - a1).abs() < 1e-9 * a0, "pose {p}: {a0} vs {a1}");
        }
    }
}
