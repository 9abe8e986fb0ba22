//! One team's learning state and its update: the paper's two DDPG phases (agents that acted alone,
//! then agents that communicated, with gradients through the channel into every member's thought),
//! soft targets, and the attention unit's binary classifier on ΔQ.

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use atoc_model::{
    ActorNet, Attention, CommPlan, Critic, Method, ModelConfig, NamedTensor, Neighbourhood,
    ParamInit, TeamNets, tensor2,
};

use crate::attention::mean_std;
pub use crate::attention::{AttentionLabels, AttentionStats, auc, min_max};
use crate::batch::{NeighbourBanks, PhaseBatches, SubBatch};
use crate::phase_steps::{Learners, Phase, StepLosses};
use crate::targets::soft_update;

/// How an update's two phases (agents that acted alone, agents that communicated) become
/// optimiser steps. Methods with one phase (DDPG, CommNet, BiCNet) train identically under both.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PhaseUpdate {
    /// Algorithm 1 as written: a critic step and an actor step per phase, so two Adam steps per
    /// update whatever each phase's size. Where nearly every agent communicates, the solo phase
    /// holds a handful of rows, and each update takes a full-size Adam step on the noise of those
    /// few rows: always-on ATOC then learns far worse than DDPG (docs/results.md, "When
    /// communication is needed"). Every ATOC run before 2026-12-20 trained this way.
    #[serde(rename = "sequential")]
    Sequential,
    /// The default: one critic step and one actor step over both phases' rows together, each
    /// row weighted alike and acting through its own path (alone, or through its groups) — the
    /// same expected gradient as the two phases, without a step sized by the smaller one.
    #[default]
    #[serde(rename = "joint")]
    Joint,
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
    /// `"joint"` (default) or `"sequential"` (Algorithm 1 as written).
    pub phase_update: PhaseUpdate,
    /// Weight of the actor's pre-activation penalty: the actor step minimises
    /// `−mean Q + action_reg · mean(z²)`, z the policy's output before its tanh (MADDPG's
    /// reference code does the same with 1e-3). Without it an actor can drive z far past the
    /// tanh's knee, where `1 − tanh²(z)` passes none of the critic's gradient: the small-preset
    /// predator–prey baselines ended with every action component at ±1, running from the prey
    /// while their critics pointed at it (docs/results.md, "Saturated actors"). Default 1e-3; a
    /// config written before the field existed (without it) means 0, the arithmetic it trained with.
    #[serde(default = "no_action_reg")]
    pub action_reg: f64,
}

/// `action_reg` of a config that predates it.
fn no_action_reg() -> f64 {
    0.0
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
            phase_update: PhaseUpdate::default(),
            action_reg: 1e-3,
        }
    }
}

/// Losses of one update, averaged over its optimiser steps, and how many phases had rows.
#[derive(Debug, Clone, Copy, Default)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub q_mean: f64,
    pub phases: u32,
}

impl UpdateStats {
    fn add(&mut self, l: StepLosses) {
        let n = self.phases as f64;
        self.critic_loss = (self.critic_loss * n + l.critic) / (n + 1.0);
        self.actor_loss = (self.actor_loss * n + l.actor) / (n + 1.0);
        self.q_mean = (self.q_mean * n + l.q_mean) / (n + 1.0);
        self.phases += 1;
    }
}

