//! The networks of one team (docs/architecture.md "Model"). The same types run with and without autodiff:
//! build them on `cpu_device().autodiff()` to train, call `.valid()` to act.

use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::activation::{relu, sigmoid, tanh};
use burn::tensor::{Device, Tensor};

use crate::channel::Channel;
use crate::config::{ChannelInput, LoneRule, ModelConfig, OWN_POSITION};
use crate::dense::linear_relu;
use crate::grouping::Group;
use crate::init::ParamInit;
use crate::neighbours::NeighbourInput;
use crate::plan::CommPlan;

/// Actor part I, `μ_I`: observation -> thought `h` (ReLU).
#[derive(Module, Debug)]
pub struct Encoder {
    pub l1: Linear,
    pub l2: Linear,
}

/// Actor part II, `μ_II`: concat(h, h̃) -> action in [-1, 1].
#[derive(Module, Debug)]
pub struct PolicyHead {
    pub l1: Linear,
    pub l2: Linear,
    pub l3: Linear,
}

#[derive(Module, Debug)]
pub struct ActorNet {
    pub encoder: Encoder,
    pub channel: Channel,
    pub policy: PolicyHead,
    /// What an agent in no group gets as `h̃` (a rule, not a weight: never exported).
    #[module(skip)]
    pub lone: LoneRule,
    /// The observation's trailing floats the actor never reads (the critic's privileged
    /// block, `ModelConfig::critic_only_dims`).
    #[module(skip)]
    pub critic_only_dims: usize,
    /// What the channel reads per member (a structural choice, fixed by the config).
    #[module(skip)]
    pub channel_input: ChannelInput,
}

/// `Q(o, a)` per agent, or `Q(o, a, o_N, a_N)` with `slots` neighbour slots (0: local).
#[derive(Module, Debug)]
pub struct Critic {
    pub l1: Linear,
    pub l2: Linear,
    pub l3: Linear,
    #[module(skip)]
    pub slots: usize,
}

/// The attention unit: thought -> probability that the agent's field needs communication.
#[derive(Module, Debug)]
pub struct Attention {
    pub l1: Linear,
    pub l2: Linear,
}

/// Everything one team shares; exported weights are named `actor.…`, `critic.…`, `attention.…`.
#[derive(Module, Debug)]
pub struct TeamNets {
    pub actor: ActorNet,
    pub critic: Critic,
    pub attention: Attention,
}

/// # Panics
/// All constructors panic on an invalid config (see `ModelConfig::validate`), naming the field.
fn checked(cfg: &ModelConfig) {
    if let Err(e) = cfg.validate() {
        panic!("{e}");
    }
}

impl ActorNet {
    /// Weights determined by `seed` alone (see [`ParamInit`]).
    pub fn new(cfg: &ModelConfig, seed: u64, device: &Device) -> Self {
        Self::init(cfg, &mut ParamInit::new(seed), device)
    }

    pub fn init(cfg: &ModelConfig, init: &mut ParamInit, device: &Device) -> Self {
        checked(cfg);
        Self {
            encoder: Encoder {
                l1: init.linear(
                    cfg.obs_dim - cfg.critic_only_dims,
                    cfg.encoder_hidden,
                    device,
                ),
                l2: init.linear(cfg.encoder_hidden, cfg.thought_dim, device),
            },
            channel: Channel::init(cfg.channel_input_dim(), cfg.lstm_hidden, init, device),
            policy: PolicyHead {
                l1: init.linear(2 * cfg.thought_dim, cfg.policy_hidden[0], device),
                l2: init.linear(cfg.policy_hidden[0], cfg.policy_hidden[1], device),
                l3: init.linear(cfg.policy_hidden[1], cfg.act_dim, device),
            },
            lone: cfg.lone,
            critic_only_dims: cfg.critic_only_dims,
            channel_input: cfg.channel_input,
        }
    }

    /// `h = μ_I(o)`, `[B, thought]`, from what the agent observes: the critic-only tail of
    /// `obs` (`[B, obs_dim]`) is cut off first, so nothing the agent cannot see reaches the
    /// actor, its channel or its attention.
    pub fn thoughts(&self, obs: Tensor<2>) -> Tensor<2> {
        let obs = match self.critic_only_dims {
            0 => obs,
            c => {
                let w = obs.dims()[1];
                obs.narrow(1, 0, w - c)
            }
        };
        linear_relu(&self.encoder.l2, linear_relu(&self.encoder.l1, obs))
    }

