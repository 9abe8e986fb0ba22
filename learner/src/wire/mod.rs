//! The learner's one adapter to the wire (docs/protocol.md): every check that goes beyond
//! decoding (which `proto` did: the message belongs to this run and to a known team, its sizes
//! and values fit that team, its actor field matches its key), every conversion between messages
//! and the core's domain values, and the assembly of what the learner publishes (`Weights`,
//! `LearnerStatus`). The core (core/) knows none of it.

use std::collections::BTreeMap;

use atoc_model::{Group, Method};
use atoc_proto::{DeltaQBatch, ExperienceBatch, LearnerStatus, Weights, bounds};

use crate::core::{DeltaQSamples, Experience, Health, LearnerCore, Published, Refusal, TeamSpec};
use crate::replay::JointStep;

/// Checks and converts what arrives for the core, counting what it refuses by reason.
#[derive(Debug, Clone)]
pub struct Intake {
    run: String,
    rejected: BTreeMap<&'static str, u64>,
}

impl Intake {
    /// The intake of run `run` (messages of other runs are refused).
    pub fn new(run: &str) -> Self {
        Self {
            run: run.to_string(),
            rejected: BTreeMap::new(),
        }
    }

    /// Hands an experience batch that arrived under `key` to the core; a refusal, the wire's or
    /// the core's, is counted under its reason.
    pub fn experience(
        &mut self,
        core: &mut LearnerCore,
        key: &str,
        m: &ExperienceBatch,
    ) -> Result<(), Reject> {
        let e = self.checked(experience(&self.run, core.teams(), key, m))?;
        Ok(core.ingest_experience(e)?)
    }

    /// Hands an actor-episode's ΔQ that arrived under `key` to the core; a refusal is counted.
    pub fn delta_q(
        &mut self,
        core: &mut LearnerCore,
        key: &str,
        m: DeltaQBatch,
    ) -> Result<(), Reject> {
        let d = self.checked(delta_q(&self.run, core.teams(), key, m))?;
        core.ingest_delta_q(d);
        Ok(())
    }

    fn checked<T>(&mut self, r: Result<T, Reject>) -> Result<T, Reject> {
        r.inspect_err(|r| *self.rejected.entry(r.reason()).or_default() += 1)
    }

    /// Messages refused so far for `reason`, by this intake or by `core`.
    pub fn rejected(&self, core: &LearnerCore, reason: &str) -> u64 {
        self.rejected.get(reason).copied().unwrap_or(0) + core.refused(reason)
    }

    /// The status actors pace themselves by. `transport_rejected` adds what the subscribers
    /// refused before decoding finished; roll-backs are reported among the refusals, as
    /// docs/protocol.md lists them. `updates_per_s`, `steps_per_s` and `losses` are the
    /// service's to fill.
    pub fn status(
        &self,
        core: &LearnerCore,
        transport_rejected: BTreeMap<String, u64>,
    ) -> LearnerStatus {
        let h = core.health();
        let mut rejected = transport_rejected;
        let ours = self.rejected.iter().chain(&h.refused).chain(&h.rollbacks);
        for (k, v) in ours {
            *rejected.entry((*k).to_string()).or_default() += v;
        }
        status(&h, rejected)
    }
}

fn status(h: &Health, rejected: BTreeMap<String, u64>) -> LearnerStatus {
    let c = h.counters;
    LearnerStatus {
        schema: atoc_proto::SCHEMA,
        version: c.version,
        updates: c.updates,
        buffer_fill: h.buffer_fill,
        buffer_capacity: h.buffer_capacity,
        per_actor: h
            .senders
            .iter()
            .map(|(name, s)| {
                let counts = atoc_proto::ActorCounts {
                    batches: s.batches,
                    steps: s.steps,
                    last_seq: s.last_seq,
                };
                (name.clone(), counts)
            })
            .collect(),
        updates_per_s: 0.0,
        steps_per_s: 0.0,
        rejected,
        allowed_steps: h.allowed_steps,
        env_steps: c.env_steps,
        episodes: c.episodes,
        warming_up: h.warming_up,
        seq_gaps: h.seq_gaps,
        attention_updates: h.attention_updates,
        losses: BTreeMap::new(),
    }
}

/// One `Weights` message per team from a published version.
pub fn weights(method: Method, teams: &[TeamSpec], p: Published) -> Vec<Weights> {
    teams
        .iter()
        .zip(p.teams)
        .map(|(t, tensors)| {
            let tensors = tensors
                .into_iter()
                .map(|t| atoc_proto::NamedTensor::from_dims(t.name, &t.shape, t.data))
                .collect();
            Weights::new(p.version, method.as_str(), &t.name, tensors)
        })
        .collect()
}

/// The team index and actor of a message on a stream key, checked against the message's actor.
fn team_of(
    run: &str,
    teams: &[TeamSpec],
    key: &str,
    actor: &str,
) -> Result<(usize, String), Reject> {
    let (team, actor) = stream_of(key, run, actor)?;
    let ti = teams
        .iter()
        .position(|t| t.name == team)
        .ok_or(Reject::UnknownTeam(team))?;
    Ok((ti, actor))
}

fn experience(
    run: &str,
    teams: &[TeamSpec],
    key: &str,
    m: &ExperienceBatch,
) -> Result<Experience, Reject> {
    let (team, actor) = team_of(run, teams, key, &m.actor)?;
    let spec = &teams[team];
    let fit = Fit {
        n_agents: spec.n_agents,
        obs_dim: spec.model.obs_dim,
        act_dim: spec.model.act_dim,
        slots: spec.model.critic_slots(),
        max_group: spec.max_group,
    };
    Ok(Experience {
        team,
        actor,
        seq: m.seq,
        policy_version: m.policy_version,
        steps: joint_steps(m, fit)?,
        episodes_ended: m.steps.iter().filter(|s| s.terminal || s.truncated).count() as u64,
    })
}

