//! Observation layouts, rewards and metrics of the three scenarios on constructed states.

mod common;

use atoc_world::predator_prey::boundary_penalty;
use atoc_world::{
    Entity, NavigationConfig, PredatorPreyConfig, PushballConfig, PushballReward, ScenarioConfig,
    VecWorld, World,
};
use common::{agent, metric, park_all, step, step_idle};

fn nav(n_agents: usize, n_landmarks: usize, episode_len: usize) -> World {
    let cfg = ScenarioConfig::Navigation(NavigationConfig {
        n_agents,
        n_landmarks,
        episode_len,
        ..NavigationConfig::default()
    });
    World::new(&cfg, 11, 0).unwrap()
}

fn pp(n_predators: usize, n_prey: usize, n_landmarks: usize) -> World {
    let cfg = ScenarioConfig::PredatorPrey(PredatorPreyConfig {
        n_predators,
        n_prey,
        n_landmarks,
        ..PredatorPreyConfig::default()
    });
    World::new(&cfg, 5, 0).unwrap()
}

#[test]
fn default_observation_sizes_are_32_48_40() {
    let dims = |cfg: ScenarioConfig| {
        let v = VecWorld::new(&cfg, 2, 0).unwrap();
        let t: Vec<_> = v
            .teams()
            .iter()
            .map(|t| (t.name.clone(), t.n_agents, t.obs_dim, t.act_dim))
            .collect();
        for (team, spec) in v.teams().iter().enumerate() {
            assert_eq!(v.obs(1, team).len(), spec.n_agents * spec.obs_dim);
            assert!(v.obs(1, team).iter().all(|x| x.is_finite()));
        }
        t
    };
    let nav = dims(ScenarioConfig::by_name("navigation").unwrap());
    assert_eq!(nav, vec![("agents".into(), 50, 32, 2)]);
    let push = dims(ScenarioConfig::by_name("pushball").unwrap());
    assert_eq!(push, vec![("agents".into(), 50, 48, 2)]);
    let prey = dims(ScenarioConfig::by_name("predator_prey").unwrap());
    assert_eq!(
        prey,
        vec![("predators".into(), 60, 40, 2), ("prey".into(), 20, 40, 2)]
    );
}

#[test]
fn navigation_observation_is_nearest_first_and_zero_padded() {
    // 3 agents (2 others < obs_agents = 3) and 2 landmarks (< obs_landmarks = 4).
    let mut w = nav(3, 2, 50);
    w.place(agent(0, 0), [0.0, 0.0], [0.5, -0.25]).unwrap();
    w.place(agent(0, 1), [0.9, 0.0], [0.0, 1.0]).unwrap();
    w.place(agent(0, 2), [0.0, -0.4], [0.0, 0.0]).unwrap();
    w.place(Entity::Landmark(0), [-0.7, 0.0], [0.0, 0.0])
        .unwrap();
    w.place(Entity::Landmark(1), [0.0, 0.2], [0.0, 0.0])
        .unwrap();
    let row = &w.obs(0)[..32];
    let want: [f32; 32] = [
        0.5, -0.25, 0.0, 0.0, // own vel, pos
        0.0, -0.4, -0.5, 0.25, // agent 2 (0.4 away)
        0.9, 0.0, -0.5, 1.25, // agent 1 (0.9 away)
        0.0, 0.0, 0.0, 0.0, // padding
        0.0, 0.2, -0.5, 0.25, // landmark 1 (0.2 away)
        -0.7, 0.0, -0.5, 0.25, // landmark 0 (0.7 away)
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, // padding
    ];
    assert_eq!(row, &want);
    let fields = w.fields(0);
    assert_eq!(
        fields[0].iter().map(|n| n.index).collect::<Vec<_>>(),
        vec![2, 1]
    );
    assert!((fields[0][0].dist - 0.4).abs() < 1e-6 && (fields[0][1].dist - 0.9).abs() < 1e-6);
}

