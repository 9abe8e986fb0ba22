//! The channel carries information: agent 0 of each pair must put into its action a value that
//! only its partner observes, and it learns to through the real channel code (thoughts, the
//! bi-LSTM over the group, μ_II), trained by Adam on a supervised loss. With the channel cut
//! (no groups: every agent alone) the same networks, trained the same way, cannot do better
//! than guessing the mean.

mod common;

use atoc_model::{ActorNet, CommPlan, Group, cpu_device, tensor2};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor};
use common::{rng, small_cfg};
use rand::Rng;
use rand::rngs::StdRng;

/// Pairs per batch, Adam steps, learning rate, and the range of the relayed value.
const PAIRS: usize = 64;
const STEPS: usize = 400;
const LR: f64 = 3e-3;
const RANGE: f32 = 0.7;

/// Observations of `PAIRS` pairs (agent 0 sees nothing, agent 1 sees `v` in its first slot) and
/// the values.
fn batch(r: &mut StdRng, obs_dim: usize) -> (Vec<f32>, Vec<f32>) {
    let v: Vec<f32> = (0..PAIRS).map(|_| r.random_range(-RANGE..RANGE)).collect();
    let mut obs = vec![0.0; 2 * PAIRS * obs_dim];
    for (k, &x) in v.iter().enumerate() {
        obs[(2 * k + 1) * obs_dim] = x;
    }
    (obs, v)
}

/// Mean squared error of agent 0's first action component against its partner's value.
fn loss(
    actor: &ActorNet,
    (obs, v): &(Vec<f32>, Vec<f32>),
    plan: &CommPlan,
    dev: &Device,
) -> Tensor<1> {
    let cfg = small_cfg();
    let a = actor.act(tensor2(obs, 2 * PAIRS, cfg.obs_dim, dev), plan);
    let first = a.reshape([PAIRS, 2 * cfg.act_dim]).narrow(1, 0, 1);
    (first - tensor2(v, PAIRS, 1, dev)).powf_scalar(2.0).mean()
}

/// The held-out error after training a fresh actor (seed 5) under `plan`.
fn trained_error(plan: &CommPlan) -> f32 {
    let dev = cpu_device().autodiff();
    let mut actor = ActorNet::new(&small_cfg(), 5, &dev);
    let mut opt = AdamConfig::new().init();
    let mut r = rng(17);
    for _ in 0..STEPS {
        let b = batch(&mut r, small_cfg().obs_dim);
        let grads = GradientsParams::from_grads(loss(&actor, &b, plan, &dev).backward(), &actor);
        actor = opt.step(LR, actor, grads);
    }
    let held_out = batch(&mut rng(99), small_cfg().obs_dim);
    loss(&actor, &held_out, plan, &dev).into_scalar::<f32>()
}

#[test]
fn agent_zero_learns_its_partners_private_value_through_the_channel_and_not_without_it() {
    let pairs: Vec<Group> = (0..PAIRS)
        .map(|k| Group::from_members(vec![2 * k, 2 * k + 1]))
        .collect();
    let variance = RANGE * RANGE / 3.0;
    let through_channel = trained_error(&CommPlan::groups(&pairs, 2 * PAIRS));
    let channel_cut = trained_error(&CommPlan::None);
    println!(
        "held-out error: {through_channel:.4} through the channel, {channel_cut:.4} cut; variance {variance:.4}"
    );
    assert!(
        through_channel < 0.2 * variance,
        "through the channel: error {through_channel}, the value's variance {variance}"
    );
    assert!(
        channel_cut > 0.8 * variance,
        "with the channel cut: error {channel_cut}, the value's variance {variance}"
    );
}