fn delta_q(
    run: &str,
    teams: &[TeamSpec],
    key: &str,
    m: DeltaQBatch,
) -> Result<DeltaQSamples, Reject> {
    let (team, actor) = team_of(run, teams, key, &m.actor)?;
    let want = teams[team].model.thought_dim;
    if m.thought_dim as usize != want {
        return Err(Reject::Shape(format!(
            "ΔQ thought_dim {} but team {} thinks in {want}",
            m.thought_dim, teams[team].name
        )));
    }
    within("thoughts", &m.thoughts.data, bounds::THOUGHT)?;
    within("delta_q", &m.delta_q.data, bounds::DELTA_Q)?;
    Ok(DeltaQSamples {
        team,
        actor,
        episode: m.episode,
        thoughts: m.thoughts.data,
        delta_q: m.delta_q.data,
    })
}

fn group(g: &atoc_proto::Group) -> Group {
    Group {
        initiator: g.initiator as usize,
        members: g.member_indices(),
    }
}

/// Why a decoded message was still refused; counted by `reason()` in the learner status.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reject {
    #[error("bad key: {0}")]
    Key(String),
    #[error("unknown team {0:?}")]
    UnknownTeam(String),
    #[error("shape mismatch: {0}")]
    Shape(String),
    #[error("value outside its bound: {0}")]
    Extreme(String),
    #[error("group too large: {0}")]
    GroupSize(String),
    #[error(transparent)]
    Refused(#[from] Refusal),
}

impl Reject {
    pub fn reason(&self) -> &'static str {
        match self {
            Reject::Key(_) => "key",
            Reject::UnknownTeam(_) => "unknown_team",
            Reject::Shape(_) => "shape_mismatch",
            Reject::Extreme(_) => "extreme_value",
            Reject::GroupSize(_) => "group_size",
            Reject::Refused(r) => r.reason(),
        }
    }
}

/// Refuses `values` if one lies outside `±bound` (the protocol already refused non-finite ones).
fn within(field: &str, values: &[f32], bound: f32) -> Result<(), Reject> {
    match bounds::first_outside(values, bound) {
        None => Ok(()),
        Some((i, v)) => Err(Reject::Extreme(format!(
            "{field}[{i}] = {v} is outside ±{bound}"
        ))),
    }
}

/// `(team, actor)` of an `exp`/`dq` key of this run whose actor segment matches the message.
fn stream_of(key: &str, run: &str, msg_actor: &str) -> Result<(String, String), Reject> {
    let k = atoc_proto::keys::parse_stream_key(key).map_err(|e| Reject::Key(e.to_string()))?;
    if k.run != run {
        return Err(Reject::Key(format!(
            "{key}: run {:?} is not this run {run:?}",
            k.run
        )));
    }
    if k.actor != msg_actor {
        return Err(Reject::Key(format!(
            "{key}: message says actor {msg_actor:?}"
        )));
    }
    Ok((k.team.to_string(), k.actor.to_string()))
}

/// What a team's batches must fit: its sizes, the neighbour slots its critic reads (0: any sent
/// are dropped) and the largest group the run forms (an initiator and its `m` collaborators).
#[derive(Debug, Clone, Copy)]
struct Fit {
    n_agents: usize,
    obs_dim: usize,
    act_dim: usize,
    slots: usize,
    max_group: usize,
}

/// The batch's steps as replay entries, if they fit the team.
fn joint_steps(b: &ExperienceBatch, fit: Fit) -> Result<Vec<JointStep>, Reject> {
    let Fit {
        n_agents,
        obs_dim,
        act_dim,
        slots,
        max_group,
    } = fit;
    let got = (b.n_agents as usize, b.obs_dim as usize, b.act_dim as usize);
    if got != (n_agents, obs_dim, act_dim) {
        return Err(Reject::Shape(format!(
            "batch from {} has (n_agents, obs_dim, act_dim) = {got:?}, the team has {:?}",
            b.actor,
            (n_agents, obs_dim, act_dim)
        )));
    }
    if let Some(s) = b
        .steps
        .iter()
        .find(|s| slots > 0 && s.neighbour_slots(b.n_agents) != slots)
    {
        return Err(Reject::Shape(format!(
            "batch from {} has {} neighbour slots per agent, the team's critic reads {slots}",
            b.actor,
            s.neighbour_slots(b.n_agents)
        )));
    }
    if let Some(g) = b
        .steps
        .iter()
        .flat_map(|s| &s.groups)
        .find(|g| g.members.len() > max_group)
    {
        return Err(Reject::GroupSize(format!(
            "batch from {} has a group of {} members, this run's groups have at most {max_group}",
            b.actor,
            g.members.len()
        )));
    }
    for s in &b.steps {
        within("obs", &s.obs.data, bounds::OBSERVATION)?;
        within("next_obs", &s.next_obs.data, bounds::OBSERVATION)?;
        within("actions", &s.actions.data, bounds::ACTION)?;
        within("rewards", &s.rewards.data, bounds::REWARD)?;
    }
    Ok(b.steps
        .iter()
        .map(|s| JointStep {
            obs: s.obs.data.clone().into(),
            actions: s.actions.data.clone().into(),
            rewards: s.rewards.data.clone().into(),
            next_obs: s.next_obs.data.clone().into(),
            terminal: s.terminal,
            groups: s.groups.iter().map(group).collect(),
            neighbours: if slots > 0 {
                s.neighbours.clone().into()
            } else {
                Box::new([])
            },
        })
        .collect())
}

#[cfg(test)]
mod tests;
