//! ΔQ, the attention unit's training signal (DESIGN.md "Model"):
//! `ΔQ_i = mean_{j∈G_i} [Q(o_j, μ_II(h_j, h̃_j)) − Q(o_j, μ_II(h_j, alone(h_j)))]`, noise-free,
//! where `alone` is the net's rule for an agent in no group.

use burn::tensor::{Int, Tensor, TensorData};

use crate::device::to_vec;
use crate::grouping::Group;
use crate::nets::TeamNets;
use crate::plan::CommPlan;

/// ΔQ of each group's initiator, in group order. `obs` is `[n_agents, obs_dim]` of one joint
/// step; `h̃_j` is what the channel gives j with all the groups applied, i.e. the thought j acts
/// on. One batched forward pass for all groups.
///
/// # Panics
/// If a group names a row outside `obs` (see `CommPlan::groups`).
pub fn delta_q(nets: &TeamNets, obs: Tensor<2>, groups: &[Group]) -> Vec<f32> {
    if groups.is_empty() {
        return Vec::new();
    }
    let n = obs.dims()[0];
    let plan = CommPlan::groups(groups, n);
    let h = nets.actor.thoughts(obs.clone());
    let h_tilde = nets.actor.integrate(h.clone(), &plan);
    delta_q_given(nets, &obs, &h, &h_tilde, groups)
}

/// [`delta_q`] for a forward pass already made: `h` and `h̃` of every row of `obs` under
/// `groups` (how the actor calls it, with the rows of all its envs stacked). Only member rows
/// are evaluated.
pub fn delta_q_given(nets: &TeamNets, obs: &Tensor<2>, h: &Tensor<2>, h_tilde: &Tensor<2>, groups: &[Group]) -> Vec<f32> {
    let mut pos = vec![usize::MAX; obs.dims()[0]];
    let mut rows: Vec<i64> = Vec::new();
    for &m in groups.iter().flat_map(|g| &g.members) {
        if pos[m] == usize::MAX {
            pos[m] = rows.len();
            rows.push(m as i64);
        }
    }
    if rows.is_empty() {
        return Vec::new();
    }
    let idx = Tensor::<1, Int>::from_data(TensorData::new(rows.clone(), [rows.len()]), &obs.device());
    let (actor, critic) = (&nets.actor, &nets.critic);
    let o = obs.clone().select(0, idx.clone());
    let hm = h.clone().select(0, idx.clone());
    let a_comm = actor.policy(hm.clone(), h_tilde.clone().select(0, idx));
    let a_alone = actor.policy(hm.clone(), actor.alone(hm));
    let diff = to_vec(critic.q(o.clone(), a_comm) - critic.q(o, a_alone));
    groups
        .iter()
        .map(|g| g.members.iter().map(|&j| diff[pos[j]]).sum::<f32>() / g.len() as f32)
        .collect()
}
