//! An indexed binary min-heap with decrease-key over ids `0..capacity`: the open list of the
//! grid and hybrid A* searches. It holds each id at most once, so it never outgrows the
//! capacity given at construction (a heap with lazy deletion could).

/// Marks an id as "not in the heap".
const NOT_OPEN: u32 = u32::MAX;

/// A heap entry: an id with its key `f` and cost so far `g` (for tie-breaking).
#[derive(Clone, Copy, Debug)]
struct Entry {
    f: f64,
    g: f64,
    id: u32,
}

impl Entry {
    /// Whether self comes before other: lower f, then higher g (nearer the goal).
    fn before(&self, other: &Entry) -> bool {
        self.f < other.f || (self.f == other.f && self.g > other.g)
    }
}

/// Min-heap of ids keyed by `f` (ties: higher `g` first), with decrease-key.
#[derive(Clone, Debug)]
pub(crate) struct IndexedHeap {
    heap: Vec<Entry>,
    /// Position of each id in `heap`, or NOT_OPEN.
    slot: Vec<u32>,
}

impl IndexedHeap {
    /// An empty heap for ids `0..capacity` (`capacity` < 2³²).
    pub(crate) fn new(capacity: usize) -> Self {
        IndexedHeap {
            heap: Vec::with_capacity(capacity),
            slot: vec![NOT_OPEN; capacity],
        }
    }

    /// Empties the heap in time proportional to its length.
    pub(crate) fn clear(&mut self) {
        for e in &self.heap {
            self.slot[e.id as usize] = NOT_OPEN;
        }
        self.heap.clear();
    }

    /// Inserts `id` with key `f` and cost `g`, or replaces its entry (the caller only ever
    /// lowers `f`).
    pub(crate) fn push(&mut self, id: usize, f: f64, g: f64) {
        let entry = Entry {
            f,
            g,
            id: id as u32,
        };
        if self.slot[id] == NOT_OPEN {
            self.slot[id] = self.heap.len() as u32;
            self.heap.push(entry);
        } else {
            self.heap[self.slot[id] as usize] = entry;
        }
        self.sift_up(self.slot[id] as usize);
    }

    /// Removes and returns the id with the lowest key.
    pub(crate) fn pop(&mut self) -> Option<usize> {
        let top = self.heap.first()?.id as usize;
        let last = self.heap.len() - 1;
        self.swap(0, last);
        self.heap.pop();
        self.slot[top] = NOT_OPEN;
        self.sift_down(0);
        Some(top)
    }

    fn swap(&mut self, a: usize, b: usize) {
        self.heap.swap(a, b);
        self.slot[self.heap[a].id as usize] = a as u32;
        self.slot[self.heap[b].id as usize] = b as u32;
    }

    fn sift_up(&mut self, mut at: usize) {
        while at > 0 {
            let parent = (at - 1) / 2;
            if !self.heap[at].before(&self.heap[parent]) {
                break;
            }
            self.swap(at, parent);
            at = parent;
        }
    }

    fn sift_down(&mut self, mut at: usize) {
        loop {
            let (left, right) = (2 * at + 1, 2 * at + 2);
            let mut first = at;
            for child in [left, right] {
                if child < self.heap.len() && self.heap[child].before(&self.heap[first]) {
                    first = child;
                }
            }
            if first == at {
                break;
            }
            self.swap(at, first);
            at = first;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::Rng;

    #[test]
    fn pops_in_key_order_with_decrease_key() {
        let mut heap = IndexedHeap::new(50);
        let mut rng = Rng(3);
        let mut f: Vec<f64> = (0..50).map(|_| rng.uniform(0.0, 10.0)).collect();
        for (i, &key) in f.iter().enumerate() {
            heap.push(i, key, 0.0);
        }
        for i in (0..50).step_by(5) {
            f[i] -= 5.0;
            heap.push(i, f[i], 0.0);
        }
        let mut popped = Vec::new();
        while let Some(i) = heap.pop() {
            popped.push(i);
        }
        let mut sorted: Vec<usize> = (0..50).collect();
        sorted.sort_by(|&a, &b| f[a].total_cmp(&f[b]));
        assert_eq!(popped, sorted);
    }

    #[test]
    fn clear_forgets_every_entry() {
        let mut heap = IndexedHeap::new(10);
        for i in 0..10 {
            heap.push(i, i as f64, 0.0);
        }
        heap.pop();
        heap.clear();
        assert_eq!(heap.pop(), None);
        heap.push(3, 1.0, 0.0);
        assert_eq!((heap.pop(), heap.pop()), (Some(3), None));
    }
}
