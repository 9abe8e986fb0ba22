//! One team's learning state and its update: the paper's two DDPG phases (agents that acted alone,
//! then agents that communicated, with gradients through the channel into every member's thought),
//! soft targets, and the attention unit's binary classifier on normalised ΔQ.

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use atoc_model::{ActorNet, Attention, CommPlan, Critic, Method, ModelConfig, NamedTensor, TeamNets, tensor2};

use crate::batch::{PhaseBatches, SubBatch};
use crate::targets::soft_update;

/// Optimisation settings; defaults are the paper's.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Hyper {
    pub lr_actor: f64,
    pub lr_critic: f64,
    pub lr_attention: f64,
    pub gamma: f64,
    pub tau: f64,
    /// PyTorch's Adam epsilon (burn's default is 1e-5).
    pub adam_epsilon: f64,
}

impl Default for Hyper {
    fn default() -> Self {
        Self { lr_actor: 1e-3, lr_critic: 1e-3, lr_attention: 1e-3, gamma: 0.96, tau: 0.001, adam_epsilon: 1e-8 }
    }
}

/// Losses of one update, averaged over the phases that ran.
#[derive(Debug, Clone, Copy, Default)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub q_mean: f64,
    pub phases: u32,
}

impl UpdateStats {
    fn add(&mut self, critic: f64, actor: f64, q: f64) {
        let n = self.phases as f64;
        self.critic_loss = (self.critic_loss * n + critic) / (n + 1.0);
        self.actor_loss = (self.actor_loss * n + actor) / (n + 1.0);
        self.q_mean = (self.q_mean * n + q) / (n + 1.0);
        self.phases += 1;
    }
}

pub struct TeamTrainer {
    pub team: String,
    pub method: Method,
    pub cfg: ModelConfig,
    hyper: Hyper,
    dev: Device,
    ad: Device,
    pub(crate) actor: ActorNet,
    pub(crate) critic: Critic,
    pub(crate) attention: Attention,
    pub(crate) target_actor: ActorNet,
    pub(crate) target_critic: Critic,
    pub(crate) opt_actor: ModuleOptimizer,
    pub(crate) opt_critic: ModuleOptimizer,
    pub(crate) opt_attention: ModuleOptimizer,
}

impl TeamTrainer {
    /// Fresh networks on `dev` (the learner trains on `dev.autodiff()`).
    pub fn new(team: &str, method: Method, cfg: ModelConfig, hyper: Hyper, dev: &Device) -> Self {
        let ad = dev.clone().autodiff();
        let actor = ActorNet::new(&cfg, &ad);
        let critic = Critic::new(&cfg, &ad);
        let attention = Attention::new(&cfg, &ad);
        let adam = AdamConfig::new().with_epsilon(hyper.adam_epsilon as f32);
        Self {
            team: team.to_string(),
            method,
            target_actor: actor.valid(),
            target_critic: critic.valid(),
            actor,
            critic,
            attention,
            opt_actor: adam.init(),
            opt_critic: adam.init(),
            opt_attention: adam.init(),
            cfg,
            hyper,
            dev: dev.clone(),
            ad,
        }
    }

    /// One learner update on a sampled minibatch: each non-empty phase does a critic TD step and an
    /// actor step, then the targets move by `τ`.
    pub fn update(&mut self, batch: &PhaseBatches) -> UpdateStats {
        atoc_model::on_compute_pool(|| self.update_here(batch))
    }

    fn update_here(&mut self, batch: &PhaseBatches) -> UpdateStats {
        let phases = self.phases(batch);
        let (lr_c, lr_a) = (self.hyper.lr_critic, self.hyper.lr_actor);
        let mut stats = UpdateStats::default();
        match phases.as_slice() {
            [p] => {
                let (c, q) = critic_step(&mut self.critic, &mut self.opt_critic, lr_c, p);
                let a = actor_step(&mut self.actor, &mut self.opt_actor, lr_a, &self.critic, p);
                stats.add(c, a, q);
            }
            [p1, p2] => {
                let (c1, q1) = critic_step(&mut self.critic, &mut self.opt_critic, lr_c, p1);
                // Phase 1's actor step reads the critic as phase 1 left it; phase 2's critic step
                // starts from that same critic and does not involve the actor. So the two are
                // independent and run side by side: each fills the other's single-threaded
                // stretches (element-wise ops, autodiff bookkeeping) with matmul work.
                let frozen = self.critic.clone();
                let (a1, (c2, q2)) = rayon::join(
                    || actor_step(&mut self.actor, &mut self.opt_actor, lr_a, &frozen, p1),
                    || critic_step(&mut self.critic, &mut self.opt_critic, lr_c, p2),
                );
                let a2 = actor_step(&mut self.actor, &mut self.opt_actor, lr_a, &self.critic, p2);
                stats.add(c1, a1, q1);
                stats.add(c2, a2, q2);
            }
            _ => {}
        }
        self.target_actor = soft_update(self.target_actor.clone(), &self.actor, self.hyper.tau);
        self.target_critic = soft_update(self.target_critic.clone(), &self.critic, self.hyper.tau);
        stats
    }

    /// The non-empty phases of a minibatch, in the paper's order (alone, then communicating),
    /// with their TD targets. The target networks only move after both phases, so both targets
    /// are computed first, side by side.
    fn phases(&self, batch: &PhaseBatches) -> Vec<Phase> {
        let solo = (batch.solo.rows > 0).then(|| (&batch.solo, CommPlan::none()));
        let comm = (batch.comm.rows > 0).then(|| (&batch.comm, self.comm_plan(&batch.comm)));
        match (solo, comm) {
            (Some(a), Some(b)) => {
                let (pa, pb) = rayon::join(|| self.phase(a), || self.phase(b));
                vec![pa, pb]
            }
            (a, b) => a.or(b).map(|p| self.phase(p)).into_iter().collect(),
        }
    }

