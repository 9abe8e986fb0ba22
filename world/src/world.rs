//! One environment: episodes, the step loop and the public accessors. The state lives in
//! `state.rs`; the scenario's rules, called through `ScenarioConfig::scenario`, in its own file.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::{ConfigError, ScenarioConfig};
use crate::physics::V2;
use crate::scene::Scene;
use crate::state::{Outputs, State, Tally, Team};
use crate::svg::Canvas;

/// One team's shape: every agent of a team has the same observation and action sizes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TeamSpec {
    /// `"agents"` (navigation, pushball), `"predators"` or `"prey"`.
    pub name: String,
    pub n_agents: usize,
    /// Floats per agent observation, `critic_only_dims` included.
    pub obs_dim: usize,
    /// The observation's last `critic_only_dims` floats are for the critic alone (centralised
    /// training: what the agent cannot observe); the actor must not read them. 0 but where a
    /// scenario asks for a privileged critic.
    pub critic_only_dims: usize,
    /// Always 2: an acceleration command in `[-1, 1]^2`.
    pub act_dim: usize,
}

/// A same-team agent in another agent's observation (so within its `view_radius`, where set).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the agent within its team.
    pub index: usize,
    /// Centre distance.
    pub dist: f32,
}

/// What one env reports for one step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EnvStep {
    /// `[team][agent]` reward of this step.
    pub rewards: Vec<Vec<f32>>,
    /// `[team]`, `n_agents * obs_dim` row-major: the observation after this step, before any reset.
    pub next_obs: Vec<Vec<f32>>,
    /// Always false here: the three scenarios end only by their time limit.
    pub terminal: bool,
    /// True on the last step of an episode (time limit).
    pub truncated: bool,
    /// Set when this step ended the episode; the env has then been reset.
    pub finished: Option<EpisodeSummary>,
}

/// Result of one finished episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    /// Per-env episode counter, from 0.
    pub episode: u64,
    /// Per team: mean over its agents of the summed reward.
    pub returns: Vec<f64>,
    /// Scenario metrics by name; see the crate documentation for each scenario's names.
    pub metrics: Vec<(String, f64)>,
}

/// An action vector that cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ActionError {
    #[error("actions: expected one array per team ({expected}), got {got}")]
    Teams { expected: usize, got: usize },
    #[error("actions[{team}]: expected {expected} values (n_envs * n_agents * 2), got {got}")]
    Length {
        team: usize,
        expected: usize,
        got: usize,
    },
    #[error(
        "actions[{team}] env {env} agent {agent} component {component} = {value}: must be finite (finite values are clipped to [-1, 1])"
    )]
    NotFinite {
        team: usize,
        env: usize,
        agent: usize,
        component: usize,
        value: f32,
    },
}

/// A `World::place` request that names no entity or carries a non-finite value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlaceError {
    #[error("no such entity: {0:?}")]
    NoSuchEntity(Entity),
    #[error("{what} = {value:?} for {entity:?}: must be finite")]
    NotFinite {
        entity: Entity,
        what: &'static str,
        value: [f32; 2],
    },
    #[error("{entity:?} is static: its velocity must be zero, got {value:?}")]
    StaticMoving { entity: Entity, value: [f32; 2] },
}

/// An entity of a world, for `World::place` and the position accessors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entity {
    Agent { team: usize, index: usize },
    Landmark(usize),
    Ball,
}

/// One environment of a scenario.
#[derive(Debug, Clone)]
pub struct World {
    cfg: ScenarioConfig,
    rng: ChaCha8Rng,
    teams: Vec<TeamSpec>,
    state: State,
    out: Outputs,
    tally: Tally,
    episode: u64,
}

impl TeamSpec {
    pub(crate) fn new(t: &Team) -> Self {
        Self {
            name: t.name.to_string(),
            n_agents: t.n_agents,
            obs_dim: t.obs_dim,
            critic_only_dims: t.critic_only_dims,
            act_dim: 2,
        }
    }
}

