//! The relative channel (`ChannelInput::Relative`): the batched plan gives the one-by-one
//! reference semantics (values and gradients), depends on positions only through members'
//! offsets to the receiver, and lets an agent learn a value composed of its partner's private
//! observation and the partner's place relative to it.

mod common;

use atoc_model::{
    ActorNet, ChannelInput, CommPlan, Group, ModelConfig, cpu_device, tensor2, to_vec,
};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor};
use common::{max_abs_diff, rand_vec, rng, small_cfg};
use rand::Rng;
use rand::rngs::StdRng;

fn relative_cfg() -> ModelConfig {
    ModelConfig {
        channel_input: ChannelInput::Relative,
        ..small_cfg()
    }
}

const N: usize = 7;

/// Overlapping groups in a non-sorted order, with row 6 in none.
fn groups() -> Vec<Group> {
    [vec![2, 0, 1], vec![1, 3], vec![4, 3, 0, 5], vec![5, 2]]
        .into_iter()
        .map(Group::from_members)
        .collect()
}

fn positions(obs: &[f32], d: usize) -> Vec<[f32; 2]> {
    (0..obs.len() / d)
        .map(|r| [obs[r * d + 2], obs[r * d + 3]])
        .collect()
}

#[test]
fn batched_relative_plan_equals_one_group_and_one_receiver_at_a_time() {
    let dev = cpu_device().autodiff();
    let cfg = relative_cfg();
    let actor = ActorNet::new(&cfg, 3, &dev);
    let obs = rand_vec(&mut rng(1), N * cfg.obs_dim);
    let o = tensor2(&obs, N, cfg.obs_dim, &dev);
    let weights = tensor2(
        &rand_vec(&mut rng(2), N * cfg.thought_dim),
        N,
        cfg.thought_dim,
        &dev,
    );
    let plan = CommPlan::groups(&groups(), N);

    let pos = positions(&obs, cfg.obs_dim);
    // Each path on its own forward pass: a backward pass consumes its graph.
    let batched = || actor.integrate_from(&o, actor.thoughts(o.clone()), &plan);
    let reference =
        || actor.integrate_relative_one_by_one(actor.thoughts(o.clone()), &pos, &groups());
    let diff = max_abs_diff(batched(), reference());
    assert!(diff < 1e-5, "h̃ differs by {diff}");

    let grad_of = |h_tilde: Tensor<2>| {
        let grads = (h_tilde * weights.clone()).sum().backward();
        let g = |p: Option<Tensor<3>>| to_vec(p.expect("w_ih gradient"));
        (
            g(actor.channel.w_ih.grad(&grads)),
            to_vec(
                actor
                    .encoder
                    .l1
                    .weight
                    .grad(&grads)
                    .expect("encoder gradient"),
            ),
        )
    };
    let (b_ih, b_enc) = grad_of(batched());
    let (r_ih, r_enc) = grad_of(reference());
    let worst = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    };
    assert!(
        b_ih.iter().any(|&x| x != 0.0),
        "the channel got no gradient"
    );
    assert!(
        worst(&b_ih, &r_ih) < 1e-5,
        "w_ih gradients differ by {}",
        worst(&b_ih, &r_ih)
    );
    assert!(
        worst(&b_enc, &r_enc) < 1e-5,
        "encoder gradients differ by {}",
        worst(&b_enc, &r_enc)
    );
}

#[test]
fn only_offsets_to_the_receiver_matter() {
    let dev = cpu_device();
    let cfg = relative_cfg();
    let actor = ActorNet::new(&cfg, 4, &dev);
    let obs = rand_vec(&mut rng(5), N * cfg.obs_dim);
    let h = tensor2(
        &rand_vec(&mut rng(6), N * cfg.thought_dim),
        N,
        cfg.thought_dim,
        &dev,
    );
    let plan = CommPlan::groups(&groups(), N);
    let with =
        |obs: &[f32]| actor.integrate_from(&tensor2(obs, N, cfg.obs_dim, &dev), h.clone(), &plan);
    let base = with(&obs);

    // Every agent moved by the same vector: no offset changes.
    let mut shifted = obs.clone();
    for r in 0..N {
        shifted[r * cfg.obs_dim + 2] += 0.7;
        shifted[r * cfg.obs_dim + 3] -= 0.4;
    }
    assert!(max_abs_diff(base.clone(), with(&shifted)) < 1e-5);

    // Agent 3 moved alone: its groups' members (0, 1, 4, 5 and 2 through 5) hear it differently,
    // agent 6 (in no group) does not.
    let mut moved = obs.clone();
    moved[3 * cfg.obs_dim + 2] += 0.5;
    let (a, b) = (to_vec(base), to_vec(with(&moved)));
    let row_diff = |r: usize| {
        let d = cfg.thought_dim;
        (0..d)
            .map(|c| (a[r * d + c] - b[r * d + c]).abs())
            .fold(0.0, f32::max)
    };
    assert!(
        row_diff(4) > 1e-4 && row_diff(1) > 1e-4,
        "receivers of agent 3 did not change"
    );
    assert_eq!(row_diff(6), 0.0, "an agent in no group changed");

    // The paper's input does not read positions at all.
    let paper = ActorNet::new(&small_cfg(), 4, &dev);
    let o = tensor2(&obs, N, cfg.obs_dim, &dev);
    let m = tensor2(&moved, N, cfg.obs_dim, &dev);
    let diff = max_abs_diff(
        paper.integrate_from(&o, h.clone(), &plan),
        paper.integrate_from(&m, h, &plan),
    );
    assert_eq!(diff, 0.0);
}