    /// `h̃` for every row of `obs` (whose thoughts are `h`), `[B, thought]`: [`Self::integrate`],
    /// given the rows' own positions where the relative channel needs them.
    pub fn integrate_from(&self, obs: &Tensor<2>, h: Tensor<2>, plan: &CommPlan) -> Tensor<2> {
        match (self.channel_input, plan) {
            (ChannelInput::Relative, CommPlan::Groups(p) | CommPlan::Sequence(p))
                if p.n_waves() > 0 =>
            {
                assert_rows(&h, p);
                let pos = obs
                    .clone()
                    .narrow(1, OWN_POSITION.start, OWN_POSITION.len());
                let bank = crate::plan::relative::bank(self, h.clone(), pos, p);
                self.finish_bank(h, bank, p)
            }
            _ => self.integrate(h, plan),
        }
    }

    /// `h̃` for every row, `[B, thought]`; rows in no group get [`Self::alone`].
    ///
    /// # Panics
    /// If a group plan was built for a different number of rows than `h` has, or if the net
    /// has the relative channel and the plan has groups (it needs positions:
    /// [`Self::integrate_from`]).
    pub fn integrate(&self, h: Tensor<2>, plan: &CommPlan) -> Tensor<2> {
        match plan {
            CommPlan::None => self.alone(h),
            CommPlan::Groups(p) | CommPlan::Sequence(p) => {
                assert_rows(&h, p);
                if p.n_waves() == 0 {
                    return self.alone(h);
                }
                assert!(
                    self.channel_input == ChannelInput::Thoughts,
                    "the relative channel needs the rows' positions: call integrate_from"
                );
                let t = p.tensors(&h.device());
                let bank = crate::channel_bank::run(h.clone(), &self.channel, p)
                    .unwrap_or_else(|| self.bank_in_burn_ops(h.clone(), &t));
                self.finish_bank(h, bank, p)
            }
            CommPlan::Mean(p) => {
                let t = p.tensors(h.dims()[0], &h.device());
                let sums = t.membership.matmul(h.clone()).select(0, t.segment_of);
                (sums - h.clone()) * t.a + h * t.b
            }
        }
    }

    /// The bank of thoughts after every wave of a plan, wave by wave in burn ops: the definition
    /// crate::channel_bank's fused op is tested against, and the path of other backends.
    pub(crate) fn bank_in_burn_ops(&self, h: Tensor<2>, t: &crate::plan::PlanTensors) -> Tensor<2> {
        let mut bank = h;
        for w in &t.waves {
            let out = self.channel.integrate_wave(bank.clone(), w);
            bank = Tensor::cat(vec![bank, out], 0);
        }
        bank
    }

    /// Each row's final `h̃` from the bank after every wave of `p`, the lone rows by their rule.
    fn finish_bank(&self, h: Tensor<2>, bank: Tensor<2>, p: &crate::plan::GroupPlan) -> Tensor<2> {
        let t = p.tensors(&h.device());
        match (&t.lone_rows, self.lone) {
            (Some(lone), LoneRule::Channel) => {
                let alone = self.alone(h.select(0, lone.clone()));
                Tensor::cat(vec![bank, alone], 0).select(0, t.final_loc_lone)
            }
            _ => bank.select(0, t.final_loc),
        }
    }

    /// `h̃` of agents that communicate with nobody, by the net's [`LoneRule`]: the channel run on
    /// each row as a group of one (with the relative input, at offset 0 from itself), or `h`.
    pub fn alone(&self, h: Tensor<2>) -> Tensor<2> {
        match self.lone {
            LoneRule::Channel => self.channel.run_alone(self.with_zero_offsets(h)),
            LoneRule::Identity => h,
        }
    }

    /// `h` as the channel reads it when every member is its own receiver: with the relative
    /// input, two zero columns appended.
    pub(crate) fn with_zero_offsets(&self, h: Tensor<2>) -> Tensor<2> {
        match self.channel_input {
            ChannelInput::Thoughts => h,
            ChannelInput::Relative => {
                let zeros = Tensor::zeros([h.dims()[0], OWN_POSITION.len()], &h.device());
                Tensor::cat(vec![h, zeros], 1)
            }
        }
    }

