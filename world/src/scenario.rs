//! Dispatch from a world to its scenario's rules, and helpers the scenarios share.

use rand::Rng;

use crate::config::ScenarioConfig;
use crate::physics::V2;
use crate::world::{TeamSpec, World};
use crate::{navigation, predator_prey, pushball};

pub(crate) fn teams(cfg: &ScenarioConfig) -> Vec<TeamSpec> {
    let team = |name: &str, n_agents, obs_dim| TeamSpec {
        name: name.to_string(),
        n_agents,
        obs_dim,
        act_dim: 2,
    };
    match cfg {
        ScenarioConfig::Navigation(c) => vec![team("agents", c.n_agents, c.obs_dim())],
        ScenarioConfig::Pushball(c) => vec![team("agents", c.n_agents, c.obs_dim())],
        ScenarioConfig::PredatorPrey(c) => vec![
            team("predators", c.n_predators, c.obs_dim()),
            team("prey", c.n_prey, c.obs_dim()),
        ],
    }
}

/// Slots of the observable field per agent, per team.
pub(crate) fn field_sizes(cfg: &ScenarioConfig) -> Vec<usize> {
    match cfg {
        ScenarioConfig::Navigation(c) => vec![c.obs_agents],
        ScenarioConfig::Pushball(c) => vec![c.obs_agents],
        ScenarioConfig::PredatorPrey(c) => vec![c.obs_predators, c.obs_prey],
    }
}

/// Agent radius per team.
pub(crate) fn team_radii(cfg: &ScenarioConfig) -> Vec<f32> {
    match cfg {
        ScenarioConfig::Navigation(c) => vec![c.agent_radius],
        ScenarioConfig::Pushball(c) => vec![c.agent_radius],
        ScenarioConfig::PredatorPrey(c) => vec![c.predator_radius, c.prey_radius],
    }
}

pub(crate) fn spawn(w: &mut World) {
    match w.cfg.clone() {
        ScenarioConfig::Navigation(c) => navigation::spawn(w, &c),
        ScenarioConfig::Pushball(c) => pushball::spawn(w, &c),
        ScenarioConfig::PredatorPrey(c) => predator_prey::spawn(w, &c),
    }
}

pub(crate) fn on_episode_start(w: &mut World) {
    if let ScenarioConfig::Pushball(_) = w.cfg {
        pushball::on_episode_start(w);
    }
}

pub(crate) fn observe_and_reward(w: &mut World) {
    // The configs are small and plain; matching on a reference would borrow all of `w`.
    match &w.cfg {
        ScenarioConfig::Navigation(c) => {
            let p = navigation::Params::from(c);
            navigation::observe_and_reward(w, &p)
        }
        ScenarioConfig::Pushball(c) => {
            let p = pushball::Params::from(c);
            pushball::observe_and_reward(w, &p)
        }
        ScenarioConfig::PredatorPrey(c) => {
            let p = predator_prey::Params::from(c);
            predator_prey::observe_and_reward(w, &p)
        }
    }
}

pub(crate) fn tally_step(w: &mut World) {
    match w.cfg {
        ScenarioConfig::Navigation(_) => navigation::tally_step(w),
        ScenarioConfig::Pushball(_) => pushball::tally_step(w),
        ScenarioConfig::PredatorPrey(_) => predator_prey::tally_step(w),
    }
}

pub(crate) fn metrics(w: &World) -> Vec<(String, f64)> {
    let named = |m: Vec<(&str, f64)>| m.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    match &w.cfg {
        ScenarioConfig::Navigation(c) => named(navigation::metrics(w, c)),
        ScenarioConfig::Pushball(_) => named(pushball::metrics(w)),
        ScenarioConfig::PredatorPrey(_) => named(predator_prey::metrics(w)),
    }
}

/// A point uniform in `[-half, half]^2`.
pub(crate) fn uniform_in_square(rng: &mut impl Rng, half: f32) -> V2 {
    V2::new(
        rng.random_range(-half..=half),
        rng.random_range(-half..=half),
    )
}

/// Writes `[dx, dy, dvx, dvy]` of entity (`pj`, `vj`) relative to (`p`, `v`) at `row[at..at+4]`.
#[inline]
pub(crate) fn write_rel(row: &mut [f32], at: usize, p: V2, v: V2, pj: V2, vj: V2) {
    row[at] = pj.x - p.x;
    row[at + 1] = pj.y - p.y;
    row[at + 2] = vj.x - v.x;
    row[at + 3] = vj.y - v.y;
}

/// Writes `[vx, vy, px, py]` at the start of `row` and zeroes the rest (the padding).
#[inline]
pub(crate) fn write_own(row: &mut [f32], p: V2, v: V2) {
    row.fill(0.0);
    row[0] = v.x;
    row[1] = v.y;
    row[2] = p.x;
    row[3] = p.y;
}

/// Records an agent's observable field (`idx`, `dist`: its `k` slots) from a k-nearest result.
#[inline]
pub(crate) fn write_field(idx: &mut [u32], dist: &mut [f32], len: &mut u32, found: &[(f32, u32)]) {
    for (s, &(d2, j)) in found.iter().enumerate() {
        idx[s] = j;
        dist[s] = d2.sqrt();
    }
    *len = found.len() as u32;
}
