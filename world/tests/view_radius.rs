//! `view_radius`: what lies beyond it is not observed (zero slot, 0 flag) and not in the
//! observable field; a finite radius appends one seen flag per slot; unlimited is today's view.

mod common;

use atoc_world::{
    Entity, NavigationConfig, Neighbour, PredatorPreyConfig, ScenarioConfig, VecWorld, World,
};
use common::{agent, step, step_idle};

fn nav_cfg(n_agents: usize, n_landmarks: usize, view_radius: Option<f32>) -> ScenarioConfig {
    ScenarioConfig::Navigation(NavigationConfig {
        n_agents,
        n_landmarks,
        view_radius,
        ..NavigationConfig::default()
    })
}

fn pp_cfg(n_predators: usize, n_prey: usize, n_landmarks: usize, r: Option<f32>) -> ScenarioConfig {
    ScenarioConfig::PredatorPrey(PredatorPreyConfig {
        n_predators,
        n_prey,
        n_landmarks,
        view_radius: r,
        ..PredatorPreyConfig::default()
    })
}

fn indices(field: &[Neighbour]) -> Vec<usize> {
    field.iter().map(|n| n.index).collect()
}

#[test]
fn navigation_sees_just_inside_and_not_just_outside() {
    let mut w = World::new(&nav_cfg(4, 3, Some(0.5)), 11, 0).unwrap();
    assert_eq!(w.teams()[0].obs_dim, 4 + 5 * 3 + 5 * 4);
    w.place(agent(0, 0), [0.0, 0.0], [0.5, -0.25]).unwrap();
    w.place(agent(0, 1), [0.499, 0.0], [0.0, 1.0]).unwrap(); // inside
    w.place(agent(0, 2), [0.0, 0.501], [0.0, 0.0]).unwrap(); // outside
    w.place(agent(0, 3), [-0.5, 0.0], [0.0, 0.0]).unwrap(); // on the edge: seen
    w.place(Entity::Landmark(0), [0.0, -0.499], [0.0, 0.0])
        .unwrap(); // inside
    w.place(Entity::Landmark(1), [-0.3, 0.41], [0.0, 0.0])
        .unwrap(); // 0.508: outside
    w.place(Entity::Landmark(2), [0.354, -0.354], [0.0, 0.0])
        .unwrap(); // 0.5006: outside
    let row = &w.obs(0)[..39];
    let want: [f32; 39] = [
        0.5, -0.25, 0.0, 0.0, // own vel, pos
        0.499, 0.0, -0.5, 1.25, // agent 1 (0.499 away)
        -0.5, 0.0, -0.5, 0.25, // agent 3 (0.5 away, on the edge)
        0.0, 0.0, 0.0, 0.0, // agent 2 (0.501 away) is not seen
        0.0, -0.499, -0.5, 0.25, // landmark 0 (0.499 away)
        0.0, 0.0, 0.0, 0.0, // landmarks 1 and 2 are not seen, and a fourth is missing
        0.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, 0.0, 0.0, //
        1.0, 1.0, 0.0, // agent flags
        1.0, 0.0, 0.0, 0.0, // landmark flags
    ];
    assert_eq!(row, &want);
    let fields = w.fields(0);
    assert_eq!(indices(&fields[0]), vec![1, 3]);
    assert!((fields[0][0].dist - 0.499).abs() < 1e-6 && fields[0][1].dist == 0.5);
    // Agent 2 sees agent 0 at 0.501 and agent 1 at 0.707: nobody.
    assert!(fields[2].is_empty(), "{:?}", fields[2]);
    assert_eq!(&w.obs(0)[2 * 39 + 4..2 * 39 + 16], &[0.0; 12]);
    assert_eq!(&w.obs(0)[2 * 39 + 32..2 * 39 + 35], &[0.0; 3]);
    // The same state seen without a limit: agent 2 and every landmark are in the slots.
    let mut full = World::new(&nav_cfg(4, 3, None), 11, 0).unwrap();
    for e in [agent(0, 0), agent(0, 1), agent(0, 2), agent(0, 3)] {
        let Entity::Agent { index, .. } = e else {
            unreachable!()
        };
        let (p, v) = (w.agent_positions(0)[index], w.agent_velocities(0)[index]);
        full.place(e, [p.x, p.y], [v.x, v.y]).unwrap();
    }
    for (l, p) in w.landmark_positions().to_vec().iter().enumerate() {
        full.place(Entity::Landmark(l), [p.x, p.y], [0.0, 0.0])
            .unwrap();
    }
    assert_eq!(full.teams()[0].obs_dim, 32);
    assert_eq!(&full.obs(0)[12..16], &[0.0, 0.501, -0.5, 0.25]);
    assert_eq!(indices(&full.fields(0)[0]), vec![1, 3, 2]);
    // The reward is the distance to the nearest landmark, seen or not.
    assert_eq!(w.rewards(), full.rewards());
    let (a, b) = (step_idle(&mut w), step_idle(&mut full));
    assert_eq!(a.rewards, b.rewards);
}

