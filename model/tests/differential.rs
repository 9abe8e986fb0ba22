//! ATOC's group plan against the plans it must agree with, in actions and in the gradient of
//! every actor weight: one group of every row in index order is BiCNet's sequence, disjoint
//! groups are BiCNet's separate segments, overlapping groups are the one-by-one definition.
//! If the communicating path of ATOC held a defect of its own (waves, the bank, the mapping of
//! outputs back to rows), one of these would differ.

mod common;

use atoc_model::{ActorNet, CommPlan, Critic, Group, cpu_device, tensor2, to_vec};
use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::{Gradients, Tensor};
use common::{rand_vec, rng, small_cfg};

/// Every actor weight's gradient, flattened in visiting order.
struct Collect<'a> {
    grads: &'a Gradients,
    out: Vec<f32>,
}

impl ModuleVisitor for Collect<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let g = param
            .val()
            .grad(self.grads)
            .expect("every actor weight has a gradient");
        self.out.extend(to_vec(g));
    }
}

fn actor_grads(actor: &ActorNet, grads: &Gradients) -> Vec<f32> {
    let mut c = Collect { grads, out: vec![] };
    actor.visit(&mut c);
    c.out
}

/// Actions of `n` rows under `plan` and the gradient of the critic's mean Q over them (the
/// actor step's loss) with respect to every actor weight.
fn actions_and_grads(
    actor: &ActorNet,
    critic: &Critic,
    obs: &[f32],
    n: usize,
    plan: &CommPlan,
) -> (Vec<f32>, Vec<f32>) {
    let dev = cpu_device().autodiff();
    let o = tensor2(obs, n, small_cfg().obs_dim, &dev);
    let a = actor.act(o.clone(), plan);
    let actions = to_vec(a.clone().inner());
    let grads = critic.q(o, a).mean().neg().backward();
    (actions, actor_grads(actor, &grads))
}

fn nets() -> (ActorNet, Critic) {
    let dev = cpu_device().autodiff();
    let cfg = small_cfg();
    (ActorNet::new(&cfg, 11, &dev), Critic::new(&cfg, 12, &dev))
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn one_group_of_every_row_in_index_order_is_bicnet_exactly() {
    let (actor, critic) = nets();
    let n = 7;
    let obs = rand_vec(&mut rng(31), n * small_cfg().obs_dim);
    let atoc = CommPlan::groups(&[Group::from_members((0..n).collect())], n);
    let bicnet = CommPlan::bicnet(std::iter::once(0..n).collect(), n);
    let (a1, g1) = actions_and_grads(&actor, &critic, &obs, n, &atoc);
    let (a2, g2) = actions_and_grads(&actor, &critic, &obs, n, &bicnet);
    assert_eq!(a1, a2, "actions");
    assert_eq!(g1, g2, "gradients of every actor weight");
}

#[test]
fn disjoint_groups_are_bicnet_segments_exactly() {
    let (actor, critic) = nets();
    let n = 9;
    let obs = rand_vec(&mut rng(32), n * small_cfg().obs_dim);
    let groups = [
        Group::from_members(vec![0, 1, 2, 3]),
        Group::from_members(vec![4, 5]),
        Group::from_members(vec![6, 7, 8]),
    ];
    let atoc = CommPlan::groups(&groups, n);
    let bicnet = CommPlan::bicnet(vec![0..4, 4..6, 6..9], n);
    let (a1, g1) = actions_and_grads(&actor, &critic, &obs, n, &atoc);
    let (a2, g2) = actions_and_grads(&actor, &critic, &obs, n, &bicnet);
    assert_eq!(a1, a2, "actions");
    assert!(
        max_diff(&g1, &g2) < 1e-6,
        "gradients {}",
        max_diff(&g1, &g2)
    );
}

#[test]
fn overlapping_groups_equal_the_one_by_one_definition_in_gradients_too() {
    let (actor, critic) = nets();
    let n = 10;
    let cfg = small_cfg();
    let obs = rand_vec(&mut rng(33), n * cfg.obs_dim);
    // Every row an initiator with its two nearest on a ring: each row in three groups, as
    // always-on ATOC forms them.
    let groups: Vec<Group> = (0..n)
        .map(|i| Group::from_members(vec![i, (i + 1) % n, (i + n - 1) % n]))
        .collect();
    let plan = CommPlan::groups(&groups, n);
    let (a1, g1) = actions_and_grads(&actor, &critic, &obs, n, &plan);
    // The definition: one group at a time, in order, on the same autodiff graph.
    let dev = cpu_device().autodiff();
    let o = tensor2(&obs, n, cfg.obs_dim, &dev);
    let h = actor.thoughts(o.clone());
    let a = actor.policy(h.clone(), actor.integrate_one_by_one(h, &groups));
    let a2 = to_vec(a.clone().inner());
    let g2 = actor_grads(&actor, &critic.q(o, a).mean().neg().backward());
    assert!(max_diff(&a1, &a2) < 1e-6, "actions {}", max_diff(&a1, &a2));
    let scale = g2.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    assert!(
        max_diff(&g1, &g2) < 1e-5 * scale.max(1.0),
        "gradients {} (largest {scale})",
        max_diff(&g1, &g2)
    );
}
