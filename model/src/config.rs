//! Network sizes and the training method: what the learner and the actor must agree on.

use std::fmt;
use std::str::FromStr;

/// What fills the `h̃` slot of an agent that is in no group (docs/architecture.md "Grouping", rule 4).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoneRule {
    /// The agent runs through the channel as a group of one, so `h̃` is always an LSTM output in
    /// (−1, 1), grouped or not, and `μ_II` cannot learn to ignore the slot by telling them apart.
    #[default]
    Channel,
    /// `h̃ = h` (unbounded ReLU values where grouped agents have LSTM outputs): the rule before,
    /// kept to measure against.
    Identity,
}

/// What the critic sees (docs/architecture.md "Critic variants").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticKind {
    /// The paper's `Q(o_i, a_i)`: it cannot tell what the channel coordinated, so the actor
    /// gradient drives the communicating and the lone policy to the same action.
    #[default]
    Local,
    /// `Q(o_i, a_i, o_N(i), a_N(i))` over the agent's `critic_neighbours` nearest observed
    /// same-team agents: an action's value depends on what the neighbours do, so coordinating
    /// through the channel can be credited. Centralised training, decentralised execution.
    Neighbours,
}

/// What the channel reads for each group member (docs/architecture.md "Channel input").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChannelInput {
    /// The paper's: the members' thoughts, one sequence per group.
    #[default]
    Thoughts,
    /// Each member's thought with its position relative to the receiving member, one sequence
    /// per receiver (a group of k runs k sequences). A scout's landmark offsets then become the
    /// receiver's by one addition, which the paper's channel would have to learn to compose
    /// from absolute positions; it costs k times the channel's arithmetic.
    Relative,
}

/// Columns of an observation holding the agent's own position (the world's layout puts
/// `[vx, vy, px, py]` first in every scenario); the relative channel reads them.
pub const OWN_POSITION: std::ops::Range<usize> = 2..4;

/// Sizes of one team's networks. Defaults are the paper's (docs/architecture.md "Model").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelConfig {
    /// Observation size per agent (set by the scenario).
    pub obs_dim: usize,
    /// Action size per agent (2 for the particle world).
    pub act_dim: usize,
    /// Thought `h` size, output of actor part I and of the channel.
    pub thought_dim: usize,
    /// Hidden layer of actor part I.
    pub encoder_hidden: usize,
    /// The two hidden layers of actor part II.
    pub policy_hidden: [usize; 2],
    /// The two hidden layers of the critic.
    pub critic_hidden: [usize; 2],
    /// Hidden layer of the attention unit.
    pub attention_hidden: usize,
    /// LSTM units per direction; the channel output (2 × this) replaces the thought.
    pub lstm_hidden: usize,
    /// `h̃` of agents in no group.
    pub lone: LoneRule,
    pub critic: CriticKind,
    /// Neighbour slots of a `neighbours` critic (nearest first; fewer are zero-padded).
    pub critic_neighbours: usize,
    /// Trailing observation floats only the critic reads (set by the scenario: a privileged
    /// block for centralised training); the actor's encoder reads the first
    /// `obs_dim − critic_only_dims`. 0 by default.
    pub critic_only_dims: usize,
    /// What the channel reads per member.
    pub channel_input: ChannelInput,
}

/// Most neighbour slots a critic may have.
pub const MAX_CRITIC_NEIGHBOURS: usize = 16;

/// Upper bound on every layer size; far above anything sensible, it only catches garbage input.
pub const MAX_LAYER: usize = 1 << 16;

/// A config field out of its allowed range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("model config: {field} = {value} is invalid: {allowed}")]
pub struct ConfigError {
    pub field: &'static str,
    pub value: String,
    pub allowed: String,
}

