//! Cooperative navigation: agents spread over landmarks without colliding.
//!
//! Observation of agent i (`4 + 4*obs_agents + 4*obs_landmarks` f32, 32 at the defaults):
//! `[vx, vy, px, py]`, then for each of the `obs_agents` nearest other agents (nearest first)
//! `[dx, dy, dvx, dvy]` (its position and velocity minus agent i's), then for each of the
//! `obs_landmarks` nearest landmarks `[dx, dy, dvx, dvy]` (landmarks are static, so
//! `dv = -v_i`). Missing entries are zeros. The observable field is the observed agents.
//!
//! Reward: `-d` (distance to the nearest landmark) minus `collision_penalty` when the agent
//! touches any other agent (`d < r_a + r_b`), after the step.

use crate::config::NavigationConfig;
use crate::physics::V2;
use crate::scenario::{uniform_in_square, write_field, write_own, write_rel};
use crate::world::World;

pub(crate) struct Params {
    obs_agents: usize,
    obs_landmarks: usize,
    penalty: f32,
    obs_dim: usize,
}

impl From<&NavigationConfig> for Params {
    fn from(c: &NavigationConfig) -> Self {
        Self {
            obs_agents: c.obs_agents,
            obs_landmarks: c.obs_landmarks,
            penalty: c.collision_penalty,
            obs_dim: c.obs_dim(),
        }
    }
}

pub(crate) fn spawn(w: &mut World, c: &NavigationConfig) {
    let b = &mut w.bodies;
    b.clear();
    for _ in 0..c.n_agents {
        let p = uniform_in_square(&mut w.rng, c.arena);
        b.push(p, c.agent_radius, Some(c.agent_mass), c.accel, c.max_speed);
    }
    for _ in 0..c.n_landmarks {
        let p = uniform_in_square(&mut w.rng, c.arena);
        b.push(p, c.landmark_radius, None, 0.0, None);
    }
    b.n_agents = c.n_agents;
    b.n_movable = c.n_agents;
    w.landmarks = c.n_agents..c.n_agents + c.n_landmarks;
    w.obstacles = 0..0;
}

pub(crate) fn observe_and_reward(w: &mut World, p: &Params) {
    let (d, k) = (p.obs_dim, p.obs_agents);
    let l0 = w.landmarks.start;
    w.knn.reset(k);
    // At least one landmark is searched: the reward needs the nearest.
    w.knn2.reset(p.obs_landmarks.max(1));
    let pos = &w.bodies.pos;
    let vel = &w.bodies.vel;
    for i in 0..w.bodies.n_agents {
        let (pi, vi) = (pos[i], vel[i]);
        let row = &mut w.obs[0][i * d..(i + 1) * d];
        write_own(row, pi, vi);
        w.grids[0].knn(pi, f32::INFINITY, i as u32, &mut w.knn);
        let found = w.knn.as_slice();
        for (s, &(_, j)) in found.iter().enumerate() {
            write_rel(row, 4 + 4 * s, pi, vi, pos[j as usize], vel[j as usize]);
        }
        let f = i * k..(i + 1) * k;
        write_field(
            &mut w.field_idx[0][f.clone()],
            &mut w.field_dist[0][f],
            &mut w.field_len[0][i],
            found,
        );
        w.landmark_grid
            .knn(pi, f32::INFINITY, u32::MAX, &mut w.knn2);
        let lms = w.knn2.as_slice();
        let at = 4 + 4 * k;
        for (s, &(_, j)) in lms.iter().take(p.obs_landmarks).enumerate() {
            write_rel(row, at + 4 * s, pi, vi, pos[l0 + j as usize], V2::zeros());
        }
        let nearest = lms.first().map_or(0.0, |e| e.0.sqrt());
        let hit = if w.touch_count[i] > 0 { p.penalty } else { 0.0 };
        w.rewards[0][i] = -nearest - hit;
    }
}

pub(crate) fn tally_step(w: &mut World) {
    w.tally.onsets += w.count_onsets(|_, _| true);
}

/// `mean_reward` (over agents and steps), `collisions` (contact onsets between agent pairs),
/// `occupied_pct` (landmarks with an agent centre within `occupy_radius` at the end, in %).
pub(crate) fn metrics(w: &World, c: &NavigationConfig) -> Vec<(&'static str, f64)> {
    let r = c.occupy_radius;
    let occupied = w
        .landmark_positions()
        .iter()
        .filter(|&&l| {
            let mut hit = false;
            w.grids[0].for_each_within(l, r, |_, _| hit = true);
            hit
        })
        .count();
    vec![
        ("mean_reward", w.tally.returns[0] / w.t.max(1) as f64),
        ("collisions", w.tally.onsets as f64),
        (
            "occupied_pct",
            100.0 * occupied as f64 / c.n_landmarks as f64,
        ),
    ]
}
