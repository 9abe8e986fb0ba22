//! The batched channel against the one-by-one definition, and the LSTM math against a plain
//! scalar implementation.

mod common;

use atoc_model::{
    ActorNet, CommPlan, Group, LoneRule, ModelConfig, cpu_device, export_named, tensor2, to_vec,
};
use common::{max_abs_diff, rand_vec, rng, small_cfg};
use rand::Rng;

/// Random groups over `n` rows: mixed sizes 1..=5, members drawn with overlaps.
fn random_groups(rng: &mut rand::rngs::StdRng, n: usize, count: usize) -> Vec<Group> {
    (0..count)
        .map(|_| {
            let size = rng.random_range(1..=5.min(n));
            // Partial Fisher-Yates: `size` distinct rows in random order.
            let mut rows: Vec<usize> = (0..n).collect();
            for k in 0..size {
                let j = rng.random_range(k..n);
                rows.swap(k, j);
            }
            rows.truncate(size);
            Group::from_members(rows)
        })
        .collect()
}

#[test]
fn batched_equals_one_by_one_on_random_overlapping_groups() {
    let device = cpu_device();
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &device);
    let mut r = rng(7);
    let mut max_waves = 0;
    for case in 0..40 {
        let n = r.random_range(2..30);
        let count = r.random_range(1..14);
        let groups = random_groups(&mut r, n, count);
        let h = tensor2(
            &rand_vec(&mut r, n * cfg.thought_dim),
            n,
            cfg.thought_dim,
            &device,
        );
        let plan = CommPlan::groups(&groups, n);
        if let CommPlan::Groups(p) = &plan {
            max_waves = max_waves.max(p.n_waves());
        }
        let batched = actor.integrate(h.clone(), &plan);
        let reference = actor.integrate_one_by_one(h, &groups);
        let d = max_abs_diff(batched, reference);
        assert!(
            d < 1e-5,
            "case {case}: n={n}, groups {groups:?}: max |diff| {d}"
        );
    }
    assert!(
        max_waves >= 3,
        "the cases should exercise several waves, got {max_waves}"
    );
}

#[test]
fn plan_is_reusable_and_rows_outside_groups_follow_the_lone_rule() {
    let device = cpu_device();
    let mut r = rng(3);
    let n = 6;
    for lone in [LoneRule::Channel, LoneRule::Identity] {
        let cfg = ModelConfig {
            lone,
            ..small_cfg()
        };
        let actor = ActorNet::new(&cfg, 1, &device);
        let h = tensor2(
            &rand_vec(&mut r, n * cfg.thought_dim),
            n,
            cfg.thought_dim,
            &device,
        )
        .mul_scalar(3.0);
        let plan = CommPlan::groups(&[Group::from_members(vec![4, 1, 2])], n);
        let first = to_vec(actor.integrate(h.clone(), &plan));
        assert_eq!(first, to_vec(actor.integrate(h.clone(), &plan)), "{lone:?}");
        let d = cfg.thought_dim;
        let hv = to_vec(h.clone());
        for row in [0, 3, 5] {
            let got = &first[row * d..(row + 1) * d];
            let want = match lone {
                // A group of one, the same channel: what a lone agent's thought would be in any group.
                LoneRule::Channel => to_vec(actor.channel.run_single(h.clone().narrow(0, row, 1))),
                LoneRule::Identity => hv[row * d..(row + 1) * d].to_vec(),
            };
            let diff = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(diff < 1e-6, "{lone:?} row {row}: {got:?} vs {want:?}");
        }
        assert_ne!(
            first[d..2 * d],
            hv[d..2 * d],
            "a group member's thought changes"
        );
        // With no groups at all, every row is lone; under `channel` its h̃ is an LSTM output like a
        // grouped row's, in (−1, 1), where h (ReLU, scaled by 3 here) is not.
        let none = to_vec(actor.integrate(h.clone(), &CommPlan::none()));
        let bounded = none.iter().all(|v| v.abs() < 1.0);
        assert_eq!(bounded, lone == LoneRule::Channel, "{lone:?}");
        assert_eq!(
            none[0..d],
            first[0..d],
            "{lone:?}: a lone row is the same with or without others' groups"
        );
    }
}