#[test]
fn navigation_reward_needs_no_landmark_in_sight() {
    let mut w = World::new(&nav_cfg(1, 1, Some(0.1)), 3, 0).unwrap();
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(Entity::Landmark(0), [0.6, 0.8], [0.0, 0.0])
        .unwrap();
    let out = step_idle(&mut w);
    assert!((out.rewards[0][0] + 1.0).abs() < 1e-6, "{:?}", out.rewards);
    let row = &out.next_obs[0];
    assert_eq!(row.len(), 4 + 5 * 3 + 5 * 4);
    assert!(row[4..].iter().all(|&x| x == 0.0), "{row:?}");
}

#[test]
fn predator_prey_sees_just_inside_and_not_just_outside() {
    let mut w = World::new(&pp_cfg(3, 2, 2, Some(0.6)), 5, 0).unwrap();
    // 4 + 4*5 + 4*3 + 2*2 = 40, plus 5 + 3 + 2 flags.
    let d = 50;
    assert!(w.teams().iter().all(|t| t.obs_dim == d));
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.599, 0.0], [0.0, 0.0]).unwrap(); // inside
    w.place(agent(0, 2), [-0.601, 0.0], [0.0, 0.0]).unwrap(); // outside
    w.place(agent(1, 0), [0.0, 0.599], [0.0, 0.0]).unwrap(); // inside
    w.place(agent(1, 1), [0.0, -0.601], [0.0, 0.0]).unwrap(); // outside
    w.place(Entity::Landmark(0), [0.42, 0.42], [0.0, 0.0])
        .unwrap(); // 0.594: inside
    w.place(Entity::Landmark(1), [-0.43, -0.43], [0.0, 0.0])
        .unwrap(); // 0.608: outside
    let pred0 = &w.obs(0)[..d];
    assert_eq!(&pred0[4..8], &[0.599, 0.0, 0.0, 0.0]);
    assert!(pred0[8..24].iter().all(|&x| x == 0.0), "{pred0:?}");
    assert_eq!(&pred0[24..28], &[0.0, 0.599, 0.0, 0.0]);
    assert!(pred0[28..36].iter().all(|&x| x == 0.0), "{pred0:?}");
    assert_eq!(&pred0[36..40], &[0.42, 0.42, 0.0, 0.0]);
    let flags = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0];
    assert_eq!(&pred0[40..], &flags);
    assert_eq!(indices(&w.fields(0)[0]), vec![1]);
    assert!(w.fields(0)[2].is_empty(), "{:?}", w.fields(0)[2]);
    // Prey 1 sees neither predator 0 (0.601) nor prey 0 (1.2), only landmark 1 (0.463).
    let prey1 = &w.obs(1)[d..2 * d];
    assert!(prey1[4..36].iter().all(|&x| x == 0.0), "{prey1:?}");
    assert_eq!(&prey1[36..40], &[-0.43, -0.43f32 + 0.601f32, 0.0, 0.0]);
    assert_eq!(
        &prey1[40..],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    );
    assert!(w.fields(1)[1].is_empty());
    // Prey 0 sees predators 0 (0.599) and 1 (0.847 is outside), and landmark 0 (0.42, -0.179).
    let prey0 = &w.obs(1)[..d];
    assert_eq!(&prey0[4..8], &[0.0, -0.599, 0.0, 0.0]);
    assert_eq!(
        &prey0[40..],
        &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    );
}

