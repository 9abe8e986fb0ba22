//! Cooperative pushball: agents push a heavy ball to the origin and share one reward.
//!
//! Observation of agent i (`8 + 4*obs_agents` f32, 48 at the defaults): `[vx, vy, px, py]`,
//! the ball `[dx, dy, dvx, dvy]` relative to agent i, then for each of the at most `obs_agents`
//! nearest other agents within `obs_radius` (nearest first) `[dx, dy, dvx, dvy]`; missing
//! entries are zeros. The observable field is those observed agents.
//!
//! Reward (every agent, after the step): `-d`, the ball centre's distance to the origin.

use std::f32::consts::TAU;

use rand::Rng;

use crate::config::PushballConfig;
use crate::physics::V2;
use crate::scenario::{uniform_in_square, write_field, write_own, write_rel};
use crate::world::World;

/// Attempts to place an agent off the ball before accepting an overlapping spot.
const SPAWN_TRIES: usize = 100;

pub(crate) struct Params {
    obs_agents: usize,
    obs_radius: f32,
    obs_dim: usize,
}

impl From<&PushballConfig> for Params {
    fn from(c: &PushballConfig) -> Self {
        Self {
            obs_agents: c.obs_agents,
            obs_radius: c.obs_radius,
            obs_dim: c.obs_dim(),
        }
    }
}

pub(crate) fn spawn(w: &mut World, c: &PushballConfig) {
    let rng = &mut w.rng;
    let angle = rng.random_range(0.0..TAU);
    let dist = rng.random_range(c.ball_start_min..=c.ball_start_max);
    let ball = V2::new(angle.cos(), angle.sin()) * dist;
    let b = &mut w.bodies;
    b.clear();
    let clear = c.ball_radius + c.agent_radius;
    for _ in 0..c.n_agents {
        let mut p = uniform_in_square(rng, c.arena);
        for _ in 1..SPAWN_TRIES {
            if (p - ball).norm() >= clear {
                break;
            }
            p = uniform_in_square(rng, c.arena);
        }
        b.push(p, c.agent_radius, Some(c.agent_mass), c.accel, c.max_speed);
    }
    b.push(ball, c.ball_radius, Some(c.ball_mass), 0.0, None);
    b.n_agents = c.n_agents;
    b.n_movable = c.n_agents + 1;
    w.obstacles = c.n_agents..c.n_agents + 1;
    w.landmarks = c.n_agents + 1..c.n_agents + 1;
}

pub(crate) fn on_episode_start(w: &mut World) {
    w.tally.d0 = ball_distance(w);
}

fn ball_distance(w: &World) -> f64 {
    w.bodies.pos[w.obstacles.start].norm() as f64
}

pub(crate) fn observe_and_reward(w: &mut World, p: &Params) {
    let (d, k) = (p.obs_dim, p.obs_agents);
    let r2 = p.obs_radius * p.obs_radius;
    let ball = w.obstacles.start;
    let pos = &w.bodies.pos;
    let vel = &w.bodies.vel;
    let (pb, vb) = (pos[ball], vel[ball]);
    w.knn.reset(k);
    for i in 0..w.bodies.n_agents {
        let (pi, vi) = (pos[i], vel[i]);
        let row = &mut w.obs[0][i * d..(i + 1) * d];
        write_own(row, pi, vi);
        write_rel(row, 4, pi, vi, pb, vb);
        w.grids[0].knn(pi, r2, i as u32, &mut w.knn);
        let found = w.knn.as_slice();
        for (s, &(_, j)) in found.iter().enumerate() {
            write_rel(row, 8 + 4 * s, pi, vi, pos[j as usize], vel[j as usize]);
        }
        let f = i * k..(i + 1) * k;
        write_field(
            &mut w.field_idx[0][f.clone()],
            &mut w.field_dist[0][f],
            &mut w.field_len[0][i],
            found,
        );
    }
    w.rewards[0].fill(-pb.norm());
}

pub(crate) fn tally_step(w: &mut World) {
    w.tally.d_sum += ball_distance(w);
}

/// `score` = `1 - mean_t(d_t) / d_0` over the episode's steps (0 when `d_0 = 0`),
/// `final_distance` = ball–origin distance at the end.
pub(crate) fn metrics(w: &World) -> Vec<(&'static str, f64)> {
    let mean = w.tally.d_sum / w.t.max(1) as f64;
    let score = if w.tally.d0 > 0.0 {
        1.0 - mean / w.tally.d0
    } else {
        0.0
    };
    vec![("score", score), ("final_distance", ball_distance(w))]
}
