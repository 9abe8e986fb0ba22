//! Cooperative pushball: agents push a heavy ball to the origin and share one reward. The
//! observation layout and the reward are documented on [`PushballConfig`].

use std::f32::consts::TAU;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::check::{Check, ConfigError, MAX_AGENTS, MAX_OBSERVED};
use crate::physics::{Bodies, PhysicsConfig, V2};
use crate::scenario::{Scenario, uniform_in_square, write_own, write_rel};
use crate::state::{Layout, Outputs, State, Tally, Team};
use crate::svg::Canvas;

/// Attempts to place an agent off the ball before accepting an overlapping spot.
const SPAWN_TRIES: usize = 100;
const BALL_COLOUR: &str = "#e67e22";
/// `Tally::sums` slots: the ball–target distance at the start, and summed after each step.
const D0: usize = 0;
const D_SUM: usize = 1;

/// Cooperative pushball: agents push a heavy ball to the origin; one shared reward.
///
/// Observation of agent i (`8 + 4*obs_agents` f32, 48 at the defaults): `[vx, vy, px, py]`,
/// the ball `[dx, dy, dvx, dvy]` relative to agent i, then for each of the at most `obs_agents`
/// nearest other agents within `obs_radius` (nearest first) `[dx, dy, dvx, dvy]`; missing
/// entries are zeros. The observable field is those observed agents.
///
/// Reward (every agent, after each step): `-d`, the ball centre's distance to the origin (the
/// paper's), or with `reward = "approach"` the ball's speed towards the origin. Agents also
/// collide with each other. Metrics: `score`, `final_distance`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PushballConfig {
    /// Agents, 50.
    pub n_agents: usize,
    /// Agents spawn uniformly in `[-arena, arena]^2`, off the ball; 3.0.
    pub arena: f32,
    /// Agent radius, 0.05.
    pub agent_radius: f32,
    /// Agent mass, 1.
    pub agent_mass: f32,
    /// Action scale, 5.0.
    pub accel: f32,
    /// Agent speed limit; none by default.
    pub max_speed: Option<f32>,
    /// Ball radius, 0.6 (12x the agent radius: 144x the area).
    pub ball_radius: f32,
    /// Ball mass, 200 at 50 agents; a change of `n_agents` through the scenario's `set_agents`
    /// (`--agents`) keeps this 4 per agent, so the team's push against the ball's inertia stays
    /// the paper's at any team size.
    pub ball_mass: f32,
    /// The ball starts at a uniform distance in `[ball_start_min, ball_start_max]` from the origin
    /// (the target), at a uniform angle; 1.5 and 2.5.
    pub ball_start_min: f32,
    /// See `ball_start_min`.
    pub ball_start_max: f32,
    /// At most this many nearest other agents are observed, 10 ...
    pub obs_agents: usize,
    /// ... and only those within this distance, 1.0.
    pub obs_radius: f32,
    /// Steps per episode, 100.
    pub episode_len: usize,
    /// What every agent is rewarded with; the paper's `distance` by default.
    pub reward: PushballReward,
    /// MPE integration constants.
    pub physics: PhysicsConfig,
}

/// The shared pushball reward.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushballReward {
    /// `-d`, the ball's distance to the origin: the paper's.
    #[default]
    Distance,
    /// `-ḋ = -(v_ball · p_ball) / d`, the ball's speed towards the origin (0 at the origin): a
    /// departure from the paper for the experiment of docs/results.md, "Why pushball does not
    /// learn". The step's push shows in its own reward, and Q carries no large action-blind
    /// offset (under `-d` it is ≈ -d/(1-γ) ≈ -50, which one agent's push barely changes).
    Approach,
}

impl Default for PushballConfig {
    fn default() -> Self {
        Self {
            n_agents: 50,
            arena: 3.0,
            agent_radius: 0.05,
            agent_mass: 1.0,
            accel: 5.0,
            max_speed: None,
            ball_radius: 0.6,
            ball_mass: 200.0,
            ball_start_min: 1.5,
            ball_start_max: 2.5,
            obs_agents: 10,
            obs_radius: 1.0,
            episode_len: 100,
            reward: PushballReward::Distance,
            physics: PhysicsConfig::default(),
        }
    }
}

impl PushballConfig {
    /// Checks every field; the error names the first bad one and its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Check { scope: "pushball" };
        c.count("n_agents", self.n_agents, 1, MAX_AGENTS)?;
        c.positive("arena", self.arena)?;
        c.positive("agent_radius", self.agent_radius)?;
        c.positive("agent_mass", self.agent_mass)?;
        c.non_negative("accel", self.accel)?;
        c.max_speed("max_speed", self.max_speed)?;
        c.positive("ball_radius", self.ball_radius)?;
        c.positive("ball_mass", self.ball_mass)?;
        c.non_negative("ball_start_min", self.ball_start_min)?;
        c.non_negative("ball_start_max", self.ball_start_max)?;
        if self.ball_start_max < self.ball_start_min {
            return Err(c.err(
                "ball_start_max",
                self.ball_start_max,
                &format!(">= ball_start_min ({})", self.ball_start_min),
            ));
        }
        c.count("obs_agents", self.obs_agents, 0, MAX_OBSERVED)?;
        c.non_negative("obs_radius", self.obs_radius)?;
        c.count("episode_len", self.episode_len, 1, u32::MAX as usize)?;
        self.physics.validate("pushball")
    }

    /// The shared reward for a ball at `pos` moving at `vel`.
    fn reward_at(&self, pos: V2, vel: V2) -> f32 {
        let d = pos.norm();
        match self.reward {
            PushballReward::Distance => -d,
            PushballReward::Approach if d > 0.0 => -vel.dot(&pos) / d,
            PushballReward::Approach => 0.0,
        }
    }

    /// Observation size: own vel + pos, ball rel pos + vel, then the observed agents.
    pub fn obs_dim(&self) -> usize {
        8 + 4 * self.obs_agents
    }
}