#[test]
fn pushball_observation_has_ball_then_agents_within_radius() {
    let cfg = ScenarioConfig::Pushball(PushballConfig {
        n_agents: 3,
        ..PushballConfig::default()
    });
    let mut w = World::new(&cfg, 2, 0).unwrap();
    w.place(Entity::Ball, [2.0, 0.0], [0.1, 0.0]).unwrap();
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.0, 0.99], [0.0, 0.0]).unwrap();
    w.place(agent(0, 2), [-1.01, 0.0], [0.0, 0.0]).unwrap();
    let row = &w.obs(0)[..48];
    assert_eq!(
        &row[..12],
        &[0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.1, 0.0, 0.0, 0.99, 0.0, 0.0]
    );
    assert!(
        row[12..].iter().all(|&x| x == 0.0),
        "agent 2 is beyond obs_radius 1.0"
    );
    assert_eq!(w.fields(0)[0].len(), 1);
    // The shared reward is minus the ball's distance to the origin after the step.
    let out = step_idle(&mut w);
    let d = w.ball().unwrap().0.norm();
    assert!(out.rewards[0].iter().all(|&r| r == -d));
}

#[test]
fn predator_prey_observation_blocks_exclude_self() {
    let mut w = pp(2, 2, 3);
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.5, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(1, 0), [0.0, 0.6], [0.0, 0.0]).unwrap();
    w.place(agent(1, 1), [0.0, -0.7], [0.0, 0.0]).unwrap();
    w.place(Entity::Landmark(0), [1.5, 1.5], [0.0, 0.0])
        .unwrap();
    w.place(Entity::Landmark(1), [-1.0, 0.0], [0.0, 0.0])
        .unwrap();
    w.place(Entity::Landmark(2), [1.5, -1.5], [0.0, 0.0])
        .unwrap();
    let pred0 = &w.obs(0)[..40];
    assert_eq!(&pred0[4..8], &[0.5, 0.0, 0.0, 0.0]); // the other predator
    assert!(pred0[8..24].iter().all(|&x| x == 0.0)); // 4 missing predators
    assert_eq!(&pred0[24..32], &[0.0, 0.6, 0.0, 0.0, 0.0, -0.7, 0.0, 0.0]); // prey, nearest first
    assert!(pred0[32..36].iter().all(|&x| x == 0.0)); // third prey missing
    assert_eq!(&pred0[36..40], &[-1.0, 0.0, 1.5, 1.5]); // 2 nearest landmarks, tie by index
    let prey1 = &w.obs(1)[40..80];
    assert_eq!(&prey1[4..8], &[0.0, 0.7, 0.0, 0.0]); // nearest predator first
    // The other prey (not itself): 0.6 - (-0.7) in f32.
    assert_eq!(&prey1[24..28], &[0.0, 0.6f32 + 0.7f32, 0.0, 0.0]);
    assert_eq!(w.fields(0)[0][0].index, 1);
    assert_eq!(w.fields(1)[1][0].index, 0);
}

#[test]
fn landmark_is_occupied_exactly_within_point_one() {
    for (x, want) in [(0.099f32, 100.0), (0.1, 100.0), (0.101, 0.0)] {
        let mut w = nav(1, 1, 1);
        w.place(Entity::Landmark(0), [0.0, 0.0], [0.0, 0.0])
            .unwrap();
        w.place(agent(0, 0), [x, 0.0], [0.0, 0.0]).unwrap();
        let out = step_idle(&mut w);
        let s = out.finished.expect("episode_len 1 ends at once");
        assert_eq!(metric(&s, "occupied_pct"), want, "agent at {x}");
    }
}

/// Two agents pushed into each other (half throttle, so they stay pressed together).
fn press(w: &mut World, steps: usize) -> Vec<atoc_world::EnvStep> {
    (0..steps)
        .map(|_| step(w, &[vec![[0.5, 0.0], [-0.5, 0.0]]]))
        .collect()
}

