//! Checks that go beyond decoding (which `proto` did): the message belongs to this run and to a
//! known team, its sizes match that team's networks, and its actor field matches its key.
//! Then converts wire steps into replay joint steps.

use atoc_model::Group;
use atoc_proto::ExperienceBatch;

use crate::replay::JointStep;

/// Why a decoded message was still refused; counted by `reason()` in the learner status.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reject {
    #[error("bad key: {0}")]
    Key(String),
    #[error("unknown team {0:?}")]
    UnknownTeam(String),
    #[error("shape mismatch: {0}")]
    Shape(String),
    #[error("ΔQ backlog full: the oldest waiting batch was dropped")]
    Backlog,
    #[error("value outside its bound: {0}")]
    Extreme(String),
    #[error("group too large: {0}")]
    GroupSize(String),
    #[error("the limiter's allowance and overshoot are used up: batch refused")]
    OverLimit,
}

impl Reject {
    pub fn reason(&self) -> &'static str {
        match self {
            Reject::Key(_) => "key",
            Reject::UnknownTeam(_) => "unknown_team",
            Reject::Shape(_) => "shape_mismatch",
            Reject::Backlog => "delta_q_backlog",
            Reject::Extreme(_) => "extreme_value",
            Reject::GroupSize(_) => "group_size",
            Reject::OverLimit => "over_limit",
        }
    }
}

/// Largest magnitude accepted per field (docs/protocol.md, "Value bounds"): far above anything a
/// world or network produces, far below what overflows a squared error or an Adam moment in f32.
/// Observations and rewards of the three worlds are of order 1 to 10; actions are clipped to [-1, 1];
/// thoughts are ReLU outputs of a 256-wide layer; ΔQ is a difference of two Q values.
pub mod bounds {
    pub const OBSERVATION: f32 = 1e3;
    pub const ACTION: f32 = 1.0;
    pub const REWARD: f32 = 1e3;
    pub const THOUGHT: f32 = 1e4;
    pub const DELTA_Q: f32 = 1e3;
}

/// Refuses `values` if one lies outside `±bound` (the protocol already refused non-finite ones).
pub fn within(field: &str, values: &[f32], bound: f32) -> Result<(), Reject> {
    match values.iter().position(|v| v.abs() > bound) {
        None => Ok(()),
        Some(i) => Err(Reject::Extreme(format!(
            "{field}[{i}] = {} is outside ±{bound}",
            values[i]
        ))),
    }
}

/// `(team, actor)` of an `exp`/`dq` key of this run whose actor segment matches the message.
pub fn stream_of(key: &str, run: &str, msg_actor: &str) -> Result<(String, String), Reject> {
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
pub struct Fit {
    pub n_agents: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub slots: usize,
    pub max_group: usize,
}

/// The batch's steps as replay entries, if they fit the team.
pub fn joint_steps(b: &ExperienceBatch, fit: Fit) -> Result<Vec<JointStep>, Reject> {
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
            groups: s
                .groups
                .iter()
                .map(|g| Group {
                    initiator: g.initiator as usize,
                    members: g.members.iter().map(|&m| m as usize).collect(),
                })
                .collect(),
            neighbours: if slots > 0 {
                s.neighbours.clone().into()
            } else {
                Box::new([])
            },
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_of_other_runs_or_actors_are_refused() {
        assert_eq!(
            stream_of("atoc/r1/exp/agents/a0", "r1", "a0").unwrap(),
            ("agents".into(), "a0".into())
        );
        assert_eq!(
            stream_of("atoc/r2/exp/agents/a0", "r1", "a0")
                .unwrap_err()
                .reason(),
            "key"
        );
        assert_eq!(
            stream_of("atoc/r1/exp/agents/a0", "r1", "a1")
                .unwrap_err()
                .reason(),
            "key"
        );
        assert_eq!(
            stream_of("atoc/r1/weights/agents", "r1", "a1")
                .unwrap_err()
                .reason(),
            "key"
        );
    }
}
