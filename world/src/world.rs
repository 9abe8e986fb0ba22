//! One environment: bodies, neighbour grids, the step loop and the bookkeeping shared by the
//! scenarios (per-scenario rules live in `navigation.rs`, `pushball.rs`, `predator_prey.rs`).

use std::ops::Range;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::{ConfigError, PhysicsConfig, ScenarioConfig};
use crate::grid::{Grid, KBest};
use crate::physics::{self, Bodies, CUTOFF_MARGINS, V2};

/// One team's shape: every agent of a team has the same observation and action sizes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TeamSpec {
    /// `"agents"` (navigation, pushball), `"predators"` or `"prey"`.
    pub name: String,
    pub n_agents: usize,
    pub obs_dim: usize,
    /// Always 2: an acceleration command in `[-1, 1]^2`.
    pub act_dim: usize,
}

/// A same-team agent in another agent's observation.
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

/// Contact bookkeeping of one state: pairs of agents in soft-contact range and touching pairs.
#[derive(Debug, Clone, Default)]
pub(crate) struct Contacts {
    /// Agent pairs `(a, b)`, `a < b` (global indices), within the force cutoff; sorted.
    pub pairs: Vec<(u32, u32)>,
    /// Agent pairs whose discs overlap (`d < r_a + r_b`, MPE `is_collision`); sorted.
    pub touching: Vec<(u32, u32)>,
    /// Touching pairs of the previous state, for contact onsets.
    pub prev_touching: Vec<(u32, u32)>,
    /// Candidate pairs `(a << 32 | b, d2)` of the current search, before sorting.
    found: Vec<(u64, f32)>,
}

/// Running sums of one episode.
#[derive(Debug, Clone, Default)]
pub(crate) struct Tally {
    pub returns: Vec<f64>,
    /// Contact onsets between agent pairs (navigation: all; predator_prey: predator–prey).
    pub onsets: u64,
    /// Touching predator–prey pair-steps.
    pub contact_steps: u64,
    /// Pushball: initial and summed ball–target distances.
    pub d0: f64,
    pub d_sum: f64,
}

/// One environment of a scenario.
#[derive(Debug, Clone)]
pub struct World {
    pub(crate) cfg: ScenarioConfig,
    pub(crate) phys: PhysicsConfig,
    pub(crate) rng: ChaCha8Rng,
    pub(crate) bodies: Bodies,
    pub(crate) teams: Vec<TeamSpec>,
    /// Global index range of each team's agents (teams are contiguous, in team order).
    pub(crate) team_range: Vec<Range<usize>>,
    pub(crate) team_radius: Vec<f32>,
    /// Static landmarks (navigation, predator_prey).
    pub(crate) landmarks: Range<usize>,
    /// Non-agent entities that collide with agents (the ball; predator_prey landmarks).
    pub(crate) obstacles: Range<usize>,
    pub(crate) grids: Vec<Grid>,
    pub(crate) landmark_grid: Grid,
    pub(crate) contacts: Contacts,
    pub(crate) obs: Vec<Vec<f32>>,
    /// Per team: the observable field, `field_k[team]` slots per agent.
    pub(crate) field_k: Vec<usize>,
    pub(crate) field_idx: Vec<Vec<u32>>,
    pub(crate) field_dist: Vec<Vec<f32>>,
    pub(crate) field_len: Vec<Vec<u32>>,
    pub(crate) rewards: Vec<Vec<f32>>,
    /// Per agent (global): touching partners in the current state.
    pub(crate) touch_count: Vec<u32>,
    pub(crate) knn: KBest,
    pub(crate) knn2: KBest,
    pub(crate) t: usize,
    pub(crate) episode: u64,
    pub(crate) tally: Tally,
}

impl World {
    /// A world in the first state of its first episode. `stream` separates envs sharing `seed`
    /// (VecWorld passes the env index), so each env's trajectory depends only on (seed, stream).
    pub fn new(cfg: &ScenarioConfig, seed: u64, stream: u64) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let teams = crate::scenario::teams(cfg);
        let mut start = 0;
        let team_range: Vec<Range<usize>> = teams
            .iter()
            .map(|t| {
                let r = start..start + t.n_agents;
                start += t.n_agents;
                r
            })
            .collect();
        let field_k = crate::scenario::field_sizes(cfg);
        let n_teams = teams.len();
        let mut world = Self {
            cfg: cfg.clone(),
            phys: cfg.physics().clone(),
            rng,
            bodies: Bodies::default(),
            obs: teams
                .iter()
                .map(|t| vec![0.0; t.n_agents * t.obs_dim])
                .collect(),
            field_idx: teams
                .iter()
                .zip(&field_k)
                .map(|(t, k)| vec![0; t.n_agents * k])
                .collect(),
            field_dist: teams
                .iter()
                .zip(&field_k)
                .map(|(t, k)| vec![0.0; t.n_agents * k])
                .collect(),
            field_len: teams.iter().map(|t| vec![0; t.n_agents]).collect(),
            rewards: teams.iter().map(|t| vec![0.0; t.n_agents]).collect(),
            touch_count: vec![0; start],
            field_k,
            team_range,
            team_radius: crate::scenario::team_radii(cfg),
            teams,
            landmarks: 0..0,
            obstacles: 0..0,
            grids: vec![Grid::default(); n_teams],
            landmark_grid: Grid::default(),
            contacts: Contacts::default(),
            knn: KBest::default(),
            knn2: KBest::default(),
            t: 0,
            episode: 0,
            tally: Tally::default(),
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
        self.t
    }

