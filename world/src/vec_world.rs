//! E independent envs of one scenario stepped in one call, with auto-reset.

use crate::config::{ConfigError, ScenarioConfig};
use crate::world::{ActionError, EnvStep, Neighbour, TeamSpec, World};

/// Most teams a scenario has (predator_prey: predators and prey).
const MAX_TEAMS: usize = 2;

/// What one `VecWorld::step` reports: one `EnvStep` per env, in env order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VecStep {
    pub envs: Vec<EnvStep>,
}

/// E envs of one scenario. Env `e` is seeded by `(seed, e)`, so its trajectory under given
/// actions does not depend on how many envs run beside it.
#[derive(Debug, Clone)]
pub struct VecWorld {
    envs: Vec<World>,
}

impl VecWorld {
    /// `n_envs` fresh envs (at least 1), each in the first state of its first episode.
    pub fn new(cfg: &ScenarioConfig, n_envs: usize, seed: u64) -> Result<Self, ConfigError> {
        if n_envs == 0 {
            return Err(ConfigError::new("n_envs", 0, "an integer >= 1"));
        }
        let envs = (0..n_envs)
            .map(|e| World::new(cfg, seed, e as u64))
            .collect::<Result<_, _>>()?;
        Ok(Self { envs })
    }

    pub fn n_envs(&self) -> usize {
        self.envs.len()
    }

    /// The teams; predator_prey: `[predators, prey]`.
    pub fn teams(&self) -> &[TeamSpec] {
        self.envs[0].teams()
    }

    /// Steps per episode.
    pub fn episode_len(&self) -> usize {
        self.envs[0].episode_len()
    }

    /// One env, e.g. for its positions when rendering.
    pub fn env(&self, env: usize) -> &World {
        &self.envs[env]
    }

    /// One env, mutable (e.g. `World::place` for scripted states).
    pub fn env_mut(&mut self, env: usize) -> &mut World {
        &mut self.envs[env]
    }

    /// Current observation of `team` in `env`: `n_agents * obs_dim` f32, row-major.
    pub fn obs(&self, env: usize, team: usize) -> &[f32] {
        self.envs[env].obs(team)
    }

    /// Observable field of each agent of `team`: the same-team agents that appear in its
    /// observation, nearest first, with distances (what ATOC's grouping picks collaborators from).
    pub fn fields(&self, env: usize, team: usize) -> Vec<Vec<Neighbour>> {
        self.envs[env].fields(team)
    }

    /// Steps every env. `actions[team]` holds `n_envs * n_agents * 2` f32, env-major. A wrong
    /// length or a NaN/inf anywhere is an error and no env moves; finite values are clipped.
    pub fn step(&mut self, actions: &[Vec<f32>]) -> Result<VecStep, ActionError> {
        let mut out = VecStep::default();
        self.step_into(actions, &mut out)?;
        Ok(out)
    }

    /// `step` writing into `out`, reusing its buffers (no allocation once warm, except for the
    /// summaries of finished episodes).
    pub fn step_into(
        &mut self,
        actions: &[Vec<f32>],
        out: &mut VecStep,
    ) -> Result<(), ActionError> {
        self.check(actions)?;
        out.envs.resize_with(self.envs.len(), EnvStep::default);
        // Scenarios have one or two teams (`check` verified the count): no allocation per step.
        let mut slices: [&[f32]; MAX_TEAMS] = [&[]; MAX_TEAMS];
        let n_teams = actions.len();
        for (e, (world, step)) in self.envs.iter_mut().zip(&mut out.envs).enumerate() {
            for (slot, (a, spec)) in slices.iter_mut().zip(actions.iter().zip(world.teams())) {
                let n = spec.n_agents * 2;
                *slot = &a[e * n..(e + 1) * n];
            }
            world.step_checked(&slices[..n_teams], step);
        }
        Ok(())
    }

    fn check(&self, actions: &[Vec<f32>]) -> Result<(), ActionError> {
        let teams = self.teams();
        let n_envs = self.envs.len();
        if actions.len() != teams.len() {
            return Err(ActionError::Teams {
                expected: teams.len(),
                got: actions.len(),
            });
        }
        for (team, (a, spec)) in actions.iter().zip(teams).enumerate() {
            let per_env = spec.n_agents * 2;
            if a.len() != n_envs * per_env {
                return Err(ActionError::Length {
                    team,
                    expected: n_envs * per_env,
                    got: a.len(),
                });
            }
            if let Some(k) = a.iter().position(|v| !v.is_finite()) {
                return Err(ActionError::NotFinite {
                    team,
                    env: k / per_env,
                    agent: (k % per_env) / 2,
                    component: k % 2,
                    value: a[k],
                });
            }
        }
        Ok(())
    }

    /// SVG drawing of one env; `edges` are `(team, agent a, agent b)` group links.
    pub fn svg(&self, env: usize, edges: &[(usize, usize, usize)]) -> String {
        self.envs[env].svg(edges)
    }
}
