//! Uniform-grid neighbour search over a point set: radius queries and k-nearest queries.
//!
//! The grid is rebuilt in place (counting sort, no allocation once warm) each time its points
//! move. Results are defined by the order `(squared distance, index)`, so they equal a brute
//! force search exactly, ties included.

use nalgebra::Vector2;

type V2 = Vector2<f32>;

/// Average points per cell the cell size aims for (when the caller's minimum allows).
const POINTS_PER_CELL: f32 = 2.0;

/// Points bucketed by cell; point data is copied in cell order for cache-friendly scans.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    x0: f32,
    y0: f32,
    cell: f32,
    inv_cell: f32,
    nx: usize,
    ny: usize,
    /// `start[c]..start[c+1]` are the slots of cell `c`.
    start: Vec<u32>,
    /// Original index of each slot.
    index: Vec<u32>,
    px: Vec<f32>,
    py: Vec<f32>,
    cell_of: Vec<u32>,
}

impl Grid {
    /// Number of points in the grid.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// True when the grid holds no point.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Rebuilds the grid over `pos`; cells are at least `min_cell` wide (e.g. the contact range,
    /// so a contact query touches at most 3x3 cells). `min_cell` must be > 0.
    pub fn build(&mut self, pos: &[V2], min_cell: f32) {
        let n = pos.len();
        self.index.clear();
        self.px.clear();
        self.py.clear();
        if n == 0 {
            self.set_empty(min_cell);
            return;
        }
        let (lo, hi) = bounds(pos);
        let (w, h) = (hi.x - lo.x, hi.y - lo.y);
        // Cap the cells per axis so that a far outlier cannot blow up the cell count.
        let max_dim = (2.0 * (n as f32).sqrt()).ceil() + 1.0;
        let cell = (w * h * POINTS_PER_CELL / n as f32)
            .sqrt()
            .max(min_cell)
            .max(w / max_dim)
            .max(h / max_dim)
            .max(f32::MIN_POSITIVE);
        self.x0 = lo.x;
        self.y0 = lo.y;
        self.cell = cell;
        self.inv_cell = 1.0 / cell;
        self.nx = ((w * self.inv_cell) as usize + 1).min(max_dim as usize + 1);
        self.ny = ((h * self.inv_cell) as usize + 1).min(max_dim as usize + 1);
        self.fill(pos);
    }

    fn set_empty(&mut self, min_cell: f32) {
        self.x0 = 0.0;
        self.y0 = 0.0;
        self.cell = min_cell.max(f32::MIN_POSITIVE);
        self.inv_cell = 1.0 / self.cell;
        self.nx = 1;
        self.ny = 1;
        self.start.clear();
        self.start.extend_from_slice(&[0, 0]);
    }

    fn fill(&mut self, pos: &[V2]) {
        let cells = self.nx * self.ny;
        self.start.clear();
        self.start.resize(cells + 1, 0);
        self.cell_of.clear();
        for p in pos {
            let c = self.cell_index(p.x, p.y);
            self.cell_of.push(c as u32);
            self.start[c + 1] += 1;
        }
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        let n = pos.len();
        self.index.resize(n, 0);
        self.px.resize(n, 0.0);
        self.py.resize(n, 0.0);
        // `start[c]` is used as the write cursor of cell c and restored afterwards.
        for (i, p) in pos.iter().enumerate() {
            let c = self.cell_of[i] as usize;
            let slot = self.start[c] as usize;
            self.start[c] += 1;
            self.index[slot] = i as u32;
            self.px[slot] = p.x;
            self.py[slot] = p.y;
        }
        for c in (1..=cells).rev() {
            self.start[c] = self.start[c - 1];
        }
        self.start[0] = 0;
    }

    fn col(&self, x: f32) -> usize {
        let c = ((x - self.x0) * self.inv_cell).floor();
        c.clamp(0.0, (self.nx - 1) as f32) as usize
    }

    fn row(&self, y: f32) -> usize {
        let r = ((y - self.y0) * self.inv_cell).floor();
        r.clamp(0.0, (self.ny - 1) as f32) as usize
    }

    fn cell_index(&self, x: f32, y: f32) -> usize {
        self.row(y) * self.nx + self.col(x)
    }

    /// Slack that absorbs rounding in cell assignment, so queries never miss a border point.
    fn slack(&self, q: V2) -> f32 {
        1e-5 * (self.cell + q.x.abs() + q.y.abs() + self.x0.abs() + self.y0.abs())
    }

    /// Calls `f(index, squared distance)` for every point with squared distance `<= r*r` from `q`
    /// (and possibly a few slightly farther: callers test their own exact condition).
    #[inline]
    pub fn for_each_within(&self, q: V2, r: f32, mut f: impl FnMut(u32, f32)) {
        if self.is_empty() {
            return;
        }
        let s = r + self.slack(q);
        let (c0, c1) = (self.col(q.x - s), self.col(q.x + s));
        let (r0, r1) = (self.row(q.y - s), self.row(q.y + s));
        let r2 = r * r;
        for row in r0..=r1 {
            let base = row * self.nx;
            self.scan(self.start[base + c0], self.start[base + c1 + 1], q, |i, d2| {
                if d2 <= r2 {
                    f(i, d2)
                }
            });
        }
    }

