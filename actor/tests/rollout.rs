//! The rollout on a small navigation world with small networks.

use atoc_actor::eval::{play, play_random, summarise};
use atoc_actor::{ActorSettings, Mode, Rollout, TeamPolicy};
use atoc_model::{Method, ModelConfig, TeamNets};
use atoc_world::ScenarioConfig;

fn scenario() -> ScenarioConfig {
    let mut s = ScenarioConfig::navigation(8, 8);
    if let ScenarioConfig::Navigation(c) = &mut s {
        c.episode_len = 12;
    }
    s
}

fn policy(obs_dim: usize, seed: u64) -> TeamPolicy {
    let cfg = ModelConfig {
        thought_dim: 8,
        encoder_hidden: 16,
        policy_hidden: [16, 8],
        critic_hidden: [16, 8],
        attention_hidden: 4,
        lstm_hidden: 4,
        ..ModelConfig::new(obs_dim, 2)
    };
    let dev = atoc_model::cpu_device();
    TeamPolicy {
        nets: TeamNets::new(&cfg, seed, &dev),
        cfg,
        method: Method::Atoc,
        version: 0,
    }
}

fn settings() -> ActorSettings {
    // Everyone initiates: p >= 0 always holds, so groups are certain to form.
    ActorSettings {
        envs: 3,
        comm_period: 4,
        threshold: 0.0,
        flip_prob: 0.0,
        ..ActorSettings::default()
    }
}

fn rollout(method: Method) -> Rollout {
    let s = scenario();
    let obs_dim = atoc_world::VecWorld::new(&s, 1, 0).unwrap().teams()[0].obs_dim;
    Rollout::new(
        &s,
        vec![TeamPolicy {
            method,
            ..policy(obs_dim, 4)
        }],
        true,
        settings(),
        9,
        atoc_model::cpu_device(),
    )
    .unwrap()
}

