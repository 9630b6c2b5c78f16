//! Skeletons of the synthetic characters: capsule parts in a tree, each rotating
//! about its joint centre (where it meets its parent).

use crate::math::{Point, Vector};

/// One part: a capsule from `a` to `b` with `radius`, attached to `parent` at `joint`.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    pub name: String,
    pub parent: Option<usize>,
    /// Joint centre in the rest pose (for the root: its own centre).
    pub joint: Point,
    pub a: Point,
    pub b: Point,
    pub radius: f64,
}

impl Part {
    /// Signed distance from `p` to the capsule surface.
    pub fn distance(&self, p: &Point) -> f64 {
        let ab = self.b - self.a;
        let t = ((p - self.a).dot(&ab) / ab.norm_squared().max(1e-300)).clamp(0.0, 1.0);
        (p - (self.a + ab * t)).norm() - self.radius
    }

    /// Unit direction of the bone.
    pub fn axis(&self) -> Vector {
        let d = self.b - self.a;
        if d.norm() > 0.0 {
            d.normalize()
        } else {
            Vector::x()
        }
    }
}

/// Which synthetic character to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CharacterKind {
    /// A straight chain of `parts` segments along +x; the root is the middle segment.
    Chain { parts: usize },
    /// A body with `arms` arms of two segments each (1 + 2·arms parts).
    Star { arms: usize },
    /// A biped-like tree: pelvis (root), chest, head, two-segment arms, legs with feet
    /// (13 parts).
    Biped,
    /// A chain of `parts` slender segments (length 12.5 × radius, against 4 × for
    /// `Chain`): its joints are a small share of the surface.
    Slender { parts: usize },
}

/// A tree of parts, parents before children, with the smooth-union radius used to
/// blend capsules into one surface.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    pub parts: Vec<Part>,
    /// Smooth-minimum width (model units) joining the capsules at the joints.
    pub blend: f64,
}

fn part(
    name: &str,
    parent: Option<usize>,
    joint: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    radius: f64,
) -> Part {
    Part {
        name: name.to_string(),
        parent,
        joint: Point::from(joint),
        a: Point::from(a),
        b: Point::from(b),
        radius,
    }
}

impl Skeleton {
    pub fn new(kind: CharacterKind) -> Skeleton {
        match kind {
            CharacterKind::Chain { parts } => chain(parts.max(1), 1.0, 0.25),
            CharacterKind::Slender { parts } => chain(parts.max(1), 2.5, 0.2),
            CharacterKind::Star { arms } => star(arms.max(1)),
            CharacterKind::Biped => biped(),
        }
    }

    pub fn children(&self, p: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.parts.len()).filter(move |&c| self.parts[c].parent == Some(p))
    }
}

fn chain(n: usize, length: f64, radius: f64) -> Skeleton {
    // Root in the middle, parents toward it, so a list in parent-first order is
    // root, then outward on both sides.
    let root = n / 2;
    let mut order = vec![root];
    for d in 1..n {
        if root + d < n {
            order.push(root + d);
        }
        if d <= root {
            order.push(root - d);
        }
    }
    let index_of = |seg: usize| order.iter().position(|&s| s == seg).unwrap_or(0);
    let mut parts = Vec::with_capacity(n);
    for &seg in &order {
        let x = seg as f64 * length;
        let (a, b) = ([x, 0.0, 0.0], [x + length, 0.0, 0.0]);
        let (parent, joint) = if seg == root {
            (None, [x + 0.5 * length, 0.0, 0.0])
        } else if seg > root {
            (Some(index_of(seg - 1)), a)
        } else {
            (Some(index_of(seg + 1)), b)
        };
        parts.push(part(&format!("segment{seg}"), parent, joint, a, b, radius));
    }
    Skeleton { parts, blend: 0.08 }
}

fn star(arms: usize) -> Skeleton {
    let mut parts = vec![part(
        "body",
        None,
        [0.0, 0.0, 0.0],
        [0.0, -0.25, 0.0],
        [0.0, 0.25, 0.0],
        0.45,
    )];
    for k in 0..arms {
        let phi = std::f64::consts::TAU * k as f64 / arms as f64;
        // Slightly alternating elevation so the arms are not coplanar.
        let elev: f64 = if k % 2 == 0 { 0.25 } else { -0.2 };
        let d = Vector::new(phi.cos() * elev.cos(), elev.sin(), phi.sin() * elev.cos());
        let at = |s: f64| [d.x * s, d.y * s, d.z * s];
        let upper = parts.len();
        parts.push(part(
            &format!("arm{k}.upper"),
            Some(0),
            at(0.4),
            at(0.4),
            at(1.35),
            0.17,
        ));
        parts.push(part(
            &format!("arm{k}.lower"),
            Some(upper),
            at(1.35),
            at(1.35),
            at(2.25),
            0.14,
        ));
    }
    Skeleton { parts, blend: 0.08 }
}

fn biped() -> Skeleton {
    let mut p = vec![
        part(
            "pelvis",
            None,
            [0.0, 1.1, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 1.2, 0.0],
            0.17,
        ),
        part(
            "chest",
            Some(0),
            [0.0, 1.22, 0.0],
            [0.0, 1.3, 0.0],
            [0.0, 1.55, 0.0],
            0.19,
        ),
        part(
            "head",
            Some(1),
            [0.0, 1.72, 0.0],
            [0.0, 1.82, 0.0],
            [0.0, 1.92, 0.0],
            0.12,
        ),
    ];
    for (side, s) in [("L", 1.0), ("R", -1.0)] {
        let upper = p.len();
        p.push(part(
            &format!("upperarm.{side}"),
            Some(1),
            [0.22 * s, 1.5, 0.0],
            [0.2 * s, 1.5, 0.0],
            [0.54 * s, 1.5, 0.0],
            0.065,
        ));
        p.push(part(
            &format!("forearm.{side}"),
            Some(upper),
            [0.55 * s, 1.5, 0.0],
            [0.57 * s, 1.5, 0.0],
            [0.84 * s, 1.5, 0.0],
            0.055,
        ));
    }
    for (side, s) in [("L", 1.0), ("R", -1.0)] {
        let thigh = p.len();
        p.push(part(
            &format!("thigh.{side}"),
            Some(0),
            [0.13 * s, 0.98, 0.0],
            [0.13 * s, 0.93, 0.0],
            [0.13 * s, 0.56, 0.0],
            0.085,
        ));
        p.push(part(
            &format!("shin.{side}"),
            Some(thigh),
            [0.13 * s, 0.53, 0.0],
            [0.13 * s, 0.5, 0.0],
            [0.13 * s, 0.14, 0.0],
            0.07,
        ));
        p.push(part(
            &format!("foot.{side}"),
            Some(thigh + 1),
            [0.13 * s, 0.08, 0.0],
            [0.13 * s, 0.05, 0.04],
            [0.13 * s, 0.05, 0.2],
            0.05,
        ));
    }
    Skeleton {
        parts: p,
        blend: 0.04,
    }
}
