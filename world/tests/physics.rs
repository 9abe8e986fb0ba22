//! Physics against values computed here, independently, from the MPE formulas.

mod common;

use atoc_world::{NavigationConfig, PredatorPreyConfig, PushballConfig, ScenarioConfig, World};
use common::{agent, park_all, step, step_idle};

const DT: f64 = 0.1;
const DAMPING: f64 = 0.25;
const K: f64 = 1e-3;
const CONTACT: f64 = 100.0;

/// MPE soft contact force magnitude for centre distance `d` and radius sum `dmin`.
fn mpe_contact(d: f64, dmin: f64) -> f64 {
    CONTACT * K * (1.0 + (-(d - dmin) / K).exp()).ln()
}

fn navigation(n_agents: usize, episode_len: usize) -> World {
    let cfg = ScenarioConfig::Navigation(NavigationConfig {
        n_agents,
        n_landmarks: 1,
        episode_len,
        ..NavigationConfig::default()
    });
    World::new(&cfg, 7, 0).unwrap()
}

#[test]
fn lone_agent_approaches_terminal_speed_along_mpe_recurrence() {
    let mut w = navigation(1, 200);
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    let accel = 5.0;
    let (mut v, mut x) = (0.0f64, 0.0f64);
    for _ in 0..60 {
        step(&mut w, &[vec![[1.0, 0.0]]]);
        v = v * (1.0 - DAMPING) + accel * 1.0 * DT;
        x += v * DT;
        let got = w.agent_velocities(0)[0];
        assert!((got.x as f64 - v).abs() < 1e-4, "v {} vs {}", got.x, v);
        assert_eq!(got.y, 0.0);
        assert!((w.agent_positions(0)[0].x as f64 - x).abs() < 1e-3);
    }
    let terminal = accel * DT / DAMPING;
    assert!((w.agent_velocities(0)[0].x as f64 - terminal).abs() < 1e-4);
    assert!((terminal - 2.0).abs() < 1e-12);
}

#[test]
fn out_of_range_action_is_clipped_to_unit() {
    let mut a = navigation(1, 200);
    let mut b = navigation(1, 200);
    for w in [&mut a, &mut b] {
        w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    }
    for _ in 0..5 {
        step(&mut a, &[vec![[1.0, -1.0]]]);
        step(&mut b, &[vec![[250.0, -3.5]]]);
    }
    assert_eq!(a.agent_positions(0), b.agent_positions(0));
    assert_eq!(a.agent_velocities(0), b.agent_velocities(0));
}

#[test]
fn overlapping_agents_get_equal_and_opposite_contact_forces() {
    let mut w = navigation(2, 10);
    let (xa, xb) = (-0.03f32, 0.03f32);
    w.place(agent(0, 0), [xa, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [xb, 0.0], [0.0, 0.0]).unwrap();
    step_idle(&mut w);
    let f = mpe_contact((xb - xa) as f64, 0.1);
    let expect_v = f * DT; // mass 1, from rest
    let v = w.agent_velocities(0);
    assert!(
        (v[0].x as f64 + expect_v).abs() < 1e-4 * expect_v,
        "{} vs -{}",
        v[0].x,
        expect_v
    );
    assert_eq!(v[0].x, -v[1].x);
    assert_eq!(v[0].y, 0.0);
    assert_eq!(v[1].y, 0.0);
    // Position moved by v * dt after the velocity update (MPE integration order).
    let p = w.agent_positions(0);
    assert!(((p[0].x - xa) as f64 + expect_v * DT).abs() < 1e-5);
}

#[test]
fn contact_force_is_negligible_beyond_the_margin_and_zero_past_cutoff() {
    let mut w = navigation(2, 10);
    // Just apart by 5 margins: force is tiny but present in MPE; past 20 margins it is skipped.
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.1 + 0.025, 0.0], [0.0, 0.0])
        .unwrap();
    step_idle(&mut w);
    assert_eq!(w.agent_velocities(0)[0].x, 0.0);
    let mut w = navigation(2, 10);
    w.place(agent(0, 0), [0.0, 0.0], [0.0, 0.0]).unwrap();
    w.place(agent(0, 1), [0.1 + 0.005, 0.0], [0.0, 0.0])
        .unwrap();
    step_idle(&mut w);
    let expect = mpe_contact(0.105, 0.1) * DT;
    let got = -w.agent_velocities(0)[0].x as f64;
    assert!(
        got > 0.0 && (got - expect).abs() < 1e-3 * expect + 1e-12,
        "{got} vs {expect}"
    );
}

#[test]
fn ball_accelerates_two_hundred_times_less_than_the_agent_in_the_same_contact() {
    let cfg = ScenarioConfig::Pushball(PushballConfig {
        n_agents: 1,
        ..PushballConfig::default()
    });
    let mut w = World::new(&cfg, 3, 0).unwrap();
    let overlap = 0.02f32;
    w.place(atoc_world::Entity::Ball, [1.0, 0.0], [0.0, 0.0])
        .unwrap();
    w.place(agent(0, 0), [1.0 - 0.65 + overlap, 0.0], [0.0, 0.0])
        .unwrap();
    step_idle(&mut w);
    let (_, vball) = w.ball().unwrap();
    let vagent = w.agent_velocities(0)[0];
    let f = mpe_contact(0.65 - overlap as f64, 0.65);
    assert!((vagent.x as f64 + f * DT).abs() < 1e-4 * f * DT);
    assert!((vball.x as f64 - f * DT / 200.0).abs() < 1e-4 * f * DT / 200.0);
    let ratio = -(vagent.x / vball.x) as f64;
    assert!((ratio - 200.0).abs() < 0.01, "ratio {ratio}");
}

#[test]
fn max_speed_caps_predators_and_prey() {
    let cfg = ScenarioConfig::PredatorPrey(PredatorPreyConfig {
        n_predators: 1,
        n_prey: 1,
        n_landmarks: 0,
        episode_len: 200,
        ..PredatorPreyConfig::default()
    });
    let mut w = World::new(&cfg, 1, 0).unwrap();
    park_all(&mut w);
    let mut top = [0.0f32; 2];
    for _ in 0..50 {
        step(&mut w, &[vec![[1.0, 1.0]], vec![[-1.0, 1.0]]]);
        for (team, top) in top.iter_mut().enumerate() {
            *top = top.max(w.agent_velocities(team)[0].norm());
        }
    }
    // Uncapped terminal speeds would be 3*0.1/0.25*sqrt(2) and 4*0.1/0.25*sqrt(2).
    assert!(
        top[0] <= 1.0 + 1e-6 && top[0] > 1.0 - 1e-4,
        "predator {}",
        top[0]
    );
    assert!(
        top[1] <= 1.3 + 1e-6 && top[1] > 1.3 - 1e-4,
        "prey {}",
        top[1]
    );
}