#[test]
fn stacked_joint_steps_with_global_indices_match_each_step_alone() {
    let device = cpu_device();
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &device);
    let mut r = rng(11);
    let n = 10;
    let steps = 3;
    let mut all_groups = Vec::new();
    let mut expected = Vec::new();
    let h_all = rand_vec(&mut r, steps * n * cfg.thought_dim);
    for s in 0..steps {
        let groups = random_groups(&mut r, n, 4);
        let slice = &h_all[s * n * cfg.thought_dim..(s + 1) * n * cfg.thought_dim];
        let h = tensor2(slice, n, cfg.thought_dim, &device);
        expected.extend(to_vec(actor.integrate(h, &CommPlan::groups(&groups, n))));
        all_groups.extend(
            groups
                .into_iter()
                .map(|g| Group::from_members(g.members.iter().map(|m| m + s * n).collect())),
        );
    }
    let h = tensor2(&h_all, steps * n, cfg.thought_dim, &device);
    let got = to_vec(actor.integrate(h, &CommPlan::groups(&all_groups, steps * n)));
    let d = got
        .iter()
        .zip(&expected)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(d < 1e-5, "max |diff| {d}");
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// One direction of a PyTorch-style LSTM (gates i, f, g, o) over `xs`, in f64.
fn scalar_lstm(xs: &[Vec<f64>], w_ih: &[f32], w_hh: &[f32], b: &[f32], h: usize) -> Vec<Vec<f64>> {
    let d_in = xs[0].len();
    let (mut hs, mut cs) = (vec![0.0; h], vec![0.0; h]);
    let mut out = Vec::new();
    for x in xs {
        let mut z = vec![0.0; 4 * h];
        for (k, zk) in z.iter_mut().enumerate() {
            *zk = b[k] as f64
                + (0..d_in)
                    .map(|i| x[i] * w_ih[i * 4 * h + k] as f64)
                    .sum::<f64>()
                + (0..h)
                    .map(|j| hs[j] * w_hh[j * 4 * h + k] as f64)
                    .sum::<f64>();
        }
        for u in 0..h {
            let (i, f) = (sigmoid(z[u]), sigmoid(z[h + u]));
            let (g, o) = (z[2 * h + u].tanh(), sigmoid(z[3 * h + u]));
            cs[u] = f * cs[u] + i * g;
            hs[u] = o * cs[u].tanh();
        }
        out.push(hs.clone());
    }
    out
}

#[test]
fn channel_is_a_bidirectional_lstm_in_group_order() {
    let device = cpu_device();
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &device);
    let w = export_named(&actor.channel);
    let get = |name: &str| w.iter().find(|t| t.name == name).unwrap().data.clone();
    let (w_ih, w_hh, bias) = (get("w_ih"), get("w_hh"), get("bias"));
    let (d, h) = (cfg.thought_dim, cfg.lstm_hidden);
    let (ih, hh, bb) = (d * 4 * h, h * 4 * h, 4 * h);
    let mut r = rng(5);
    let n = 4;
    let x = rand_vec(&mut r, n * d);
    let xs: Vec<Vec<f64>> = x
        .chunks(d)
        .map(|c| c.iter().map(|&v| v as f64).collect())
        .collect();
    let fwd = scalar_lstm(&xs, &w_ih[..ih], &w_hh[..hh], &bias[..bb], h);
    let rev: Vec<Vec<f64>> = xs.iter().rev().cloned().collect();
    let mut bwd = scalar_lstm(&rev, &w_ih[ih..], &w_hh[hh..], &bias[bb..], h);
    bwd.reverse();
    let got = to_vec(actor.channel.run_single(tensor2(&x, n, d, &device)));
    for p in 0..n {
        let want: Vec<f64> = fwd[p].iter().chain(&bwd[p]).copied().collect();
        for (k, w) in want.iter().enumerate() {
            let g = got[p * 2 * h + k] as f64;
            assert!((g - w).abs() < 1e-5, "position {p} unit {k}: {g} vs {w}");
        }
    }
    // Group order matters: the same thoughts in another order give another result.
    let group = |m: Vec<usize>| CommPlan::groups(&[Group::from_members(m)], n);
    let ht = tensor2(&x, n, d, &device);
    let a = actor.integrate(ht.clone(), &group(vec![0, 1, 2, 3]));
    let b = actor.integrate(ht, &group(vec![3, 2, 1, 0]));
    assert!(max_abs_diff(a, b) > 1e-4);
}

