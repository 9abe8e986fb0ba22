//! The optimiser steps of one update (docs/architecture.md "Learner"): a critic TD step and an
//! actor step per phase (Algorithm 1 as written, run overlapped), or one of each over both
//! phases' rows together.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Tensor;

use atoc_model::{ActorNet, CommPlan, Critic, NeighbourInput};

/// One phase's minibatch on the autodiff device, with its TD targets and communication plan,
/// and for the neighbours critic what the neighbours did (critic step) and do now (actor step).
pub(crate) struct Phase {
    pub obs: Tensor<2>,
    pub act: Tensor<2>,
    pub y: Tensor<2>,
    pub plan: CommPlan,
    pub nb_critic: Option<NeighbourInput>,
    pub nb_actor: Option<NeighbourInput>,
}

impl Phase {
    fn rows(&self) -> usize {
        self.y.dims()[0]
    }
}

/// What one critic step and the actor step after it reported.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepLosses {
    pub critic: f64,
    pub q_mean: f64,
    pub actor: f64,
}

/// The networks one update trains, with their optimisers and learning rates.
pub(crate) struct Learners<'a> {
    pub critic: &'a mut Critic,
    pub opt_critic: &'a mut ModuleOptimizer,
    pub lr_critic: f64,
    pub actor: &'a mut ActorNet,
    pub opt_actor: &'a mut ModuleOptimizer,
    pub lr_actor: f64,
    /// The actor step's pre-activation penalty (`Hyper::action_reg`; 0: none).
    pub action_reg: f64,
}

impl Learners<'_> {
    /// `for p in phases { critic step on p; actor step on p }`, Algorithm 1's order, run
    /// overlapped: phase k's actor step runs concurrently with phase k+1's critic step. That
    /// changes no number: actor(k) reads the critic as critic(k) left it (a copy taken then), and
    /// critic(k+1) reads neither the actor nor anything actor(k) writes. Side by side, each fills
    /// the other's single-threaded stretches (element-wise ops, autodiff bookkeeping) with matmul
    /// work.
    pub fn per_phase_overlapped(&mut self, phases: &[Phase]) -> Vec<StepLosses> {
        let (lr_c, lr_a, reg) = (self.lr_critic, self.lr_actor, self.action_reg);
        let Self {
            critic,
            opt_critic,
            actor,
            opt_actor,
            ..
        } = self;
        let mut out = Vec::with_capacity(phases.len());
        // The phase whose actor step is due, the critic its critic step left, and that step's result.
        let mut due: Option<(&Phase, Critic, (f64, f64))> = None;
        for p in phases {
            let critic_result = match due.take() {
                None => critic_step(critic, opt_critic, lr_c, std::slice::from_ref(p)),
                Some((prev, critic_after_prev, (c, q))) => {
                    let (a, result) = rayon::join(
                        || actor_step(actor, opt_actor, (lr_a, reg), &critic_after_prev, prev),
                        || critic_step(critic, opt_critic, lr_c, std::slice::from_ref(p)),
                    );
                    out.push(StepLosses {
                        critic: c,
                        q_mean: q,
                        actor: a,
                    });
                    result
                }
            };
            due = Some((p, critic.clone(), critic_result));
        }
        if let Some((last, critic_after_last, (c, q))) = due {
            out.push(StepLosses {
                critic: c,
                q_mean: q,
                actor: actor_step(actor, opt_actor, (lr_a, reg), &critic_after_last, last),
            });
        }
        out
    }

    /// One critic step on every phase's rows together, then one actor step likewise, each row
    /// acting through its own phase's plan and weighing the same in both means. With one phase
    /// this is `per_phase_overlapped` exactly.
    pub fn joint(&mut self, phases: &[Phase]) -> Option<StepLosses> {
        if phases.len() < 2 {
            return self.per_phase_overlapped(phases).pop();
        }
        let (c, q) = critic_step(self.critic, self.opt_critic, self.lr_critic, phases);
        let critic_now = self.critic.clone();
        let a = actor_step_rows(
            self.actor,
            self.opt_actor,
            (self.lr_actor, self.action_reg),
            &critic_now,
            phases,
        );
        Some(StepLosses {
            critic: c,
            q_mean: q,
            actor: a,
        })
    }
}