    /// Index of the current episode (from 0).
    pub fn episode(&self) -> u64 {
        self.episode
    }

    /// Current observation of `team`: `n_agents * obs_dim` f32, row-major.
    pub fn obs(&self, team: usize) -> &[f32] {
        &self.obs[team]
    }

    /// Each agent's observable field: the same-team agents in its observation, nearest first.
    pub fn fields(&self, team: usize) -> Vec<Vec<Neighbour>> {
        let k = self.field_k[team];
        (0..self.teams[team].n_agents)
            .map(|i| {
                let n = self.field_len[team][i] as usize;
                (0..n)
                    .map(|s| Neighbour {
                        index: self.field_idx[team][i * k + s] as usize,
                        dist: self.field_dist[team][i * k + s],
                    })
                    .collect()
            })
            .collect()
    }

    /// Rewards of the last step (zeros right after a reset), `[team][agent]`.
    pub fn rewards(&self) -> &[Vec<f32>] {
        &self.rewards
    }

    /// Positions of a team's agents.
    pub fn agent_positions(&self, team: usize) -> &[V2] {
        &self.bodies.pos[self.team_range[team].clone()]
    }

    /// Velocities of a team's agents.
    pub fn agent_velocities(&self, team: usize) -> &[V2] {
        &self.bodies.vel[self.team_range[team].clone()]
    }

    /// Landmark positions (empty in pushball).
    pub fn landmark_positions(&self) -> &[V2] {
        &self.bodies.pos[self.landmarks.clone()]
    }

    /// Ball position and velocity (pushball only).
    pub fn ball(&self) -> Option<(V2, V2)> {
        matches!(self.cfg, ScenarioConfig::Pushball(_)).then(|| {
            let b = self.obstacles.start;
            (self.bodies.pos[b], self.bodies.vel[b])
        })
    }

    /// Ends the current episode without a summary and starts the next one.
    pub fn reset(&mut self) {
        self.episode += 1;
        self.start_episode();
    }

    fn start_episode(&mut self) {
        self.t = 0;
        crate::scenario::spawn(self);
        self.landmark_grid
            .build(&self.bodies.pos[self.landmarks.clone()], 1e-3);
        self.tally = Tally {
            returns: vec![0.0; self.teams.len()],
            ..Tally::default()
        };
        self.refresh();
        for r in &mut self.rewards {
            r.fill(0.0);
        }
        self.contacts
            .prev_touching
            .clone_from(&self.contacts.touching);
        crate::scenario::on_episode_start(self);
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
        if i >= self.bodies.n_movable && vel != [0.0, 0.0] {
            return Err(PlaceError::StaticMoving { entity, value: vel });
        }
        self.bodies.pos[i] = V2::new(pos[0], pos[1]);
        self.bodies.vel[i] = V2::new(vel[0], vel[1]);
        if self.landmarks.contains(&i) {
            self.landmark_grid
                .build(&self.bodies.pos[self.landmarks.clone()], 1e-3);
        }
        self.refresh();
        self.contacts
            .prev_touching
            .clone_from(&self.contacts.touching);
        if self.t == 0 {
            crate::scenario::on_episode_start(self);
        }
        Ok(())
    }

