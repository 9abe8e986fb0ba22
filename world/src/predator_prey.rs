//! Predator–prey: slower predators (team 0) chase faster prey (team 1) among static landmarks
//! that both collide with. The observation layout and the rewards are documented on
//! [`PredatorPreyConfig`].

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::check::{Check, ConfigError, MAX_AGENTS, MAX_OBSERVED};
use crate::physics::{Bodies, PhysicsConfig, V2};
use crate::scenario::{Scenario, uniform_in_square, write_own, write_rel};
use crate::state::{Layout, Outputs, State, Tally, Team};
use crate::view::{self, flag_dims, max_d2, write_flags};

/// Landmarks spawn in this fraction of the arena (MPE `simple_tag` uses 0.9 of [-1, 1]).
const LANDMARK_SPAWN: f32 = 0.9;
/// `Tally::sums` slots: predator–prey contact onsets, and touching predator–prey pair-steps.
const CATCHES: usize = 0;
const CONTACT_STEPS: usize = 1;

/// Predator–prey: slower predators chase faster prey among static landmarks; two teams.
///
/// Teams: 0 = predators, 1 = prey. Observation of any agent
/// (`4 + 4*obs_predators + 4*obs_prey + 2*obs_landmarks` f32, 40 at the defaults):
/// `[vx, vy, px, py]`, the `obs_predators` nearest other predators and the `obs_prey` nearest
/// other prey as `[dx, dy, dvx, dvy]`, then the `obs_landmarks` nearest landmarks as `[dx, dy]`;
/// each block nearest first, missing entries zeros. The observable field of a predator is its
/// observed predators, of a prey its observed prey.
///
/// With a finite `view_radius` (one for both teams) only predators, prey and landmarks whose
/// centre is within it are observed (the nearest of those, in the same slots; the rest stay
/// zero), and the observation gains `obs_predators + obs_prey + obs_landmarks` flags at its end,
/// one per slot in slot order (predators, prey, landmarks): 1 where the slot holds an entity, 0
/// where it is empty (`4 + 5*obs_predators + 5*obs_prey + 3*obs_landmarks` f32, 50 at the
/// other defaults). The observable field then holds only same-team agents inside the radius.
/// Unlimited (the default) is the layout above without flags.
///
/// Rewards after each step, per touching predator–prey pair (`d < r_a + r_b`): the predator
/// gets `+catch_reward`, the prey `-catch_reward`. Each prey also gets `-f(|x|/W) - f(|y|/W)`
/// ([`boundary_penalty`]), `W` = `arena`: the paper's `f` is written for
/// MPE's `[-1, 1]^2` arena, so with the arena scaled to `[-W, W]^2` it is applied to the
/// coordinate relative to `W` (the penalty starts 90% of the way to the edge).
/// Metrics: `predator_score`, `prey_score`, `catches`, `contact_steps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredatorPreyConfig {
    /// Predators (team 0), 60.
    pub n_predators: usize,
    /// Prey (team 1), 20.
    pub n_prey: usize,
    /// Static colliding landmarks, 5.
    pub n_landmarks: usize,
    /// Arena half-width `W`, 2.0: agents spawn in `[-W, W]^2`, landmarks in `[-0.9W, 0.9W]^2`, and
    /// the prey boundary penalty is applied to `|x|/W` and `|y|/W`.
    pub arena: f32,
    /// Predator radius, 0.075.
    pub predator_radius: f32,
    /// Predator action scale, 3.0.
    pub predator_accel: f32,
    /// Predator speed limit, 1.0.
    pub predator_max_speed: Option<f32>,
    /// Prey radius, 0.05.
    pub prey_radius: f32,
    /// Prey action scale, 4.0.
    pub prey_accel: f32,
    /// Prey speed limit, 1.3.
    pub prey_max_speed: Option<f32>,
    /// Mass of every agent, 1.
    pub agent_mass: f32,
    /// Landmark radius, 0.2.
    pub landmark_radius: f32,
    /// Nearest other predators in the observation, 5.
    pub obs_predators: usize,
    /// Nearest other prey in the observation, 3.
    pub obs_prey: usize,
    /// Nearest landmarks in the observation (rel pos only), 2.
    pub obs_landmarks: usize,
    /// Sight range of every agent, both teams: predators, prey and landmarks whose centre is
    /// farther than this are not observed (slot zero, flag 0) and not in the observable field; a
    /// finite radius adds the flags. Unlimited by default (`None`, written `"unlimited"`): the k
    /// nearest at any distance and no flags.
    #[serde(with = "view::serde_radius")]
    pub view_radius: Option<f32>,
    /// A predator gains and a prey loses this per touching predator–prey pair per step, 10.
    pub catch_reward: f32,
    /// Steps per episode, 100.
    pub episode_len: usize,
    /// MPE integration constants.
    pub physics: PhysicsConfig,
}

