//! `comm_roles`: who initiates and who is grouped, sighted and blind agents apart, measured with
//! an attention whose probability is fixed (its last layer zero, its bias a chosen logit), so
//! every share is known from the threshold.

use atoc_actor::comm_roles::{CommRoles, comm_roles};
use atoc_actor::{ActorSettings, TeamPolicy};
use atoc_model::burn::module::Param;
use atoc_model::burn::tensor::{Tensor, TensorData};
use atoc_model::{Method, ModelConfig, TeamNets};
use atoc_world::{ScenarioConfig, VecWorld};

const EPISODES: usize = 3;
const LEN: usize = 12;

/// The compass with 4 of 8 agents blind, short episodes.
fn compass() -> ScenarioConfig {
    let mut s = ScenarioConfig::navigation(8, 8);
    if let ScenarioConfig::Navigation(c) = &mut s {
        (c.episode_len, c.blind_agents, c.compass) = (LEN, 4, true);
    }
    s
}

/// Small networks of `method`; with attention, `p = sigmoid(logit)` for every agent.
fn policy(s: &ScenarioConfig, method: Method, logit: f32) -> TeamPolicy {
    let obs_dim = VecWorld::new(s, 1, 0).unwrap().teams()[0].obs_dim;
    let cfg = ModelConfig {
        thought_dim: 8,
        encoder_hidden: 16,
        policy_hidden: [16, 8],
        critic_hidden: [8, 4],
        attention_hidden: 4,
        lstm_hidden: 4,
        ..ModelConfig::new(obs_dim, 2)
    };
    let dev = atoc_model::cpu_device().autodiff();
    let mut nets = TeamNets::new(&cfg, 5, &dev);
    let zeros = Tensor::from_data(TensorData::new(vec![0.0f32; 4], [4, 1]), &dev);
    nets.attention.l2.weight = Param::from_tensor(zeros);
    let bias = Tensor::from_data(TensorData::new(vec![logit], [1]), &dev);
    nets.attention.l2.bias = Some(Param::from_tensor(bias));
    TeamPolicy {
        nets,
        cfg,
        method,
        version: 0,
    }
}

fn roles(method: Method, logit: f32, threshold: f32) -> CommRoles {
    let s = compass();
    let settings = ActorSettings {
        threshold,
        comm_period: 5,
        ..ActorSettings::default()
    };
    let dev = atoc_model::cpu_device().autodiff();
    let p = policy(&s, method, logit);
    comm_roles(&s, vec![p], settings, EPISODES, 3, dev).unwrap()
}

#[test]
fn everyone_initiates_below_p_and_nobody_above_it() {
    let p = 1.0 / (1.0 + (-2.0f64).exp());
    let on = roles(Method::Atoc, 2.0, 0.5);
    // 4 agents of each kind, every step of every game; groupings at steps 0, 5 and 10.
    for r in [on.sighted, on.blind] {
        assert_eq!(r.agent_steps, 4 * LEN * EPISODES, "{on:?}");
        assert_eq!(r.decisions, 4 * 3 * EPISODES, "{on:?}");
        assert!((r.mean_p - p).abs() < 1e-5, "{on:?}");
        assert_eq!((r.initiates, r.initiates_at_start), (1.0, 1.0), "{on:?}");
        // Unlimited view: every initiator finds collaborators.
        assert_eq!(r.grouped, 1.0, "{on:?}");
    }
    // Groups of 4 among 8 agents, half of them sighted: most hold a sighted agent, none is
    // counted for a blind agent more often than it is grouped.
    assert!(
        on.blind.with_sighted > 0.0 && on.blind.with_sighted <= 1.0,
        "{on:?}"
    );
    assert!(on.blind.with_sighted_at_start > 0.0, "{on:?}");
    let off = roles(Method::Atoc, 2.0, 0.9);
    for r in [off.sighted, off.blind] {
        assert!((r.mean_p - p).abs() < 1e-5, "{off:?}");
        assert_eq!(
            (r.initiates, r.initiates_at_start, r.grouped, r.with_sighted),
            (0.0, 0.0, 0.0, 0.0),
            "{off:?}"
        );
        assert_eq!(r.with_sighted_at_start, 0.0, "{off:?}");
    }
}

#[test]
fn a_method_without_attention_has_no_decisions() {
    let r = roles(Method::Ddpg, 2.0, 0.5);
    for x in [r.sighted, r.blind] {
        assert_eq!(x.decisions, 0, "{r:?}");
        assert_eq!((x.initiates, x.grouped), (0.0, 0.0), "{r:?}");
        assert_eq!(x.agent_steps, 4 * LEN * EPISODES, "{r:?}");
    }
}