    /// The reference semantics of `integrate` for groups: one group at a time, in order, each
    /// member entering with its latest `h̃`, agents in no group by [`Self::alone`]. Slow (one
    /// channel call per group); for tests and for reading.
    pub fn integrate_one_by_one(&self, h: Tensor<2>, groups: &[Group]) -> Tensor<2> {
        let mut rows = self.rows_before_groups(h, groups);
        for g in groups {
            let x = Tensor::cat(g.members.iter().map(|&m| rows[m].clone()).collect(), 0);
            let out = self.channel.run_single(x);
            for (p, &m) in g.members.iter().enumerate() {
                rows[m] = out.clone().narrow(0, p, 1);
            }
        }
        Tensor::cat(rows, 0)
    }

    /// Each row of `h` as the one-by-one references start: rows in no group already by
    /// [`Self::alone`], the others as they are.
    pub(crate) fn rows_before_groups(&self, h: Tensor<2>, groups: &[Group]) -> Vec<Tensor<2>> {
        let mut rows: Vec<Tensor<2>> = h.iter_dim(0).collect();
        let mut grouped = vec![false; rows.len()];
        groups
            .iter()
            .flat_map(|g| &g.members)
            .for_each(|&m| grouped[m] = true);
        for (r, row) in rows.iter_mut().enumerate() {
            if !grouped[r] {
                *row = self.alone(row.clone());
            }
        }
        rows
    }

    /// `a = μ_II(h, h̃)`, `[B, act]`.
    pub fn policy(&self, h: Tensor<2>, h_tilde: Tensor<2>) -> Tensor<2> {
        tanh(self.policy_pre(h, h_tilde))
    }

    /// μ_II's output before its tanh, `[B, act]`: what the learner's action penalty reads.
    pub fn policy_pre(&self, h: Tensor<2>, h_tilde: Tensor<2>) -> Tensor<2> {
        let x = Tensor::cat(vec![h, h_tilde], 1);
        let x = linear_relu(&self.policy.l1, x);
        let x = linear_relu(&self.policy.l2, x);
        self.policy.l3.forward(x)
    }

    /// Thoughts, channel and policy in one call (noise-free actions).
    pub fn act(&self, obs: Tensor<2>, plan: &CommPlan) -> Tensor<2> {
        tanh(self.act_pre(obs, plan))
    }

    /// [`Self::act`] before the policy's tanh.
    pub fn act_pre(&self, obs: Tensor<2>, plan: &CommPlan) -> Tensor<2> {
        let h = self.thoughts(obs.clone());
        let h_tilde = self.integrate_from(&obs, h.clone(), plan);
        self.policy_pre(h, h_tilde)
    }
}

/// # Panics
/// If `p` was built for a different number of rows than `h` has.
fn assert_rows(h: &Tensor<2>, p: &crate::plan::GroupPlan) {
    let rows = h.dims()[0];
    assert_eq!(
        rows,
        p.n_rows(),
        "plan built for {} rows, got {rows}",
        p.n_rows()
    );
}

impl Critic {
    /// Weights determined by `seed` alone (see [`ParamInit`]).
    pub fn new(cfg: &ModelConfig, seed: u64, device: &Device) -> Self {
        Self::init(cfg, &mut ParamInit::new(seed), device)
    }

    pub fn init(cfg: &ModelConfig, init: &mut ParamInit, device: &Device) -> Self {
        checked(cfg);
        let slots = cfg.critic_slots();
        // Own observation and action, then per slot the neighbour's observation, action, mask.
        let d_in = (cfg.obs_dim + cfg.act_dim) * (1 + slots) + slots;
        Self {
            l1: init.linear(d_in, cfg.critic_hidden[0], device),
            l2: init.linear(cfg.critic_hidden[0], cfg.critic_hidden[1], device),
            l3: init.linear(cfg.critic_hidden[1], 1, device),
            slots,
        }
    }

