//! One team's learning state and its update: the paper's two DDPG phases (agents that acted alone,
//! then agents that communicated, with gradients through the channel into every member's thought),
//! soft targets, and the attention unit's binary classifier on normalised ΔQ.

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::relu;
use burn::tensor::Device;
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
        let mut stats = UpdateStats::default();
        if batch.solo.rows > 0 {
            let (c, a, q) = self.phase(&batch.solo, &CommPlan::none());
            stats.add(c, a, q);
        }
        if batch.comm.rows > 0 {
            let plan = self.comm_plan(&batch.comm);
            let (c, a, q) = self.phase(&batch.comm, &plan);
            stats.add(c, a, q);
        }
        self.target_actor = soft_update(self.target_actor.clone(), &self.actor, self.hyper.tau);
        self.target_critic = soft_update(self.target_critic.clone(), &self.critic, self.hyper.tau);
        stats
    }

    fn comm_plan(&self, sb: &SubBatch) -> CommPlan {
        match self.method {
            Method::Atoc => CommPlan::groups(&sb.groups, sb.rows),
            Method::CommNet => CommPlan::commnet(sb.segments.clone()),
            Method::BiCNet => CommPlan::bicnet(sb.segments.clone(), sb.rows),
            Method::Ddpg => CommPlan::none(),
        }
    }

    /// Returns (critic loss, actor loss, mean Q).
    fn phase(&mut self, sb: &SubBatch, plan: &CommPlan) -> (f64, f64, f64) {
        let (o, d) = (self.cfg.obs_dim, self.cfg.act_dim);
        // TD target on the plain device: y = r + γ·(1-terminal)·Q'(o', μ'(o')) with the same groups.
        let next = tensor2(&sb.next_obs, sb.rows, o, &self.dev);
        let a_next = self.target_actor.act(next.clone(), plan);
        let q_next = self.target_critic.q(next, a_next);
        let r = tensor2(&sb.rewards, sb.rows, 1, &self.dev);
        let not_done = tensor2(&sb.not_done, sb.rows, 1, &self.dev);
        let y = (r + q_next.mul(not_done).mul_scalar(self.hyper.gamma)).autodiff();

        let obs = tensor2(&sb.obs, sb.rows, o, &self.ad);
        let act = tensor2(&sb.actions, sb.rows, d, &self.ad);
        let q = self.critic.q(obs.clone(), act);
        let q_mean = q.clone().mean().into_scalar::<f32>() as f64;
        let critic_loss = (q - y).square().mean();
        let critic_loss_v = critic_loss.clone().into_scalar::<f32>() as f64;
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        self.critic = self.opt_critic.step(self.hyper.lr_critic, self.critic.clone(), grads);

        // Policy gradient through μ_II, the channel and μ_I of every member: maximise Q(o, μ(o)).
        let a = self.actor.act(obs.clone(), plan);
        let actor_loss = self.critic.q(obs, a).mean().neg();
        let actor_loss_v = actor_loss.clone().into_scalar::<f32>() as f64;
        let grads = GradientsParams::from_grads(actor_loss.backward(), &self.actor);
        self.actor = self.opt_actor.step(self.hyper.lr_actor, self.actor.clone(), grads);
        (critic_loss_v, actor_loss_v, q_mean)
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