impl Scenario for PushballConfig {
    fn name(&self) -> &'static str {
        "pushball"
    }

    fn validate(&self) -> Result<(), ConfigError> {
        PushballConfig::validate(self)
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

    fn set_agents(&mut self, n: usize) {
        // Ten agents against the paper's 200 could move the ball ≈ 0.01 per step at most: the
        // reward never changed in the 400-episode small-preset runs (REPRODUCTION.md).
        if self.n_agents > 0 {
            self.ball_mass *= n as f32 / self.n_agents as f32;
        }
        self.n_agents = n;
    }

    fn teams(&self) -> Vec<Team> {
        vec![Team {
            name: "agents",
            n_agents: self.n_agents,
            obs_dim: self.obs_dim(),
            critic_only_dims: 0,
            field_slots: self.obs_agents,
            radius: self.agent_radius,
        }]
    }

    fn spawn(&self, rng: &mut ChaCha8Rng, b: &mut Bodies) -> Layout {
        let angle = rng.random_range(0.0..TAU);
        let dist = rng.random_range(self.ball_start_min..=self.ball_start_max);
        let ball = V2::new(angle.cos(), angle.sin()) * dist;
        let clear = self.ball_radius + self.agent_radius;
        for _ in 0..self.n_agents {
            let mut p = uniform_in_square(rng, self.arena);
            for _ in 1..SPAWN_TRIES {
                if (p - ball).norm() >= clear {
                    break;
                }
                p = uniform_in_square(rng, self.arena);
            }
            b.push(
                p,
                self.agent_radius,
                Some(self.agent_mass),
                self.accel,
                self.max_speed,
            );
        }
        b.push(ball, self.ball_radius, Some(self.ball_mass), 0.0, None);
        let n = self.n_agents;
        b.n_agents = n;
        b.n_movable = n + 1;
        Layout {
            landmarks: n + 1..n + 1,
            obstacles: n..n + 1,
            ball: Some(n),
            compass: None,
        }
    }

    fn on_episode_start(&self, state: &State, tally: &mut Tally) {
        tally.sums[D0] = ball_distance(state);
    }

    fn observe_and_reward(&self, state: &State, out: &mut Outputs) {
        let (d, k) = (self.obs_dim(), self.obs_agents);
        let r2 = self.obs_radius * self.obs_radius;
        let (pos, vel) = (state.pos(), state.vel());
        let ball = ball_index(state);
        let (pb, vb) = (pos[ball], vel[ball]);
        let grid = state.grid(0);
        let knn = &mut out.knn[0];
        knn.reset(k);
        for i in 0..state.n_agents() {
            let (pi, vi) = (pos[i], vel[i]);
            let row = &mut out.obs[0][i * d..(i + 1) * d];
            write_own(row, pi, vi);
            write_rel(row, 4, pi, vi, pb, vb);
            grid.knn(pi, r2, i as u32, knn);
            let found = knn.as_slice();
            for (slot, &(_, j)) in found.iter().enumerate() {
                write_rel(row, 8 + 4 * slot, pi, vi, pos[j as usize], vel[j as usize]);
            }
            out.fields[0].set(i, found);
        }
        out.rewards[0].fill(self.reward_at(pb, vb));
    }

    fn tally_step(&self, state: &State, tally: &mut Tally) {
        tally.sums[D_SUM] += ball_distance(state);
    }

    /// `score` = `1 - mean_t(d_t) / d_0` over the episode's steps (0 when `d_0 = 0`),
    /// `final_distance` = ball–origin distance at the end.
    fn metrics(&self, state: &State, tally: &Tally) -> Vec<(&'static str, f64)> {
        let mean = tally.sums[D_SUM] / state.t().max(1) as f64;
        let d0 = tally.sums[D0];
        let score = if d0 > 0.0 { 1.0 - mean / d0 } else { 0.0 };
        vec![("score", score), ("final_distance", ball_distance(state))]
    }

    /// The target (the ball's outline at the origin), then the ball.
    fn draw(&self, state: &State, canvas: &mut Canvas) {
        let ball = ball_index(state);
        let r = state.radius()[ball];
        canvas.dashed_circle(V2::zeros(), r, BALL_COLOUR, r * 0.05, 0.05);
        canvas.circle(state.pos()[ball], r, BALL_COLOUR, 0.9);
    }
}

fn ball_index(state: &State) -> usize {
    state.ball().expect("pushball spawns a ball")
}

fn ball_distance(state: &State) -> f64 {
    state.pos()[ball_index(state)].norm() as f64
}

#[cfg(test)]
mod tests {
    use crate::ScenarioConfig;

    #[test]
    fn a_smaller_team_pushes_a_proportionally_lighter_ball() {
        let paper = ScenarioConfig::by_name("pushball").unwrap();
        let mass = |s: &ScenarioConfig| match s {
            ScenarioConfig::Pushball(p) => (p.n_agents, p.ball_mass),
            _ => unreachable!(),
        };
        assert_eq!(mass(&paper), (50, 200.0));
        let small = paper.with_agents(10);
        assert_eq!(mass(&small), (10, 40.0));
        assert_eq!(mass(&small.with_agents(50)), (50, 200.0));
        small.validate().unwrap();
    }
}
