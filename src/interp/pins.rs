//! Positional constraints (DESIGN "Positional constraints"): one pinned vertex per
//! connected piece, moved with the piece's root component plus its residual from that
//! rigid motion, so a frame is placed in space as the poses are.

use crate::geom::RigidTransform;
use crate::math::{Point, Vector};
use crate::mesh::Topology;
use crate::mms::PoseConfiguration;

/// The vertex each root component would pin: the one nearest its joint centre (a
/// root's centroid). The Poisson system keeps one per connected piece.
pub(super) fn preferred(
    topo: &Topology,
    config: &PoseConfiguration,
    reference: &[Point],
    joints: &[Point],
) -> Vec<u32> {
    let labels = &config.labels;
    config
        .roots
        .iter()
        .filter_map(|&r| {
            let r = r as usize;
            let distance = |v: u32| (reference[v as usize] - joints[r]).norm();
            topo.triangles()
                .iter()
                .enumerate()
                .filter(|(t, _)| labels[*t] as usize == r)
                .flat_map(|(_, c)| c.iter().copied())
                .min_by(|&a, &b| distance(a).total_cmp(&distance(b)))
        })
        .collect()
}

/// The root component of each pin's piece: the root above the component of a triangle
/// the pin belongs to.
pub(super) fn roots(
    pins: &[u32],
    topo: &Topology,
    labels: &[u32],
    parents: &[Option<u32>],
) -> Vec<usize> {
    let mut tri_of_vertex = vec![u32::MAX; topo.vertex_count()];
    for (t, c) in topo.triangles().iter().enumerate() {
        for &v in c {
            if tri_of_vertex[v as usize] == u32::MAX {
                tri_of_vertex[v as usize] = t as u32;
            }
        }
    }
    pins.iter()
        .map(|&v| {
            let mut c = labels[tri_of_vertex[v as usize] as usize] as usize;
            while let Some(p) = parents[c] {
                c = p as usize;
            }
            c
        })
        .collect()
}

/// residual[pose][pin]: where the pin is in the pose, less where its root's rigid
/// motion takes it from the reference.
pub(super) fn residuals(
    pins: &[u32],
    pin_root: &[usize],
    global: &[Vec<RigidTransform>],
    poses: &[Vec<Point>],
    reference: &[Point],
) -> Vec<Vec<Vector>> {
    global
        .iter()
        .zip(poses)
        .map(|(g, pose)| {
            pins.iter()
                .zip(pin_root)
                .map(|(&v, &r)| pose[v as usize] - g[r].apply(&reference[v as usize]))
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Rotation;

    #[test]
    fn a_pin_belongs_to_its_root_and_moves_with_it() {
        // Two triangles, one per component; component 1 is a child of 0.
        let topo = Topology::new(4, vec![[0, 1, 2], [1, 3, 2]]);
        let labels = [0, 1];
        let parents = [None, Some(0)];
        assert_eq!(roots(&[3, 0], &topo, &labels, &parents), vec![0, 0]);
        let reference = vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(1.0, 0.0, 0.0),
            Point::new(0.0, 1.0, 0.0),
            Point::new(1.0, 1.0, 0.0),
        ];
        let motion = RigidTransform {
            rotation: Rotation::from_axis_angle(&Vector::z_axis(), 0.7),
            translation: Vector::new(3.0, -1.0, 2.0),
        };
        let moved: Vec<Point> = reference.iter().map(|p| motion.apply(p)).collect();
        let mut nudged = moved.clone();
        nudged[0] += Vector::new(0.0, 0.0, 0.25);
        let global = vec![vec![motion, motion]; 2];
        let r = residuals(&[0], &[0], &global, &[moved, nudged], &reference);
        assert!(r[0][0].norm() < 1e-12, "a rigid pose has no residual");
        assert!((r[1][0] - Vector::new(0.0, 0.0, 0.25)).norm() < 1e-12);
    }
}