impl Default for PredatorPreyConfig {
    fn default() -> Self {
        Self {
            n_predators: 60,
            n_prey: 20,
            n_landmarks: 5,
            arena: 2.0,
            predator_radius: 0.075,
            predator_accel: 3.0,
            predator_max_speed: Some(1.0),
            prey_radius: 0.05,
            prey_accel: 4.0,
            prey_max_speed: Some(1.3),
            agent_mass: 1.0,
            landmark_radius: 0.2,
            obs_predators: 5,
            obs_prey: 3,
            obs_landmarks: 2,
            view_radius: None,
            catch_reward: 10.0,
            episode_len: 100,
            physics: PhysicsConfig::default(),
        }
    }
}

impl PredatorPreyConfig {
    /// Checks every field; the error names the first bad one and its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Check {
            scope: "predator_prey",
        };
        c.count("n_predators", self.n_predators, 1, MAX_AGENTS)?;
        c.count("n_prey", self.n_prey, 1, MAX_AGENTS)?;
        c.count("n_landmarks", self.n_landmarks, 0, MAX_AGENTS)?;
        c.positive("arena", self.arena)?;
        c.positive("predator_radius", self.predator_radius)?;
        c.non_negative("predator_accel", self.predator_accel)?;
        c.max_speed("predator_max_speed", self.predator_max_speed)?;
        c.positive("prey_radius", self.prey_radius)?;
        c.non_negative("prey_accel", self.prey_accel)?;
        c.max_speed("prey_max_speed", self.prey_max_speed)?;
        c.positive("agent_mass", self.agent_mass)?;
        c.positive("landmark_radius", self.landmark_radius)?;
        c.count("obs_predators", self.obs_predators, 0, MAX_OBSERVED)?;
        c.count("obs_prey", self.obs_prey, 0, MAX_OBSERVED)?;
        c.count("obs_landmarks", self.obs_landmarks, 0, MAX_OBSERVED)?;
        c.view_radius("view_radius", self.view_radius)?;
        c.non_negative("catch_reward", self.catch_reward)?;
        c.count("episode_len", self.episode_len, 1, u32::MAX as usize)?;
        self.physics.validate("predator_prey")
    }

    /// Observation size (both teams): own vel + pos, predators and prey (rel pos + vel), landmarks
    /// (rel pos), then (finite `view_radius` only) one seen flag per slot.
    pub fn obs_dim(&self) -> usize {
        let slots = self.obs_predators + self.obs_prey + self.obs_landmarks;
        4 + 4 * self.obs_predators
            + 4 * self.obs_prey
            + 2 * self.obs_landmarks
            + flag_dims(self.view_radius.is_some(), slots)
    }
}

/// The paper's prey boundary penalty `f(a)` for one coordinate, `a = |x| / W`: 0 for
/// `a <= 0.9`, `10 (a - 0.9)` for `0.9 < a < 1`, `e^{2a - 2}` otherwise.
pub fn boundary_penalty(a: f32) -> f32 {
    if a <= 0.9 {
        0.0
    } else if a < 1.0 {
        10.0 * (a - 0.9)
    } else {
        (2.0 * a - 2.0).exp()
    }
}

