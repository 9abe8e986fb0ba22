//! What actors send the learner: joint env steps `(O, A, R, O', C)` and ΔQ samples.

use serde::{Deserialize, Serialize};

use crate::array::F32Array;
use crate::codec::Message;
use crate::error::ProtoError;
use crate::keys::last_segment_is;
use crate::limits::{
    MAX_AGENTS, MAX_DIM, MAX_DQ_SAMPLES, MAX_GROUPS_PER_STEP, MAX_NEIGHBOUR_SLOTS,
    MAX_STEPS_PER_BATCH,
};
use crate::validate::{check_len, check_range, check_schema, validate_name};

/// The team whose stream paces a run: env steps, episodes and sequence numbers are counted on
/// its batches. Every team sees every env step, so one team suffices; the first in the world's
/// order is the one every scenario has.
pub const PACE_TEAM: usize = 0;

/// One communication group: agent indices in the order the channel saw them, initiator first.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Group {
    pub initiator: u32,
    pub members: Vec<u32>,
}

impl Group {
    /// A group of agent indices (an index is below [`crate::limits::MAX_AGENTS`], so it fits u32).
    pub fn from_indices(initiator: usize, members: &[usize]) -> Self {
        Group {
            initiator: initiator as u32,
            members: members.iter().map(|&m| m as u32).collect(),
        }
    }

    /// The members as indices, in channel order.
    pub fn member_indices(&self) -> Vec<usize> {
        self.members.iter().map(|&m| m as usize).collect()
    }
}

/// One joint step of one env: every agent's transition plus the groups in force.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Step {
    /// `[n_agents, obs_dim]`
    pub obs: F32Array,
    /// `[n_agents, act_dim]`, the actions actually taken (with exploration noise)
    pub actions: F32Array,
    /// `[n_agents]`
    pub rewards: F32Array,
    /// `[n_agents, obs_dim]`
    pub next_obs: F32Array,
    /// The episode ended in a terminal state: do not bootstrap.
    pub terminal: bool,
    /// The episode was cut by its time limit: still bootstrap.
    pub truncated: bool,
    /// Groups in the order the channel processed them (empty: nobody communicated).
    pub groups: Vec<Group>,
    /// `[n_agents × K]`, row-major: each agent's K nearest observed teammates, nearest first;
    /// `n_agents` marks an empty slot. Empty when the run's critic needs no neighbours (and then
    /// not written at all, so such steps encode as before this field existed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub neighbours: Vec<u32>,
}

impl Step {
    /// Neighbour slots per agent (0 when none were sent).
    pub fn neighbour_slots(&self, n_agents: u32) -> usize {
        self.neighbours.len() / (n_agents.max(1) as usize)
    }
}

/// A run of consecutive joint steps from one env of one actor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperienceBatch {
    pub schema: u16,
    pub actor: String,
    /// Per actor, +1 for every batch it sends (all envs share the counter), starting at 0.
    pub seq: u64,
    pub env: u32,
    pub episode: u64,
    pub policy_version: u64,
    pub n_agents: u32,
    pub obs_dim: u32,
    pub act_dim: u32,
    pub steps: Vec<Step>,
}

impl ExperienceBatch {
    /// Agent transitions carried (`steps × n_agents`): what the replay capacity counts.
    pub fn agent_transitions(&self) -> u64 {
        self.steps.len() as u64 * u64::from(self.n_agents)
    }
}

impl Message for ExperienceBatch {
    const NAME: &'static str = "ExperienceBatch";

    fn schema(&self) -> u16 {
        self.schema
    }

    fn validate(&self) -> Result<(), ProtoError> {
        check_schema(Self::NAME, self.schema)?;
        validate_name("actor", &self.actor)?;
        check_range(
            || "n_agents".into(),
            self.n_agents.into(),
            1,
            MAX_AGENTS.into(),
        )?;
        check_range(|| "obs_dim".into(), self.obs_dim.into(), 1, MAX_DIM.into())?;
        check_range(|| "act_dim".into(), self.act_dim.into(), 1, MAX_DIM.into())?;
        check_len(
            || "steps.len".into(),
            self.steps.len(),
            1,
            MAX_STEPS_PER_BATCH,
        )?;
        let mut seen = GroupScratch::new(self.n_agents);
        for (i, step) in self.steps.iter().enumerate() {
            self.validate_step(i, step, &mut seen)?;
        }
        Ok(())
    }

    fn check_key(&self, key: &str) -> Result<(), ProtoError> {
        last_segment_is(key, "actor", &self.actor)
    }

    fn size_hint(&self) -> usize {
        let per_step =
            self.n_agents as usize * (2 * self.obs_dim as usize + self.act_dim as usize + 1) * 4;
        256 + self.steps.len() * (per_step + 64 + 16 * self.n_agents as usize)
    }
}

impl ExperienceBatch {
    fn validate_step(
        &self,
        i: usize,
        step: &Step,
        seen: &mut GroupScratch,
    ) -> Result<(), ProtoError> {
        let (n, od, ad) = (
            u64::from(self.n_agents),
            u64::from(self.obs_dim),
            u64::from(self.act_dim),
        );
        step.obs.check(|| format!("steps[{i}].obs"), &[n, od])?;
        step.actions
            .check(|| format!("steps[{i}].actions"), &[n, ad])?;
        step.rewards.check(|| format!("steps[{i}].rewards"), &[n])?;
        step.next_obs
            .check(|| format!("steps[{i}].next_obs"), &[n, od])?;
        validate_neighbours(i, step, self.n_agents)?;
        validate_groups(&step.groups, self.n_agents, seen, &|| {
            format!("steps[{i}].groups")
        })
    }
}

