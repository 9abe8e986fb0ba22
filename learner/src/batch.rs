//! Turns sampled joint steps into the two training sub-batches of the paper's Algorithm 1:
//! agents that acted alone, and agents that acted after communicating. Group indices are rewritten
//! from per-step agent indices to row indices of the communicating sub-batch.

use std::ops::Range;

use atoc_model::{Group, Method};

use crate::replay::JointStep;

/// Rows of one training phase, row-major, ready to become tensors.
#[derive(Debug, Default, Clone)]
pub struct SubBatch {
    pub rows: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// `γ`-mask: 0 for terminal rows (no bootstrap), 1 otherwise (truncated rows still bootstrap).
    pub not_done: Vec<f32>,
    /// ATOC: the stored groups in sub-batch row indices, in channel order.
    pub groups: Vec<Group>,
    /// CommNet/BiCNet: one segment of rows per joint step.
    pub segments: Vec<Range<usize>>,
    /// The agent (index in its joint step) each row was taken from.
    pub agents: Vec<usize>,
    /// Neighbours critic: each row's place in [`NeighbourBanks`] (`step × n_agents + agent`)…
    pub global_row: Vec<usize>,
    /// …and its K neighbours' places there (`NeighbourBanks::rows` marks an empty slot).
    pub nb_index: Vec<usize>,
}

/// Every agent of every sampled joint step, in `step × n_agents + agent` order: what the
/// neighbours critic reads its neighbours' observations and stored actions from.
#[derive(Debug, Default, Clone)]
pub struct NeighbourBanks {
    pub slots: usize,
    pub rows: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub next_obs: Vec<f32>,
}

impl SubBatch {
    fn push_row(&mut self, s: &JointStep, agent: usize, obs_dim: usize, act_dim: usize) {
        self.obs
            .extend_from_slice(&s.obs[agent * obs_dim..(agent + 1) * obs_dim]);
        self.next_obs
            .extend_from_slice(&s.next_obs[agent * obs_dim..(agent + 1) * obs_dim]);
        self.actions
            .extend_from_slice(&s.actions[agent * act_dim..(agent + 1) * act_dim]);
        self.rewards.push(s.rewards[agent]);
        self.not_done.push(if s.terminal { 0.0 } else { 1.0 });
        self.agents.push(agent);
        self.rows += 1;
    }
}

/// The two phases: `solo` (no communication) and `comm` (through the channel).
#[derive(Debug, Default, Clone)]
pub struct PhaseBatches {
    pub solo: SubBatch,
    pub comm: SubBatch,
    /// Present when the critic reads `slots > 0` neighbours.
    pub neighbours: Option<NeighbourBanks>,
}

/// Splits joint steps by how their agents acted under `method`; with `slots > 0` neighbour
/// slots, also lays out every agent for the neighbours critic.
pub fn split(
    steps: &[&JointStep],
    method: Method,
    n_agents: usize,
    obs_dim: usize,
    act_dim: usize,
    slots: usize,
) -> PhaseBatches {
    let mut out = PhaseBatches::default();
    for s in steps {
        let (solo_start, comm_start) = (out.solo.rows, out.comm.rows);
        match method {
            Method::Ddpg => (0..n_agents).for_each(|i| out.solo.push_row(s, i, obs_dim, act_dim)),
            Method::CommNet | Method::BiCNet => {
                let start = out.comm.rows;
                (0..n_agents).for_each(|i| out.comm.push_row(s, i, obs_dim, act_dim));
                out.comm.segments.push(start..out.comm.rows);
            }
            Method::Atoc => split_atoc_step(s, n_agents, obs_dim, act_dim, &mut out),
        }
        if slots > 0 {
            add_neighbours(
                &mut out,
                s,
                n_agents,
                (solo_start, comm_start),
                steps.len(),
                slots,
            );
        }
    }
    out
}

/// Appends joint step `s` to the banks and records, for its rows just added to each phase,
/// where they and their neighbours sit in the banks.
fn add_neighbours(
    out: &mut PhaseBatches,
    s: &JointStep,
    n: usize,
    starts: (usize, usize),
    n_steps: usize,
    slots: usize,
) {
    let banks = out.neighbours.get_or_insert_with(|| NeighbourBanks {
        slots,
        rows: n_steps * n,
        ..Default::default()
    });
    let base = banks.actions.len() / (s.actions.len() / n).max(1);
    banks.obs.extend_from_slice(&s.obs);
    banks.actions.extend_from_slice(&s.actions);
    banks.next_obs.extend_from_slice(&s.next_obs);
    let total = banks.rows;
    for (sb, start) in [(&mut out.solo, starts.0), (&mut out.comm, starts.1)] {
        for r in start..sb.rows {
            let agent = sb.agents[r];
            sb.global_row.push(base + agent);
            for k in 0..slots {
                let j = s
                    .neighbours
                    .get(agent * slots + k)
                    .map_or(n, |&j| j as usize);
                sb.nb_index.push(if j < n { base + j } else { total });
            }
        }
    }
}