#[test]
fn steps_carry_whole_transitions_and_groups_hold_for_t_steps() {
    let mut r = rollout(Method::Atoc);
    let obs0: Vec<f32> = r.world.obs(1, 0).to_vec();
    let mut per_step_groups = Vec::new();
    let mut finished = Vec::new();
    for t in 0..12 {
        let out = r.step(Mode::Train).unwrap();
        assert_eq!(out.steps.len(), 3, "one joint step per env");
        let s = &out.steps[1];
        assert_eq!(
            (
                s.obs.len() % 8,
                s.actions.len(),
                s.rewards.len(),
                s.next_obs.len()
            ),
            (0, 16, 8, s.obs.len())
        );
        if t == 0 {
            assert_eq!(
                s.obs, obs0,
                "the step's O is the observation the policy saw"
            );
        }
        assert!(s.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
        assert!(
            !s.groups.is_empty(),
            "with threshold 0 every agent initiates"
        );
        per_step_groups.push(s.groups.clone());
        assert_eq!(s.truncated, t == 11);
        finished.extend(out.finished);
    }
    for t in 0..12 {
        if t % 4 != 0 {
            assert_eq!(
                per_step_groups[t],
                per_step_groups[t - 1],
                "groups are fixed between T boundaries (step {t})"
            );
        }
    }
    assert_eq!(finished.len(), 3);
    for f in &finished {
        let dq = &f.delta_q[0];
        assert!(
            !dq.delta_q.is_empty(),
            "ΔQ recorded for the episode's initiators"
        );
        assert_eq!(dq.thoughts.len(), dq.delta_q.len() * 8);
        assert!(dq.delta_q.iter().all(|x| x.is_finite()));
        assert!(f.comm_rate[0] > 0.0 && f.comm_rate[0] <= 1.0);
        assert!(f.summary.metrics.iter().any(|(k, _)| k == "occupied_pct"));
    }
}

#[test]
fn baselines_never_form_groups_nor_record_delta_q() {
    for method in [Method::Ddpg, Method::CommNet, Method::BiCNet] {
        let mut r = rollout(method);
        for _ in 0..12 {
            let out = r.step(Mode::Train).unwrap();
            assert!(out.steps.iter().all(|s| s.groups.is_empty()), "{method}");
            for f in out.finished {
                assert!(f.delta_q[0].delta_q.is_empty(), "{method}");
                // CommNet's and BiCNet's channel spans the team at every step; DDPG has none.
                let all = if method == Method::Ddpg { 0.0 } else { 1.0 };
                assert_eq!(f.comm_rate[0], all, "{method}");
            }
        }
    }
}

#[test]
fn test_games_are_deterministic_and_comm_off_changes_the_policy() {
    let s = scenario();
    let obs_dim = atoc_world::VecWorld::new(&s, 1, 0).unwrap().teams()[0].obs_dim;
    let run = |comm: bool| {
        let eps = play(
            &s,
            vec![policy(obs_dim, 4)],
            comm,
            settings(),
            5,
            77,
            atoc_model::cpu_device(),
        )
        .unwrap();
        assert_eq!(eps.len(), 5);
        summarise(&eps)
    };
    let a = run(true);
    assert_eq!(a, run(true), "same checkpoint and seed, same games");
    let off = run(false);
    assert_eq!(off["comm_rate"].mean, 0.0);
    assert!(a["comm_rate"].mean > 0.0);
    assert_ne!(
        a["mean_reward"], off["mean_reward"],
        "communication changes the actions"
    );
    let rnd = summarise(&play_random(&s, 5, 77).unwrap());
    assert!(rnd.contains_key("collisions") && rnd["return"].mean.is_finite());
}

#[test]
fn training_forms_the_groups_evaluation_forms_when_nothing_is_flipped() {
    // A threshold in the middle of the untrained attention's range: some agents initiate, some not.
    // Under the old rule (Bernoulli(p) in training) the two modes disagreed on most agents.
    let s = scenario();
    let obs_dim = atoc_world::VecWorld::new(&s, 1, 0).unwrap().teams()[0].obs_dim;
    let groups_at_start = |mode: Mode| {
        let probe = ActorSettings {
            threshold: 0.0,
            flip_prob: 0.0,
            ..settings()
        };
        let mut r = Rollout::new(
            &s,
            vec![policy(obs_dim, 4)],
            true,
            probe,
            9,
            atoc_model::cpu_device(),
        )
        .unwrap();
        let median = {
            let h = r.policies[0].nets.actor.thoughts(atoc_model::tensor2(
                r.world.obs(0, 0),
                8,
                obs_dim,
                &atoc_model::cpu_device(),
            ));
            let mut p = atoc_model::to_vec(r.policies[0].nets.attention.probs(h));
            p.sort_by(f32::total_cmp);
            p[4]
        };
        let cfg = ActorSettings {
            threshold: median,
            flip_prob: 0.0,
            ..settings()
        };
        r = Rollout::new(
            &s,
            vec![policy(obs_dim, 4)],
            true,
            cfg,
            9,
            atoc_model::cpu_device(),
        )
        .unwrap();
        r.step(mode)
            .unwrap()
            .steps
            .into_iter()
            .map(|s| s.groups)
            .collect::<Vec<_>>()
    };
    let (train, eval) = (groups_at_start(Mode::Train), groups_at_start(Mode::Eval));
    assert!(train.iter().any(|g| !g.is_empty()), "some agents initiate");
    assert!(
        train.iter().all(|g| g.len() < 8),
        "not every agent initiates"
    );
    assert_eq!(train, eval, "one initiator rule in training and evaluation");
}

#[test]
fn the_neighbours_critic_gets_each_agents_nearest_teammates_and_its_delta_q() {
    let s = scenario();
    let obs_dim = atoc_world::VecWorld::new(&s, 1, 0).unwrap().teams()[0].obs_dim;
    let mut p = policy(obs_dim, 4);
    p.cfg.critic = atoc_model::CriticKind::Neighbours;
    p.cfg.critic_neighbours = 2;
    p.nets = TeamNets::new(&p.cfg, 4, &atoc_model::cpu_device());
    let mut r = Rollout::new(&s, vec![p], true, settings(), 9, atoc_model::cpu_device()).unwrap();
    let fields = r.world.fields(0, 0);
    let out = r.step(Mode::Train).unwrap();
    let nb = &out.steps[0].neighbours;
    assert_eq!(nb.len(), 8 * 2, "two slots per agent");
    for (i, f) in fields.iter().enumerate() {
        let want: Vec<u32> = f
            .iter()
            .take(2)
            .map(|n| n.index as u32)
            .chain(std::iter::repeat(8))
            .take(2)
            .collect();
        assert_eq!(
            nb[i * 2..i * 2 + 2],
            want[..],
            "agent {i}: nearest observed teammates first, 8 = empty"
        );
    }
    let mut finished = Vec::new();
    for _ in 1..12 {
        finished.extend(r.step(Mode::Train).unwrap().finished);
    }
    assert!(
        finished.iter().all(|f| !f.delta_q[0].delta_q.is_empty()
            && f.delta_q[0].delta_q.iter().all(|d| d.is_finite()))
    );
}

#[test]
fn a_view_frame_shows_every_agent_its_attention_and_the_groups_in_force() {
    use atoc_actor::view::{FrameId, frame};
    use atoc_proto::Message;
    let id = |seq| FrameId {
        actor: "a0",
        incarnation: 7,
        seq,
        episode: 0,
    };
    let mut r = rollout(Method::Atoc);
    r.step(Mode::Train).unwrap();
    r.step(Mode::Train).unwrap();
    let f = frame(&r, 1, id(0));
    f.validate().unwrap();
    let team = &f.teams[0];
    let world_pos: Vec<f32> = r
        .world
        .env(1)
        .agent_positions(0)
        .iter()
        .flat_map(|p| [p.x, p.y])
        .collect();
    assert_eq!(team.positions.shape, vec![8, 2]);
    assert_eq!(team.positions.data, world_pos);
    assert_eq!(team.attention.data, r.attention(0, 1));
    assert_eq!(team.attention.data.len(), 8);
    assert!(
        !team.groups.is_empty(),
        "everyone initiates under threshold 0"
    );
    assert_eq!(team.groups.len(), r.groups(0, 1).len());
    assert_eq!((f.env, f.step, f.scenario.as_str()), (1, 2, "navigation"));
    assert_eq!(f.landmarks.shape, vec![8, 3]);
    assert_eq!(f.ball.shape, vec![0, 3]);

    // A baseline without an attention unit: no p, no groups, still a valid frame.
    let mut d = rollout(Method::Ddpg);
    d.step(Mode::Train).unwrap();
    let f = frame(&d, 0, id(1));
    f.validate().unwrap();
    assert!(f.teams[0].attention.data.is_empty() && f.teams[0].groups.is_empty());
}

/// Every collaborator's distance to its initiator at the step its group formed, over the first
/// formation steps of a few episodes (`comm_period` 4: steps 0, 4, 8 of each episode).
fn collaborator_distances(s: &ScenarioConfig) -> Vec<f32> {
    let obs_dim = atoc_world::VecWorld::new(s, 1, 0).unwrap().teams()[0].obs_dim;
    let policy = TeamPolicy {
        method: Method::Atoc,
        ..policy(obs_dim, 4)
    };
    let mut r = Rollout::new(
        s,
        vec![policy],
        true,
        settings(),
        9,
        atoc_model::cpu_device(),
    )
    .unwrap();
    let mut out = Vec::new();
    for t in 0..36 {
        let before: Vec<Vec<_>> = (0..r.n_envs())
            .map(|e| r.world.env(e).agent_positions(0).to_vec())
            .collect();
        r.step(Mode::Train).unwrap();
        if t % 4 != 0 {
            continue;
        }
        for (e, pos) in before.iter().enumerate() {
            for g in r.groups(0, e) {
                let p0 = pos[g.initiator];
                out.extend(g.members[1..].iter().map(|&m| (pos[m] - p0).norm()));
            }
        }
    }
    out
}

#[test]
fn initiators_choose_collaborators_only_inside_the_view_radius() {
    let radius = 0.4;
    let unlimited = collaborator_distances(&scenario());
    assert!(
        unlimited.iter().any(|&d| d > radius),
        "without a radius some collaborator is farther than {radius} (the test has teeth)"
    );
    let limited = collaborator_distances(&scenario().with_view_radius(Some(radius)).unwrap());
    assert!(!limited.is_empty(), "some collaborator is in sight");
    let farthest = limited.iter().copied().fold(0.0, f32::max);
    assert!(
        farthest <= radius,
        "a collaborator {farthest} away, radius {radius}"
    );
}
