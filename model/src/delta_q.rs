//! ΔQ, the attention unit's training signal (docs/architecture.md "Model"):
//! `ΔQ_i = mean_{j∈G_i} [Q(o_j, μ_II(h_j, h̃_j)) − Q(o_j, μ_II(h_j, alone(h_j)))]`, noise-free,
//! where `alone` is the net's rule for an agent in no group. With the neighbours critic each
//! term also sees j's neighbours, whose actions switch between comm and alone with j's when
//! they are members of `G_i` too (the group's coordination is what is being valued) and are
//! their actual, communicating actions otherwise.

use burn::tensor::{Int, Tensor, TensorData};

use crate::device::to_vec;
use crate::grouping::Group;
use crate::neighbours::Neighbourhood;
use crate::nets::TeamNets;
use crate::plan::CommPlan;

/// ΔQ of each group's initiator, in group order. `obs` is `[n_agents, obs_dim]` of one joint
/// step; `h̃_j` is what the channel gives j with all the groups applied, i.e. the thought j acts
/// on. One batched forward pass for all groups.
///
/// # Panics
/// If a group names a row outside `obs` (see `CommPlan::groups`).
pub fn delta_q(
    nets: &TeamNets,
    obs: Tensor<2>,
    groups: &[Group],
    nb: Option<&Neighbourhood>,
) -> Vec<f32> {
    if groups.is_empty() {
        return Vec::new();
    }
    let n = obs.dims()[0];
    let plan = CommPlan::groups(groups, n);
    let h = nets.actor.thoughts(obs.clone());
    let h_tilde = nets.actor.integrate_from(&obs, h.clone(), &plan);
    delta_q_given(nets, &obs, &h, &h_tilde, groups, nb)
}

/// [`delta_q`] for a forward pass already made: `h` and `h̃` of every row of `obs` under
/// `groups` (how the actor calls it, with the rows of all its envs stacked). `nb` gives each row
/// of `obs` its neighbour rows (required by, and only used with, a neighbours critic).
///
/// # Panics
/// If the critic's kind and `nb` disagree.
pub fn delta_q_given(
    nets: &TeamNets,
    obs: &Tensor<2>,
    h: &Tensor<2>,
    h_tilde: &Tensor<2>,
    groups: &[Group],
    nb: Option<&Neighbourhood>,
) -> Vec<f32> {
    match nb {
        Some(nb) if nets.critic.slots > 0 => delta_q_neighbours(nets, obs, h, h_tilde, groups, nb),
        _ => delta_q_local(nets, obs, h, h_tilde, groups),
    }
}

/// The local critic: every member row evaluated once, whatever groups it is in.
fn delta_q_local(
    nets: &TeamNets,
    obs: &Tensor<2>,
    h: &Tensor<2>,
    h_tilde: &Tensor<2>,
    groups: &[Group],
) -> Vec<f32> {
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
    let idx =
        Tensor::<1, Int>::from_data(TensorData::new(rows.clone(), [rows.len()]), &obs.device());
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

/// The neighbours critic: one evaluation row per (group, member), since what a member's
/// neighbours do in the "alone" case depends on the group.
fn delta_q_neighbours(
    nets: &TeamNets,
    obs: &Tensor<2>,
    h: &Tensor<2>,
    h_tilde: &Tensor<2>,
    groups: &[Group],
    nb: &Neighbourhood,
) -> Vec<f32> {
    let r = obs.dims()[0];
    assert_eq!(nb.rows(), r, "one neighbourhood per row of obs");
    let (actor, critic) = (&nets.actor, &nets.critic);
    let a_comm = actor.policy(h.clone(), h_tilde.clone());
    let a_alone = actor.policy(h.clone(), actor.alone(h.clone()));
    // Evaluation rows: (group, member) in group order.
    let pairs: Vec<(usize, usize)> = groups
        .iter()
        .enumerate()
        .flat_map(|(g, gr)| gr.members.iter().map(move |&j| (g, j)))
        .collect();
    let member_rows: Vec<usize> = pairs.iter().map(|&(_, j)| j).collect();
    let device = obs.device();
    let idx = crate::device::index_tensor(&member_rows, &device);
    let eval = Neighbourhood::new(
        nb.k(),
        r,
        member_rows
            .iter()
            .flat_map(|&j| (0..nb.k()).map(move |s| nb.slot(j, s).unwrap_or(r)))
            .collect(),
    );
    // Alone: neighbours in the same group act alone too (rows r.. of the doubled action bank).
    let in_group = |g: usize, k: usize| groups[g].members.contains(&k);
    let alone_nb = eval.remap(
        2 * r,
        |row, k| if in_group(pairs[row].0, k) { r + k } else { k },
    );
    let o = obs.clone().select(0, idx.clone());
    let q_comm = critic.q_with(
        o.clone(),
        a_comm.clone().select(0, idx.clone()),
        Some(eval.input(obs.clone(), a_comm.clone())),
    );
    let both = Tensor::cat(vec![a_comm, a_alone.clone()], 0);
    let obs2 = Tensor::cat(vec![obs.clone(), obs.clone()], 0);
    let q_alone = critic.q_with(o, a_alone.select(0, idx), Some(alone_nb.input(obs2, both)));
    let diff = to_vec(q_comm - q_alone);
    let mut out = vec![0f32; groups.len()];
    for (&(g, _), d) in pairs.iter().zip(diff) {
        out[g] += d / groups[g].len() as f32;
    }
    out
}
