//! Navigation's privileged critic block: every agent's observation gains, after what it
//! observes, the relative positions of its nearest landmarks at any distance (blind or not),
//! for the critic alone; everything before the block, the rewards and the games are unchanged.

use atoc_world::{NavigationConfig, ScenarioConfig, VecWorld};

fn nav(blind_agents: usize, view_radius: Option<f32>, privileged_critic: bool) -> ScenarioConfig {
    ScenarioConfig::Navigation(NavigationConfig {
        n_agents: 10,
        n_landmarks: 10,
        blind_agents,
        view_radius,
        privileged_critic,
        ..NavigationConfig::default()
    })
}

#[test]
fn the_block_holds_every_agents_nearest_landmarks_blind_or_not() {
    let (mut with, mut without, mut sighted) = (
        VecWorld::new(&nav(5, Some(0.3), true), 2, 7).unwrap(),
        VecWorld::new(&nav(5, Some(0.3), false), 2, 7).unwrap(),
        VecWorld::new(&nav(0, None, false), 2, 7).unwrap(),
    );
    let (dw, d0, ds) = (
        with.teams()[0].obs_dim,
        without.teams()[0].obs_dim,
        sighted.teams()[0].obs_dim,
    );
    // 4 landmark slots of (dx, dy) after the 39 floats the agent observes.
    assert_eq!(
        (dw, d0, ds, with.teams()[0].critic_only_dims),
        (47, 39, 32, 8)
    );
    assert_eq!(without.teams()[0].critic_only_dims, 0);
    for _ in 0..4 {
        for e in 0..2 {
            let (ow, o0, os) = (with.obs(e, 0), without.obs(e, 0), sighted.obs(e, 0));
            for i in 0..10 {
                let row = &ow[i * dw..(i + 1) * dw];
                assert_eq!(
                    &row[..d0],
                    &o0[i * d0..(i + 1) * d0],
                    "agent {i}: what it observes"
                );
                // The sighted layout's landmark slots are (dx, dy, dvx, dvy) from float 16 on.
                let landmarks = &os[i * ds + 16..i * ds + 32];
                for s in 0..4 {
                    assert_eq!(
                        &row[d0 + 2 * s..d0 + 2 * s + 2],
                        &landmarks[4 * s..4 * s + 2],
                        "agent {i} slot {s}"
                    );
                }
            }
        }
        let acts = vec![vec![0.3; 2 * 10 * 2]];
        let (a, b) = (with.step(&acts).unwrap(), without.step(&acts).unwrap());
        assert_eq!(a.envs[1].rewards, b.envs[1].rewards);
        sighted.step(&acts).unwrap();
    }
    assert!(nav(5, Some(0.3), true).same_games(&nav(0, None, false)));
}

#[test]
fn fewer_landmarks_than_slots_leave_zeros_and_pushball_has_no_block() {
    let cfg = ScenarioConfig::Navigation(NavigationConfig {
        n_agents: 3,
        n_landmarks: 2,
        privileged_critic: true,
        ..NavigationConfig::default()
    });
    let w = VecWorld::new(&cfg, 1, 3).unwrap();
    let (d, c) = (w.teams()[0].obs_dim, w.teams()[0].critic_only_dims);
    assert_eq!(
        (d, c),
        (32 + 8, 8),
        "no flags: nobody is blind and the view is unlimited"
    );
    for row in w.obs(0, 0).chunks(d) {
        let block = &row[d - c..];
        assert!(
            block[..4].iter().all(|&x| x != 0.0),
            "two landmarks: {block:?}"
        );
        assert_eq!(&block[4..], &[0.0; 4], "two slots empty");
    }
    let p = VecWorld::new(&ScenarioConfig::pushball(4), 1, 0).unwrap();
    assert_eq!(p.teams()[0].critic_only_dims, 0);
}