fn validate_neighbours(i: usize, step: &Step, n_agents: u32) -> Result<(), ProtoError> {
    let len = step.neighbours.len();
    let n = n_agents as usize;
    if !len.is_multiple_of(n) || len / n > MAX_NEIGHBOUR_SLOTS {
        return Err(ProtoError::Invalid {
            field: format!("steps[{i}].neighbours"),
            detail: format!(
                "{len} entries: must be n_agents ({n}) × K with K in 0..={MAX_NEIGHBOUR_SLOTS}"
            ),
        });
    }
    let k = len / n;
    for (at, &j) in step.neighbours.iter().enumerate() {
        if j > n_agents || j as usize == at / k.max(1) {
            return Err(ProtoError::Invalid {
                field: format!("steps[{i}].neighbours[{at}]"),
                detail: format!(
                    "{j}: must be another agent's index < {n_agents}, or {n_agents} for an empty slot"
                ),
            });
        }
    }
    Ok(())
}

/// Reusable marks for duplicate detection: `mark[agent] == stamp` means "seen in this scope".
/// Bumping the stamp clears all marks in O(1), so a whole batch costs one allocation.
struct GroupScratch {
    member_mark: Vec<u32>,
    initiator_mark: Vec<u32>,
    stamp: u32,
}

impl GroupScratch {
    fn new(n_agents: u32) -> Self {
        GroupScratch {
            member_mark: vec![0; n_agents as usize],
            initiator_mark: vec![0; n_agents as usize],
            stamp: 0,
        }
    }

    fn next_stamp(&mut self) -> u32 {
        self.stamp += 1;
        self.stamp
    }
}

/// The group rules for one step's groups on their own (the live view's groups).
pub(crate) fn validate_group_list(
    groups: &[Group],
    n_agents: u32,
    field: &dyn Fn() -> String,
) -> Result<(), ProtoError> {
    validate_groups(groups, n_agents, &mut GroupScratch::new(n_agents), field)
}

fn validate_groups(
    groups: &[Group],
    n_agents: u32,
    seen: &mut GroupScratch,
    field: &dyn Fn() -> String,
) -> Result<(), ProtoError> {
    let max_groups = MAX_GROUPS_PER_STEP.min(n_agents as usize);
    check_len(|| format!("{}.len", field()), groups.len(), 0, max_groups)?;
    let step_stamp = seen.next_stamp();
    for (g, group) in groups.iter().enumerate() {
        let at = || format!("{}[{g}]", field());
        let bad = |detail: String| ProtoError::Group {
            field: at(),
            detail,
        };
        check_len(
            || format!("{}.members.len", at()),
            group.members.len(),
            1,
            n_agents as usize,
        )?;
        if group.members[0] != group.initiator {
            return Err(bad(format!(
                "members[0] = {} but initiator = {}; the initiator must come first",
                group.members[0], group.initiator
            )));
        }
        if group.initiator >= n_agents {
            return Err(bad(format!(
                "initiator {} is not < n_agents = {n_agents}",
                group.initiator
            )));
        }
        let init = group.initiator as usize;
        if seen.initiator_mark[init] == step_stamp {
            return Err(bad(format!(
                "agent {} already initiated an earlier group in this step",
                group.initiator
            )));
        }
        seen.initiator_mark[init] = step_stamp;
        let group_stamp = seen.next_stamp();
        for (k, &m) in group.members.iter().enumerate() {
            if m >= n_agents {
                return Err(bad(format!(
                    "members[{k}] = {m} is not < n_agents = {n_agents}"
                )));
            }
            if seen.member_mark[m as usize] == group_stamp {
                return Err(bad(format!(
                    "agent {m} appears twice (again at members[{k}])"
                )));
            }
            seen.member_mark[m as usize] = group_stamp;
        }
    }
    Ok(())
}

/// The `(h_i, ΔQ_i)` samples of one actor-episode, for the attention unit's classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeltaQBatch {
    pub schema: u16,
    pub actor: String,
    pub episode: u64,
    pub policy_version: u64,
    pub thought_dim: u32,
    /// `[k, thought_dim]`: the initiators' thoughts `h_i`
    pub thoughts: F32Array,
    /// `[k]`: `ΔQ_i` for the same initiators, unnormalised
    pub delta_q: F32Array,
}

impl DeltaQBatch {
    /// Number of samples `k`.
    pub fn len(&self) -> usize {
        self.delta_q.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Message for DeltaQBatch {
    const NAME: &'static str = "DeltaQBatch";

    fn schema(&self) -> u16 {
        self.schema
    }

    fn validate(&self) -> Result<(), ProtoError> {
        check_schema(Self::NAME, self.schema)?;
        validate_name("actor", &self.actor)?;
        check_range(
            || "thought_dim".into(),
            self.thought_dim.into(),
            1,
            MAX_DIM.into(),
        )?;
        let k = self.delta_q.shape.first().copied().unwrap_or(0);
        check_len(|| "delta_q.shape[0]".into(), k as usize, 0, MAX_DQ_SAMPLES)?;
        let k = u64::from(k);
        self.delta_q.check(|| "delta_q".into(), &[k])?;
        self.thoughts
            .check(|| "thoughts".into(), &[k, self.thought_dim.into()])
    }

    fn check_key(&self, key: &str) -> Result<(), ProtoError> {
        last_segment_is(key, "actor", &self.actor)
    }

    fn size_hint(&self) -> usize {
        256 + (self.thoughts.data.len() + self.delta_q.data.len()) * 4
    }
}