    #[inline]
    fn scan(&self, from: u32, to: u32, q: V2, mut f: impl FnMut(u32, f32)) {
        for s in from as usize..to as usize {
            let dx = self.px[s] - q.x;
            let dy = self.py[s] - q.y;
            f(self.index[s], dx * dx + dy * dy);
        }
    }

    /// The `best.capacity()` nearest points to `q` with squared distance `<= max_d2`, other than
    /// `exclude` (pass `u32::MAX` to exclude none), into `best`, nearest first.
    pub fn knn(&self, q: V2, max_d2: f32, exclude: u32, best: &mut KBest) {
        best.clear();
        if self.is_empty() || best.cap == 0 {
            return;
        }
        let (cx, cy) = (self.col(q.x) as isize, self.row(q.y) as isize);
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let slack = self.slack(q);
        let mut ring = 0isize;
        loop {
            self.visit_ring(cx, cy, ring, q, &mut |i: u32, d2: f32| {
                if i != exclude && d2 <= max_d2 {
                    best.offer(d2, i);
                }
            });
            let (x_lo, x_hi) = (cx - ring, cx + ring);
            let (y_lo, y_hi) = (cy - ring, cy + ring);
            // Lower bound on the distance of any point in a cell not yet visited.
            let mut bound = f32::INFINITY;
            if x_lo > 0 {
                bound = bound.min(q.x - (self.x0 + x_lo as f32 * self.cell));
            }
            if x_hi < nx - 1 {
                bound = bound.min(self.x0 + (x_hi + 1) as f32 * self.cell - q.x);
            }
            if y_lo > 0 {
                bound = bound.min(q.y - (self.y0 + y_lo as f32 * self.cell));
            }
            if y_hi < ny - 1 {
                bound = bound.min(self.y0 + (y_hi + 1) as f32 * self.cell - q.y);
            }
            if bound == f32::INFINITY {
                return;
            }
            let b = (bound - slack).max(0.0);
            let b2 = b * b;
            if max_d2 < b2 || (best.is_full() && best.worst_d2() < b2) {
                return;
            }
            ring += 1;
        }
    }

    /// Visits the cells at Chebyshev distance exactly `ring` from cell `(cx, cy)`.
    fn visit_ring(&self, cx: isize, cy: isize, ring: isize, q: V2, f: &mut impl FnMut(u32, f32)) {
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let x_lo = (cx - ring).max(0);
        let x_hi = (cx + ring).min(nx - 1);
        for y in (cy - ring).max(0)..=(cy + ring).min(ny - 1) {
            let base = (y * nx) as usize;
            if y == cy - ring || y == cy + ring {
                self.visit_span(base, x_lo as usize, x_hi as usize, q, f);
            } else {
                if cx - ring >= 0 {
                    self.visit_span(base, (cx - ring) as usize, (cx - ring) as usize, q, f);
                }
                if ring > 0 && cx + ring < nx {
                    self.visit_span(base, (cx + ring) as usize, (cx + ring) as usize, q, f);
                }
            }
        }
    }

    #[inline]
    fn visit_span(&self, base: usize, c0: usize, c1: usize, q: V2, f: &mut impl FnMut(u32, f32)) {
        self.scan(self.start[base + c0], self.start[base + c1 + 1], q, f);
    }
}

fn bounds(pos: &[V2]) -> (V2, V2) {
    let mut lo = pos[0];
    let mut hi = pos[0];
    for p in &pos[1..] {
        lo.x = lo.x.min(p.x);
        lo.y = lo.y.min(p.y);
        hi.x = hi.x.max(p.x);
        hi.y = hi.y.max(p.y);
    }
    (lo, hi)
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

    fn clear(&mut self) {
        self.items.clear();
    }

    fn is_full(&self) -> bool {
        self.items.len() == self.cap
    }

    fn worst_d2(&self) -> f32 {
        self.items.last().map_or(f32::INFINITY, |e| e.0)
    }

    /// Keeps `(d2, i)` if it is among the k smallest so far (ties broken by lower index).
    #[inline]
    pub fn offer(&mut self, d2: f32, i: u32) {
        if self.is_full() {
            let w = self.items[self.cap - 1];
            if (d2, i) >= w {
                return;
            }
            self.items.pop();
        }
        let mut at = self.items.len();
        while at > 0 && (d2, i) < self.items[at - 1] {
            at -= 1;
        }
        self.items.insert(at, (d2, i));
    }

    /// The selection, nearest first: `(squared distance, index)`.
    pub fn as_slice(&self) -> &[(f32, u32)] {
        &self.items
    }
}