impl World {
    /// A world in the first state of its first episode. `stream` separates envs sharing `seed`
    /// (VecWorld passes the env index), so each env's trajectory depends only on (seed, stream).
    pub fn new(cfg: &ScenarioConfig, seed: u64, stream: u64) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let scenario = cfg.scenario();
        let teams = scenario.teams();
        let mut world = Self {
            cfg: cfg.clone(),
            rng,
            teams: teams.iter().map(TeamSpec::new).collect(),
            state: State::new(scenario.physics().clone(), &teams),
            out: Outputs::new(&teams),
            tally: Tally::default(),
            episode: 0,
        };
        world.start_episode();
        Ok(world)
    }

    /// The teams, in the order `obs`, `step` and the rewards use.
    pub fn teams(&self) -> &[TeamSpec] {
        &self.teams
    }

    /// The scenario this world runs.
    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }

    /// Steps per episode.
    pub fn episode_len(&self) -> usize {
        self.cfg.episode_len()
    }

    /// Steps taken in the current episode.
    pub fn t(&self) -> usize {
        self.state.t()
    }

    /// Index of the current episode (from 0).
    pub fn episode(&self) -> u64 {
        self.episode
    }

    /// Current observation of `team`: `n_agents * obs_dim` f32, row-major.
    pub fn obs(&self, team: usize) -> &[f32] {
        &self.out.obs[team]
    }

    /// Each agent's observable field: the same-team agents in its observation, nearest first;
    /// with a finite `view_radius` only those within it (ATOC initiators choose collaborators
    /// from here).
    pub fn fields(&self, team: usize) -> Vec<Vec<Neighbour>> {
        let field = &self.out.fields[team];
        (0..self.teams[team].n_agents)
            .map(|i| {
                field
                    .get(i)
                    .map(|(index, dist)| Neighbour { index, dist })
                    .collect()
            })
            .collect()
    }

    /// Rewards of the last step (zeros right after a reset), `[team][agent]`.
    pub fn rewards(&self) -> &[Vec<f32>] {
        &self.out.rewards
    }

    /// Positions of a team's agents.
    pub fn agent_positions(&self, team: usize) -> &[V2] {
        &self.state.pos()[self.state.team_ranges()[team].clone()]
    }

    /// Velocities of a team's agents.
    pub fn agent_velocities(&self, team: usize) -> &[V2] {
        &self.state.vel()[self.state.team_ranges()[team].clone()]
    }

    /// Landmark positions (empty in pushball).
    pub fn landmark_positions(&self) -> &[V2] {
        &self.state.pos()[self.state.landmarks()]
    }

    /// Ball position and velocity (pushball only).
    pub fn ball(&self) -> Option<(V2, V2)> {
        let b = self.state.ball()?;
        Some((self.state.pos()[b], self.state.vel()[b]))
    }

    /// This episode's compass bearing (navigation's compass variant only), a unit vector.
    pub fn compass(&self) -> Option<V2> {
        self.state.compass()
    }

    /// Positions and radii of every body now, for drawing elsewhere.
    pub fn scene(&self) -> Scene {
        let names: Vec<String> = self.teams.iter().map(|t| t.name.clone()).collect();
        Scene::of(&self.state, self.cfg.scenario().arena(), &names)
    }

    /// The current state as a standalone SVG document (y up). `edges` are
    /// `(team, agent a, agent b)`; an edge naming a missing team or agent is not drawn and is
    /// listed in an XML comment instead.
    pub fn svg(&self, edges: &[(usize, usize, usize)]) -> String {
        let scenario = self.cfg.scenario();
        let mut canvas = Canvas::new(scenario.arena());
        canvas.landmarks(&self.state);
        scenario.draw(&self.state, &mut canvas);
        canvas.edges(&self.state, edges);
        canvas.agents(&self.state);
        canvas.finish()
    }

    /// Ends the current episode without a summary and starts the next one.
    pub fn reset(&mut self) {
        self.episode += 1;
        self.start_episode();
    }

    fn start_episode(&mut self) {
        let scenario = self.cfg.scenario();
        let rng = &mut self.rng;
        self.state.respawn(|bodies| scenario.spawn(rng, bodies));
        self.tally = Tally {
            returns: vec![0.0; self.teams.len()],
            ..Tally::default()
        };
        self.refresh();
        for r in &mut self.out.rewards {
            r.fill(0.0);
        }
        self.state.keep_contacts();
        self.cfg
            .scenario()
            .on_episode_start(&self.state, &mut self.tally);
    }

    /// Moves one entity and recomputes observations; the new state counts as the current one
    /// (a contact that already exists here is not an onset; before the first step it is also the
    /// episode's initial state, e.g. pushball's `d_0`). For tests and scripted setups.
    pub fn place(
        &mut self,
        entity: Entity,
        pos: [f32; 2],
        vel: [f32; 2],
    ) -> Result<(), PlaceError> {
        let i = self.entity_index(entity)?;
        for (what, value) in [("pos", pos), ("vel", vel)] {
            if !value.iter().all(|v| v.is_finite()) {
                return Err(PlaceError::NotFinite {
                    entity,
                    what,
                    value,
                });
            }
        }
        if i >= self.state.n_movable() && vel != [0.0, 0.0] {
            return Err(PlaceError::StaticMoving { entity, value: vel });
        }
        self.state
            .place(i, V2::new(pos[0], pos[1]), V2::new(vel[0], vel[1]));
        self.refresh();
        self.state.keep_contacts();
        if self.state.t() == 0 {
            self.cfg
                .scenario()
                .on_episode_start(&self.state, &mut self.tally);
        }
        Ok(())
    }

    fn entity_index(&self, entity: Entity) -> Result<usize, PlaceError> {
        let missing = PlaceError::NoSuchEntity(entity);
        match entity {
            Entity::Agent { team, index } => match self.state.team_ranges().get(team) {
                Some(r) if index < r.len() => Ok(r.start + index),
                _ => Err(missing),
            },
            Entity::Landmark(l) => {
                let lm = self.state.landmarks();
                (l < lm.len()).then_some(lm.start + l).ok_or(missing)
            }
            Entity::Ball => self.state.ball().ok_or(missing),
        }
    }

    /// Checks one env's actions: `actions[team]` holds `n_agents * 2` values.
    pub(crate) fn check_actions(&self, actions: &[&[f32]], env: usize) -> Result<(), ActionError> {
        if actions.len() != self.teams.len() {
            return Err(ActionError::Teams {
                expected: self.teams.len(),
                got: actions.len(),
            });
        }
        for (team, (a, spec)) in actions.iter().zip(&self.teams).enumerate() {
            if a.len() != spec.n_agents * 2 {
                return Err(ActionError::Length {
                    team,
                    expected: spec.n_agents * 2,
                    got: a.len(),
                });
            }
            if let Some(k) = a.iter().position(|v| !v.is_finite()) {
                return Err(ActionError::NotFinite {
                    team,
                    env,
                    agent: k / 2,
                    component: k % 2,
                    value: a[k],
                });
            }
        }
        Ok(())
    }

    /// Advances one step; `actions[team]` holds `n_agents * 2` values (clipped to [-1, 1]).
    /// On the episode's last step `out.finished` is set and the world starts the next episode.
    pub fn step(&mut self, actions: &[&[f32]], out: &mut EnvStep) -> Result<(), ActionError> {
        self.check_actions(actions, 0)?;
        self.step_checked(actions, out);
        Ok(())
    }

    pub(crate) fn step_checked(&mut self, actions: &[&[f32]], out: &mut EnvStep) {
        let clipped = actions.iter().flat_map(|a| {
            a.chunks_exact(2)
                .map(|c| V2::new(c[0].clamp(-1.0, 1.0), c[1].clamp(-1.0, 1.0)))
        });
        self.state.advance(clipped);
        self.refresh();
        self.tally_step();
        self.state.roll_contacts();
        copy_rows(&mut out.rewards, &self.out.rewards);
        copy_rows(&mut out.next_obs, &self.out.obs);
        out.terminal = false;
        out.truncated = self.state.t() >= self.episode_len();
        out.finished = None;
        if out.truncated {
            out.finished = Some(self.summary());
            self.reset();
        }
    }

    fn tally_step(&mut self) {
        for (team, r) in self.out.rewards.iter().enumerate() {
            let sum: f64 = r.iter().map(|&v| v as f64).sum();
            self.tally.returns[team] += sum / r.len() as f64;
        }
        self.cfg.scenario().tally_step(&self.state, &mut self.tally);
    }

    fn summary(&self) -> EpisodeSummary {
        let metrics = self.cfg.scenario().metrics(&self.state, &self.tally);
        EpisodeSummary {
            episode: self.episode,
            returns: self.tally.returns.clone(),
            metrics: metrics
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        }
    }

    /// Recomputes everything derived from positions: grids, contacts, observations, rewards.
    fn refresh(&mut self) {
        self.state.refresh();
        self.cfg
            .scenario()
            .observe_and_reward(&self.state, &mut self.out);
    }
}

fn copy_rows(dst: &mut Vec<Vec<f32>>, src: &[Vec<f32>]) {
    dst.resize_with(src.len(), Vec::new);
    for (d, s) in dst.iter_mut().zip(src) {
        d.clear();
        d.extend_from_slice(s);
    }
}
