//! Scenario configurations: every size, count, radius, speed and episode length is a field with
//! the paper's value (or the MPE constant) as its default, and `validate` names the bad field.

use serde::{Deserialize, Serialize};

use crate::check::Check;
pub use crate::check::{ConfigError, MAX_AGENTS, MAX_OBSERVED};
pub use crate::physics::PhysicsConfig;

/// Cooperative navigation: N agents should occupy L landmarks without colliding.
///
/// Observation of agent i (`4 + 4*obs_agents + 4*obs_landmarks` f32, 32 at the defaults):
/// `[vx, vy, px, py]`, then for each of the `obs_agents` nearest other agents (nearest first)
/// `[dx, dy, dvx, dvy]` (its position and velocity minus agent i's), then for each of the
/// `obs_landmarks` nearest landmarks `[dx, dy, dvx, dvy]` (landmarks are static: `dv = -v_i`).
/// Missing entries are zeros. The observable field is the observed agents.
///
/// Reward after each step: `-d` (distance to the nearest landmark), minus `collision_penalty`
/// when the agent touches another agent (`d < r_a + r_b`). Metrics: `mean_reward`,
/// `collisions`, `occupied_pct` (see the crate docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavigationConfig {
    /// Agents, 50 (the transfer test uses 100).
    pub n_agents: usize,
    /// Landmarks, 50 (at least 1: the reward is the distance to the nearest one).
    pub n_landmarks: usize,
    /// Agents and landmarks spawn uniformly in `[-arena, arena]^2`; 1.0.
    pub arena: f32,
    /// Agent radius, 0.05.
    pub agent_radius: f32,
    /// Landmark radius (drawn only; landmarks do not collide), 0.05.
    pub landmark_radius: f32,
    /// Agent mass, 1.
    pub agent_mass: f32,
    /// Action scale (MPE `accel`/sensitivity), 5.0.
    pub accel: f32,
    /// Speed limit; none by default.
    pub max_speed: Option<f32>,
    /// Nearest other agents in the observation (and the observable field), 3.
    pub obs_agents: usize,
    /// Nearest landmarks in the observation, 4.
    pub obs_landmarks: usize,
    /// Extra penalty for a step in which the agent touches another agent, 1.0.
    pub collision_penalty: f32,
    /// A landmark is occupied when an agent centre is within this distance, 0.1.
    pub occupy_radius: f32,
    /// Steps per episode, 50.
    pub episode_len: usize,
    /// MPE integration constants.
    pub physics: PhysicsConfig,
}

impl Default for NavigationConfig {
    fn default() -> Self {
        Self {
            n_agents: 50,
            n_landmarks: 50,
            arena: 1.0,
            agent_radius: 0.05,
            landmark_radius: 0.05,
            agent_mass: 1.0,
            accel: 5.0,
            max_speed: None,
            obs_agents: 3,
            obs_landmarks: 4,
            collision_penalty: 1.0,
            occupy_radius: 0.1,
            episode_len: 50,
            physics: PhysicsConfig::default(),
        }
    }
}

impl NavigationConfig {
    /// Checks every field; the error names the first bad one and its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Check {
            scope: "navigation",
        };
        c.count("n_agents", self.n_agents, 1, MAX_AGENTS)?;
        c.count("n_landmarks", self.n_landmarks, 1, MAX_AGENTS)?;
        c.positive("arena", self.arena)?;
        c.positive("agent_radius", self.agent_radius)?;
        c.positive("landmark_radius", self.landmark_radius)?;
        c.positive("agent_mass", self.agent_mass)?;
        c.non_negative("accel", self.accel)?;
        c.max_speed("max_speed", self.max_speed)?;
        c.count("obs_agents", self.obs_agents, 0, MAX_OBSERVED)?;
        c.count("obs_landmarks", self.obs_landmarks, 0, MAX_OBSERVED)?;
        c.non_negative("collision_penalty", self.collision_penalty)?;
        c.non_negative("occupy_radius", self.occupy_radius)?;
        c.count("episode_len", self.episode_len, 1, u32::MAX as usize)?;
        self.physics.validate("navigation")
    }

    /// Observation size: own vel + pos, then rel pos + rel vel of the observed agents and landmarks.
    pub fn obs_dim(&self) -> usize {
        4 + 4 * self.obs_agents + 4 * self.obs_landmarks
    }
}

/// Cooperative pushball: agents push a heavy ball to the origin; one shared reward.
///
/// Observation of agent i (`8 + 4*obs_agents` f32, 48 at the defaults): `[vx, vy, px, py]`,
/// the ball `[dx, dy, dvx, dvy]` relative to agent i, then for each of the at most `obs_agents`
/// nearest other agents within `obs_radius` (nearest first) `[dx, dy, dvx, dvy]`; missing
/// entries are zeros. The observable field is those observed agents.
///
/// Reward (every agent, after each step): `-d`, the ball centre's distance to the origin.
/// Agents also collide with each other. Metrics: `score`, `final_distance`.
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
    /// Ball mass, 200.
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
    /// MPE integration constants.
    pub physics: PhysicsConfig,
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

    /// Observation size: own vel + pos, ball rel pos + vel, then the observed agents.
    pub fn obs_dim(&self) -> usize {
        8 + 4 * self.obs_agents
    }
}

