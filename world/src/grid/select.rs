//! Running k-smallest selections over `(squared distance, index)`, the order that makes the
//! grid's k-nearest results equal a brute-force search, ties included.

/// Strict `(squared distance, index)` order; distances are never NaN.
#[inline(always)]
fn before(a: (f32, u32), b: (f32, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

/// A running k-smallest selection over `(squared distance, index)`.
pub(super) trait Select {
    /// How many nearest are kept.
    fn k(&self) -> usize;
    /// Forgets every candidate.
    fn clear(&mut self);
    /// Offers a candidate; `ok = false` offers nothing (kept as data, not a branch).
    fn offer(&mut self, d2: f32, i: u32, ok: bool);
    /// Squared distance of the k-th best so far; infinite until k are held.
    fn worst_d2(&self) -> f32;
}

/// Candidates packed as `d2 bits << 32 | index`: for d2 >= 0 the integer order is the
/// `(d2, index)` order, so a sorted insert is a chain of branch-free min/max. Nearest-neighbour
/// scans otherwise spend most of their time on mispredicted compares.
pub(super) struct SmallSelect<const K: usize> {
    /// Slots asked for (`<= K`).
    k: usize,
    keys: [u64; K],
}

impl<const K: usize> SmallSelect<K> {
    pub(super) fn new(k: usize) -> Self {
        Self {
            k,
            keys: [u64::MAX; K],
        }
    }

    pub(super) fn write_to(&self, best: &mut KBest) {
        for &key in self.keys[..self.k].iter().take_while(|&&k| k != u64::MAX) {
            best.items
                .push((f32::from_bits((key >> 32) as u32), key as u32));
        }
    }
}

impl<const K: usize> Select for SmallSelect<K> {
    fn k(&self) -> usize {
        self.k
    }

    fn clear(&mut self) {
        self.keys = [u64::MAX; K];
    }

    #[inline(always)]
    fn offer(&mut self, d2: f32, i: u32, ok: bool) {
        let key = ((d2.to_bits() as u64) << 32) | i as u64;
        let mut c = if ok { key } else { u64::MAX };
        // All K slots (a fixed, unrolled chain): they hold the K smallest, of which only the
        // first k are read.
        for slot in &mut self.keys {
            let lo = (*slot).min(c);
            c = (*slot).max(c);
            *slot = lo;
        }
    }

    #[inline(always)]
    fn worst_d2(&self) -> f32 {
        let w = self.keys[self.k - 1];
        if w == u64::MAX {
            f32::INFINITY
        } else {
            f32::from_bits((w >> 32) as u32)
        }
    }
}

impl Select for KBest {
    fn k(&self) -> usize {
        self.cap
    }

    fn clear(&mut self) {
        self.items.clear();
    }

    #[inline(always)]
    fn offer(&mut self, d2: f32, i: u32, ok: bool) {
        if ok {
            KBest::offer(self, d2, i);
        }
    }

    fn worst_d2(&self) -> f32 {
        if self.is_full() {
            self.items[self.cap - 1].0
        } else {
            f32::INFINITY
        }
    }
}

/// The k best `(squared distance, index)` pairs seen so far, kept sorted ascending.
#[derive(Debug, Clone, Default)]
pub struct KBest {
    cap: usize,
    items: Vec<(f32, u32)>,
}

impl KBest {
    /// An empty selection that keeps at most `k` entries.
    pub fn new(k: usize) -> Self {
        Self {
            cap: k,
            items: Vec::with_capacity(k + 1),
        }
    }

    /// Changes the number of entries kept and empties the selection.
    pub fn reset(&mut self, k: usize) {
        self.cap = k;
        self.items.clear();
        self.items.reserve(k + 1);
    }

    /// The most entries kept.
    pub fn capacity(&self) -> usize {
        self.cap
    }

    fn is_full(&self) -> bool {
        self.items.len() == self.cap
    }

    /// Keeps `(d2, i)` if it is among the k smallest so far (ties broken by lower index).
    #[inline(always)]
    pub fn offer(&mut self, d2: f32, i: u32) {
        let n = self.items.len();
        if n == self.cap {
            // Cheap float test first: most candidates are farther than the current k-th.
            let (wd, wi) = self.items[n - 1];
            if d2 > wd || (d2 == wd && i > wi) {
                return;
            }
        } else {
            self.items.push((d2, i));
        }
        // Shift larger entries up one slot and drop the new one in (k is small); shifting
        // rather than swapping avoids store-to-load stalls on the just-written slot.
        let items = &mut self.items[..];
        let mut at = items.len() - 1;
        while at > 0 && before((d2, i), items[at - 1]) {
            items[at] = items[at - 1];
            at -= 1;
        }
        items[at] = (d2, i);
    }

    /// The selection, nearest first: `(squared distance, index)`.
    pub fn as_slice(&self) -> &[(f32, u32)] {
        &self.items
    }
}