#[test]
fn commnet_is_mean_of_the_other_agents_in_the_segment() {
    let device = cpu_device();
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &device);
    let d = cfg.thought_dim;
    let mut r = rng(9);
    let n = 9;
    let hv = rand_vec(&mut r, n * d);
    let h = tensor2(&hv, n, d, &device);
    // Segments 0..4 and 4..7 (two joint steps); row 7..9 outside, plus a single-row segment.
    let plan = CommPlan::commnet(vec![0..4, 4..7, 8..9]);
    let got = to_vec(actor.integrate(h, &plan));
    let row = |i: usize| &hv[i * d..(i + 1) * d];
    for (seg, rows) in [(0..4, 0..4), (4..7, 4..7)] {
        for i in rows {
            for k in 0..d {
                let others: f32 = seg.clone().filter(|&j| j != i).map(|j| row(j)[k]).sum();
                let want = others / (seg.len() - 1) as f32;
                assert!((got[i * d + k] - want).abs() < 1e-5, "row {i}");
            }
        }
    }
    assert_eq!(
        &got[7 * d..9 * d],
        &hv[7 * d..9 * d],
        "rows without others keep h"
    );
}

#[test]
fn bicnet_runs_each_segment_in_index_order_and_none_leaves_every_row_alone() {
    let device = cpu_device();
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &device);
    let d = cfg.thought_dim;
    let mut r = rng(13);
    let n = 8;
    let h = tensor2(&rand_vec(&mut r, n * d), n, d, &device);
    let got = actor.integrate(h.clone(), &CommPlan::bicnet(vec![0..5, 5..8], n));
    let groups = [
        Group::from_members((0..5).collect()),
        Group::from_members((5..8).collect()),
    ];
    let want = actor.integrate_one_by_one(h.clone(), &groups);
    assert!(max_abs_diff(got, want) < 1e-5);
    assert_eq!(
        max_abs_diff(
            actor.integrate(h.clone(), &CommPlan::none()),
            actor.alone(h.clone())
        ),
        0.0
    );
    let identity = ActorNet::new(
        &ModelConfig {
            lone: LoneRule::Identity,
            ..cfg
        },
        1,
        &device,
    );
    assert_eq!(
        max_abs_diff(identity.integrate(h.clone(), &CommPlan::none()), h),
        0.0
    );
}

#[test]
fn invalid_plans_are_errors_naming_the_problem() {
    let bad = CommPlan::try_groups(&[Group::from_members(vec![0, 5])], 3).unwrap_err();
    assert_eq!(bad.to_string(), "group 0: member 5 out of range 0..3");
    let dup = CommPlan::try_groups(
        &[
            Group::from_members(vec![1]),
            Group::from_members(vec![0, 2, 0]),
        ],
        3,
    );
    assert_eq!(
        dup.unwrap_err().to_string(),
        "group 1: member 0 appears twice"
    );
    assert!(CommPlan::try_commnet(vec![0..4, 3..6]).is_err());
    assert!(CommPlan::try_bicnet(vec![0..4, 4..5], 3).is_err());
}

#[test]
fn plans_can_be_shared_between_threads() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<CommPlan>();
    send_sync::<ActorNet>();
}
