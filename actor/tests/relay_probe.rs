//! The relay probe: it fits what an agent's own observation holds (a sighted agent's direction
//! to its landmark), fits a blind agent's better through the channel than without it, runs
//! ATOC's groups when the policy forms them and none for DDPG (where channel and cut are the
//! same networks).

use anyhow::Result;
use atoc_actor::relay_probe::{ProbeBudget, relay_probe};
use atoc_actor::{ActorSettings, TeamPolicy};
use atoc_model::{Method, ModelConfig, TeamNets};
use atoc_world::{ScenarioConfig, VecWorld};

fn scenario(blind: usize) -> ScenarioConfig {
    let mut s = ScenarioConfig::navigation(6, 6);
    if let ScenarioConfig::Navigation(c) = &mut s {
        c.episode_len = 10;
        c.blind_agents = blind;
    }
    s
}

/// Untrained networks of `method` (the probe reads only their sizes and the games they play).
fn policies(s: &ScenarioConfig, method: Method) -> Result<Vec<TeamPolicy>> {
    let obs_dim = VecWorld::new(s, 1, 0)?.teams()[0].obs_dim;
    let cfg = ModelConfig {
        thought_dim: 32,
        encoder_hidden: 64,
        policy_hidden: [64, 32],
        critic_hidden: [8, 8],
        attention_hidden: 8,
        lstm_hidden: 16,
        ..ModelConfig::new(obs_dim, 2)
    };
    let dev = atoc_model::cpu_device().autodiff();
    Ok(vec![TeamPolicy {
        nets: TeamNets::new(&cfg, 3, &dev),
        cfg,
        method,
        version: 0,
    }])
}

fn budget() -> ProbeBudget {
    ProbeBudget {
        train_games: 16,
        steps: 400,
        batch: 8,
        lr: 3e-3,
        seed: 7,
        channel_input: None,
    }
}

fn always_on() -> ActorSettings {
    ActorSettings {
        threshold: 0.0,
        ..ActorSettings::default()
    }
}

#[test]
fn sighted_agents_are_fitted_and_blind_ones_not_from_their_own_view() {
    let s = scenario(3);
    let dev = atoc_model::cpu_device().autodiff();
    let p = relay_probe(
        &s,
        &|| policies(&s, Method::Atoc),
        always_on(),
        4,
        1000,
        budget(),
        dev,
    )
    .unwrap();
    println!("{p:?}");
    assert!(p.grouped > 0.5, "every agent initiates: {p:?}");
    // 4 test games of 10 steps, 3 sighted and 3 blind agents, some of them at a landmark.
    let critic = p.critic.expect("a local critic teaches too");
    let from_policy = p
        .critic_from_policy
        .expect("a local critic teaches the policy too");
    let fits = [
        p.supervised.channel,
        p.supervised.cut,
        critic.channel,
        critic.cut,
        from_policy,
    ];
    for c in std::iter::once(p.policy).chain(fits.iter().map(|f| f.held_out)) {
        assert!(c.sighted.rows > 0 && c.sighted.rows <= 4 * 10 * 3, "{c:?}");
        assert!(c.blind.rows > 0 && c.blind.rows <= 4 * 10 * 3, "{c:?}");
    }
    // Its 16 training games, scored as well.
    for f in fits {
        assert!(
            f.trained_on.blind.rows > 4 * f.held_out.blind.rows / 2,
            "{f:?}"
        );
    }
    assert!(
        p.supervised.cut.held_out.sighted.cos > 0.8,
        "a sighted agent's direction is in its own observation: {p:?}"
    );
    assert!(
        p.supervised.cut.held_out.blind.cos < p.supervised.cut.held_out.sighted.cos - 0.3,
        "a blind agent's is not: {p:?}"
    );
    assert!(
        p.supervised.channel.held_out.blind.cos > p.supervised.cut.held_out.blind.cos + 0.1,
        "its scouts' messages hold it: {p:?}"
    );
}

#[test]
fn without_groups_the_channel_probe_is_the_cut_one() {
    let s = scenario(3);
    let dev = atoc_model::cpu_device().autodiff();
    let small = ProbeBudget {
        steps: 20,
        ..budget()
    };
    let p = relay_probe(
        &s,
        &|| policies(&s, Method::Ddpg),
        ActorSettings::default(),
        2,
        1000,
        small,
        dev,
    )
    .unwrap();
    assert_eq!(p.grouped, 0.0);
    assert_eq!(
        p.supervised.channel, p.supervised.cut,
        "DDPG has no channel to cut"
    );
    let critic = p.critic.expect("a local critic teaches too");
    assert_eq!(critic.channel, critic.cut);
}

#[test]
fn the_probe_needs_navigation_with_landmarks_to_point_at() {
    let dev = atoc_model::cpu_device().autodiff();
    let pushball = ScenarioConfig::pushball(4);
    let e = relay_probe(
        &pushball,
        &|| policies(&scenario(0), Method::Ddpg),
        ActorSettings::default(),
        1,
        5,
        budget(),
        dev,
    )
    .unwrap_err();
    assert!(e.to_string().contains("navigation"), "{e}");
    // The compass's blind agents have no landmark to point at: refused, naming the measure to use.
    let mut compass = scenario(3);
    if let ScenarioConfig::Navigation(c) = &mut compass {
        c.compass = true;
    }
    let e = relay_probe(
        &compass,
        &|| policies(&compass, Method::Ddpg),
        ActorSettings::default(),
        1,
        5,
        budget(),
        atoc_model::cpu_device().autodiff(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("--critic-aim"), "{e}");
}
