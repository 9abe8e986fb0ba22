//! Navigation's relay variant: the last `blind_agents` agents observe no landmark (zero slots,
//! 0 flags) and see agents as before; the scouts see what an unblinded agent sees; the games
//! are the same, and bad counts are refused.

mod common;

use atoc_world::{Entity, NavigationConfig, ScenarioConfig, VecWorld, World};
use common::{agent, step_idle};

fn nav(n: usize, blind_agents: usize, view_radius: Option<f32>) -> ScenarioConfig {
    ScenarioConfig::Navigation(NavigationConfig {
        n_agents: n,
        n_landmarks: n,
        blind_agents,
        view_radius,
        ..NavigationConfig::default()
    })
}

#[test]
fn blind_agents_see_agents_but_no_landmark() {
    let mut w = World::new(&nav(4, 2, None), 3, 0).unwrap();
    // 4 + 4 * (3 + 4) + 7 flags: the flags come with the blind agents at an unlimited view.
    assert_eq!(w.teams()[0].obs_dim, 39);
    let at = [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.3, 0.0]];
    for (i, p) in at.iter().enumerate() {
        w.place(agent(0, i), *p, [0.0, 0.0]).unwrap();
    }
    for l in 0..4 {
        w.place(Entity::Landmark(l), [0.0, 0.5 + l as f32], [0.0, 0.0])
            .unwrap();
    }
    let obs = w.obs(0).to_vec();
    for (i, row) in obs.chunks(39).enumerate() {
        let (agents, landmarks) = (&row[4..16], &row[16..32]);
        let (agent_flags, landmark_flags) = (&row[32..35], &row[35..39]);
        assert_eq!(
            agent_flags, &[1.0; 3],
            "agent {i} sees its 3 nearest agents"
        );
        assert!(agents.iter().any(|&x| x != 0.0), "agent {i}");
        if i < 2 {
            assert_eq!(landmark_flags, &[1.0; 4], "scout {i}");
            assert_eq!(landmarks[1], 0.5, "scout {i}: nearest landmark 0.5 above");
        } else {
            assert_eq!(landmark_flags, &[0.0; 4], "blind agent {i}");
            assert_eq!(landmarks, &[0.0; 16], "blind agent {i}");
        }
    }
}

/// A scout's row is an unblinded agent's row with the flags appended; the rewards do not change.
#[test]
fn scouts_observe_what_a_sighted_team_observes() {
    let (mut blind, mut sighted) = (
        VecWorld::new(&nav(10, 5, None), 2, 7).unwrap(),
        VecWorld::new(&nav(10, 0, None), 2, 7).unwrap(),
    );
    let (db, ds) = (blind.teams()[0].obs_dim, sighted.teams()[0].obs_dim);
    assert_eq!((db, ds), (39, 32));
    for _ in 0..5 {
        for e in 0..2 {
            let (ob, os) = (blind.obs(e, 0), sighted.obs(e, 0));
            for i in 0..5 {
                assert_eq!(
                    &ob[i * db..i * db + ds],
                    &os[i * ds..(i + 1) * ds],
                    "scout {i}"
                );
            }
            for i in 5..10 {
                let (b, s) = (&ob[i * db..(i + 1) * db], &os[i * ds..(i + 1) * ds]);
                assert_eq!(&b[..16], &s[..16], "blind agent {i}: itself and its agents");
                assert_eq!(&b[16..32], &[0.0; 16], "blind agent {i}: no landmark");
            }
        }
        let acts = vec![vec![0.4; 2 * 10 * 2]]; // 2 envs × 10 agents × 2
        let (a, b) = (blind.step(&acts).unwrap(), sighted.step(&acts).unwrap());
        assert_eq!(a.envs[0].rewards, b.envs[0].rewards);
    }
    assert!(nav(10, 5, None).same_games(&nav(10, 0, None)));
}

#[test]
fn blind_agents_combine_with_a_view_radius() {
    let mut w = World::new(&nav(2, 1, Some(0.5)), 3, 0).unwrap();
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.2, 0.0], [0.0, 0.0]).unwrap();
    w.place(Entity::Landmark(0), [0.0, 0.3], [0.0, 0.0])
        .unwrap();
    w.place(Entity::Landmark(1), [0.0, -0.9], [0.0, 0.0])
        .unwrap(); // beyond the radius of both
    step_idle(&mut w);
    let obs = w.obs(0).to_vec();
    let d = w.teams()[0].obs_dim;
    let landmark_flags = |i: usize| obs[i * d + d - 4..(i + 1) * d].to_vec();
    assert_eq!(
        landmark_flags(0),
        [1.0, 0.0, 0.0, 0.0],
        "the scout sees one"
    );
    assert_eq!(landmark_flags(1), [0.0; 4], "the blind agent none");
}

#[test]
fn blind_counts_are_checked_and_scale_with_the_team() {
    let e = VecWorld::new(&nav(4, 5, None), 1, 0).expect_err("5 blind of 4");
    assert_eq!(e.field, "navigation.blind_agents");
    assert!(e.allowed.contains("[0, 4]"), "{e}");
    let ScenarioConfig::Navigation(c) = nav(10, 5, None).with_agents(100) else {
        unreachable!()
    };
    assert_eq!((c.n_agents, c.blind_agents), (100, 50));
}

/// The relay's metrics: each class's distance to its nearest landmark at the episode's end, and
/// only where some agents are blind.
#[test]
fn episode_metrics_split_blind_agents_from_scouts() {
    let cfg = |blind| {
        ScenarioConfig::Navigation(NavigationConfig {
            n_agents: 2,
            n_landmarks: 2,
            blind_agents: blind,
            episode_len: 1,
            ..NavigationConfig::default()
        })
    };
    let mut w = World::new(&cfg(1), 3, 0).unwrap();
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.5, 0.0], [0.0, 0.0]).unwrap();
    w.place(Entity::Landmark(0), [0.0, 0.1], [0.0, 0.0])
        .unwrap();
    w.place(Entity::Landmark(1), [0.5, 0.3], [0.0, 0.0])
        .unwrap();
    let done = step_idle(&mut w).finished.expect("a one-step episode ends");
    let (blind, scout) = (
        common::metric(&done, "blind_distance"),
        common::metric(&done, "scout_distance"),
    );
    assert!(
        (scout - 0.1).abs() < 1e-6 && (blind - 0.3).abs() < 1e-6,
        "{scout} {blind}"
    );
    let mut sighted = World::new(&cfg(0), 3, 0).unwrap();
    let done = step_idle(&mut sighted).finished.unwrap();
    assert!(
        done.metrics.iter().all(|(k, _)| !k.contains("distance")),
        "{done:?}"
    );
}