    fn entity_index(&self, entity: Entity) -> Result<usize, PlaceError> {
        let missing = Err(PlaceError::NoSuchEntity(entity));
        match entity {
            Entity::Agent { team, index } => match self.team_range.get(team) {
                Some(r) if index < r.len() => Ok(r.start + index),
                _ => missing,
            },
            Entity::Landmark(l) if l < self.landmarks.len() => Ok(self.landmarks.start + l),
            Entity::Ball if matches!(self.cfg, ScenarioConfig::Pushball(_)) => {
                Ok(self.obstacles.start)
            }
            _ => missing,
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
        physics::apply_actions(&mut self.bodies, clipped);
        for &(a, b) in &self.contacts.pairs {
            physics::add_contact(&self.phys, &mut self.bodies, a as usize, b as usize);
        }
        for o in self.obstacles.clone() {
            for i in 0..self.bodies.n_agents {
                physics::add_contact(&self.phys, &mut self.bodies, i, o);
            }
        }
        physics::integrate(&self.phys, &mut self.bodies);
        self.t += 1;
        self.refresh();
        self.tally_step();
        std::mem::swap(
            &mut self.contacts.prev_touching,
            &mut self.contacts.touching,
        );
        copy_rows(&mut out.rewards, &self.rewards);
        copy_rows(&mut out.next_obs, &self.obs);
        out.terminal = false;
        out.truncated = self.t >= self.episode_len();
        out.finished = None;
        if out.truncated {
            out.finished = Some(self.summary());
            self.reset();
        }
    }

    fn tally_step(&mut self) {
        for (team, r) in self.rewards.iter().enumerate() {
            let sum: f64 = r.iter().map(|&v| v as f64).sum();
            self.tally.returns[team] += sum / r.len() as f64;
        }
        crate::scenario::tally_step(self);
    }

    fn summary(&self) -> EpisodeSummary {
        EpisodeSummary {
            episode: self.episode,
            returns: self.tally.returns.clone(),
            metrics: crate::scenario::metrics(self),
        }
    }

    /// Recomputes everything derived from positions: grids, contacts, observations, rewards.
    pub(crate) fn refresh(&mut self) {
        let margin = CUTOFF_MARGINS * self.phys.contact_margin;
        for (team, range) in self.team_range.iter().enumerate() {
            // Strictly wider than the pair cutoff, as `for_each_pair_within` needs.
            let min_cell = (2.0 * self.team_radius[team] + margin) * 1.001;
            self.grids[team].build(&self.bodies.pos[range.clone()], min_cell);
        }
        self.find_contacts(margin);
        crate::scenario::observe_and_reward(self);
    }

    /// Agent pairs within the force cutoff and touching pairs, both sorted by (a, b).
    fn find_contacts(&mut self, margin: f32) {
        let c = &mut self.contacts;
        c.found.clear();
        let pos = &self.bodies.pos;
        let radius = &self.bodies.radius;
        let key = |a: usize, b: usize| ((a as u64) << 32) | b as u64;
        for (ti, range) in self.team_range.iter().enumerate() {
            // A team's agents share one radius, so one cutoff serves all its pairs.
            let base = range.start;
            let cut = 2.0 * self.team_radius[ti] + margin;
            self.grids[ti].for_each_pair_within(cut, |a, b, d2| {
                let (a, b) = (base + a.min(b) as usize, base + a.max(b) as usize);
                c.found.push((key(a, b), d2));
            });
            for tj in ti + 1..self.team_range.len() {
                let base_j = self.team_range[tj].start;
                for i in range.clone() {
                    let reach = radius[i] + self.team_radius[tj] + margin;
                    self.grids[tj].for_each_within(pos[i], reach, |lj, d2| {
                        c.found.push((key(i, base_j + lj as usize), d2));
                    });
                }
            }
        }
        c.found.sort_unstable_by_key(|e| e.0);
        c.pairs.clear();
        c.touching.clear();
        self.touch_count.fill(0);
        for &(k, d2) in &c.found {
            let (a, b) = ((k >> 32) as u32, k as u32);
            c.pairs.push((a, b));
            let dmin = radius[a as usize] + radius[b as usize];
            if d2 < dmin * dmin {
                c.touching.push((a, b));
                self.touch_count[a as usize] += 1;
                self.touch_count[b as usize] += 1;
            }
        }
    }

    /// Touching pairs now that did not touch in the previous state, filtered by `keep`.
    pub(crate) fn count_onsets(&self, keep: impl Fn(u32, u32) -> bool) -> u64 {
        let (now, prev) = (&self.contacts.touching, &self.contacts.prev_touching);
        let mut p = 0;
        let mut n = 0;
        for &pair in now {
            while p < prev.len() && prev[p] < pair {
                p += 1;
            }
            let existed = p < prev.len() && prev[p] == pair;
            if !existed && keep(pair.0, pair.1) {
                n += 1;
            }
        }
        n
    }
}

fn copy_rows(dst: &mut Vec<Vec<f32>>, src: &[Vec<f32>]) {
    dst.resize_with(src.len(), Vec::new);
    for (d, s) in dst.iter_mut().zip(src) {
        d.clear();
        d.extend_from_slice(s);
    }
}
