//! Predator–prey: 60 slower predators (team 0) chase 20 faster prey (team 1) among static
//! landmarks that both collide with.
//!
//! Observation of any agent (`4 + 4*obs_predators + 4*obs_prey + 2*obs_landmarks` f32, 40 at
//! the defaults): `[vx, vy, px, py]`, the `obs_predators` nearest other predators and the
//! `obs_prey` nearest other prey as `[dx, dy, dvx, dvy]`, then the `obs_landmarks` nearest
//! landmarks as `[dx, dy]`; each block nearest first, missing entries zeros. The observable
//! field of a predator is its observed predators, of a prey its observed prey.
//!
//! Rewards after the step, per touching predator–prey pair (`d < r_a + r_b`): the predator
//! gets `+catch_reward`, the prey `-catch_reward`. Each prey also gets `-f(|x|/W) - f(|y|/W)`,
//! `W` the arena half-width, with the paper's `f(a) = 0` for `a <= 0.9`, `10 (a - 0.9)` for
//! `0.9 < a < 1`, `e^{2a - 2}` otherwise. The paper (like MPE's `simple_tag`, whose arena is
//! `[-1, 1]^2`) applies `f` to the raw coordinate; with the arena scaled to `[-W, W]^2` we apply
//! it to the coordinate relative to `W`, so the penalty starts at 90% of the way to the edge.

use crate::config::PredatorPreyConfig;
use crate::physics::V2;
use crate::scenario::{uniform_in_square, write_field, write_own, write_rel};
use crate::world::World;

/// Landmarks spawn in this fraction of the arena (MPE `simple_tag` uses 0.9 of [-1, 1]).
const LANDMARK_SPAWN: f32 = 0.9;

pub(crate) struct Params {
    n_pred: usize,
    k_pred: usize,
    k_prey: usize,
    k_land: usize,
    arena: f32,
    catch_reward: f32,
    obs_dim: usize,
}

impl From<&PredatorPreyConfig> for Params {
    fn from(c: &PredatorPreyConfig) -> Self {
        Self {
            n_pred: c.n_predators,
            k_pred: c.obs_predators,
            k_prey: c.obs_prey,
            k_land: c.obs_landmarks,
            arena: c.arena,
            catch_reward: c.catch_reward,
            obs_dim: c.obs_dim(),
        }
    }
}

/// The paper's prey boundary penalty `f(a)` for one coordinate, `a = |x| / W`.
pub fn boundary_penalty(a: f32) -> f32 {
    if a <= 0.9 {
        0.0
    } else if a < 1.0 {
        10.0 * (a - 0.9)
    } else {
        (2.0 * a - 2.0).exp()
    }
}

pub(crate) fn spawn(w: &mut World, c: &PredatorPreyConfig) {
    let b = &mut w.bodies;
    b.clear();
    for _ in 0..c.n_predators {
        let p = uniform_in_square(&mut w.rng, c.arena);
        b.push(
            p,
            c.predator_radius,
            Some(c.agent_mass),
            c.predator_accel,
            c.predator_max_speed,
        );
    }
    for _ in 0..c.n_prey {
        let p = uniform_in_square(&mut w.rng, c.arena);
        b.push(
            p,
            c.prey_radius,
            Some(c.agent_mass),
            c.prey_accel,
            c.prey_max_speed,
        );
    }
    for _ in 0..c.n_landmarks {
        let p = uniform_in_square(&mut w.rng, LANDMARK_SPAWN * c.arena);
        b.push(p, c.landmark_radius, None, 0.0, None);
    }
    let n = c.n_predators + c.n_prey;
    b.n_agents = n;
    b.n_movable = n;
    w.landmarks = n..n + c.n_landmarks;
    w.obstacles = w.landmarks.clone();
}

pub(crate) fn observe_and_reward(w: &mut World, p: &Params) {
    let d = p.obs_dim;
    let l0 = w.landmarks.start;
    let pos = &w.bodies.pos;
    let vel = &w.bodies.vel;
    for team in 0..2 {
        let range = w.team_range[team].clone();
        for i in range.clone() {
            let local = i - range.start;
            let (pi, vi) = (pos[i], vel[i]);
            let row = &mut w.obs[team][local * d..(local + 1) * d];
            write_own(row, pi, vi);
            let mut at = 4;
            for (other, k) in [(0, p.k_pred), (1, p.k_prey)] {
                let base = w.team_range[other].start;
                let exclude = if other == team {
                    local as u32
                } else {
                    u32::MAX
                };
                w.knn.reset(k);
                w.grids[other].knn(pi, f32::INFINITY, exclude, &mut w.knn);
                let found = w.knn.as_slice();
                for (s, &(_, j)) in found.iter().enumerate() {
                    let j = base + j as usize;
                    write_rel(row, at + 4 * s, pi, vi, pos[j], vel[j]);
                }
                if other == team {
                    let f = local * k..(local + 1) * k;
                    write_field(
                        &mut w.field_idx[team][f.clone()],
                        &mut w.field_dist[team][f],
                        &mut w.field_len[team][local],
                        found,
                    );
                }
                at += 4 * k;
            }
            w.knn.reset(p.k_land);
            w.landmark_grid.knn(pi, f32::INFINITY, u32::MAX, &mut w.knn);
            for (s, &(_, j)) in w.knn.as_slice().iter().enumerate() {
                let rel: V2 = pos[l0 + j as usize] - pi;
                row[at + 2 * s] = rel.x;
                row[at + 2 * s + 1] = rel.y;
            }
        }
    }
    reward(w, p);
}

fn reward(w: &mut World, p: &Params) {
    w.rewards[0].fill(0.0);
    let prey = w.team_range[1].clone();
    for (r, i) in w.rewards[1].iter_mut().zip(prey) {
        let q = w.bodies.pos[i];
        *r = -boundary_penalty(q.x.abs() / p.arena) - boundary_penalty(q.y.abs() / p.arena);
    }
    for &(a, b) in &w.contacts.touching {
        let (a, b) = (a as usize, b as usize);
        // Pairs are (a < b) and predators come first, so a cross pair is a predator a, prey b.
        if a < p.n_pred && b >= p.n_pred {
            w.rewards[0][a] += p.catch_reward;
            w.rewards[1][b - p.n_pred] -= p.catch_reward;
        }
    }
}

fn is_catch(n_pred: usize) -> impl Fn(u32, u32) -> bool {
    move |a, b| (a as usize) < n_pred && (b as usize) >= n_pred
}

pub(crate) fn tally_step(w: &mut World) {
    let n_pred = w.team_range[0].len();
    w.tally.onsets += w.count_onsets(is_catch(n_pred));
    let catch = is_catch(n_pred);
    w.tally.contact_steps += w
        .contacts
        .touching
        .iter()
        .filter(|&&(a, b)| catch(a, b))
        .count() as u64;
}

/// `predator_score` / `prey_score` (per team, mean over agents of the episode's summed reward),
/// `catches` (onsets of predator–prey contact), `contact_steps` (touching predator–prey pairs
/// summed over steps: each is one +catch_reward for a predator).
pub(crate) fn metrics(w: &World) -> Vec<(&'static str, f64)> {
    vec![
        ("predator_score", w.tally.returns[0]),
        ("prey_score", w.tally.returns[1]),
        ("catches", w.tally.onsets as f64),
        ("contact_steps", w.tally.contact_steps as f64),
    ]
}