/// Brute force: the entities at `pts` within `r` of `p` (other than `exclude`), nearest first,
/// at most `k`, as (index, position).
fn within(pts: &[V2], p: V2, exclude: Option<usize>, r: f32, k: usize) -> Vec<(usize, V2)> {
    let mut near: Vec<(f32, usize)> = (0..pts.len())
        .filter(|&j| Some(j) != exclude)
        .map(|j| {
            let (dx, dy) = (pts[j].x - p.x, pts[j].y - p.y);
            (dx * dx + dy * dy, j)
        })
        .filter(|&(d2, _)| d2 <= r * r)
        .collect();
    near.sort_by(|a, b| a.partial_cmp(b).unwrap());
    near.into_iter().take(k).map(|e| (e.1, pts[e.1])).collect()
}

type V2 = atoc_world::Vector2<f32>;

/// One block of an observation: what it observes, its slots, where they and their flags start.
struct Block {
    /// `Some(team)` for agents of that team, `None` for landmarks.
    of: Option<usize>,
    k: usize,
    at: usize,
    width: usize,
    flags: usize,
}

fn block(of: Option<usize>, k: usize, at: usize, width: usize, flags: usize) -> Block {
    Block {
        of,
        k,
        at,
        width,
        flags,
    }
}

fn wander(v: &mut VecWorld, steps: usize) {
    for t in 0..steps {
        let a: Vec<Vec<f32>> = v
            .teams()
            .iter()
            .map(|s| {
                (0..v.n_envs() * s.n_agents * 2)
                    .map(|i| ((i * 13 + t * 7) % 17) as f32 / 8.0 - 1.0)
                    .collect()
            })
            .collect();
        v.step(&a).unwrap();
    }
}

#[test]
fn fields_slots_and_flags_hold_only_what_is_inside_the_radius() {
    let r = 0.3;
    let nav = vec![block(Some(0), 3, 4, 4, 32), block(None, 4, 16, 4, 35)];
    let pp = vec![
        block(Some(0), 5, 4, 4, 40),
        block(Some(1), 3, 24, 4, 45),
        block(None, 2, 36, 2, 48),
    ];
    let cases = [
        (nav_cfg(50, 50, Some(r)), nav),
        (pp_cfg(60, 20, 5, Some(r)), pp),
    ];
    for (cfg, blocks) in cases {
        let name = cfg.name();
        let mut v = VecWorld::new(&cfg, 2, 8).unwrap();
        wander(&mut v, 20);
        let (mut cut, mut empty) = (0, 0);
        for env in 0..2 {
            let w = v.env(env);
            for team in 0..w.teams().len() {
                let d = w.teams()[team].obs_dim;
                assert_eq!(w.obs(team).len(), w.teams()[team].n_agents * d);
                let fields = w.fields(team);
                for (i, &p) in w.agent_positions(team).iter().enumerate() {
                    let row = &w.obs(team)[i * d..(i + 1) * d];
                    let here = format!("{name} env {env} team {team} agent {i}");
                    for b in &blocks {
                        let (pts, exclude) = match b.of {
                            Some(t) => (w.agent_positions(t), (t == team).then_some(i)),
                            None => (w.landmark_positions(), None),
                        };
                        let want = within(pts, p, exclude, r, b.k);
                        cut += usize::from(!want.is_empty() && want.len() < b.k);
                        empty += usize::from(want.is_empty());
                        let flags = &row[b.flags..b.flags + b.k];
                        for s in 0..b.k {
                            let slot = &row[b.at + b.width * s..b.at + b.width * (s + 1)];
                            if let Some(&(_, q)) = want.get(s) {
                                assert_eq!(flags[s], 1.0, "{here}");
                                assert_eq!(&slot[..2], &[q.x - p.x, q.y - p.y], "{here}");
                            } else {
                                assert_eq!(flags[s], 0.0, "{here}");
                                assert!(slot.iter().all(|&x| x == 0.0), "{here}: {slot:?}");
                            }
                        }
                        if b.of == Some(team) {
                            let idx: Vec<usize> = want.iter().map(|e| e.0).collect();
                            assert_eq!(indices(&fields[i]), idx, "{here}");
                            assert!(fields[i].iter().all(|n| n.dist <= r), "{here}");
                        }
                    }
                }
            }
        }
        assert!(
            cut > 0 && empty > 0,
            "{name}: the radius must cut some blocks"
        );
    }
}

