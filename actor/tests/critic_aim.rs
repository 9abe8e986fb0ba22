//! `critic_aim`: the direction to each agent's nearest landmark (navigation) or of its scripted
//! action (pushball), and the cosines measured with a critic whose gradient is known (Q = s·(a_x + 10) on the ReLUs' linear side, so ∂Q/∂a = (s, 0)).

use atoc_actor::critic_aim::{
    AT_LANDMARK, Towards, cosine, critic_aim, nearest_landmark_directions, scripted_directions,
};
use atoc_actor::{ActorSettings, TeamPolicy};
use atoc_model::burn::module::Param;
use atoc_model::burn::tensor::{Device, Tensor, TensorData};
use atoc_model::{Method, ModelConfig, TeamNets};
use atoc_world::{Entity, ScenarioConfig, VecWorld, scripted};

fn scenario(blind: usize) -> ScenarioConfig {
    let mut s = ScenarioConfig::navigation(8, 8);
    if let ScenarioConfig::Navigation(c) = &mut s {
        c.episode_len = 12;
        c.blind_agents = blind;
    }
    s
}

fn param2(values: Vec<f32>, shape: [usize; 2], dev: &Device) -> Param<Tensor<2>> {
    Param::from_tensor(Tensor::from_data(TensorData::new(values, shape), dev))
}

fn param1(values: Vec<f32>, dev: &Device) -> Param<Tensor<1>> {
    let n = values.len();
    Param::from_tensor(Tensor::from_data(TensorData::new(values, [n]), dev))
}

