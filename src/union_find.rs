//! Disjoint sets (union–find with path halving) for the connected pieces of a mesh, the
//! merging of clusters and the spanning trees of the part hierarchy. A union makes the
//! smaller root the root, so anything numbered by roots is deterministic.

/// Disjoint sets over `0..n`.
#[derive(Clone, Debug)]
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons.
    pub fn new(n: usize) -> UnionFind {
        assert!(n <= u32::MAX as usize, "union–find over {n} elements");
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }

    /// The root of `x`'s set (the smallest element ever joined into its root).
    pub fn find(&mut self, x: usize) -> usize {
        let p = &mut self.parent;
        let mut x = x as u32;
        while p[x as usize] != x {
            let grand = p[p[x as usize] as usize];
            p[x as usize] = grand;
            x = grand;
        }
        x as usize
    }

    /// Joins the sets of `a` and `b`; false if they were one already.
    pub fn union(&mut self, a: usize, b: usize) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        self.parent[ra.max(rb)] = ra.min(rb) as u32;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_join_and_the_smallest_root_leads() {
        let mut u = UnionFind::new(6);
        assert!(u.union(4, 5));
        assert!(u.union(5, 2));
        assert!(!u.union(4, 2));
        assert!(u.union(1, 0));
        assert_eq!([u.find(4), u.find(5), u.find(2)], [2, 2, 2]);
        assert_eq!([u.find(0), u.find(1), u.find(3)], [0, 0, 3]);
        // A chain joined high to low, in any order, ends at its smallest element.
        let mut c = UnionFind::new(100);
        for k in (1..100).rev() {
            c.union(k, k - 1);
        }
        assert!((0..100).all(|k| c.find(k) == 0));
    }
}
