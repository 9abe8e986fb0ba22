//! Progress reports: actors put theirs about once a second, the learner answers queries for its own.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::codec::Message;
use crate::error::ProtoError;
use crate::keys::last_segment_is;
use crate::limits::MAX_MAP_ENTRIES;
use crate::validate::{check_finite_f64, check_len, check_schema, validate_label, validate_name};

/// An actor's progress and the policy version it is running.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorStatus {
    pub schema: u16,
    pub actor: String,
    /// Joint env steps taken, over all envs.
    pub steps: u64,
    pub episodes: u64,
    /// Mean return over recent episodes (0 before the first one ends).
    pub recent_return: f64,
    /// Scenario metrics of recent episodes (`collisions`, `landmarks_occupied`, ...).
    pub metrics: BTreeMap<String, f64>,
    pub version_in_use: u64,
    /// The actor is held back by the learner's samples-per-insert limit.
    pub waiting: bool,
    /// Episodes finished since the previous status, one report per env and team; the learner
    /// writes them to `metrics.jsonl`. (Added by the lead for the training loop.)
    pub finished: Vec<EpisodeReport>,
    /// Live-view frames put since the actor started (0 while nobody watches). Absent in
    /// statuses from before the live view: read as 0.
    #[serde(default)]
    pub view_frames: u64,
}

/// One finished episode of one env and team, as an actor saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeReport {
    pub team: String,
    pub env: u32,
    /// Per-env episode counter of this actor.
    pub episode: u64,
    /// Policy version the episode was played with (0: the actor's own initial networks).
    pub policy_version: u64,
    /// Mean over the team's agents of their summed reward.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Share of agent-steps spent in a communication group.
    pub comm_rate: f64,
    /// The scenario's metrics for the episode.
    pub metrics: BTreeMap<String, f64>,
}

impl EpisodeReport {
    fn validate(&self, i: usize) -> Result<(), ProtoError> {
        validate_name("team", &self.team)?;
        check_finite_f64(|| format!("finished[{i}].return"), self.ret)?;
        check_finite_f64(|| format!("finished[{i}].comm_rate"), self.comm_rate)?;
        check_len(
            || format!("finished[{i}].metrics.len"),
            self.metrics.len(),
            0,
            MAX_MAP_ENTRIES,
        )?;
        for (name, &value) in &self.metrics {
            validate_label("metric", name)?;
            check_finite_f64(|| format!("finished[{i}].metrics[{name}]"), value)?;
        }
        Ok(())
    }
}

impl Message for ActorStatus {
    const NAME: &'static str = "ActorStatus";

    fn schema(&self) -> u16 {
        self.schema
    }

    fn validate(&self) -> Result<(), ProtoError> {
        check_schema(Self::NAME, self.schema)?;
        validate_name("actor", &self.actor)?;
        check_finite_f64(|| "recent_return".into(), self.recent_return)?;
        check_len(
            || "metrics.len".into(),
            self.metrics.len(),
            0,
            MAX_MAP_ENTRIES,
        )?;
        for (name, &value) in &self.metrics {
            validate_label("metric", name)?;
            check_finite_f64(|| format!("metrics[{name}]"), value)?;
        }
        check_len(
            || "finished.len".into(),
            self.finished.len(),
            0,
            MAX_MAP_ENTRIES,
        )?;
        for (i, ep) in self.finished.iter().enumerate() {
            ep.validate(i)?;
        }
        Ok(())
    }

    fn check_key(&self, key: &str) -> Result<(), ProtoError> {
        last_segment_is(key, "actor", &self.actor)
    }
}

/// What the learner has received from one actor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ActorCounts {
    pub batches: u64,
    /// Joint env steps received.
    pub steps: u64,
    /// Highest `seq` received.
    pub last_seq: u64,
}

/// The learner's progress; served on `atoc/<run>/status/learner` for `get`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerStatus {
    pub schema: u16,
    /// Version of the latest published weights.
    pub version: u64,
    pub updates: u64,
    /// Agent transitions held in replay.
    pub buffer_fill: u64,
    pub buffer_capacity: u64,
    pub per_actor: BTreeMap<String, ActorCounts>,
    pub updates_per_s: f64,
    /// Joint env steps received per second.
    pub steps_per_s: f64,
    /// Messages refused, by reason (see `ProtoError::reason`).
    pub rejected: BTreeMap<String, u64>,
    /// Samples-per-insert limiter: total joint steps the actors together may have sent so far
    /// (`u64::MAX` during warm-up: no limit).
    pub allowed_steps: u64,
    /// Joint env steps received in all (the sum of `per_actor[*].steps`, kept across a resume).
    pub env_steps: u64,
    /// Episodes finished in the received experience.
    pub episodes: u64,
    /// Still collecting the warm-up episodes: no updates yet.
    pub warming_up: bool,
    /// Experience batches whose `seq` was not the previous one + 1 (lost or reordered data,
    /// or an actor that restarted).
    pub seq_gaps: u64,
    /// Attention-unit updates made from ΔQ batches.
    pub attention_updates: u64,
    /// The latest metrics interval's learner losses by name (`critic_loss`, `actor_loss`,
    /// `q_mean`, `attention_loss`; a name is absent when the interval had none). Absent in
    /// statuses from before it existed: read as empty.
    #[serde(default)]
    pub losses: BTreeMap<String, f64>,
}

impl Message for LearnerStatus {
    const NAME: &'static str = "LearnerStatus";

    fn schema(&self) -> u16 {
        self.schema
    }

    fn validate(&self) -> Result<(), ProtoError> {
        check_schema(Self::NAME, self.schema)?;
        if self.buffer_fill > self.buffer_capacity {
            return Err(ProtoError::OutOfRange {
                field: "buffer_fill".into(),
                value: self.buffer_fill,
                min: 0,
                max: self.buffer_capacity,
            });
        }
        check_rate("updates_per_s", self.updates_per_s)?;
        check_rate("steps_per_s", self.steps_per_s)?;
        check_len(
            || "per_actor.len".into(),
            self.per_actor.len(),
            0,
            MAX_MAP_ENTRIES,
        )?;
        for actor in self.per_actor.keys() {
            validate_name("actor", actor)?;
        }
        check_len(
            || "rejected.len".into(),
            self.rejected.len(),
            0,
            MAX_MAP_ENTRIES,
        )?;
        for reason in self.rejected.keys() {
            validate_label("rejected reason", reason)?;
        }
        check_len(
            || "losses.len".into(),
            self.losses.len(),
            0,
            MAX_MAP_ENTRIES,
        )?;
        for (name, &value) in &self.losses {
            validate_label("loss", name)?;
            check_finite_f64(|| format!("losses[{name}]"), value)?;
        }
        Ok(())
    }

    fn check_key(&self, key: &str) -> Result<(), ProtoError> {
        last_segment_is(key, "status", "learner")
    }
}

fn check_rate(field: &'static str, value: f64) -> Result<(), ProtoError> {
    check_finite_f64(|| field.into(), value)?;
    if value < 0.0 {
        return Err(ProtoError::Invalid {
            field: field.into(),
            detail: format!("rate {value} is negative"),
        });
    }
    Ok(())
}