/// A DDPG policy (local critic) whose critic is `Q = sign·(a_x + 10)`.
fn policy(s: &ScenarioConfig, sign: f32) -> TeamPolicy {
    let obs_dim = VecWorld::new(s, 1, 0).unwrap().teams()[0].obs_dim;
    let cfg = ModelConfig {
        thought_dim: 8,
        encoder_hidden: 16,
        policy_hidden: [16, 8],
        critic_hidden: [4, 2],
        attention_hidden: 4,
        lstm_hidden: 4,
        ..ModelConfig::new(obs_dim, 2)
    };
    let dev = atoc_model::cpu_device().autodiff();
    let mut nets = TeamNets::new(&cfg, 3, &dev);
    let d_in = obs_dim + 2;
    // Hidden unit 0 = a_x + 10 (always on), unit 1 = a_y + 10; l2 passes them; l3 reads unit 0.
    let mut w1 = vec![0.0; d_in * 4];
    w1[obs_dim * 4] = 1.0;
    w1[(obs_dim + 1) * 4 + 1] = 1.0;
    let c = &mut nets.critic;
    c.l1.weight = param2(w1, [d_in, 4], &dev);
    c.l1.bias = Some(param1(vec![10.0, 10.0, 0.0, 0.0], &dev));
    c.l2.weight = param2(vec![1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [4, 2], &dev);
    c.l2.bias = Some(param1(vec![0.0, 0.0], &dev));
    c.l3.weight = param2(vec![sign, 0.0], [2, 1], &dev);
    TeamPolicy {
        nets,
        cfg,
        method: Method::Ddpg,
        version: 0,
    }
}

#[test]
fn directions_are_unit_vectors_to_the_nearest_landmark_and_none_when_there() {
    let s = scenario(0);
    let mut w = VecWorld::new(&s, 2, 7).unwrap();
    for env in 0..2 {
        let dirs = nearest_landmark_directions(&w, env);
        let (agents, landmarks) = (
            w.env(env).agent_positions(0).to_vec(),
            w.env(env).landmark_positions().to_vec(),
        );
        assert_eq!(dirs.len(), 8);
        for (p, d) in agents.iter().zip(&dirs) {
            let near = landmarks
                .iter()
                .min_by(|a, b| (*a - p).norm().total_cmp(&(*b - p).norm()))
                .unwrap();
            let to = near - p;
            match d {
                None => assert!(to.norm() <= AT_LANDMARK),
                Some(u) => {
                    assert!(
                        (u[0].hypot(u[1]) - 1.0).abs() < 1e-5,
                        "{u:?} is not a unit vector"
                    );
                    assert!((cosine(&[to.x, to.y], u) - 1.0).abs() < 1e-5);
                }
            }
        }
    }
    // An agent put on a landmark has no direction to go.
    let l0 = w.env(0).landmark_positions()[0];
    w.env_mut(0)
        .place(
            Entity::Agent { team: 0, index: 2 },
            [l0.x, l0.y],
            [0.0, 0.0],
        )
        .unwrap();
    assert_eq!(nearest_landmark_directions(&w, 0)[2], None);
}

#[test]
fn the_aim_follows_the_critics_gradient_by_class_of_agent() {
    let settings = ActorSettings::default();
    let s = scenario(3);
    let dev = atoc_model::cpu_device().autodiff();
    let up = critic_aim(
        &s,
        vec![policy(&s, 1.0)],
        settings.clone(),
        2,
        5,
        dev.clone(),
    )
    .unwrap();
    let down = critic_aim(
        &s,
        vec![policy(&s, -1.0)],
        settings.clone(),
        2,
        5,
        dev.clone(),
    )
    .unwrap();
    for (a, b) in [(up.sighted, down.sighted), (up.blind, down.blind)] {
        assert!(a.rows > 0 && a.rows == b.rows, "{a:?} {b:?}");
        // ∂Q/∂a = (±1, 0) on every row: its norm is 1 and its cosine is ± the direction's x.
        assert!((a.grad_norm - 1.0).abs() < 1e-6 && (b.grad_norm - 1.0).abs() < 1e-6);
        assert!((a.grad_cos + b.grad_cos).abs() < 1e-9, "{a:?} {b:?}");
        assert!(a.grad_cos.abs() <= 1.0 && a.grad_cos != 0.0);
        assert_eq!(a.action_cos, b.action_cos, "the actor is the same");
    }
    // 2 games of 12 steps, 5 sighted and 3 blind agents, a few of them at a landmark.
    assert!(up.sighted.rows <= 2 * 12 * 5 && up.blind.rows <= 2 * 12 * 3);
    assert!(up.sighted.rows > up.blind.rows);
    let none_blind = critic_aim(
        &scenario(0),
        vec![policy(&scenario(0), 1.0)],
        settings,
        2,
        5,
        dev,
    )
    .unwrap();
    assert_eq!(none_blind.blind.rows, 0);
}

/// Outside navigation the reference is the scripted ceiling's move: every agent whose scripted
/// action is not zero is measured, against that action's direction.
#[test]
fn pushball_aims_at_the_scripted_action() {
    let mut s = ScenarioConfig::pushball(4);
    if let ScenarioConfig::Pushball(c) = &mut s {
        c.episode_len = 6;
    }
    let w = VecWorld::new(&s, 2, 7).unwrap();
    for env in 0..2 {
        let script = &scripted::env_actions(w.env(env))[0];
        let dirs = scripted_directions(&w, env);
        assert_eq!(dirs.len(), 4);
        for (a, d) in script.chunks_exact(2).zip(&dirs) {
            let u = d.expect("agents start off the target: the script moves every one");
            assert!((u[0].hypot(u[1]) - 1.0).abs() < 1e-5, "{u:?}");
            assert!((cosine(a, &u) - 1.0).abs() < 1e-5, "{a:?} {u:?}");
        }
    }
    let dev = atoc_model::cpu_device().autodiff();
    let aim = |sign| {
        let settings = ActorSettings::default();
        critic_aim(&s, vec![policy(&s, sign)], settings, 2, 5, dev.clone()).unwrap()
    };
    let (up, down) = (aim(1.0), aim(-1.0));
    assert_eq!(up.towards, Towards::ScriptedAction);
    // 2 games of 6 steps, 4 agents, none blind.
    assert_eq!((up.sighted.rows, up.blind.rows), (2 * 6 * 4, 0));
    assert!((up.sighted.grad_norm - 1.0).abs() < 1e-6);
    assert!((up.sighted.grad_cos + down.sighted.grad_cos).abs() < 1e-9);
    assert!(up.sighted.grad_cos != 0.0 && up.sighted.grad_cos.abs() <= 1.0);
}

/// The compass's blind agents have no landmark to aim at: navigation is measured against the
/// scripted action there, which runs them along the bearing.
#[test]
fn the_compass_aims_at_the_scripted_action() {
    let mut s = ScenarioConfig::navigation(4, 4);
    assert_eq!(Towards::of(&s), Towards::NearestLandmark);
    if let ScenarioConfig::Navigation(c) = &mut s {
        (c.blind_agents, c.compass) = (2, true);
    }
    assert_eq!(Towards::of(&s), Towards::ScriptedAction);
    let w = VecWorld::new(&s, 1, 7).unwrap();
    let u = w.env(0).compass().unwrap();
    for d in &scripted_directions(&w, 0)[2..] {
        let d = d.expect("the script runs every blind agent");
        assert!(
            d[0] * u.x + d[1] * u.y > 0.7,
            "{d:?} against the bearing {u}"
        );
    }
}
