//! Uniform-grid neighbour search over a point set: radius queries and k-nearest queries.
//!
//! The grid is rebuilt in place (counting sort, no allocation once warm) each time its points
//! move. Results are defined by the order `(squared distance, index)`, so they equal a brute
//! force search exactly, ties included.

use nalgebra::Vector2;

mod select;

pub use select::KBest;
use select::{Select, SmallSelect};

type V2 = Vector2<f32>;

/// The first k-nearest pass searches `KNN_REACH * sqrt(k) * spacing` around the query; for
/// uniform points it then holds the k nearest about 95% of the time (Poisson tail).
const KNN_REACH: f32 = 1.4;

/// Average points per cell the cell size aims for (when the caller's minimum allows).
const POINTS_PER_CELL: f32 = 1.0;

/// Points bucketed by cell; point data is copied in cell order for cache-friendly scans.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    x0: f32,
    y0: f32,
    /// Far corner of the grid's extent (covers every point).
    x1: f32,
    y1: f32,
    cell: f32,
    inv_cell: f32,
    /// Mean distance scale between points, `sqrt(area / (pi n))`: the k-th nearest neighbour
    /// of a uniform set lies near `sqrt(k) * spacing`.
    spacing: f32,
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
        self.spacing = ((w * h).max(cell * cell) / (std::f32::consts::PI * n as f32)).sqrt();
        self.x1 = (lo.x + self.nx as f32 * cell).max(hi.x);
        self.y1 = (lo.y + self.ny as f32 * cell).max(hi.y);
        self.fill(pos);
    }

    fn set_empty(&mut self, min_cell: f32) {
        self.x0 = 0.0;
        self.y0 = 0.0;
        self.x1 = 0.0;
        self.y1 = 0.0;
        self.spacing = 0.0;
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

    // `as usize` truncates toward zero and saturates (negatives and NaN to 0), which equals
    // floor-then-clamp here without a libm call.
    #[inline]
    fn col(&self, x: f32) -> usize {
        (((x - self.x0) * self.inv_cell) as usize).min(self.nx - 1)
    }

    #[inline]
    fn row(&self, y: f32) -> usize {
        (((y - self.y0) * self.inv_cell) as usize).min(self.ny - 1)
    }

    fn cell_index(&self, x: f32, y: f32) -> usize {
        self.row(y) * self.nx + self.col(x)
    }

    /// Slack that absorbs rounding in cell assignment, so queries never miss a border point.
    fn slack(&self, q: V2) -> f32 {
        1e-5 * (self.cell + q.x.abs() + q.y.abs() + self.x0.abs() + self.y0.abs())
    }

    /// Calls `f(index, squared distance)` for every point with squared distance `<= r*r` from `q`.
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
            self.scan(
                self.start[base + c0],
                self.start[base + c1 + 1],
                q,
                |i, d2| {
                    if d2 <= r2 {
                        f(i, d2)
                    }
                },
            );
        }
    }

    /// Calls `f(a, b, squared distance)` once for every unordered pair of distinct points with
    /// squared distance `<= r*r`. Needs `r` below the cell size (build with `min_cell > r`), so a
    /// pair lies in one cell or two adjacent ones: each cell is paired with itself, its right
    /// neighbour and the three cells above (a half shell).
    pub fn for_each_pair_within(&self, r: f32, mut f: impl FnMut(u32, u32, f32)) {
        debug_assert!(
            self.is_empty() || r < self.cell,
            "pair radius {r} >= cell {}",
            self.cell
        );
        let r2 = r * r;
        let (nx, ny) = (self.nx, self.ny);
        for y in 0..ny {
            for x in 0..nx {
                let c = y * nx + x;
                let (s0, s1) = (self.start[c] as usize, self.start[c + 1] as usize);
                if s0 == s1 {
                    continue;
                }
                // This cell and its right neighbour are contiguous slots.
                let same_row_end = self.start[if x + 1 < nx { c + 2 } else { c + 1 }] as usize;
                let above = (y + 1 < ny).then(|| {
                    let base = (y + 1) * nx;
                    let (a, b) = (x.saturating_sub(1), (x + 1).min(nx - 1));
                    (
                        self.start[base + a] as usize,
                        self.start[base + b + 1] as usize,
                    )
                });
                for s in s0..s1 {
                    let (sx, sy) = (self.px[s], self.py[s]);
                    let mut pair = |t: usize| {
                        let (dx, dy) = (self.px[t] - sx, self.py[t] - sy);
                        let d2 = dx * dx + dy * dy;
                        if d2 <= r2 {
                            f(self.index[s], self.index[t], d2);
                        }
                    };
                    (s + 1..same_row_end).for_each(&mut pair);
                    if let Some((a, b)) = above {
                        (a..b).for_each(&mut pair);
                    }
                }
            }
        }
    }

    #[inline(always)]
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
        if self.is_empty() || best.capacity() == 0 {
            return;
        }
        // Up to 5 nearest (the paper's settings use 2 to 5, and 10 in pushball) are selected
        // branch-free, with exact sizes so the compiler keeps the k keys in registers.
        match best.capacity() {
            1 => self.knn_small::<1>(q, max_d2, exclude, best),
            2 => self.knn_small::<2>(q, max_d2, exclude, best),
            3 => self.knn_small::<3>(q, max_d2, exclude, best),
            4 => self.knn_small::<4>(q, max_d2, exclude, best),
            5 => self.knn_small::<5>(q, max_d2, exclude, best),
            // Longer chains cost more than the branches they save.
            _ => self.knn_with(q, max_d2, exclude, best),
        }
    }

    fn knn_small<const K: usize>(&self, q: V2, max_d2: f32, exclude: u32, best: &mut KBest) {
        let mut small = SmallSelect::<K>::new(best.capacity());
        self.knn_with(q, max_d2, exclude, &mut small);
        small.write_to(best);
    }

    fn knn_with(&self, q: V2, max_d2: f32, exclude: u32, sel: &mut impl Select) {
        let slack = self.slack(q);
        // First pass: a box expected to hold the k nearest (a few percent of queries miss).
        let r = (KNN_REACH * self.spacing * (sel.k() as f32).sqrt()).min(max_d2.sqrt());
        let s = r + slack;
        let (c0, c1) = (self.col(q.x - s), self.col(q.x + s));
        let (r0, r1) = (self.row(q.y - s), self.row(q.y + s));
        for row in r0..=r1 {
            self.visit_span(row * self.nx, c0, c1, q, &mut |i: u32, d2: f32| {
                sel.offer(d2, i, i != exclude && d2 <= max_d2)
            });
        }
        // Every point outside the box is farther than r.
        let covers_grid = c0 == 0 && r0 == 0 && c1 == self.nx - 1 && r1 == self.ny - 1;
        if covers_grid || max_d2.sqrt() <= r || sel.worst_d2() < r * r {
            return;
        }
        sel.clear();
        self.knn_rings(q, max_d2, exclude, slack, sel);
    }

    /// k-nearest by rings of cells around q's cell, stopping once no unvisited cell can hold a
    /// closer point.
    fn knn_rings(&self, q: V2, max_d2: f32, exclude: u32, slack: f32, sel: &mut impl Select) {
        let (cx, cy) = (self.col(q.x) as isize, self.row(q.y) as isize);
        let mut offer = |i: u32, d2: f32| sel.offer(d2, i, i != exclude && d2 <= max_d2);
        // Rings 0 and 1 at once: three contiguous row spans.
        self.visit_block(cx, cy, 1, q, &mut offer);
        let mut ring = 1isize;
        loop {
            let b2 = self.unvisited_d2(q, cx, cy, ring, slack);
            if b2 == f32::INFINITY || max_d2 < b2 || sel.worst_d2() < b2 {
                return;
            }
            ring += 1;
            self.visit_ring(cx, cy, ring, q, &mut |i: u32, d2: f32| {
                sel.offer(d2, i, i != exclude && d2 <= max_d2)
            });
        }
    }

    /// Visits every cell within Chebyshev distance `ring` of cell `(cx, cy)`, row by row.
    #[inline(always)]
    fn visit_block(&self, cx: isize, cy: isize, ring: isize, q: V2, f: &mut impl FnMut(u32, f32)) {
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let (x_lo, x_hi) = (
            (cx - ring).max(0) as usize,
            (cx + ring).min(nx - 1) as usize,
        );
        for y in (cy - ring).max(0)..=(cy + ring).min(ny - 1) {
            self.visit_span(y as usize * self.nx, x_lo, x_hi, q, f);
        }
    }

    /// Lower bound on the squared distance from `q` to any point in a cell outside the block of
    /// rings `0..=ring` around `(cx, cy)` (infinite when the block covers the grid): the nearest
    /// of the up to four strips of the grid left, right, below and above the block.
    #[inline(always)]
    fn unvisited_d2(&self, q: V2, cx: isize, cy: isize, ring: isize, slack: f32) -> f32 {
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let (x_lo, x_hi) = ((cx - ring).max(0), (cx + ring).min(nx - 1));
        let (y_lo, y_hi) = ((cy - ring).max(0), (cy + ring).min(ny - 1));
        let inside = q.x >= self.x0 && q.x <= self.x1 && q.y >= self.y0 && q.y <= self.y1;
        if inside {
            // The nearest strip is straight across the nearest block side that is not a grid edge.
            let mut b = f32::INFINITY;
            if x_lo > 0 {
                b = b.min(q.x - (self.x0 + x_lo as f32 * self.cell));
            }
            if x_hi < nx - 1 {
                b = b.min(self.x0 + (x_hi + 1) as f32 * self.cell - q.x);
            }
            if y_lo > 0 {
                b = b.min(q.y - (self.y0 + y_lo as f32 * self.cell));
            }
            if y_hi < ny - 1 {
                b = b.min(self.y0 + (y_hi + 1) as f32 * self.cell - q.y);
            }
            let b = (b - slack).max(0.0);
            return b * b;
        }
        let bx0 = self.x0 + x_lo as f32 * self.cell;
        let bx1 = self.x0 + (x_hi + 1) as f32 * self.cell;
        let by0 = self.y0 + y_lo as f32 * self.cell;
        let by1 = self.y0 + (y_hi + 1) as f32 * self.cell;
        let (gx0, gx1, gy0, gy1) = (self.x0, self.x1, self.y0, self.y1);
        let rect = |xa: f32, xb: f32, ya: f32, yb: f32| {
            let dx = ((xa - q.x).max(q.x - xb).max(0.0) - slack).max(0.0);
            let dy = ((ya - q.y).max(q.y - yb).max(0.0) - slack).max(0.0);
            dx * dx + dy * dy
        };
        let mut b2 = f32::INFINITY;
        if x_lo > 0 {
            b2 = b2.min(rect(gx0, bx0, gy0, gy1));
        }
        if x_hi < nx - 1 {
            b2 = b2.min(rect(bx1, gx1, gy0, gy1));
        }
        if y_lo > 0 {
            b2 = b2.min(rect(gx0, gx1, gy0, by0));
        }
        if y_hi < ny - 1 {
            b2 = b2.min(rect(gx0, gx1, by1, gy1));
        }
        b2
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

    #[inline(always)]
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
