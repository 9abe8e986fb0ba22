//! The `Scenario` trait, which each scenario's config implements in its own file
//! (`navigation.rs`, `pushball.rs`, `predator_prey.rs`), and helpers the scenarios share.
//!
//! A scenario sees only the view in `state.rs`, never `World` (docs/architecture.md, "World").
//! The world calls it once per step or reset, never per agent, so the per-agent loops inside
//! each scenario are plain static code.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::check::ConfigError;
use crate::physics::{Bodies, PhysicsConfig, V2};
use crate::state::{Layout, Outputs, State, Tally, Team};
use crate::svg::Canvas;

/// The rules of one scenario, implemented by its config.
pub(crate) trait Scenario {
    /// The name `ScenarioConfig` serialises it under, e.g. `"navigation"`.
    fn name(&self) -> &'static str;

    /// Checks every field; the error names the first bad one and its allowed range.
    fn validate(&self) -> Result<(), ConfigError>;

    fn episode_len(&self) -> usize;

    fn physics(&self) -> &PhysicsConfig;

    /// Half-width of the square the scenario spawns in (the drawn view).
    fn arena(&self) -> f32;

    /// Sets the size `--agents` asks for (the scenario's file says what it scales).
    fn set_agents(&mut self, n: usize);

    /// The teams, in the order observations, actions and rewards use.
    fn teams(&self) -> Vec<Team>;

    /// Fills the emptied `bodies` with an episode's first state: agents first, in team order.
    fn spawn(&self, rng: &mut ChaCha8Rng, bodies: &mut Bodies) -> Layout;

    /// Records what the episode's metrics compare against, once its first state is final.
    fn on_episode_start(&self, _state: &State, _tally: &mut Tally) {}

    /// Writes every observation, observable field and reward of the current state.
    fn observe_and_reward(&self, state: &State, out: &mut Outputs);

    /// Adds the step just taken to the scenario's episode sums.
    fn tally_step(&self, state: &State, tally: &mut Tally);

    /// The episode's metrics by name, at its end.
    fn metrics(&self, state: &State, tally: &Tally) -> Vec<(&'static str, f64)>;

    /// Draws what is the scenario's own, over the landmarks and under the edges and agents.
    fn draw(&self, _state: &State, _canvas: &mut Canvas) {}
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