impl Scenario for PredatorPreyConfig {
    fn name(&self) -> &'static str {
        "predator_prey"
    }

    fn validate(&self) -> Result<(), ConfigError> {
        PredatorPreyConfig::validate(self)
    }

    fn episode_len(&self) -> usize {
        self.episode_len
    }

    fn physics(&self) -> &PhysicsConfig {
        &self.physics
    }

    fn arena(&self) -> f32 {
        self.arena
    }

    /// The predators: the team whose communication the paper studies.
    fn set_agents(&mut self, n: usize) {
        self.n_predators = n;
    }

    fn teams(&self) -> Vec<Team> {
        let team = |name, n_agents, field_slots, radius| Team {
            name,
            n_agents,
            obs_dim: self.obs_dim(),
            critic_only_dims: 0,
            field_slots,
            radius,
        };
        vec![
            team(
                "predators",
                self.n_predators,
                self.obs_predators,
                self.predator_radius,
            ),
            team("prey", self.n_prey, self.obs_prey, self.prey_radius),
        ]
    }

    fn spawn(&self, rng: &mut ChaCha8Rng, b: &mut Bodies) -> Layout {
        for _ in 0..self.n_predators {
            let p = uniform_in_square(rng, self.arena);
            b.push(
                p,
                self.predator_radius,
                Some(self.agent_mass),
                self.predator_accel,
                self.predator_max_speed,
            );
        }
        for _ in 0..self.n_prey {
            let p = uniform_in_square(rng, self.arena);
            b.push(
                p,
                self.prey_radius,
                Some(self.agent_mass),
                self.prey_accel,
                self.prey_max_speed,
            );
        }
        for _ in 0..self.n_landmarks {
            let p = uniform_in_square(rng, LANDMARK_SPAWN * self.arena);
            b.push(p, self.landmark_radius, None, 0.0, None);
        }
        let n = self.n_predators + self.n_prey;
        b.n_agents = n;
        b.n_movable = n;
        Layout {
            landmarks: n..n + self.n_landmarks,
            obstacles: n..n + self.n_landmarks,
            ball: None,
            compass: None,
        }
    }

    fn observe_and_reward(&self, state: &State, out: &mut Outputs) {
        for team in 0..2 {
            for i in state.team_ranges()[team].clone() {
                self.observe(state, out, team, i);
            }
        }
        self.reward(state, out);
    }

    fn tally_step(&self, state: &State, tally: &mut Tally) {
        let catch =
            |a: u32, b: u32| (a as usize) < self.n_predators && (b as usize) >= self.n_predators;
        tally.sums[CATCHES] += state.count_onsets(catch) as f64;
        let touching = state.touching().iter().filter(|&&(a, b)| catch(a, b));
        tally.sums[CONTACT_STEPS] += touching.count() as f64;
    }

    /// `predator_score` / `prey_score` (per team, mean over agents of the episode's summed reward),
    /// `catches` (onsets of predator–prey contact), `contact_steps` (touching predator–prey pairs
    /// summed over steps: each is one +catch_reward for a predator).
    fn metrics(&self, _state: &State, tally: &Tally) -> Vec<(&'static str, f64)> {
        vec![
            ("predator_score", tally.returns[0]),
            ("prey_score", tally.returns[1]),
            ("catches", tally.sums[CATCHES]),
            ("contact_steps", tally.sums[CONTACT_STEPS]),
        ]
    }
}

impl PredatorPreyConfig {
    /// Writes the observation and observable field of agent `i` (global index) of `team`.
    fn observe(&self, state: &State, out: &mut Outputs, team: usize, i: usize) {
        let d = self.obs_dim();
        let (pos, vel) = (state.pos(), state.vel());
        let local = i - state.team_ranges()[team].start;
        let (pi, vi) = (pos[i], vel[i]);
        let row = &mut out.obs[team][local * d..(local + 1) * d];
        write_own(row, pi, vi);
        let (seen_d2, flagged) = (max_d2(self.view_radius), self.view_radius.is_some());
        // Flags (finite radius only) follow the predator, prey and landmark blocks.
        let mut flags = 4 + 4 * self.obs_predators + 4 * self.obs_prey + 2 * self.obs_landmarks;
        let mut at = 4;
        let knn = &mut out.knn[0];
        for (other, k) in [(0, self.obs_predators), (1, self.obs_prey)] {
            let base = state.team_ranges()[other].start;
            let exclude = if other == team {
                local as u32
            } else {
                u32::MAX
            };
            knn.reset(k);
            state.grid(other).knn(pi, seen_d2, exclude, knn);
            let found = knn.as_slice();
            write_flags(row, flagged, flags, found.len());
            flags += k;
            for (slot, &(_, j)) in found.iter().enumerate() {
                let j = base + j as usize;
                write_rel(row, at + 4 * slot, pi, vi, pos[j], vel[j]);
            }
            if other == team {
                out.fields[team].set(local, found);
            }
            at += 4 * k;
        }
        knn.reset(self.obs_landmarks);
        state.landmark_grid().knn(pi, seen_d2, u32::MAX, knn);
        write_flags(row, flagged, flags, knn.as_slice().len());
        let l0 = state.landmarks().start;
        for (slot, &(_, j)) in knn.as_slice().iter().enumerate() {
            let rel: V2 = pos[l0 + j as usize] - pi;
            row[at + 2 * slot] = rel.x;
            row[at + 2 * slot + 1] = rel.y;
        }
    }

    fn reward(&self, state: &State, out: &mut Outputs) {
        let n_pred = self.n_predators;
        out.rewards[0].fill(0.0);
        let prey = state.team_ranges()[1].clone();
        for (r, i) in out.rewards[1].iter_mut().zip(prey) {
            let q = state.pos()[i];
            *r = -boundary_penalty(q.x.abs() / self.arena)
                - boundary_penalty(q.y.abs() / self.arena);
        }
        for &(a, b) in state.touching() {
            let (a, b) = (a as usize, b as usize);
            // Pairs are (a < b) and predators come first, so a cross pair is a predator a, prey b.
            if a < n_pred && b >= n_pred {
                out.rewards[0][a] += self.catch_reward;
                out.rewards[1][b - n_pred] -= self.catch_reward;
            }
        }
    }
}
