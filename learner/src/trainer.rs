//! One team's learning state and its update: the paper's two DDPG phases (agents that acted alone,
//! then agents that communicated, with gradients through the channel into every member's thought),
//! soft targets, and the attention unit's binary classifier on normalised ΔQ.

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use atoc_model::{ActorNet, Attention, CommPlan, Critic, Method, ModelConfig, NamedTensor, ParamInit, TeamNets, tensor2};

use crate::batch::{PhaseBatches, SubBatch};
use crate::targets::soft_update;

/// How an episode's ΔQ become the attention unit's labels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum AttentionLabels {
    /// The paper's: ΔQ min-max normalised per episode to [0, 1]. Soft-label BCE then has its
    /// optimum at the mean label, so `p` hovers there and the 0.5 threshold means little.
    #[serde(rename = "minmax")]
    MinMax,
    /// `1[ΔQ > 0]`: `p` estimates P(communication helps | h), and 0.5 is the break-even point.
    #[default]
    #[serde(rename = "sign")]
    Sign,
}

impl AttentionLabels {
    pub fn labels(self, delta_q: &[f32]) -> Vec<f32> {
        match self {
            AttentionLabels::MinMax => min_max(delta_q),
            AttentionLabels::Sign => delta_q.iter().map(|&d| if d > 0.0 { 1.0 } else { 0.0 }).collect(),
        }
    }
}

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
    /// `"sign"` (default) or `"minmax"` (the paper's).
    pub attention_labels: AttentionLabels,
    /// Attention Adam steps on each episode's ΔQ batch.
    pub attention_passes: u32,
}

impl Default for Hyper {
    fn default() -> Self {
        Self {
            lr_actor: 1e-3,
            lr_critic: 1e-3,
            lr_attention: 1e-3,
            gamma: 0.96,
            tau: 0.001,
            adam_epsilon: 1e-8,
            attention_labels: AttentionLabels::default(),
            attention_passes: 1,
        }
    }
}

/// What one ΔQ batch (one actor-episode) told the attention unit, and how well it already knew.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttentionStats {
    pub samples: usize,
    pub dq_mean: f64,
    pub dq_std: f64,
    /// Share of samples with ΔQ > 0 (communication helped).
    pub dq_positive: f64,
    /// AUC of the attention's `p` for "ΔQ > 0" on this batch before training on it (0.5: no skill);
    /// `None` when the batch holds only one class.
    pub auc_before: Option<f64>,
    /// BCE loss of the first pass.
    pub loss: f64,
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
    /// Fresh networks on `dev` (the learner trains on `dev.autodiff()`), equal to
    /// `TeamNets::new(&cfg, seed, dev)`: the same draws in the same order.
    pub fn new(team: &str, method: Method, cfg: ModelConfig, hyper: Hyper, seed: u64, dev: &Device) -> Self {
        let ad = dev.clone().autodiff();
        let mut init = ParamInit::new(seed);
        let actor = ActorNet::init(&cfg, &mut init, &ad);
        let critic = Critic::init(&cfg, &mut init, &ad);
        let attention = Attention::init(&cfg, &mut init, &ad);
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

    /// Attention steps on an episode's initiator thoughts and raw ΔQ: labels by
    /// `hyper.attention_labels`, binary cross-entropy, `hyper.attention_passes` Adam steps.
    /// Returns the batch's statistics, or `None` for an empty or mis-sized batch.
    pub fn train_attention(&mut self, thoughts: &[f32], delta_q: &[f32]) -> Option<AttentionStats> {
        let k = delta_q.len();
        if k == 0 || thoughts.len() != k * self.cfg.thought_dim {
            return None;
        }
        let before = atoc_model::to_vec(self.attention.valid().probs(tensor2(thoughts, k, self.cfg.thought_dim, &self.dev)));
        let positive: Vec<bool> = delta_q.iter().map(|&d| d > 0.0).collect();
        let labels = self.hyper.attention_labels.labels(delta_q);
        let h = tensor2(thoughts, k, self.cfg.thought_dim, &self.ad);
        let y = tensor2(&labels, k, 1, &self.ad);
        let mut first_loss = None;
        for _ in 0..self.hyper.attention_passes.max(1) {
            let loss = self.attention.bce_loss(h.clone(), y.clone());
            first_loss.get_or_insert(loss.clone().into_scalar::<f32>() as f64);
            let grads = GradientsParams::from_grads(loss.backward(), &self.attention);
            self.attention = self.opt_attention.step(self.hyper.lr_attention, self.attention.clone(), grads);
        }
        let (mean, std) = mean_std(delta_q);
        Some(AttentionStats {
            samples: k,
            dq_mean: mean,
            dq_std: std,
            dq_positive: positive.iter().filter(|&&p| p).count() as f64 / k as f64,
            auc_before: auc(&before, &positive),
            loss: first_loss.unwrap_or(f64::NAN),
        })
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

fn mean_std(v: &[f32]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Area under the ROC curve of `scores` for the `positive` class (Mann–Whitney, ties count half);
/// `None` when either class is empty.
pub fn auc(scores: &[f32], positive: &[bool]) -> Option<f64> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    // Average ranks (1-based) over runs of equal scores.
    let mut rank = vec![0.0f64; scores.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        let r = (i + j) as f64 / 2.0 + 1.0;
        order[i..=j].iter().for_each(|&k| rank[k] = r);
        i = j + 1;
    }
    let n_pos = positive.iter().filter(|&&p| p).count() as f64;
    let n_neg = positive.len() as f64 - n_pos;
    if n_pos == 0.0 || n_neg == 0.0 {
        return None;
    }
    let pos_ranks: f64 = rank.iter().zip(positive).filter(|&(_, &p)| p).map(|(r, _)| r).sum();
    Some((pos_ranks - n_pos * (n_pos + 1.0) / 2.0) / (n_pos * n_neg))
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
    fn auc_ranks_and_ties() {
        assert_eq!(auc(&[0.1, 0.2, 0.8, 0.9], &[false, false, true, true]), Some(1.0));
        assert_eq!(auc(&[0.9, 0.8, 0.2, 0.1], &[false, false, true, true]), Some(0.0));
        assert_eq!(auc(&[0.5, 0.5], &[false, true]), Some(0.5));
        assert_eq!(auc(&[0.1, 0.4, 0.35, 0.8], &[false, false, true, true]), Some(0.75));
        assert_eq!(auc(&[0.1, 0.2], &[true, true]), None);
    }

    #[test]
    fn sign_labels_are_one_where_communication_helped() {
        assert_eq!(AttentionLabels::Sign.labels(&[-0.2, 0.0, 0.3]), vec![0.0, 0.0, 1.0]);
        assert_eq!(AttentionLabels::MinMax.labels(&[-0.2, 0.0, 0.3]), min_max(&[-0.2, 0.0, 0.3]));
    }

    #[test]
    fn min_max_maps_to_unit_interval() {
        assert_eq!(min_max(&[2.0, 4.0, 3.0]), vec![0.0, 1.0, 0.5]);
        assert_eq!(min_max(&[1.0, 1.0]), vec![0.5, 0.5]);
    }
}