fn split_atoc_step(
    s: &JointStep,
    n_agents: usize,
    obs_dim: usize,
    act_dim: usize,
    out: &mut PhaseBatches,
) {
    // Row of each agent in the comm sub-batch, for agents that are in at least one group.
    let mut row_of = vec![usize::MAX; n_agents];
    for g in &s.groups {
        for &m in &g.members {
            if row_of[m] == usize::MAX {
                row_of[m] = out.comm.rows;
                out.comm.push_row(s, m, obs_dim, act_dim);
            }
        }
    }
    for (i, &row) in row_of.iter().enumerate() {
        if row == usize::MAX {
            out.solo.push_row(s, i, obs_dim, act_dim);
        }
    }
    out.comm.groups.extend(s.groups.iter().map(|g| Group {
        initiator: row_of[g.initiator],
        members: g.members.iter().map(|&m| row_of[m]).collect(),
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint(n: usize, groups: Vec<Group>, terminal: bool) -> JointStep {
        let obs: Vec<f32> = (0..n).map(|i| i as f32).collect();
        JointStep {
            obs: obs.clone().into(),
            actions: (0..2 * n)
                .map(|i| (i / 2) as f32)
                .collect::<Vec<_>>()
                .into(),
            rewards: obs.iter().map(|x| -x).collect::<Vec<_>>().into(),
            next_obs: obs.iter().map(|x| x + 100.0).collect::<Vec<_>>().into(),
            terminal,
            groups,
            neighbours: Box::new([]),
        }
    }

    fn g(members: &[usize]) -> Group {
        Group {
            initiator: members[0],
            members: members.to_vec(),
        }
    }

    #[test]
    fn atoc_rows_split_by_membership_and_groups_are_reindexed() {
        // 6 agents; groups [4,1,2] then [2,5] (agent 2 in both); agents 0 and 3 act alone.
        let s = joint(6, vec![g(&[4, 1, 2]), g(&[2, 5])], false);
        let b = split(&[&s, &s], Method::Atoc, 6, 1, 2, 0);
        assert_eq!(b.solo.rows, 4);
        assert_eq!(b.comm.rows, 8);
        assert_eq!(b.solo.obs, vec![0.0, 3.0, 0.0, 3.0]);
        assert_eq!(b.comm.obs, vec![4.0, 1.0, 2.0, 5.0, 4.0, 1.0, 2.0, 5.0]);
        assert_eq!(b.comm.next_obs[0], 104.0);
        assert_eq!(b.comm.actions[..4], [4.0, 4.0, 1.0, 1.0]);
        assert_eq!(b.comm.rewards[3], -5.0);
        let members: Vec<Vec<usize>> = b.comm.groups.iter().map(|g| g.members.clone()).collect();
        assert_eq!(
            members,
            vec![vec![0, 1, 2], vec![2, 3], vec![4, 5, 6], vec![6, 7]]
        );
        assert_eq!(b.comm.groups[3].initiator, 6);
    }

    #[test]
    fn terminal_rows_do_not_bootstrap_and_baselines_use_whole_steps() {
        let s = joint(3, vec![], true);
        let t = joint(3, vec![], false);
        let d = split(&[&s, &t], Method::Ddpg, 3, 1, 2, 0);
        assert_eq!(d.comm.rows, 0);
        assert_eq!(d.solo.not_done, vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        let c = split(&[&s, &t], Method::CommNet, 3, 1, 2, 0);
        assert_eq!(c.solo.rows, 0);
        assert_eq!(c.comm.segments, vec![0..3, 3..6]);
        let a = split(&[&t], Method::Atoc, 3, 1, 2, 0);
        assert_eq!((a.solo.rows, a.comm.rows), (3, 0));
    }

    #[test]
    fn neighbour_banks_hold_every_agent_and_rows_point_into_them() {
        // 4 agents, 2 slots; agent 3 sees only agent 2 (slot 1 empty = 4).
        let mut s = joint(4, vec![g(&[2, 0])], false);
        s.neighbours = vec![1, 2, 0, 2, 3, 1, 2, 4].into();
        let b = split(&[&s, &s], Method::Atoc, 4, 1, 2, 2);
        let banks = b.neighbours.as_ref().unwrap();
        assert_eq!((banks.rows, banks.slots, banks.obs.len()), (8, 2, 8));
        // comm rows: agents 2, 0 of step 0, then of step 1; solo rows: 1, 3, then again.
        assert_eq!(b.comm.global_row, vec![2, 0, 6, 4]);
        assert_eq!(b.solo.global_row, vec![1, 3, 5, 7]);
        assert_eq!(b.comm.nb_index[..4], [3, 1, 1, 2]);
        assert_eq!(
            b.solo.nb_index[2..4],
            [2, 8],
            "agent 3: neighbour 2, then an empty slot"
        );
        assert_eq!(
            b.solo.nb_index[6..8],
            [6, 8],
            "the second step's rows point into its own bank rows"
        );
        assert!(split(&[&s], Method::Atoc, 4, 1, 2, 0).neighbours.is_none());
    }
}
