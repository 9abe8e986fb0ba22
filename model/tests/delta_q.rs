//! ΔQ on a network whose weights are set by hand so the answer is known in closed form.

mod common;

use atoc_model::{
    Group, ModelConfig, NamedTensor, TeamNets, cpu_device, delta_q, export_named, import_named,
    tensor2,
};

/// Sizes where every layer can be written down: one action, two thought units.
fn cfg() -> ModelConfig {
    ModelConfig {
        obs_dim: 2,
        act_dim: 1,
        thought_dim: 2,
        encoder_hidden: 1,
        policy_hidden: [1, 1],
        critic_hidden: [1, 1],
        attention_hidden: 1,
        lstm_hidden: 1,
        lone: atoc_model::LoneRule::Identity,
        critic: atoc_model::CriticKind::Local,
        critic_neighbours: 3,
        critic_only_dims: 0,
        channel_input: Default::default(),
    }
}

fn set(tensors: &mut [NamedTensor], name: &str, data: &[f32]) {
    let t = tensors
        .iter_mut()
        .find(|t| t.name == name)
        .unwrap_or_else(|| panic!("{name}"));
    assert_eq!(t.data.len(), data.len(), "{name}");
    t.data = data.to_vec();
}

const K: f32 = 2.0;
const GAMMA: f32 = 0.7;
const BIG: f32 = 30.0;

/// h_j = (o_j0, 0) for o_j0 >= 0; the channel ignores its input and outputs tanh(GAMMA) in
/// every unit (gates i = o = 1, f = 0, candidate g = GAMMA, so c = GAMMA); the policy gives
/// a = tanh(first unit of h̃); the critic is Q = o_1 + K·a. Hence
/// ΔQ_i = K · mean_{j∈G_i} [tanh(tanh GAMMA) − tanh(o_j0)].
fn hand_made_nets() -> TeamNets {
    let nets = TeamNets::new(&cfg(), 1, &cpu_device());
    let mut w = export_named(&nets);
    for t in w.iter_mut() {
        t.data.iter_mut().for_each(|v| *v = 0.0);
    }
    set(&mut w, "actor.encoder.l1.weight", &[1.0, 0.0]);
    set(&mut w, "actor.encoder.l2.weight", &[1.0, 0.0]);
    // Gate pre-activations i, f, g, o for each direction: constant, input ignored.
    set(
        &mut w,
        "actor.channel.bias",
        &[BIG, -BIG, GAMMA.atanh(), BIG, BIG, -BIG, GAMMA.atanh(), BIG],
    );
    // μ_II input is [h0, h1, h̃0, h̃1]; a bias of 1 keeps ReLUs linear, removed again in l3.
    set(&mut w, "actor.policy.l1.weight", &[0.0, 0.0, 1.0, 0.0]);
    set(&mut w, "actor.policy.l1.bias", &[1.0]);
    set(&mut w, "actor.policy.l2.weight", &[1.0]);
    set(&mut w, "actor.policy.l3.weight", &[1.0]);
    set(&mut w, "actor.policy.l3.bias", &[-1.0]);
    // Critic input [o0, o1, a]; bias 10 keeps the ReLUs linear for |a| <= 1, o in [0, 1].
    set(&mut w, "critic.l1.weight", &[0.0, 1.0, K]);
    set(&mut w, "critic.l1.bias", &[10.0]);
    set(&mut w, "critic.l2.weight", &[1.0]);
    set(&mut w, "critic.l3.weight", &[1.0]);
    set(&mut w, "critic.l3.bias", &[-10.0]);
    import_named(nets, &w).expect("hand-made weights fit the model")
}

#[test]
fn delta_q_matches_the_closed_form() {
    let nets = hand_made_nets();
    let obs: Vec<f32> = vec![0.1, 0.3, 0.5, 0.9, 0.2, 0.4, 0.8, 0.1, 0.0, 0.7];
    let n = 5;
    let groups = vec![
        Group::from_members(vec![0, 1, 2]),
        Group::from_members(vec![3, 1]),
        Group::from_members(vec![4, 0, 3]),
    ];
    let got = delta_q(&nets, tensor2(&obs, n, 2, &cpu_device()), &groups, None);
    // Cell value c = i·g = tanh(atanh GAMMA) = GAMMA, so h̃ = o·tanh(c) = tanh(GAMMA).
    let h_tilde0 = GAMMA.tanh() as f64;
    let a_comm = h_tilde0.tanh();
    let o0 = |j: usize| obs[2 * j] as f64;
    for (g, &dq) in groups.iter().zip(&got) {
        let want: f64 = g
            .members
            .iter()
            .map(|&j| K as f64 * (a_comm - o0(j).tanh()))
            .sum::<f64>()
            / g.len() as f64;
        assert!(
            (dq as f64 - want).abs() < 1e-5,
            "group {g:?}: {dq} vs {want}"
        );
    }
    assert!(delta_q(&nets, tensor2(&obs, n, 2, &cpu_device()), &[], None).is_empty());
}

#[test]
fn delta_q_is_zero_when_the_policy_ignores_the_channel() {
    let nets = TeamNets::new(&common::small_cfg(), 1, &cpu_device());
    let mut w = export_named(&nets);
    let cfg = common::small_cfg();
    let t = w
        .iter_mut()
        .find(|t| t.name == "actor.policy.l1.weight")
        .unwrap();
    // Rows thought_dim.. of the [2·thought, hidden] weight read h̃.
    let cols = cfg.policy_hidden[0];
    t.data[cfg.thought_dim * cols..]
        .iter_mut()
        .for_each(|v| *v = 0.0);
    let nets = import_named(nets, &w).unwrap();
    let mut r = common::rng(1);
    let obs = common::rand_vec(&mut r, 6 * cfg.obs_dim);
    let groups = vec![
        Group::from_members(vec![0, 1, 2]),
        Group::from_members(vec![3, 4, 1]),
    ];
    let dq = delta_q(
        &nets,
        tensor2(&obs, 6, cfg.obs_dim, &cpu_device()),
        &groups,
        None,
    );
    assert_eq!(dq, vec![0.0, 0.0]);
}
