//! The QEM's priority queue: a 4-ary min-heap. With a collapse per pop and several
//! pushes per collapse, the queue of a large mesh holds millions of candidates; a
//! node's four children sit in one cache line's reach, so a pop touches half the
//! levels of a binary heap (`std::collections::BinaryHeap` was the simplification's
//! largest single cost, 7 % of a 200 K-triangle extraction by perf).

/// A min-heap of `T` by its `Ord` (the least first).
pub(crate) struct MinQueue<T> {
    items: Vec<T>,
}

const ARITY: usize = 4;

impl<T: Ord> MinQueue<T> {
    pub fn from_vec(mut items: Vec<T>) -> MinQueue<T> {
        let n = items.len();
        if n > 1 {
            for i in (0..=(n - 2) / ARITY).rev() {
                sift_down(&mut items, i);
            }
        }
        MinQueue { items }
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The least item.
    pub fn peek(&self) -> Option<&T> {
        self.items.first()
    }

    pub fn push(&mut self, item: T) {
        self.items.push(item);
        let mut i = self.items.len() - 1;
        while i > 0 {
            let parent = (i - 1) / ARITY;
            if self.items[i] >= self.items[parent] {
                break;
            }
            self.items.swap(i, parent);
            i = parent;
        }
    }

    pub fn pop(&mut self) -> Option<T> {
        let n = self.items.len();
        if n == 0 {
            return None;
        }
        self.items.swap(0, n - 1);
        let top = self.items.pop();
        sift_down(&mut self.items, 0);
        top
    }
}

fn sift_down<T: Ord>(items: &mut [T], mut i: usize) {
    let n = items.len();
    loop {
        let first = ARITY * i + 1;
        if first >= n {
            return;
        }
        let last = (first + ARITY).min(n);
        let mut least = first;
        for c in first + 1..last {
            if items[c] < items[least] {
                least = c;
            }
        }
        if items[least] >= items[i] {
            return;
        }
        items.swap(i, least);
        i = least;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_order_like_a_sorted_list() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut values: Vec<u64> = (0..1000)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x % 97
            })
            .collect();
        let mut q = MinQueue::from_vec(values[..600].to_vec());
        for &v in &values[600..] {
            q.push(v);
        }
        let mut out = Vec::new();
        while let Some(v) = q.pop() {
            out.push(v);
        }
        values.sort_unstable();
        assert_eq!(out, values);
        assert!(q.is_empty());
    }
}
