//! What the learner's core takes and gives: domain values, no message formats.

use std::collections::BTreeMap;

use atoc_model::NamedTensor;

use crate::replay::JointStep;
use crate::senders::SenderCounts;
use crate::trainer::AttentionStats;

/// A batch of joint steps from one actor on one team's stream, already checked against the
/// team's sizes and value bounds (the service's adapter did that).
#[derive(Debug, Clone)]
pub struct Experience {
    pub team: usize,
    pub actor: String,
    pub seq: u64,
    /// The weights version the actor acted with.
    pub policy_version: u64,
    pub steps: Vec<JointStep>,
    /// Steps of the batch that ended an episode (terminal or cut by the time limit).
    pub episodes_ended: u64,
}

/// One actor-episode's ΔQ samples for an attention step: `thoughts` row-major, one row of the
/// team's thought size per entry of `delta_q`.
#[derive(Debug, Clone)]
pub struct DeltaQSamples {
    pub team: usize,
    pub actor: String,
    pub episode: u64,
    pub thoughts: Vec<f32>,
    pub delta_q: Vec<f32>,
}

/// Why the core refused a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("the limiter's allowance and overshoot are used up: batch refused")]
    OverLimit,
}

impl Refusal {
    pub fn reason(&self) -> &'static str {
        match self {
            Refusal::OverLimit => "over_limit",
        }
    }
}

/// ΔQ batches dropped because the backlog was full (a reason beside [`Refusal`]'s).
pub const BACKLOG: &str = "delta_q_backlog";

/// A new version of every team's online networks, in team order: what the service publishes.
#[derive(Debug, Clone)]
pub struct Published {
    pub version: u64,
    pub teams: Vec<Vec<NamedTensor>>,
}

/// What the core can say about itself: the substance of the learner's status.
#[derive(Debug, Clone)]
pub struct Health {
    pub counters: Counters,
    /// Agent transitions in the pacing team's replay, and its capacity.
    pub buffer_fill: u64,
    pub buffer_capacity: u64,
    pub senders: BTreeMap<String, SenderCounts>,
    pub seq_gaps: u64,
    /// Joint steps the actors together may have sent so far (`u64::MAX` in warm-up).
    pub allowed_steps: u64,
    pub warming_up: bool,
    pub attention_updates: u64,
    /// Batches refused or dropped, by reason (`over_limit`, `delta_q_backlog`).
    pub refused: BTreeMap<&'static str, u64>,
    /// Roll-backs to the last finite networks, by cause (`non_finite_update`,
    /// `non_finite_weights`): not refusals of anything a peer sent.
    pub rollbacks: BTreeMap<&'static str, u64>,
}

/// Counters that survive a resume.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Counters {
    pub updates: u64,
    pub version: u64,
    pub env_steps: u64,
    pub episodes: u64,
}

/// Sums over the current metrics interval (what the service turns into an `interval` line).
#[derive(Debug, Default, Clone)]
pub struct IntervalSums {
    pub updates: u64,
    pub env_steps: u64,
    pub agent_steps: u64,
    pub critic: f64,
    pub actor: f64,
    pub q: f64,
    /// Team-updates the three sums above average over.
    pub team_updates: u64,
    pub attention: f64,
    pub attention_n: u64,
    pub lag_sum: f64,
    pub lag_n: u64,
}

/// What one `step()` did.
#[derive(Debug, Clone)]
pub enum Work {
    /// One update of every team: Algorithm 1's critic and actor steps for both phases, then the
    /// targets.
    Update,
    /// One attention step on an actor-episode's ΔQ: Algorithm 1's "update the attention
    /// classifier by minimising log loss", done per actor-episode as each one's queue arrives.
    Attention(AttentionDone),
}

/// An attention step and the batch it learned from.
#[derive(Debug, Clone)]
pub struct AttentionDone {
    pub team: String,
    pub actor: String,
    pub episode: u64,
    pub stats: AttentionStats,
}