fn place_pair(w: &mut World, gap: f32) {
    let half = (0.1 + gap) / 2.0;
    w.place(agent(0, 0), [-half, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [half, 0.0], [0.0, 0.0]).unwrap();
}

#[test]
fn collision_counts_once_per_contact_onset_and_penalises_each_touching_step() {
    let mut w = nav(2, 1, 60);
    w.place(Entity::Landmark(0), [0.0, 5.0], [0.0, 0.0])
        .unwrap();
    place_pair(&mut w, 0.02);
    let mut steps = press(&mut w, 30);
    place_pair(&mut w, 0.02); // apart again: the next contact is a new onset
    steps.extend(press(&mut w, 30));
    // Count onsets independently from the trajectory (each placed state starts apart).
    let (mut onsets, mut touching_steps, mut prev) = (0, 0, false);
    for (t, out) in steps.iter().enumerate() {
        if t == 30 {
            prev = false;
        }
        let (p, q) = (&out.next_obs[0][2..4], &out.next_obs[0][32 + 2..32 + 4]);
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        let touching = d < 0.1;
        onsets += (touching && !prev) as usize;
        touching_steps += touching as usize;
        prev = touching;
        let to_landmark = (p[0].powi(2) + (p[1] - 5.0).powi(2)).sqrt();
        let want = -to_landmark - if touching { 1.0 } else { 0.0 };
        assert!(
            (out.rewards[0][0] - want).abs() < 1e-5,
            "{} vs {want}",
            out.rewards[0][0]
        );
    }
    assert!(
        onsets >= 2 && touching_steps >= 2 * onsets,
        "{onsets} onsets, {touching_steps} touching steps"
    );
    let s = steps
        .last()
        .unwrap()
        .finished
        .clone()
        .expect("60 steps end the episode");
    assert_eq!(metric(&s, "collisions"), onsets as f64);
    let mean = steps
        .iter()
        .map(|o| o.rewards[0].iter().map(|&r| r as f64).sum::<f64>() / 2.0)
        .sum::<f64>()
        / 60.0;
    assert!((metric(&s, "mean_reward") - mean).abs() < 1e-9);
    assert!((s.returns[0] - mean * 60.0).abs() < 1e-9);
}

#[test]
fn contact_at_the_start_is_not_an_onset() {
    let mut w = nav(2, 1, 5);
    w.place(Entity::Landmark(0), [0.0, 5.0], [0.0, 0.0])
        .unwrap();
    place_pair(&mut w, -0.03);
    let steps = press(&mut w, 5);
    let touching = |o: &atoc_world::EnvStep| (o.next_obs[0][2] - o.next_obs[0][34]).abs() < 0.1;
    assert!(steps.iter().all(touching));
    assert_eq!(
        metric(steps[4].finished.as_ref().unwrap(), "collisions"),
        0.0
    );
}

#[test]
fn predator_gains_and_prey_loses_ten_per_touching_pair() {
    let mut w = pp(3, 1, 0);
    park_all(&mut w);
    w.place(agent(1, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    // Just out of reach (r_pred + r_prey = 0.125); predator 2 stays parked far away.
    w.place(agent(0, 0), [-0.13, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.13, 0.0], [0.0, 0.0]).unwrap();
    let actions = [vec![[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]], vec![[0.0, 0.0]]];
    let first = step(&mut w, &actions);
    assert_eq!(first.rewards[0], vec![10.0, 10.0, 0.0]);
    assert_eq!(first.rewards[1], vec![-20.0]);
    let mut steps = vec![first];
    steps.extend((1..100).map(|_| step(&mut w, &actions)));
    // Onsets and touching pair-steps, counted independently from the positions.
    let (mut onsets, mut contact_steps, mut prev) = (0, 0, [false; 3]);
    for out in &steps {
        let prey = &out.next_obs[1][2..4];
        let mut sum = [0.0f32; 3];
        for (i, was) in prev.iter_mut().enumerate() {
            let p = &out.next_obs[0][40 * i + 2..40 * i + 4];
            let touching = ((p[0] - prey[0]).powi(2) + (p[1] - prey[1]).powi(2)).sqrt() < 0.125;
            onsets += (touching && !*was) as usize;
            contact_steps += touching as usize;
            sum[i] = if touching { 10.0 } else { 0.0 };
            *was = touching;
        }
        assert_eq!(out.rewards[0], sum.to_vec());
        assert_eq!(out.rewards[1], vec![-sum.iter().sum::<f32>()]);
    }
    let s = steps
        .last()
        .unwrap()
        .finished
        .clone()
        .expect("100 steps end the episode");
    assert!(onsets >= 2 && contact_steps > onsets);
    assert_eq!(metric(&s, "catches"), onsets as f64);
    assert_eq!(metric(&s, "contact_steps"), contact_steps as f64);
    assert!((metric(&s, "predator_score") - 10.0 * contact_steps as f64 / 3.0).abs() < 1e-6);
    assert!((metric(&s, "prey_score") + 10.0 * contact_steps as f64).abs() < 1e-6);
    assert_eq!(
        s.returns,
        vec![metric(&s, "predator_score"), metric(&s, "prey_score")]
    );
}

#[test]
fn prey_boundary_penalty_follows_the_paper_relative_to_the_arena() {
    assert_eq!(boundary_penalty(0.85), 0.0);
    assert!((boundary_penalty(0.95) - 0.5).abs() < 1e-6);
    assert!((boundary_penalty(1.2) - 0.4f32.exp()).abs() < 1e-6);
    let w_half = PredatorPreyConfig::default().arena;
    for (ax, ay, want) in [
        (0.85, 0.0, 0.0),
        (0.95, 0.0, -0.5),
        (-1.2, 0.0, -(0.4f32.exp())),
        (0.95, -1.2, -0.5 - 0.4f32.exp()),
    ] {
        let mut w = pp(1, 1, 0);
        park_all(&mut w);
        w.place(agent(1, 0), [ax * w_half, ay * w_half], [0.0, 0.0])
            .unwrap();
        let out = step_idle(&mut w);
        assert!(
            (out.rewards[1][0] - want).abs() < 1e-4,
            "({ax}, {ay}): {}",
            out.rewards[1][0]
        );
    }
}

#[test]
fn pushball_score_compares_mean_distance_with_the_start() {
    let cfg = ScenarioConfig::Pushball(PushballConfig {
        n_agents: 1,
        episode_len: 3,
        ..PushballConfig::default()
    });
    let mut w = World::new(&cfg, 2, 0).unwrap();
    w.place(agent(0, 0), [-2.5, -2.5], [0.0, 0.0]).unwrap();
    w.place(Entity::Ball, [2.0, 0.0], [-1.0, 0.0]).unwrap();
    // The ball coasts toward the origin: v_t = -(0.75^t), x_t = x_{t-1} + 0.1 v_t.
    let (mut x, mut v, mut sum) = (2.0f64, -1.0f64, 0.0);
    let mut last = None;
    for _ in 0..3 {
        v *= 0.75;
        x += 0.1 * v;
        sum += x;
        last = step_idle(&mut w).finished;
    }
    let s = last.unwrap();
    assert!((metric(&s, "final_distance") - x).abs() < 1e-5);
    assert!((metric(&s, "score") - (1.0 - sum / 3.0 / 2.0)).abs() < 1e-5);
}

#[test]
fn pushball_approach_reward_is_the_balls_speed_towards_the_origin() {
    let start = |reward| {
        let cfg = ScenarioConfig::Pushball(PushballConfig {
            n_agents: 1,
            reward,
            ..PushballConfig::default()
        });
        let mut w = World::new(&cfg, 2, 0).unwrap();
        w.place(agent(0, 0), [-2.5, -2.5], [0.0, 0.0]).unwrap();
        w
    };
    let mut w = start(PushballReward::Approach);
    // Towards the origin along x at 1 (0.75 after a step's damping): rewarded +0.75.
    w.place(Entity::Ball, [2.0, 0.0], [-1.0, 0.0]).unwrap();
    assert!((step_idle(&mut w).rewards[0][0] - 0.75).abs() < 1e-5);
    // Straight away from it: -0.75.
    w.place(Entity::Ball, [0.0, 2.0], [0.0, 1.0]).unwrap();
    assert!((step_idle(&mut w).rewards[0][0] + 0.75).abs() < 1e-5);
    // Across its bearing: only the small radial part the step's move adds.
    w.place(Entity::Ball, [0.0, 2.0], [1.0, 0.0]).unwrap();
    let radial = -0.75 * 0.075 / (0.075f32.powi(2) + 4.0).sqrt();
    assert!((step_idle(&mut w).rewards[0][0] - radial).abs() < 1e-5);
    // The paper's reward for the same ball is its distance.
    let mut w = start(PushballReward::Distance);
    w.place(Entity::Ball, [2.0, 0.0], [-1.0, 0.0]).unwrap();
    assert!((step_idle(&mut w).rewards[0][0] + (2.0 - 0.075)).abs() < 1e-5);
}

#[test]
fn env_auto_resets_after_episode_len_and_reports_once() {
    let mut v = VecWorld::new(&ScenarioConfig::navigation(4, 4), 2, 9).unwrap();
    let actions = vec![vec![0.3; 2 * 4 * 2]];
    for t in 1..=50 {
        let out = v.step(&actions).unwrap();
        for e in &out.envs {
            assert_eq!(e.truncated, t == 50);
            assert!(!e.terminal);
            assert_eq!(e.finished.is_some(), t == 50);
        }
        if t == 50 {
            let f = out.envs[1].finished.as_ref().unwrap();
            assert_eq!(f.episode, 0);
            let names: Vec<_> = f.metrics.iter().map(|m| m.0.as_str()).collect();
            assert_eq!(names, ["mean_reward", "collisions", "occupied_pct"]);
            // next_obs is the end of the old episode; obs() shows the new one.
            assert_ne!(out.envs[1].next_obs[0], v.obs(1, 0));
            assert_eq!(v.env(1).t(), 0);
            assert_eq!(v.env(1).episode(), 1);
        } else {
            assert_eq!(out.envs[0].next_obs[0], v.obs(0, 0));
        }
    }
}

#[test]
fn fields_are_the_nearest_same_team_agents_by_brute_force() {
    let mut v = VecWorld::new(&ScenarioConfig::predator_prey(60, 20), 1, 8).unwrap();
    for t in 0..30 {
        let a: Vec<Vec<f32>> = v
            .teams()
            .iter()
            .map(|s| {
                (0..s.n_agents * 2)
                    .map(|i| ((i * 13 + t * 7) % 17) as f32 / 8.0 - 1.0)
                    .collect()
            })
            .collect();
        v.step(&a).unwrap();
    }
    for (team, k) in [(0, 5), (1, 3)] {
        let pos = v.env(0).agent_positions(team);
        for (i, field) in v.fields(0, team).iter().enumerate() {
            let mut want: Vec<(f32, usize)> = (0..pos.len())
                .filter(|&j| j != i)
                .map(|j| {
                    let (dx, dy) = (pos[j].x - pos[i].x, pos[j].y - pos[i].y);
                    (dx * dx + dy * dy, j)
                })
                .collect();
            want.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let got: Vec<usize> = field.iter().map(|n| n.index).collect();
            let want_idx: Vec<usize> = want.iter().take(k).map(|w| w.1).collect();
            assert_eq!(got, want_idx, "team {team} agent {i}");
            for (n, w) in field.iter().zip(&want) {
                assert!((n.dist - w.0.sqrt()).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn svg_draws_every_entity_and_the_group_edges() {
    let v = VecWorld::new(&ScenarioConfig::predator_prey(6, 4), 1, 1).unwrap();
    let svg = v.svg(0, &[(0, 0, 1), (1, 2, 3), (1, 0, 9)]);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<circle").count(), 6 + 4 + 5);
    assert_eq!(
        svg.matches("fill=\"#3973ac\"").count(),
        6,
        "predators in the team-0 colour"
    );
    assert_eq!(
        svg.matches("fill=\"#c0392b\"").count(),
        4,
        "prey in the team-1 colour"
    );
    assert_eq!(svg.matches("<line").count(), 2);
    assert!(svg.contains("edge (1, 0, 9) names no agent"));
    let p = v.env(0).agent_positions(1)[2];
    assert!(svg.contains(&format!("x1=\"{}\" y1=\"{}\"", p.x, p.y)));
    let ball = VecWorld::new(&ScenarioConfig::pushball(3), 1, 1)
        .unwrap()
        .svg(0, &[]);
    assert_eq!(
        ball.matches("<circle").count(),
        3 + 2,
        "agents, the ball and its target ring"
    );
}