/// Pairs per batch, Adam steps, learning rate, the range of the private value and of positions.
const PAIRS: usize = 64;
const STEPS: usize = 500;
const LR: f64 = 3e-3;
const VALUE: f32 = 0.35;
const PLACE: f32 = 0.25;

/// Agent 0 of each pair sees only its position; agent 1 its position and a private value `v`
/// (column 4). Agent 0's target: `v + (x_1 - x_0)`, the partner's value moved into agent 0's
/// frame (a landmark offset the partner sees, as agent 0 needs it).
fn batch(r: &mut StdRng, d: usize) -> (Vec<f32>, Vec<f32>) {
    let mut obs = vec![0.0; 2 * PAIRS * d];
    let mut target = Vec::with_capacity(PAIRS);
    for k in 0..PAIRS {
        let (x0, x1) = (r.random_range(-PLACE..PLACE), r.random_range(-PLACE..PLACE));
        let (y0, y1) = (r.random_range(-PLACE..PLACE), r.random_range(-PLACE..PLACE));
        let v = r.random_range(-VALUE..VALUE);
        let (a, b) = (2 * k * d, (2 * k + 1) * d);
        obs[a + 2..a + 4].copy_from_slice(&[x0, y0]);
        obs[b + 2..b + 5].copy_from_slice(&[x1, y1, v]);
        target.push(v + x1 - x0);
    }
    (obs, target)
}

fn loss(
    actor: &ActorNet,
    (obs, t): &(Vec<f32>, Vec<f32>),
    plan: &CommPlan,
    dev: &Device,
) -> Tensor<1> {
    let d = relative_cfg().obs_dim;
    let a = actor.act(tensor2(obs, 2 * PAIRS, d, dev), plan);
    let first = a.reshape([PAIRS, 4]).narrow(1, 0, 1);
    (first - tensor2(t, PAIRS, 1, dev)).powf_scalar(2.0).mean()
}

fn trained_error(plan: &CommPlan) -> f32 {
    let cfg = relative_cfg();
    let dev = cpu_device().autodiff();
    // Seed 1: with seed 5 this small net learns nothing, cut or not (seeds 1-3 all learn).
    let mut actor = ActorNet::new(&cfg, 1, &dev);
    let mut opt = AdamConfig::new().init();
    let mut r = rng(17);
    for _ in 0..STEPS {
        let b = batch(&mut r, relative_cfg().obs_dim);
        let grads = GradientsParams::from_grads(loss(&actor, &b, plan, &dev).backward(), &actor);
        actor = opt.step(LR, actor, grads);
    }
    loss(
        &actor,
        &batch(&mut rng(99), relative_cfg().obs_dim),
        plan,
        &dev,
    )
    .into_scalar::<f32>()
}

#[test]
fn agent_zero_learns_its_partners_value_in_its_own_frame_through_the_relative_channel() {
    let pairs: Vec<Group> = (0..PAIRS)
        .map(|k| Group::from_members(vec![2 * k, 2 * k + 1]))
        .collect();
    let variance = (VALUE * VALUE + 2.0 * PLACE * PLACE) / 3.0;
    // Alone, agent 0 can only learn the `-x_0` part.
    let alone_floor = (VALUE * VALUE + PLACE * PLACE) / 3.0;
    let through = trained_error(&CommPlan::groups(&pairs, 2 * PAIRS));
    let cut = trained_error(&CommPlan::None);
    println!(
        "held-out error: {through:.4} through the relative channel, {cut:.4} cut; variance {variance:.4}"
    );
    assert!(
        through < 0.2 * variance,
        "through the channel: {through}, variance {variance}"
    );
    assert!(
        cut > 0.8 * alone_floor,
        "cut: {cut}, the floor alone {alone_floor}"
    );
}