    fn phase(&self, (sb, plan): (&SubBatch, CommPlan)) -> Phase {
        let (o, d) = (self.cfg.obs_dim, self.cfg.act_dim);
        // y = r + γ·(1-terminal)·Q'(o', μ'(o')) with the same groups, a constant of the graph.
        let next = tensor2(&sb.next_obs, sb.rows, o, &self.dev);
        let a_next = self.target_actor.act(next.clone(), &plan);
        let q_next = self.target_critic.q(next, a_next);
        let r = tensor2(&sb.rewards, sb.rows, 1, &self.dev);
        let not_done = tensor2(&sb.not_done, sb.rows, 1, &self.dev);
        Phase {
            y: (r + q_next.mul(not_done).mul_scalar(self.hyper.gamma)).autodiff(),
            obs: tensor2(&sb.obs, sb.rows, o, &self.ad),
            act: tensor2(&sb.actions, sb.rows, d, &self.ad),
            plan,
        }
    }

    fn comm_plan(&self, sb: &SubBatch) -> CommPlan {
        match self.method {
            Method::Atoc => CommPlan::groups(&sb.groups, sb.rows),
            Method::CommNet => CommPlan::commnet(sb.segments.clone()),
            Method::BiCNet => CommPlan::bicnet(sb.segments.clone(), sb.rows),
            Method::Ddpg => CommPlan::none(),
        }
    }

    /// One attention step on an episode's initiator thoughts and raw ΔQ: labels are ΔQ min-max
    /// normalised to [0, 1] (all equal: 0.5, no preference), loss is binary cross-entropy.
    /// Returns the loss, or `None` for an empty batch.
    pub fn train_attention(&mut self, thoughts: &[f32], delta_q: &[f32]) -> Option<f64> {
        let k = delta_q.len();
        if k == 0 || thoughts.len() != k * self.cfg.thought_dim {
            return None;
        }
        let labels = min_max(delta_q);
        let h = tensor2(thoughts, k, self.cfg.thought_dim, &self.ad);
        let y = tensor2(&labels, k, 1, &self.ad);
        let x = self.attention.logits(h);
        // Stable BCE-with-logits: max(x,0) - x·y + ln(1 + e^{-|x|}).
        let loss = (relu(x.clone()) - x.clone() * y + x.abs().neg().exp().log1p()).mean();
        let v = loss.clone().into_scalar::<f32>() as f64;
        let grads = GradientsParams::from_grads(loss.backward(), &self.attention);
        self.attention = self.opt_attention.step(self.hyper.lr_attention, self.attention.clone(), grads);
        Some(v)
    }

    /// The online networks as one plain (non-autodiff) module, what actors run.
    pub fn online(&self) -> TeamNets {
        TeamNets { actor: self.actor.valid(), critic: self.critic.valid(), attention: self.attention.valid() }
    }

    /// Online weights as named tensors for publishing and safetensors files.
    pub fn export(&self) -> Vec<NamedTensor> {
        atoc_model::export_named(&self.online())
    }

    pub fn hyper(&self) -> &Hyper {
        &self.hyper
    }
}

/// One phase's minibatch on the autodiff device, with its TD targets and communication plan.
struct Phase {
    obs: Tensor<2>,
    act: Tensor<2>,
    y: Tensor<2>,
    plan: CommPlan,
}

/// One critic Adam step on the TD error; returns (loss, mean Q).
fn critic_step(critic: &mut Critic, opt: &mut ModuleOptimizer, lr: f64, p: &Phase) -> (f64, f64) {
    let q = critic.q(p.obs.clone(), p.act.clone());
    let q_mean = q.clone().mean().into_scalar::<f32>() as f64;
    let loss = (q - p.y.clone()).square().mean();
    let loss_v = loss.clone().into_scalar::<f32>() as f64;
    let grads = GradientsParams::from_grads(loss.backward(), &*critic);
    *critic = opt.step(lr, critic.clone(), grads);
    (loss_v, q_mean)
}

/// One actor Adam step maximising `Q(o, μ(o))`: the policy gradient through μ_II, the channel and
/// μ_I of every group member; returns the loss. The critic enters as a frozen copy: its weight
/// gradients would be thrown away, and skipping them saves about a tenth of an update's
/// multiply-adds.
fn actor_step(actor: &mut ActorNet, opt: &mut ModuleOptimizer, lr: f64, critic: &Critic, p: &Phase) -> f64 {
    let a = actor.act(p.obs.clone(), &p.plan);
    let loss = critic.clone().no_grad().q(p.obs.clone(), a).mean().neg();
    let loss_v = loss.clone().into_scalar::<f32>() as f64;
    let grads = GradientsParams::from_grads(loss.backward(), &*actor);
    *actor = opt.step(lr, actor.clone(), grads);
    loss_v
}

/// Min-max normalisation to [0, 1]; a constant input maps to 0.5 (no information either way).
pub fn min_max(v: &[f32]) -> Vec<f32> {
    let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if hi - lo <= f32::EPSILON * hi.abs().max(1.0) {
        return vec![0.5; v.len()];
    }
    v.iter().map(|x| (x - lo) / (hi - lo)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_max_maps_to_unit_interval() {
        assert_eq!(min_max(&[2.0, 4.0, 3.0]), vec![0.0, 1.0, 0.5]);
        assert_eq!(min_max(&[1.0, 1.0]), vec![0.5, 0.5]);
    }
}
