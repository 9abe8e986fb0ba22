//! ΔQ, the attention unit's training signal (DESIGN.md "Model"):
//! `ΔQ_i = mean_{j∈G_i} [Q(o_j, μ_II(h_j, h̃_j)) − Q(o_j, μ_II(h_j, h_j))]`, noise-free.

use burn::tensor::Tensor;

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
    let actor = &nets.actor;
    let h = actor.thoughts(obs.clone());
    let h_tilde = actor.integrate(h.clone(), &plan);
    let a_comm = actor.policy(h.clone(), h_tilde);
    let a_alone = actor.policy(h.clone(), h);
    let diff = nets.critic.q(obs.clone(), a_comm) - nets.critic.q(obs, a_alone);
    let diff = to_vec(diff);
    groups
        .iter()
        .map(|g| g.members.iter().map(|&j| diff[j]).sum::<f32>() / g.len() as f32)
        .collect()
}