/// One critic Adam step on the mean squared TD error over the rows of `phases`; returns (loss,
/// mean Q).
fn critic_step(
    critic: &mut Critic,
    opt: &mut ModuleOptimizer,
    lr: f64,
    phases: &[Phase],
) -> (f64, f64) {
    let q: Vec<Tensor<2>> = phases
        .iter()
        .map(|p| critic.q_with(p.obs.clone(), p.act.clone(), p.nb_critic.clone()))
        .collect();
    let (loss, q_mean) = match (phases, q.as_slice()) {
        // One phase keeps the plain means (the arithmetic of every committed run).
        ([p], [q]) => (
            (q.clone() - p.y.clone()).square().mean(),
            q.clone().mean().into_scalar::<f32>() as f64,
        ),
        _ => {
            let rows: usize = phases.iter().map(Phase::rows).sum();
            let sq = q
                .iter()
                .zip(phases)
                .map(|(q, p)| (q.clone() - p.y.clone()).square().sum())
                .reduce(|a, b| a + b)
                .expect("at least one phase");
            let q_sum: f64 = q
                .iter()
                .map(|q| q.clone().sum().into_scalar::<f32>() as f64)
                .sum();
            (sq.div_scalar(rows as f32), q_sum / rows as f64)
        }
    };
    let loss_v = loss.clone().into_scalar::<f32>() as f64;
    let grads = GradientsParams::from_grads(loss.backward(), &*critic);
    *critic = opt.step(lr, critic.clone(), grads);
    (loss_v, q_mean)
}

/// One actor Adam step maximising `Q(o, μ(o))` on one phase: the policy gradient through μ_II,
/// the channel and μ_I of every group member; returns the loss (the penalty of
/// [`penalised`] included). The critic enters as a frozen copy: its weight gradients would be
/// thrown away, and skipping them saves about a tenth of an update's multiply-adds.
fn actor_step(
    actor: &mut ActorNet,
    opt: &mut ModuleOptimizer,
    (lr, reg): (f64, f64),
    critic: &Critic,
    p: &Phase,
) -> f64 {
    let (a, penalty) = penalised(actor, p, reg);
    let q = critic
        .clone()
        .no_grad()
        .q_with(p.obs.clone(), a, p.nb_actor.clone());
    let loss = match penalty {
        None => q.mean().neg(),
        Some(z2) => q.mean().neg() + z2.mean().mul_scalar(reg as f32),
    };
    apply(actor, opt, lr, loss)
}

/// `actor_step` on the rows of several phases at once: the mean of `Q(o, μ(o))` over all of
/// them, each row through its own phase's plan, and the penalty's mean over the same rows.
fn actor_step_rows(
    actor: &mut ActorNet,
    opt: &mut ModuleOptimizer,
    (lr, reg): (f64, f64),
    critic: &Critic,
    phases: &[Phase],
) -> f64 {
    let rows: usize = phases.iter().map(Phase::rows).sum();
    let frozen = critic.clone().no_grad();
    let acted: Vec<_> = phases.iter().map(|p| penalised(actor, p, reg)).collect();
    let q_sum = phases
        .iter()
        .zip(&acted)
        .map(|(p, (a, _))| {
            frozen
                .q_with(p.obs.clone(), a.clone(), p.nb_actor.clone())
                .sum()
        })
        .reduce(|a, b| a + b)
        .expect("at least one phase");
    let mut loss = q_sum.div_scalar(rows as f32).neg();
    if reg > 0.0 {
        let act_dim = actor.policy.l3.weight.dims()[1];
        let z2_sum = acted
            .into_iter()
            .filter_map(|(_, z2)| z2.map(|z2| z2.sum()))
            .reduce(|a, b| a + b)
            .expect("at least one phase");
        loss = loss + z2_sum.mul_scalar((reg / (rows * act_dim) as f64) as f32);
    }
    apply(actor, opt, lr, loss)
}

/// The phase's actions `tanh(z)` and, for a penalty `reg > 0`, `z²` (`[rows, act]`). Without a
/// penalty the actions come from `act` itself, the arithmetic of every run before the penalty.
fn penalised(actor: &ActorNet, p: &Phase, reg: f64) -> (Tensor<2>, Option<Tensor<2>>) {
    if reg > 0.0 {
        let z = actor.act_pre(p.obs.clone(), &p.plan);
        (burn::tensor::activation::tanh(z.clone()), Some(z.square()))
    } else {
        (actor.act(p.obs.clone(), &p.plan), None)
    }
}

fn apply(actor: &mut ActorNet, opt: &mut ModuleOptimizer, lr: f64, loss: Tensor<1>) -> f64 {
    let loss_v = loss.clone().into_scalar::<f32>() as f64;
    let grads = GradientsParams::from_grads(loss.backward(), &*actor);
    *actor = opt.step(lr, actor.clone(), grads);
    loss_v
}