/// Clone is cheap (tensors are shared handles): the learner keeps the last finite copy.
#[derive(Clone)]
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
    pub fn new(
        team: &str,
        method: Method,
        cfg: ModelConfig,
        hyper: Hyper,
        seed: u64,
        dev: &Device,
    ) -> Self {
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

    /// Algorithm 1's update (the paper's appendix), on one minibatch:
    ///
    /// 1. "Sample agents without communication", then "agents with communication": the batch's
    ///    two phases, each with its TD target `y = r + γ·Q'(o', μ'(o'))` through the same groups,
    ///    all formed before any network moves;
    /// 2. per phase, "update the critic θ^Q by minimising L(θ^Q)" (mean `(Q(o, a) − y)²`), then
    ///    "update the actor θ^μ" and, through every group member's thought, "the communication
    ///    channel θ^g" along the sampled policy gradient of mean `Q(o, μ(o))`
    ///    ([`PhaseUpdate::Joint`]: one critic step and one actor step over both phases' rows);
    /// 3. "update the target networks: θ' = τθ + (1 − τ)θ'".
    fn update_here(&mut self, batch: &PhaseBatches) -> UpdateStats {
        let phases = self.phases(batch);
        let mut learners = Learners {
            critic: &mut self.critic,
            opt_critic: &mut self.opt_critic,
            lr_critic: self.hyper.lr_critic,
            actor: &mut self.actor,
            opt_actor: &mut self.opt_actor,
            lr_actor: self.hyper.lr_actor,
            action_reg: self.hyper.action_reg,
        };
        let steps = match self.hyper.phase_update {
            PhaseUpdate::Sequential => learners.per_phase_overlapped(&phases),
            PhaseUpdate::Joint => learners.joint(&phases).into_iter().collect(),
        };
        let mut stats = UpdateStats::default();
        steps.into_iter().for_each(|l| stats.add(l));
        stats.phases = phases.len() as u32;
        self.target_actor = soft_update(self.target_actor.clone(), &self.actor, self.hyper.tau);
        self.target_critic = soft_update(self.target_critic.clone(), &self.critic, self.hyper.tau);
        stats
    }

    /// The non-empty phases of a minibatch, in the paper's order (alone, then communicating),
    /// with their TD targets. The target networks only move after both phases, so both targets
    /// are computed first; the two phases' forward passes run side by side.
    fn phases(&self, batch: &PhaseBatches) -> Vec<Phase> {
        let mut parts = Vec::with_capacity(2);
        if batch.solo.rows > 0 {
            parts.push((&batch.solo, CommPlan::none()));
        }
        if batch.comm.rows > 0 {
            parts.push((&batch.comm, self.comm_plan(&batch.comm)));
        }
        let banks = batch.neighbours.as_ref();
        let acted = side_by_side(&parts, |p| self.act_phase(p, banks.is_some()));
        let global = banks.map(|b| self.global_actions(b, &parts, &acted));
        parts
            .into_iter()
            .zip(acted)
            .map(|(p, a)| self.phase(p, a, banks, global.as_ref()))
            .collect()
    }

    /// What the target actor does at `o'` (and, for the neighbours critic, the online actor at
    /// `o`), on the plain device.
    fn act_phase(&self, (sb, plan): &(&SubBatch, CommPlan), with_current: bool) -> Acted {
        let next = tensor2(&sb.next_obs, sb.rows, self.cfg.obs_dim, &self.dev);
        let a_next = self.target_actor.act(next.clone(), plan);
        let a_now = with_current.then(|| {
            self.actor
                .valid()
                .act(tensor2(&sb.obs, sb.rows, self.cfg.obs_dim, &self.dev), plan)
        });
        Acted {
            next,
            a_next,
            a_now,
        }
    }

    /// Both phases' actions put back in bank order, so each row can read its neighbours'.
    fn global_actions(
        &self,
        banks: &NeighbourBanks,
        parts: &[(&SubBatch, CommPlan)],
        acted: &[Acted],
    ) -> GlobalActions {
        let order: Vec<&[usize]> = parts
            .iter()
            .map(|(sb, _)| sb.global_row.as_slice())
            .collect();
        let perm = atoc_model::to_global_order(&order, &self.dev);
        debug_assert_eq!(order.iter().map(|o| o.len()).sum::<usize>(), banks.rows);
        let gather = |f: &dyn Fn(&Acted) -> Tensor<2>| {
            Tensor::cat(acted.iter().map(f).collect(), 0).select(0, perm.clone())
        };
        GlobalActions {
            next: gather(&|a| a.a_next.clone()),
            now: gather(&|a| {
                a.a_now
                    .clone()
                    .expect("current actions for the neighbours critic")
            }),
        }
    }

    fn phase(
        &self,
        (sb, plan): (&SubBatch, CommPlan),
        acted: Acted,
        banks: Option<&NeighbourBanks>,
        global: Option<&GlobalActions>,
    ) -> Phase {
        let (o, d) = (self.cfg.obs_dim, self.cfg.act_dim);
        // The neighbours' observations and actions each use of the critic sees: stored actions
        // for the TD step, the target actor's at o' for the target, the current policy's (held
        // fixed) for the actor step.
        let nb = banks.zip(global).map(|(b, g)| {
            let hood = Neighbourhood::new(b.slots, b.rows, sb.nb_index.clone());
            let bank = |v: &[f32], dev: &Device| tensor2(v, b.rows, o, dev);
            let next = hood.input(bank(&b.next_obs, &self.dev), g.next.clone());
            let critic = hood.input(
                bank(&b.obs, &self.ad),
                tensor2(&b.actions, b.rows, d, &self.ad),
            );
            let actor = hood.input(bank(&b.obs, &self.ad), g.now.clone().autodiff());
            (next, critic, actor)
        });
        let (nb_next, nb_critic, nb_actor) = match nb {
            Some((n, c, a)) => (Some(n), Some(c), Some(a)),
            None => (None, None, None),
        };
        // y = r + γ·(1-terminal)·Q'(o', μ'(o')) with the same groups, a constant of the graph.
        let q_next = self.target_critic.q_with(acted.next, acted.a_next, nb_next);
        let r = tensor2(&sb.rewards, sb.rows, 1, &self.dev);
        let not_done = tensor2(&sb.not_done, sb.rows, 1, &self.dev);
        Phase {
            y: (r + q_next.mul(not_done).mul_scalar(self.hyper.gamma)).autodiff(),
            obs: tensor2(&sb.obs, sb.rows, o, &self.ad),
            act: tensor2(&sb.actions, sb.rows, d, &self.ad),
            plan,
            nb_critic,
            nb_actor,
        }
    }

    fn comm_plan(&self, sb: &SubBatch) -> CommPlan {
        CommPlan::for_method(self.method, &sb.groups, sb.segments.clone(), sb.rows)
    }

    /// Attention steps on an episode's initiator thoughts and raw ΔQ: labels by
    /// `hyper.attention_labels`, binary cross-entropy, `hyper.attention_passes` Adam steps.
    /// Returns the batch's statistics, or `None` for an empty or mis-sized batch.
    pub fn train_attention(&mut self, thoughts: &[f32], delta_q: &[f32]) -> Option<AttentionStats> {
        let k = delta_q.len();
        if k == 0 || thoughts.len() != k * self.cfg.thought_dim {
            return None;
        }
        let before = atoc_model::to_vec(self.attention.valid().probs(tensor2(
            thoughts,
            k,
            self.cfg.thought_dim,
            &self.dev,
        )));
        let positive: Vec<bool> = delta_q.iter().map(|&d| d > 0.0).collect();
        let labels = self.hyper.attention_labels.labels(delta_q);
        let h = tensor2(thoughts, k, self.cfg.thought_dim, &self.ad);
        let y = tensor2(&labels, k, 1, &self.ad);
        let mut first_loss = None;
        for _ in 0..self.hyper.attention_passes.max(1) {
            let loss = self.attention.bce_loss(h.clone(), y.clone());
            first_loss.get_or_insert(loss.clone().into_scalar::<f32>() as f64);
            let grads = GradientsParams::from_grads(loss.backward(), &self.attention);
            self.attention =
                self.opt_attention
                    .step(self.hyper.lr_attention, self.attention.clone(), grads);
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
        TeamNets {
            actor: self.actor.valid(),
            critic: self.critic.valid(),
            attention: self.attention.valid(),
        }
    }

    /// Online weights as named tensors for publishing and safetensors files.
    pub fn export(&self) -> Vec<NamedTensor> {
        atoc_model::export_named(&self.online())
    }

    pub fn hyper(&self) -> &Hyper {
        &self.hyper
    }
}

/// One phase's forward passes needed before its TD target can be formed.
struct Acted {
    next: Tensor<2>,
    a_next: Tensor<2>,
    a_now: Option<Tensor<2>>,
}

/// Target actions at o' and current actions at o of every bank row (neighbours critic).
struct GlobalActions {
    next: Tensor<2>,
    now: Tensor<2>,
}

/// `f` on each of (at most two) items, the two side by side on the compute pool.
fn side_by_side<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    match items {
        [a, b] => {
            let (ra, rb) = rayon::join(|| f(a), || f(b));
            vec![ra, rb]
        }
        _ => items.iter().map(f).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::split;
    use crate::replay::JointStep;
    use atoc_model::{CriticKind, Group};

    const N: usize = 4;
    const OBS: usize = 3;

    fn step(seed: f32) -> JointStep {
        let v = |n: usize, k: f32| {
            (0..n)
                .map(|i| ((i as f32 + 1.0) * k + seed).sin())
                .collect::<Vec<f32>>()
                .into()
        };
        JointStep {
            obs: v(N * OBS, 0.7),
            actions: v(N * 2, 1.3),
            rewards: v(N, 0.4),
            next_obs: v(N * OBS, 2.1),
            terminal: false,
            groups: vec![Group::from_members(vec![0, 1])],
            // 0 sees 1 and 2, 1 sees 0 and 3, 2 sees 3 (one empty slot), 3 sees 2 and 1.
            neighbours: vec![1, 2, 0, 3, 3, 4, 2, 1].into(),
        }
    }

    fn trainer(critic: CriticKind) -> TeamTrainer {
        trainer_with(critic, Method::Atoc, Hyper::default())
    }

    fn trainer_with(critic: CriticKind, method: Method, hyper: Hyper) -> TeamTrainer {
        let cfg = ModelConfig {
            thought_dim: 8,
            encoder_hidden: 8,
            policy_hidden: [8, 8],
            critic_hidden: [8, 8],
            attention_hidden: 4,
            lstm_hidden: 4,
            critic,
            critic_neighbours: 2,
            ..ModelConfig::new(OBS, 2)
        };
        TeamTrainer::new("agents", method, cfg, hyper, 3, &atoc_model::cpu_device())
    }

    fn joint() -> Hyper {
        Hyper {
            phase_update: PhaseUpdate::Joint,
            ..Hyper::default()
        }
    }

    /// A config written before the penalty existed trains as it did; a new one gets 1e-3.
    #[test]
    fn a_config_without_action_reg_means_no_penalty() {
        let old: Hyper = serde_json::from_str(r#"{"gamma": 0.95}"#).unwrap();
        assert_eq!((old.action_reg, old.gamma), (0.0, 0.95));
        assert_eq!(Hyper::default().action_reg, 1e-3);
        let dumped = serde_json::to_string(&Hyper::default()).unwrap();
        let back: Hyper = serde_json::from_str(&dumped).unwrap();
        assert_eq!(back, Hyper::default());
    }

    /// An actor driven deep into its tanh's saturation (z ≈ ±8, where `1 − tanh²` passes ~1e-6
    /// of the critic's gradient) is pulled back by the action penalty, and the actor loss it
    /// reports carries the penalty.
    #[test]
    fn the_action_penalty_pulls_a_saturated_actor_back() {
        let steps: Vec<JointStep> = (0..6).map(|i| step(i as f32)).collect();
        let refs: Vec<&JointStep> = steps.iter().collect();
        let obs: Vec<f32> = steps.iter().flat_map(|s| s.obs.iter().copied()).collect();
        let mean_abs_z = |t: &TeamTrainer| {
            let o = tensor2(&obs, obs.len() / OBS, OBS, &t.dev);
            let z = atoc_model::to_vec(t.online().actor.act_pre(o, &CommPlan::none()));
            z.iter().map(|v| f64::from(v.abs())).sum::<f64>() / z.len() as f64
        };
        let run = |action_reg: f64| {
            let hyper = Hyper {
                lr_actor: 1e-2,
                action_reg,
                ..Hyper::default()
            };
            let mut t = trainer_with(CriticKind::Local, Method::Ddpg, hyper);
            // The same parameter (its id pairs it with the target's twin), given a value of ±8.
            let bias = t.actor.policy.l3.bias.take().expect("l3 has a bias");
            let saturating = Tensor::<1>::from_floats([8.0, -8.0], &t.ad).require_grad();
            t.actor.policy.l3.bias = Some(bias.map(|_| saturating));
            let b = split(&refs, Method::Ddpg, N, OBS, 2, 0);
            let before = mean_abs_z(&t);
            let first = t.update(&b);
            for _ in 0..100 {
                t.update(&b);
            }
            (before, mean_abs_z(&t), first.actor_loss)
        };
        let (before, after, loss) = run(0.1);
        assert!(
            before > 7.5,
            "the actor starts saturated: mean |z| {before}"
        );
        assert!(after < before - 0.5, "mean |z| {before} -> {after}");
        // The first update's loss: −mean Q, plus 0.1 · mean z² (≈ 6.4) with the penalty.
        let (_, _, plain) = run(0.0);
        assert!(loss - plain > 5.0, "{loss} vs {plain}");
    }

    #[test]
    fn joint_update_is_one_critic_and_one_actor_step_over_every_row() {
        let steps: Vec<JointStep> = (0..6).map(|i| step(i as f32)).collect();
        let refs: Vec<&JointStep> = steps.iter().collect();
        for kind in [CriticKind::Local, CriticKind::Neighbours] {
            let mut t = trainer_with(kind, Method::Atoc, joint());
            let b = split(&refs, Method::Atoc, N, OBS, 2, t.cfg.critic_slots());
            assert!(b.solo.rows > 0 && b.comm.rows > 0, "both phases present");
            // The loss of the one critic step: the mean squared TD error over both phases' rows.
            let mut sq = 0.0f64;
            for p in t.phases(&b) {
                let q = t
                    .critic
                    .q_with(p.obs.clone(), p.act.clone(), p.nb_critic.clone());
                let d = atoc_model::to_vec((q - p.y.clone()).inner());
                sq += d.iter().map(|&x| (x as f64).powi(2)).sum::<f64>();
            }
            let want = sq / (b.solo.rows + b.comm.rows) as f64;
            let stats = t.update(&b);
            assert_eq!(stats.phases, 2, "{kind:?}: both phases had rows");
            // One step over every row reports the row-weighted mean (two steps would report
            // the mean of the two phases' means, each after its own step).
            assert!(
                (stats.critic_loss - want).abs() < 1e-5 * want.max(1.0),
                "{kind:?}: critic loss {} vs row mean {want}",
                stats.critic_loss
            );
            assert!(stats.actor_loss.is_finite());
        }
    }

    #[test]
    fn joint_and_sequential_agree_bit_for_bit_on_a_single_phase() {
        let steps: Vec<JointStep> = (0..4).map(|i| step(i as f32)).collect();
        let refs: Vec<&JointStep> = steps.iter().collect();
        for method in [Method::Ddpg, Method::BiCNet] {
            let b = split(&refs, method, N, OBS, 2, 0);
            let sequential = Hyper {
                phase_update: PhaseUpdate::Sequential,
                ..Hyper::default()
            };
            let mut seq = trainer_with(CriticKind::Local, method, sequential);
            let mut joint = trainer_with(CriticKind::Local, method, joint());
            for _ in 0..3 {
                seq.update(&b);
                joint.update(&b);
            }
            assert_eq!(seq.export(), joint.export(), "{method:?}");
        }
    }

    /// TD targets of the solo phase (agents 2, 3) and the comm phase (agents 0, 1).
    fn targets(t: &TeamTrainer, s: &JointStep) -> Vec<f32> {
        let b = split(&[s], Method::Atoc, N, OBS, 2, t.cfg.critic_slots());
        t.phases(&b)
            .iter()
            .flat_map(|p| atoc_model::to_vec(p.y.clone().inner()))
            .collect()
    }

    #[test]
    fn neighbours_td_targets_read_next_observations_and_target_actions_not_stored_ones() {
        let s = step(0.0);
        for kind in [CriticKind::Neighbours, CriticKind::Local] {
            let t = trainer(kind);
            let base = targets(&t, &s);
            // Agent 3's next observation: agent 2 (solo row 0) and agent 1 (comm row 1) see it.
            let mut moved = s.clone();
            moved.next_obs = s
                .next_obs
                .iter()
                .enumerate()
                .map(|(i, v)| if i / OBS == 3 { v + 0.5 } else { *v })
                .collect();
            let y = targets(&t, &moved);
            let changed = |i: usize| (y[i] - base[i]).abs() > 1e-7;
            // Rows: solo [agent 2, agent 3], comm [agent 0, agent 1].
            match kind {
                CriticKind::Neighbours => {
                    assert!(
                        changed(0) && changed(3),
                        "agents 2 and 1 see agent 3: {base:?} -> {y:?}"
                    );
                    assert!(!changed(2), "agent 0 does not see agent 3");
                }
                CriticKind::Local => assert!(
                    !changed(0) && !changed(2) && !changed(3),
                    "{base:?} -> {y:?}"
                ),
            }
            // The stored actions never enter the target: at o' the neighbours act by μ'.
            let mut acted = s.clone();
            acted.actions = s.actions.iter().map(|a| -a).collect();
            assert_eq!(targets(&t, &acted), base, "{kind:?}");
        }
    }

    #[test]
    fn neighbours_critic_trains_with_finite_losses() {
        let mut t = trainer(CriticKind::Neighbours);
        let steps: Vec<JointStep> = (0..6).map(|i| step(i as f32)).collect();
        let refs: Vec<&JointStep> = steps.iter().collect();
        let b = split(&refs, Method::Atoc, N, OBS, 2, 2);
        let first = t.update(&b);
        let mut last = first;
        for _ in 0..60 {
            last = t.update(&b);
        }
        assert_eq!(last.phases, 2);
        assert!(last.critic_loss.is_finite() && last.actor_loss.is_finite());
        assert!(
            last.critic_loss < first.critic_loss,
            "critic loss {} -> {}",
            first.critic_loss,
            last.critic_loss
        );
    }
}
