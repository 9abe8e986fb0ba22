//! Multi-agent particle worlds for ATOC: MPE physics (openai `multiagent/core.py` constants and
//! integration order, soft contacts), uniform-grid neighbour search, and the paper's three
//! scenarios with f32 agent-centric observations, teams, observable fields and metrics.
//!
//! Physics per step: `F_i = accel_i * clip(a_i, -1, 1)` plus soft contact forces
//! `F_a = contact_force * (p_a - p_b)/d * k ln(1 + e^{-(d - r_a - r_b)/k}) = -F_b` (pairs farther
//! than `r_a + r_b + 20k` are skipped); then `v <- v (1 - damping) + F/m dt`, `|v|` clipped to
//! `max_speed`, `p <- p + v dt`. Rewards and observations are computed on the new state.
//!
//! Observation layouts: [`NavigationConfig`] (32 at the defaults), [`PushballConfig`] (48),
//! [`PredatorPreyConfig`] (40); each config's documentation gives the exact order.
//! In short, every observation starts `[vx, vy, px, py]`, then blocks of nearest entities
//! (nearest first, ties by lower index) as `[dx, dy, dvx, dvy]` relative to the observer
//! (landmarks in predator_prey as `[dx, dy]`), zero-padded when fewer exist.
//!
//! - navigation: own vel, pos; 3 nearest agents; 4 nearest landmarks (`dv = -v`).
//! - pushball: own vel, pos; ball; at most 10 nearest agents within 1.0.
//! - predator_prey: own vel, pos; 5 nearest predators; 3 nearest prey; 2 nearest landmarks.
//!
//! View radius (navigation, predator_prey; [`view`]): `view_radius` is unlimited by default (the
//! layouts above, bit for bit). A finite radius `r` hides every agent and landmark whose centre is
//! farther than `r` from the observer's: the nearest of those within `r` fill the slots, the
//! rest stay zero, the observable field holds only same-team agents within `r`, and the
//! observation gains one 0/1 "seen" flag per entity slot at its end, in slot order (navigation
//! `4 + 5*obs_agents + 5*obs_landmarks`, 39 at the defaults; predator_prey
//! `4 + 5*obs_predators + 5*obs_prey + 3*obs_landmarks`, 50). Rewards do not depend on it.
//! Pushball has its own `obs_radius` for agents (1.0, no flags) and always sees the ball.
//!
//! Episode metrics (`EpisodeSummary::metrics`, by name):
//! - navigation: `mean_reward` (over agents and steps), `collisions` (contact onsets between agent
//!   pairs: a pair that touches, `d < r_a + r_b`, after a step and did not before it),
//!   `occupied_pct` (percentage of landmarks with an agent centre within `occupy_radius` = 0.1 at
//!   the end).
//! - pushball: `score` (`1 - mean_t(d_t) / d_0`, `d_t` the ball–origin distance after step t),
//!   `final_distance`.
//! - predator_prey: `predator_score`, `prey_score` (mean over the team's agents of the episode's
//!   summed reward), `catches` (predator–prey contact onsets), `contact_steps` (touching
//!   predator–prey pairs summed over steps).
//!
//! Determinism: env `e` of a `VecWorld` seeded `s` draws from ChaCha8 seeded `s`, stream `e`;
//! randomness is used only when an episode starts, and the same seed gives a bit-identical
//! trajectory.
//!
//! Layout (docs/architecture.md, "World"): `world` and `vec_world` run episodes; `config` is
//! the registry of scenarios; each scenario's config and rules live in its own file
//! (`navigation`, `pushball`, `predator_prey`) and see only the view in `state`; below them
//! sit `scenario` (the trait), `state`, `view` (the view radius), `svg`, `grid`, `physics` and
//! `check`. [`scripted`] holds the hand-written reference policies (the evaluation's ceilings),
//! which read the public state.

mod check;
pub mod config;
pub mod grid;
mod navigation;
pub mod physics;
pub mod predator_prey;
mod pushball;
mod scenario;
mod scene;
pub mod scripted;
mod state;
mod svg;
mod vec_world;
pub mod view;
mod world;

pub use config::{
    ConfigError, NavigationConfig, PhysicsConfig, PredatorPreyConfig, PushballConfig,
    PushballReward, ScenarioConfig,
};
pub use nalgebra::Vector2;
pub use scene::{Disc, Scene, SceneTeam};
pub use vec_world::{VecStep, VecWorld};
pub use world::{
    ActionError, Entity, EnvStep, EpisodeSummary, Neighbour, PlaceError, TeamSpec, World,
};
