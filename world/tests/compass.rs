//! Navigation's compass variant: each episode draws a bearing that only the scouts observe; the
//! blind agents are rewarded for their speed along it; the scouts keep the navigation reward;
//! the other variants' games are unchanged.

mod common;

use atoc_world::{NavigationConfig, ScenarioConfig, VecWorld, Vector2, World, scripted};
use common::{agent, park_all, step};

fn compass(n: usize, blind_agents: usize, privileged_critic: bool) -> NavigationConfig {
    NavigationConfig {
        n_agents: n,
        n_landmarks: n,
        blind_agents,
        privileged_critic,
        compass: true,
        ..NavigationConfig::default()
    }
}

fn world(c: NavigationConfig, seed: u64) -> World {
    World::new(&ScenarioConfig::Navigation(c), seed, 0).unwrap()
}

fn bearing(w: &World) -> Vector2<f32> {
    let u = w.compass().expect("the compass variant has a bearing");
    assert!((u.norm() - 1.0).abs() < 1e-6, "a unit bearing: {u}");
    u
}

#[test]
fn scouts_observe_the_bearing_and_blind_agents_see_zeros() {
    let w = world(compass(4, 2, false), 3);
    // 39 floats of the relay layout (flags included), then the bearing.
    assert_eq!(
        (w.teams()[0].obs_dim, w.teams()[0].critic_only_dims),
        (41, 0)
    );
    let u = bearing(&w);
    for (i, row) in w.obs(0).chunks(41).enumerate() {
        let want = if i < 2 { [u.x, u.y] } else { [0.0, 0.0] };
        assert_eq!(&row[39..41], &want, "agent {i}");
    }
}

#[test]
fn the_privileged_block_ends_with_the_bearing_for_every_agent() {
    let (with, without) = (
        world(compass(4, 2, true), 3),
        world(compass(4, 2, false), 3),
    );
    // The 41 observed floats, then 4 landmark offsets and the bearing for the critic only.
    assert_eq!(
        (with.teams()[0].obs_dim, with.teams()[0].critic_only_dims),
        (51, 10)
    );
    let u = bearing(&with);
    for (i, (row, seen)) in with
        .obs(0)
        .chunks(51)
        .zip(without.obs(0).chunks(41))
        .enumerate()
    {
        assert_eq!(&row[..41], seen, "agent {i}: what it observes");
        assert_eq!(&row[49..51], &[u.x, u.y], "agent {i}: the critic's bearing");
    }
}

#[test]
fn blind_agents_earn_their_speed_along_the_bearing_and_scouts_their_distance() {
    let mut w = world(compass(2, 1, false), 5);
    park_all(&mut w);
    let u = bearing(&w);
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [3.0, 3.0], [0.0, 0.0]).unwrap();
    let lm = w.landmark_positions().to_vec();
    for (push, sign) in [(1.0, 1.0), (-1.0, -1.0)] {
        let a = [[0.0, 0.0], [push * u.x, push * u.y]];
        let s = step(&mut w, &[a.to_vec()]);
        let v = w.agent_velocities(0)[1];
        let along = v.dot(&u);
        assert!(sign * along > 0.05, "moved along {sign} · bearing: {along}");
        assert!((s.rewards[0][1] - along).abs() < 1e-6, "{s:?}");
        let p0 = w.agent_positions(0)[0];
        let nearest = lm
            .iter()
            .map(|l| (l - p0).norm())
            .fold(f32::INFINITY, f32::min);
        assert!(
            (s.rewards[0][0] + nearest).abs() < 1e-5,
            "the scout's -d: {s:?}"
        );
    }
}

#[test]
fn the_scripted_blind_agents_run_along_the_bearing_and_the_metric_says_so() {
    let c = NavigationConfig {
        episode_len: 20,
        ..compass(6, 3, false)
    };
    let mut w = world(c.clone(), 9);
    let u = bearing(&w);
    let mut done = None;
    for _ in 0..20 {
        let acts = scripted::env_actions(&w);
        // The square's corner on the bearing's side: the most speed along it per step.
        for a in acts[0].chunks(2).skip(3) {
            assert_eq!(a, [u.x.signum(), u.y.signum()], "bearing {u}");
        }
        let pairs: Vec<[f32; 2]> = acts[0].chunks(2).map(|a| [a[0], a[1]]).collect();
        done = step(&mut w, &[pairs]).finished;
    }
    let done = done.expect("a 20-step episode ends");
    let speed = common::metric(&done, "blind_speed");
    // Flat out on both axes tends to the terminal speed accel·dt/damping = 2 per axis, i.e.
    // 2(|ux| + |uy|) >= 2 along the bearing; the mean over 20 steps from rest is a fifth less.
    assert!(speed > 1.5, "blind_speed {speed}");
    assert!(done.metrics.iter().all(|(k, _)| k != "blind_distance"));
    // Standing still earns nothing.
    let mut still = world(c, 9);
    let idle = common::idle(&still);
    let done = (0..20)
        .find_map(|_| step(&mut still, &idle).finished)
        .unwrap();
    assert_eq!(common::metric(&done, "blind_speed"), 0.0);
}

#[test]
fn bearings_vary_and_the_bodies_are_the_relays() {
    let relay = NavigationConfig {
        compass: false,
        ..compass(10, 5, false)
    };
    let (mut with, mut without) = (
        VecWorld::new(&ScenarioConfig::Navigation(compass(10, 5, false)), 8, 7).unwrap(),
        VecWorld::new(&ScenarioConfig::Navigation(relay.clone()), 8, 7).unwrap(),
    );
    let (dw, d0) = (with.teams()[0].obs_dim, without.teams()[0].obs_dim);
    // The bearing is drawn after the bodies: the first episodes are the relay's (later ones
    // differ, the bearing having taken a draw).
    for e in 0..8 {
        assert_eq!(
            with.env(e).agent_positions(0),
            without.env(e).agent_positions(0)
        );
        for (i, (a, b)) in with
            .obs(e, 0)
            .chunks(dw)
            .zip(without.obs(e, 0).chunks(d0))
            .enumerate()
        {
            assert_eq!(&a[..d0], b, "env {e} agent {i}: the relay's observation");
        }
    }
    let mut angles = Vec::new();
    for _ in 0..3 {
        for e in 0..8 {
            let u = with.env(e).compass().unwrap();
            angles.push(u.y.atan2(u.x));
        }
        // Idle for a whole episode, so every env starts a new one with a new bearing.
        let idle = vec![vec![0.0; 8 * 10 * 2]];
        for _ in 0..relay.episode_len {
            with.step(&idle).unwrap();
            without.step(&idle).unwrap();
        }
    }
    angles.sort_by(f32::total_cmp);
    angles.dedup();
    assert_eq!(angles.len(), 24, "a new bearing per env and episode");
    let spread = angles[23] - angles[0];
    assert!(spread > 4.0, "bearings all round the circle: {angles:?}");
    assert!(without.env(0).compass().is_none());
}

#[test]
fn a_compass_needs_blind_agents_and_changes_the_games() {
    let e = VecWorld::new(&ScenarioConfig::Navigation(compass(4, 0, false)), 1, 0)
        .expect_err("a compass with nobody blind");
    assert_eq!(e.field, "navigation.compass");
    assert!(e.allowed.contains("blind_agents >= 1"), "{e}");
    let relay = NavigationConfig {
        compass: false,
        ..compass(10, 5, false)
    };
    // The blind agents' reward differs, so these are not the same games.
    assert!(
        !ScenarioConfig::Navigation(compass(10, 5, false))
            .same_games(&ScenarioConfig::Navigation(relay))
    );
}