/// Predator–prey: slower predators chase faster prey among static landmarks; two teams.
///
/// Teams: 0 = predators, 1 = prey. Observation of any agent
/// (`4 + 4*obs_predators + 4*obs_prey + 2*obs_landmarks` f32, 40 at the defaults):
/// `[vx, vy, px, py]`, the `obs_predators` nearest other predators and the `obs_prey` nearest
/// other prey as `[dx, dy, dvx, dvy]`, then the `obs_landmarks` nearest landmarks as `[dx, dy]`;
/// each block nearest first, missing entries zeros. The observable field of a predator is its
/// observed predators, of a prey its observed prey.
///
/// Rewards after each step, per touching predator–prey pair (`d < r_a + r_b`): the predator
/// gets `+catch_reward`, the prey `-catch_reward`. Each prey also gets `-f(|x|/W) - f(|y|/W)`
/// ([`crate::predator_prey::boundary_penalty`]), `W` = `arena`: the paper's `f` is written for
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
        c.non_negative("catch_reward", self.catch_reward)?;
        c.count("episode_len", self.episode_len, 1, u32::MAX as usize)?;
        self.physics.validate("predator_prey")
    }

    /// Observation size (both teams): own vel + pos, predators and prey (rel pos + vel), landmarks
    /// (rel pos).
    pub fn obs_dim(&self) -> usize {
        4 + 4 * self.obs_predators + 4 * self.obs_prey + 2 * self.obs_landmarks
    }
}

/// One of the paper's three scenarios with its parameters.
///
/// Serialised internally tagged by `scenario`, so a TOML file reads
/// `scenario = "navigation"` followed by any fields to override (the rest keep their defaults),
/// and `[physics]` for the integration constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "scenario", rename_all = "snake_case")]
pub enum ScenarioConfig {
    /// Cooperative navigation.
    Navigation(NavigationConfig),
    /// Cooperative pushball.
    Pushball(PushballConfig),
    /// Predator–prey.
    PredatorPrey(PredatorPreyConfig),
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self::Navigation(NavigationConfig::default())
    }
}

impl ScenarioConfig {
    /// All scenario names, as `name()` returns them.
    pub const NAMES: [&'static str; 3] = ["navigation", "pushball", "predator_prey"];

    /// Navigation with the paper's defaults except the counts (e.g. 100/100 for the transfer test).
    pub fn navigation(n_agents: usize, n_landmarks: usize) -> Self {
        Self::Navigation(NavigationConfig {
            n_agents,
            n_landmarks,
            ..NavigationConfig::default()
        })
    }

    /// Pushball with the paper's defaults except the agent count.
    pub fn pushball(n_agents: usize) -> Self {
        Self::Pushball(PushballConfig {
            n_agents,
            ..PushballConfig::default()
        })
    }

    /// Predator–prey with the paper's defaults except the team sizes.
    pub fn predator_prey(n_predators: usize, n_prey: usize) -> Self {
        Self::PredatorPrey(PredatorPreyConfig {
            n_predators,
            n_prey,
            ..PredatorPreyConfig::default()
        })
    }

    /// The paper's settings for a scenario named as `name()` returns it.
    pub fn by_name(name: &str) -> Result<Self, ConfigError> {
        match name {
            "navigation" => Ok(Self::Navigation(NavigationConfig::default())),
            "pushball" => Ok(Self::Pushball(PushballConfig::default())),
            "predator_prey" => Ok(Self::PredatorPrey(PredatorPreyConfig::default())),
            other => Err(ConfigError::new(
                "scenario",
                other,
                "one of navigation, pushball, predator_prey",
            )),
        }
    }

    /// `"navigation"`, `"pushball"` or `"predator_prey"`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Navigation(_) => "navigation",
            Self::Pushball(_) => "pushball",
            Self::PredatorPrey(_) => "predator_prey",
        }
    }

    /// Checks every field of the chosen scenario.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            Self::Navigation(c) => c.validate(),
            Self::Pushball(c) => c.validate(),
            Self::PredatorPrey(c) => c.validate(),
        }
    }

    /// Steps per episode.
    pub fn episode_len(&self) -> usize {
        match self {
            Self::Navigation(c) => c.episode_len,
            Self::Pushball(c) => c.episode_len,
            Self::PredatorPrey(c) => c.episode_len,
        }
    }

    pub(crate) fn physics(&self) -> &PhysicsConfig {
        match self {
            Self::Navigation(c) => &c.physics,
            Self::Pushball(c) => &c.physics,
            Self::PredatorPrey(c) => &c.physics,
        }
    }
}