    /// `Q(o, a)` of the local critic, `[B, 1]`.
    ///
    /// # Panics
    /// If this is a neighbours critic (use [`Self::q_with`]).
    pub fn q(&self, obs: Tensor<2>, act: Tensor<2>) -> Tensor<2> {
        self.q_with(obs, act, None)
    }

    /// `Q(o, a)` or, for a neighbours critic, `Q(o, a, o_N, a_N)`; `[B, 1]`.
    ///
    /// # Panics
    /// If neighbours are given to a local critic or missing for a neighbours critic.
    pub fn q_with(&self, obs: Tensor<2>, act: Tensor<2>, nb: Option<NeighbourInput>) -> Tensor<2> {
        let x = match nb {
            None => {
                assert_eq!(
                    self.slots, 0,
                    "a neighbours critic needs its neighbours' observations and actions"
                );
                Tensor::cat(vec![obs, act], 1)
            }
            Some(nb) => {
                assert_eq!(
                    nb.mask.dims()[1],
                    self.slots,
                    "neighbour slots given vs the critic's"
                );
                Tensor::cat(vec![obs, act, nb.obs, nb.act, nb.mask], 1)
            }
        };
        let x = linear_relu(&self.l1, x);
        let x = linear_relu(&self.l2, x);
        self.l3.forward(x)
    }

    /// `∂Q/∂a` of each row at its own action `act` (`[B, act]`), the observations and the
    /// neighbours' part held fixed: the direction in which the critic tells each agent's action
    /// to move, i.e. what the actor step follows. Needs an autodiff device.
    ///
    /// # Panics
    /// Off an autodiff device, or as [`Self::q_with`].
    pub fn action_gradient(
        &self,
        obs: Tensor<2>,
        act: Tensor<2>,
        nb: Option<NeighbourInput>,
    ) -> Tensor<2> {
        let act = act.detach().require_grad();
        let nb = nb.map(|nb| NeighbourInput {
            obs: nb.obs.detach(),
            act: nb.act.detach(),
            mask: nb.mask.detach(),
        });
        let grads = self.q_with(obs.detach(), act.clone(), nb).sum().backward();
        act.grad(&grads)
            .expect("∂Q/∂a needs an autodiff device (cpu_device().autodiff())")
    }
}

impl Attention {
    /// Weights determined by `seed` alone (see [`ParamInit`]).
    pub fn new(cfg: &ModelConfig, seed: u64, device: &Device) -> Self {
        Self::init(cfg, &mut ParamInit::new(seed), device)
    }

    pub fn init(cfg: &ModelConfig, init: &mut ParamInit, device: &Device) -> Self {
        checked(cfg);
        Self {
            l1: init.linear(cfg.thought_dim, cfg.attention_hidden, device),
            l2: init.linear(cfg.attention_hidden, 1, device),
        }
    }

    /// Pre-sigmoid scores, `[B, 1]` (train with BCE-with-logits for numerical stability).
    pub fn logits(&self, h: Tensor<2>) -> Tensor<2> {
        self.l2.forward(linear_relu(&self.l1, h))
    }

    /// Communication probabilities `p`, `[B, 1]`.
    pub fn probs(&self, h: Tensor<2>) -> Tensor<2> {
        sigmoid(self.logits(h))
    }

    /// Mean binary cross-entropy against soft labels `y ∈ [0, 1]` (`[B, 1]`, the normalised ΔQ),
    /// in the overflow-free form `max(x, 0) − x·y + ln(1 + e^{−|x|})` on the logits `x`.
    pub fn bce_loss(&self, h: Tensor<2>, labels: Tensor<2>) -> Tensor<1> {
        let x = self.logits(h);
        (relu(x.clone()) - x.clone() * labels + x.abs().neg().exp().log1p()).mean()
    }
}

impl TeamNets {
    /// Actor, critic and attention unit drawn in that order from one stream seeded by `seed`:
    /// the same seed gives the same networks whatever else the process runs.
    pub fn new(cfg: &ModelConfig, seed: u64, device: &Device) -> Self {
        let mut init = ParamInit::new(seed);
        Self {
            actor: ActorNet::init(cfg, &mut init, device),
            critic: Critic::init(cfg, &mut init, device),
            attention: Attention::init(cfg, &mut init, device),
        }
    }
}
