//! The neighbours critic: its input layout, masking of missing neighbours, a neighbour's action
//! moving agent i's value as finite differences say, and ΔQ with both critics on one case.

mod common;

use atoc_model::{
    CommPlan, CriticKind, Group, ModelConfig, Neighbourhood, TeamNets, cpu_device, delta_q,
    delta_q_given, tensor2, to_vec,
};
use burn::module::Module;
use burn::tensor::Tensor;
use common::{rand_vec, rng, small_cfg};

const N: usize = 5;
const K: usize = 2;

fn nb_cfg() -> ModelConfig {
    ModelConfig {
        critic: CriticKind::Neighbours,
        critic_neighbours: K,
        ..small_cfg()
    }
}

/// Agent i sees i+1 and i+2 round a ring, except agent 4, who sees only 0.
fn ring() -> Neighbourhood {
    Neighbourhood::new(K, N, vec![1, 2, 2, 3, 3, 4, 4, 0, 0, N])
}

#[test]
fn gather_lays_neighbours_side_by_side_and_masks_empty_slots() {
    let dev = cpu_device();
    let bank = tensor2(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 3, 2, &dev);
    let hood = Neighbourhood::new(2, 3, vec![2, 3, 1, 0]);
    assert_eq!(
        to_vec(hood.gather(bank)),
        vec![5.0, 6.0, 0.0, 0.0, 3.0, 4.0, 1.0, 2.0]
    );
    assert_eq!(to_vec(hood.mask(&dev)), vec![1.0, 0.0, 1.0, 1.0]);
    assert_eq!((hood.slot(0, 1), hood.slot(1, 0)), (None, Some(1)));
}

#[test]
fn critic_input_width_and_missing_neighbours_read_as_zero() {
    let cfg = nb_cfg();
    let dev = cpu_device();
    let nets = TeamNets::new(&cfg, 3, &dev);
    assert_eq!(
        nets.critic.l1.weight.dims()[0],
        (cfg.obs_dim + cfg.act_dim) * (1 + K) + K
    );
    assert_eq!(
        TeamNets::new(&small_cfg(), 3, &dev).critic.l1.weight.dims()[0],
        cfg.obs_dim + cfg.act_dim
    );
    let mut r = rng(4);
    let obs = tensor2(&rand_vec(&mut r, N * cfg.obs_dim), N, cfg.obs_dim, &dev);
    let act = tensor2(&rand_vec(&mut r, N * cfg.act_dim), N, cfg.act_dim, &dev);
    let q = to_vec(nets.critic.q_with(
        obs.clone(),
        act.clone(),
        Some(ring().input(obs.clone(), act.clone())),
    ));
    assert_eq!(q.len(), N);
    // Agent 4's empty slot: changing an agent nobody sees in that slot changes nothing, and
    // the slot's input is exactly zero (mask 0).
    let input = ring().input(obs.clone(), act.clone());
    let last_obs = to_vec(input.obs.narrow(0, 4, 1));
    assert!(last_obs[cfg.obs_dim..].iter().all(|&v| v == 0.0));
    assert_eq!(to_vec(input.mask.narrow(0, 4, 1)), vec![1.0, 0.0]);
}

