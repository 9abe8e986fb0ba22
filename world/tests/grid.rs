//! The uniform grid returns exactly what a brute-force search returns.

use atoc_world::Vector2;
use atoc_world::grid::{Grid, KBest};
use proptest::prelude::*;

type V2 = Vector2<f32>;

fn d2(a: V2, b: V2) -> f32 {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    dx * dx + dy * dy
}

fn brute_knn(pts: &[V2], q: V2, k: usize, max_d2: f32, exclude: u32) -> Vec<(f32, u32)> {
    let mut all: Vec<(f32, u32)> = pts
        .iter()
        .enumerate()
        .map(|(i, &p)| (d2(q, p), i as u32))
        .filter(|&(d, i)| i != exclude && d <= max_d2)
        .collect();
    all.sort_by(|a, b| a.partial_cmp(b).unwrap());
    all.truncate(k);
    all
}

/// Points: uniform, clustered, with far outliers and duplicates, depending on `shape`.
fn points(n: usize, shape: u8, seed: u64) -> Vec<V2> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut pts: Vec<V2> = (0..n)
        .map(|_| match shape % 3 {
            0 => V2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)),
            1 => {
                let c = if rng.random_bool(0.5) { 0.8 } else { -0.5 };
                V2::new(
                    c + rng.random_range(-0.05..0.05),
                    c + rng.random_range(-0.05..0.05),
                )
            }
            _ => V2::new(rng.random_range(-3.0..3.0), rng.random_range(-0.2..0.2)),
        })
        .collect();
    if shape % 2 == 1 && n > 2 {
        pts[0] = V2::new(40.0, -25.0);
        pts[n - 1] = pts[1];
    }
    pts
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn knn_and_radius_queries_equal_brute_force(
        n in prop_oneof![0usize..20, 20usize..200, 900usize..=1000],
        shape in 0u8..6,
        seed in any::<u64>(),
        k in 0usize..12,
        min_cell in prop_oneof![Just(1e-3f32), Just(0.12f32), Just(0.5f32)],
        radius in 0.0f32..0.6,
    ) {
        let pts = points(n, shape, seed);
        let mut grid = Grid::default();
        grid.build(&pts, min_cell);
        prop_assert_eq!(grid.len(), n);
        let mut best = KBest::new(k);
        let queries: Vec<V2> = pts.iter().take(60).copied()
            .chain([V2::new(0.0, 0.0), V2::new(-7.0, 3.0), V2::new(100.0, 100.0)])
            .collect();
        for (qi, &q) in queries.iter().enumerate() {
            let exclude = if qi < n.min(60) { qi as u32 } else { u32::MAX };
            for max_d2 in [f32::INFINITY, radius * radius] {
                grid.knn(q, max_d2, exclude, &mut best);
                let want = brute_knn(&pts, q, k, max_d2, exclude);
                prop_assert_eq!(best.as_slice(), &want[..], "q {:?} k {} max_d2 {}", q, k, max_d2);
            }
            let mut got = Vec::new();
            grid.for_each_within(q, radius, |i, d| got.push((i, d)));
            got.sort_by_key(|e| e.0);
            let want: Vec<(u32, f32)> = pts.iter().enumerate()
                .map(|(i, &p)| (i as u32, d2(q, p)))
                .filter(|&(_, d)| d <= radius * radius)
                .collect();
            prop_assert_eq!(got, want);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn pair_search_equals_brute_force(
        n in prop_oneof![0usize..20, 20usize..300, 900usize..=1000],
        shape in 0u8..6,
        seed in any::<u64>(),
        r in 0.001f32..0.3,
    ) {
        let pts = points(n, shape, seed);
        let mut grid = Grid::default();
        grid.build(&pts, r * 1.001);
        let mut got = Vec::new();
        grid.for_each_pair_within(r, |a, b, d| got.push((a.min(b), a.max(b), d)));
        got.sort_by_key(|e| (e.0, e.1));
        let mut want = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                let d = d2(pts[a], pts[b]);
                if d <= r * r {
                    want.push((a as u32, b as u32, d));
                }
            }
        }
        prop_assert_eq!(got, want);
    }
}

#[test]
fn rebuilding_reuses_the_grid_for_moved_points() {
    let mut grid = Grid::default();
    let mut best = KBest::new(3);
    for seed in 0..20 {
        let pts = points(300 + seed as usize, seed as u8, seed);
        grid.build(&pts, 0.12);
        for (i, &q) in pts.iter().enumerate().step_by(7) {
            grid.knn(q, f32::INFINITY, i as u32, &mut best);
            assert_eq!(
                best.as_slice(),
                &brute_knn(&pts, q, 3, f32::INFINITY, i as u32)[..]
            );
        }
    }
}