#[test]
fn a_radius_beyond_the_arena_sees_what_unlimited_sees_plus_flags() {
    for (limited, unlimited, base) in [
        (nav_cfg(50, 50, Some(100.0)), nav_cfg(50, 50, None), 32),
        (pp_cfg(60, 20, 5, Some(100.0)), pp_cfg(60, 20, 5, None), 40),
    ] {
        let mut a = VecWorld::new(&limited, 1, 4).unwrap();
        let mut b = VecWorld::new(&unlimited, 1, 4).unwrap();
        for t in 0..3 {
            for team in 0..a.teams().len() {
                let (da, db) = (a.teams()[team].obs_dim, b.teams()[team].obs_dim);
                assert_eq!(db, base);
                for (ra, rb) in a.obs(0, team).chunks(da).zip(b.obs(0, team).chunks(db)) {
                    let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&ra[..db]), bits(rb), "{} t {t}", limited.name());
                    assert!(ra[db..].iter().all(|&f| f == 1.0), "{ra:?}");
                }
                assert_eq!(a.fields(0, team), b.fields(0, team));
            }
            let acts: Vec<Vec<f32>> = a
                .teams()
                .iter()
                .map(|s| vec![0.3; s.n_agents * 2])
                .collect();
            let (sa, sb) = (a.step(&acts).unwrap(), b.step(&acts).unwrap());
            assert_eq!(sa.envs[0].rewards, sb.envs[0].rewards);
        }
    }
}

#[test]
fn team_obs_dim_matches_the_observation_with_a_radius() {
    // (config, obs_dim with the radius, flag slots)
    let cases = [
        (nav_cfg(5, 5, Some(0.4)), 39, 7),
        (
            ScenarioConfig::Navigation(NavigationConfig {
                obs_agents: 1,
                obs_landmarks: 2,
                view_radius: Some(0.4),
                ..NavigationConfig::default()
            }),
            4 + 5 + 10,
            3,
        ),
        (pp_cfg(6, 4, 2, Some(0.4)), 50, 10),
        (
            ScenarioConfig::PredatorPrey(PredatorPreyConfig {
                obs_predators: 2,
                obs_prey: 1,
                obs_landmarks: 4,
                view_radius: Some(0.4),
                ..PredatorPreyConfig::default()
            }),
            4 + 10 + 5 + 12,
            7,
        ),
    ];
    for (cfg, dim, n_flags) in cases {
        let mut w = World::new(&cfg, 1, 0).unwrap();
        let idle = common::idle(&w);
        let out = step(&mut w, &idle);
        let mut seen = 0;
        for (team, spec) in w.teams().iter().enumerate() {
            assert_eq!(spec.obs_dim, dim, "{cfg:?}");
            assert_eq!(w.obs(team).len(), spec.n_agents * dim);
            assert_eq!(out.next_obs[team].len(), spec.n_agents * dim);
            for row in w.obs(team).chunks(dim) {
                let flags = &row[dim - n_flags..];
                assert!(flags.iter().all(|&f| f == 0.0 || f == 1.0), "{row:?}");
                seen += flags.iter().filter(|&&f| f == 1.0).count();
            }
        }
        assert!(seen > 0, "{cfg:?}: some entity is within 0.4 of some agent");
    }
}