impl ModelConfig {
    /// The paper's sizes for the given observation and action sizes.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            thought_dim: 128,
            encoder_hidden: 256,
            policy_hidden: [256, 128],
            critic_hidden: [512, 256],
            attention_hidden: 64,
            lstm_hidden: 64,
            lone: LoneRule::default(),
            critic: CriticKind::default(),
            critic_neighbours: 3,
            critic_only_dims: 0,
            channel_input: ChannelInput::default(),
        }
    }

    /// Floats per member the channel reads: the thought, and with the relative input the
    /// member's 2-d offset to the receiver.
    pub fn channel_input_dim(&self) -> usize {
        match self.channel_input {
            ChannelInput::Thoughts => self.thought_dim,
            ChannelInput::Relative => self.thought_dim + OWN_POSITION.len(),
        }
    }

    /// Neighbour slots the critic reads: 0 for the local critic.
    pub fn critic_slots(&self) -> usize {
        match self.critic {
            CriticKind::Local => 0,
            CriticKind::Neighbours => self.critic_neighbours,
        }
    }

    /// Checks every size is in `1..=MAX_LAYER` and that the channel output fits the thought.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let sizes = [
            ("obs_dim", self.obs_dim),
            ("act_dim", self.act_dim),
            ("thought_dim", self.thought_dim),
            ("encoder_hidden", self.encoder_hidden),
            ("policy_hidden[0]", self.policy_hidden[0]),
            ("policy_hidden[1]", self.policy_hidden[1]),
            ("critic_hidden[0]", self.critic_hidden[0]),
            ("critic_hidden[1]", self.critic_hidden[1]),
            ("attention_hidden", self.attention_hidden),
            ("lstm_hidden", self.lstm_hidden),
        ];
        for (field, value) in sizes {
            if !(1..=MAX_LAYER).contains(&value) {
                return Err(ConfigError {
                    field,
                    value: value.to_string(),
                    allowed: format!("must be in 1..={MAX_LAYER}"),
                });
            }
        }
        if self.critic == CriticKind::Neighbours
            && !(1..=MAX_CRITIC_NEIGHBOURS).contains(&self.critic_neighbours)
        {
            return Err(ConfigError {
                field: "critic_neighbours",
                value: self.critic_neighbours.to_string(),
                allowed: format!(
                    "must be in 1..={MAX_CRITIC_NEIGHBOURS} for the neighbours critic"
                ),
            });
        }
        if self.critic_only_dims >= self.obs_dim {
            return Err(ConfigError {
                field: "critic_only_dims",
                value: self.critic_only_dims.to_string(),
                allowed: format!(
                    "must be below obs_dim = {} (the actor must observe something)",
                    self.obs_dim
                ),
            });
        }
        if self.channel_input == ChannelInput::Relative && self.obs_dim < OWN_POSITION.end {
            return Err(ConfigError {
                field: "obs_dim",
                value: self.obs_dim.to_string(),
                allowed: format!(
                    "must be at least {} for the relative channel (it reads the own position)",
                    OWN_POSITION.end
                ),
            });
        }
        // An agent in several groups feeds its channel output back in as a thought.
        if 2 * self.lstm_hidden != self.thought_dim {
            return Err(ConfigError {
                field: "lstm_hidden",
                value: self.lstm_hidden.to_string(),
                allowed: format!(
                    "must be thought_dim / 2 = {} (the bi-LSTM output replaces the thought)",
                    self.thought_dim as f64 / 2.0
                ),
            });
        }
        Ok(())
    }
}

/// Which algorithm a team's networks implement. All share actor and critic; they differ in how
/// the integrated thought `h̃` is made. "ATOC w/o comm" is `Atoc` run with `CommPlan::none()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Atoc,
    Ddpg,
    CommNet,
    BiCNet,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::Atoc, Method::Ddpg, Method::CommNet, Method::BiCNet];

    pub fn as_str(self) -> &'static str {
        match self {
            Method::Atoc => "atoc",
            Method::Ddpg => "ddpg",
            Method::CommNet => "commnet",
            Method::BiCNet => "bicnet",
        }
    }

    /// Whether the method uses the attention unit and dynamic groups.
    pub fn uses_attention(self) -> bool {
        self == Method::Atoc
    }

    /// Whether every agent communicates with its whole team at every step (CommNet, BiCNet).
    pub fn communicates_with_all(self) -> bool {
        matches!(self, Method::CommNet | Method::BiCNet)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An unknown method name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method {0:?}: expected one of atoc, ddpg, commnet, bicnet")]
pub struct UnknownMethod(pub String);

impl FromStr for Method {
    type Err = UnknownMethod;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| UnknownMethod(s.to_string()))
    }
}