#[test]
fn a_neighbours_action_moves_q_as_finite_differences_say() {
    let cfg = nb_cfg();
    let ad = cpu_device().autodiff();
    let nets = TeamNets::new(&cfg, 5, &ad);
    let mut r = rng(9);
    let obs_v = rand_vec(&mut r, N * cfg.obs_dim);
    let act_v = rand_vec(&mut r, N * cfg.act_dim);
    let obs = tensor2(&obs_v, N, cfg.obs_dim, &ad);
    let act = tensor2(&act_v, N, cfg.act_dim, &ad).require_grad();
    // Q of agent 0, whose neighbours are 1 and 2; differentiate by the action bank.
    let q0 = nets
        .critic
        .q_with(
            obs.clone(),
            act.clone(),
            Some(ring().input(obs.clone(), act.clone())),
        )
        .narrow(0, 0, 1)
        .sum();
    let grad = to_vec(act.grad(&q0.backward()).expect("action gradient"));
    let plain = nets.critic.valid();
    let dev = cpu_device();
    let q0_at = |a: &[f32]| -> f64 {
        let (o, a) = (
            tensor2(&obs_v, N, cfg.obs_dim, &dev),
            tensor2(a, N, cfg.act_dim, &dev),
        );
        to_vec(plain.q_with(o.clone(), a.clone(), Some(ring().input(o, a))))[0] as f64
    };
    let eps = 1e-2f32;
    for j in [1usize, 2] {
        for c in 0..cfg.act_dim {
            let i = j * cfg.act_dim + c;
            let (mut up, mut down) = (act_v.clone(), act_v.clone());
            up[i] += eps;
            down[i] -= eps;
            let fd = (q0_at(&up) - q0_at(&down)) / (2.0 * eps as f64);
            assert!(
                (grad[i] as f64 - fd).abs() < 2e-3,
                "∂Q_0/∂a_{j}[{c}]: autodiff {} vs fd {fd}",
                grad[i]
            );
        }
    }
    assert!(
        grad[cfg.act_dim..3 * cfg.act_dim]
            .iter()
            .any(|g| g.abs() > 1e-5),
        "neighbours' actions matter: {grad:?}"
    );
    assert!(
        grad[3 * cfg.act_dim..].iter().all(|&g| g == 0.0),
        "agents 3 and 4 are not 0's neighbours: {grad:?}"
    );
}

/// ΔQ through the model's one definition, against the same differences written out by hand.
#[test]
fn delta_q_with_both_critics_matches_its_definition() {
    let dev = cpu_device();
    let mut r = rng(17);
    let groups = vec![
        Group::from_members(vec![0, 1, 3]),
        Group::from_members(vec![2, 1]),
    ];
    for cfg in [small_cfg(), nb_cfg()] {
        let nets = TeamNets::new(&cfg, 8, &dev);
        let obs = tensor2(&rand_vec(&mut r, N * cfg.obs_dim), N, cfg.obs_dim, &dev);
        let nb = (cfg.critic == CriticKind::Neighbours).then(ring);
        let got = delta_q(&nets, obs.clone(), &groups, nb.as_ref());
        let h = nets.actor.thoughts(obs.clone());
        let h_tilde = nets
            .actor
            .integrate(h.clone(), &CommPlan::groups(&groups, N));
        assert_eq!(
            got,
            delta_q_given(&nets, &obs, &h, &h_tilde, &groups, nb.as_ref())
        );
        let a_comm = nets.actor.policy(h.clone(), h_tilde);
        let a_alone = nets.actor.policy(h.clone(), nets.actor.alone(h));
        for (g, &dq) in groups.iter().zip(&got) {
            // Alone: the group's members act alone, everyone else as they actually do.
            let mixed: Vec<Tensor<2>> = (0..N)
                .map(|k| {
                    if g.members.contains(&k) {
                        a_alone.clone()
                    } else {
                        a_comm.clone()
                    }
                    .narrow(0, k, 1)
                })
                .collect();
            let a_mixed = Tensor::cat(mixed, 0);
            let q = |a: Tensor<2>, bank: Tensor<2>| {
                to_vec(nets.critic.q_with(
                    obs.clone(),
                    a,
                    nb.as_ref().map(|n| n.input(obs.clone(), bank)),
                ))
            };
            let (q_comm, q_alone) = (
                q(a_comm.clone(), a_comm.clone()),
                q(a_alone.clone(), a_mixed),
            );
            let want = g
                .members
                .iter()
                .map(|&j| q_comm[j] - q_alone[j])
                .sum::<f32>()
                / g.len() as f32;
            assert!(
                (dq - want).abs() < 1e-5,
                "{:?} critic, group {g:?}: {dq} vs {want}",
                cfg.critic
            );
        }
    }
}