#[test]
fn team_specs_without_a_world_are_the_worlds_own() {
    let configs = [
        ScenarioConfig::navigation(7, 5),
        ScenarioConfig::navigation(7, 5)
            .with_view_radius(Some(0.3))
            .unwrap(),
        ScenarioConfig::pushball(9),
        ScenarioConfig::predator_prey(6, 4),
        ScenarioConfig::predator_prey(6, 4)
            .with_view_radius(Some(0.3))
            .unwrap(),
    ];
    for c in configs {
        let built = VecWorld::new(&c, 1, 0).unwrap().teams().to_vec();
        assert_eq!(c.team_specs().unwrap(), built, "{}", c.name());
    }
}

/// Observation-only fields change what agents see, never the game: same seed and actions give
/// the same states, rewards and metrics at any radius or observed count, and `same_games` says
/// so; a field the game reads (counts, arena, penalties) makes other games.
#[test]
fn same_games_ignores_what_agents_observe_and_nothing_else() {
    let full = nav_cfg(12, 12, None);
    let seen_less = match nav_cfg(12, 12, Some(0.3)) {
        ScenarioConfig::Navigation(c) => ScenarioConfig::Navigation(NavigationConfig {
            obs_agents: 2,
            obs_landmarks: 1,
            ..c
        }),
        _ => unreachable!(),
    };
    assert!(full.same_games(&seen_less) && seen_less.same_games(&full));
    let (mut a, mut b) = (
        VecWorld::new(&full, 2, 9).unwrap(),
        VecWorld::new(&seen_less, 2, 9).unwrap(),
    );
    assert_ne!(
        a.obs(0, 0),
        b.obs(0, 0),
        "the two configs do observe differently"
    );
    wander(&mut a, 30);
    wander(&mut b, 30);
    for e in 0..2 {
        let (wa, wb) = (a.env(e), b.env(e));
        assert_eq!(wa.agent_positions(0), wb.agent_positions(0));
        assert_eq!(wa.landmark_positions(), wb.landmark_positions());
        assert_eq!(wa.rewards(), wb.rewards());
    }

    let pp = pp_cfg(6, 2, 2, None);
    assert!(pp.same_games(&pp_cfg(6, 2, 2, Some(0.5))));
    assert!(!pp.same_games(&pp_cfg(6, 3, 2, Some(0.5))), "prey count");
    let ball = ScenarioConfig::pushball(8);
    let narrow = match &ball {
        ScenarioConfig::Pushball(c) => ScenarioConfig::Pushball(atoc_world::PushballConfig {
            obs_radius: 0.2,
            obs_agents: 3,
            ..c.clone()
        }),
        _ => unreachable!(),
    };
    assert!(ball.same_games(&narrow));
    let approach = match &ball {
        ScenarioConfig::Pushball(c) => ScenarioConfig::Pushball(atoc_world::PushballConfig {
            reward: atoc_world::PushballReward::Approach,
            ..c.clone()
        }),
        _ => unreachable!(),
    };
    assert!(!ball.same_games(&approach), "a different reward");
    for other in [
        nav_cfg(13, 12, None),
        nav_cfg(12, 11, Some(0.3)),
        match nav_cfg(12, 12, None) {
            ScenarioConfig::Navigation(c) => ScenarioConfig::Navigation(NavigationConfig {
                collision_penalty: 2.0,
                ..c
            }),
            _ => unreachable!(),
        },
        ball,
    ] {
        assert!(!full.same_games(&other), "{other:?}");
    }
}
