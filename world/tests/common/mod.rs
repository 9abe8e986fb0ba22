//! Helpers shared by the integration tests.
#![allow(dead_code)]

use atoc_world::{Entity, EnvStep, World};

/// Steps a single world with per-team actions given as `[x, y]` per agent.
pub fn step(w: &mut World, actions: &[Vec<[f32; 2]>]) -> EnvStep {
    let flat: Vec<Vec<f32>> = actions
        .iter()
        .map(|t| t.iter().flat_map(|a| a.iter().copied()).collect())
        .collect();
    let slices: Vec<&[f32]> = flat.iter().map(|v| v.as_slice()).collect();
    let mut out = EnvStep::default();
    w.step(&slices, &mut out).expect("valid actions");
    out
}

/// Zero actions for every agent of every team.
pub fn idle(w: &World) -> Vec<Vec<[f32; 2]>> {
    w.teams()
        .iter()
        .map(|t| vec![[0.0, 0.0]; t.n_agents])
        .collect()
}

pub fn agent(team: usize, index: usize) -> Entity {
    Entity::Agent { team, index }
}

/// Parks every agent of every team far apart on a line, at rest, so tests start from a blank
/// state and place only the entities they reason about.
pub fn park_all(w: &mut World) {
    let mut x = 100.0;
    for team in 0..w.teams().len() {
        for i in 0..w.teams()[team].n_agents {
            w.place(agent(team, i), [x, 100.0], [0.0, 0.0]).unwrap();
            x += 10.0;
        }
    }
}

pub fn metric(summary: &atoc_world::EpisodeSummary, name: &str) -> f64 {
    summary
        .metrics
        .iter()
        .find(|(k, _)| k == name)
        .unwrap_or_else(|| panic!("metric {name} missing from {:?}", summary.metrics))
        .1
}

/// One step with zero actions.
pub fn step_idle(w: &mut World) -> EnvStep {
    let a = idle(w);
    step(w, &a)
}
