//! Cooperative navigation: agents spread over landmarks without colliding. The observation
//! layout and the reward are documented on [`NavigationConfig`].

use std::f32::consts::TAU;
use std::ops::Range;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::check::{Check, ConfigError, MAX_AGENTS, MAX_OBSERVED};
use crate::physics::{Bodies, PhysicsConfig, V2};
use crate::scenario::{Scenario, uniform_in_square, write_own, write_rel};
use crate::state::{Layout, Outputs, State, Tally, Team};
use crate::view::{self, flag_dims, max_d2, write_flags};

/// Cooperative navigation: N agents should occupy L landmarks without colliding.
///
/// Observation of agent i (`4 + 4*obs_agents + 4*obs_landmarks` f32, 32 at the defaults):
/// `[vx, vy, px, py]`, then for each of the `obs_agents` nearest other agents (nearest first)
/// `[dx, dy, dvx, dvy]` (its position and velocity minus agent i's), then for each of the
/// `obs_landmarks` nearest landmarks `[dx, dy, dvx, dvy]` (landmarks are static: `dv = -v_i`).
/// Missing entries are zeros. The observable field is the observed agents.
///
/// With a finite `view_radius` only agents and landmarks whose centre is within it are
/// observed (the nearest of those, in the same slots; the rest stay zero), and the observation
/// gains `obs_agents + obs_landmarks` flags at its end, one per slot in slot order (agents, then
/// landmarks): 1 where the slot holds an entity, 0 where it is empty
/// (`4 + 5*obs_agents + 5*obs_landmarks` f32, 39 at the other defaults). The observable field
/// then holds only agents inside the radius. Unlimited (the default) is the layout above
/// without flags.
///
/// With `blind_agents = b > 0` (the relay variant) the last `b` agents observe no landmark at
/// all: their landmark slots stay zero and their landmark flags 0, while the other agents (the
/// scouts) see as above. The layout then has the flags whatever the radius, so that every agent
/// can tell an empty slot from a landmark under it. A blind agent can only learn where the
/// landmarks are from others, which makes it the task in which communication is necessary: the
/// reward still counts the distance to the nearest landmark.
///
/// With `compass = true` as well (the compass variant) each episode draws a bearing `u`, a unit
/// vector uniform in angle; the observation gains `[ux, uy]` after the flags, which the scouts
/// observe and the blind agents see as zeros, and a blind agent's reward is its speed along the
/// bearing, `v·u`, in place of `-d`. The scouts keep the navigation reward, so nothing they do
/// gives the bearing away: only a message can. Unlike a landmark's offset, the bearing is the
/// same in every agent's frame, so a message can pass it on unchanged.
///
/// Reward after each step: `-d` (distance to the nearest landmark, seen or not), minus
/// `collision_penalty` when the agent touches another agent (`d < r_a + r_b`). Metrics:
/// `mean_reward`, `collisions`, `occupied_pct` (see the crate docs).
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
    /// Sight range: agents and landmarks whose centre is farther than this from the agent's are
    /// not observed (slot zero, flag 0) and not in the observable field; a finite radius adds
    /// the flags. Unlimited by default (`None`, written `"unlimited"`): every agent sees its k
    /// nearest at any distance and the layout has no flags.
    #[serde(with = "view::serde_radius")]
    pub view_radius: Option<f32>,
    /// Agents (the last ones by index) that observe no landmark, whatever their distance: the
    /// relay variant, in which only the others can tell them where the landmarks are. 0 (the
    /// default) is the paper's navigation; anything above adds the seen flags.
    pub blind_agents: usize,
    /// Centralised training's privileged view: every agent's observation ends with a block only
    /// the critic reads (the actors never do): the relative positions of its `obs_landmarks`
    /// nearest landmarks at any distance, whether the agent sees them or not
    /// (`2·obs_landmarks` floats). With blind agents it lets the critic credit a blind agent's
    /// move towards a landmark it cannot see, which the channel must then teach the actor to
    /// make. false (the default) keeps the paper's observation.
    pub privileged_critic: bool,
    /// The compass variant (needs `blind_agents >= 1`): blind agents are rewarded for their
    /// speed along a bearing drawn each episode that only the scouts observe (2 floats after the
    /// flags; zeros for the blind agents; with `privileged_critic` the critic's block ends with
    /// it for every agent). It is the plainest task in which what an agent needs is held by
    /// others alone: the positive control of the communication channel. false by default.
    pub compass: bool,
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
            view_radius: None,
            blind_agents: 0,
            privileged_critic: false,
            compass: false,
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
        c.view_radius("view_radius", self.view_radius)?;
        c.count("blind_agents", self.blind_agents, 0, self.n_agents)?;
        if self.compass && self.blind_agents == 0 {
            return Err(c.err(
                "compass",
                self.compass,
                "false unless blind_agents >= 1 (only blind agents follow the bearing)",
            ));
        }
        c.non_negative("collision_penalty", self.collision_penalty)?;
        c.non_negative("occupy_radius", self.occupy_radius)?;
        c.count("episode_len", self.episode_len, 1, u32::MAX as usize)?;
        self.physics.validate("navigation")
    }

    /// Observation size: own vel + pos, then rel pos + rel vel of the observed agents and
    /// landmarks, then (finite `view_radius` or blind agents only) one seen flag per slot, then
    /// (`compass` only) the bearing, then (`privileged_critic` only) the critic's block.
    pub fn obs_dim(&self) -> usize {
        self.compass_at() + self.compass_dims() + self.critic_only_dims()
    }

    /// The trailing floats of an observation that only a critic reads: the landmark block, and
    /// the bearing (compass only).
    pub fn critic_only_dims(&self) -> usize {
        if self.privileged_critic {
            2 * self.obs_landmarks + self.compass_dims()
        } else {
            0
        }
    }

    /// Where the bearing goes: after the entity slots and their flags.
    fn compass_at(&self) -> usize {
        let slots = self.obs_agents + self.obs_landmarks;
        4 + 4 * slots + flag_dims(self.flagged(), slots)
    }

    fn compass_dims(&self) -> usize {
        if self.compass { 2 } else { 0 }
    }

    /// Whether the layout has the seen flags: some agent may have an empty slot that zeros alone
    /// would not tell from an entity at zero offset.
    fn flagged(&self) -> bool {
        self.view_radius.is_some() || self.blind_agents > 0
    }

    /// The first blind agent's index: agents from here on observe no landmark.
    fn first_blind(&self) -> usize {
        self.n_agents - self.blind_agents
    }
}

/// `Tally::sums` slot: contact onsets between agent pairs.
const ONSETS: usize = 0;
/// `Tally::sums` slot (compass only): the blind agents' speeds along the bearing, summed.
const ALONG: usize = 1;

impl Scenario for NavigationConfig {
    fn name(&self) -> &'static str {
        "navigation"
    }

    fn validate(&self) -> Result<(), ConfigError> {
        NavigationConfig::validate(self)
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

    /// As many landmarks as agents: the paper's transfer test. Blind agents keep their share
    /// of the team (rounded down).
    fn set_agents(&mut self, n: usize) {
        self.blind_agents = self.blind_agents * n / self.n_agents.max(1);
        self.n_agents = n;
        self.n_landmarks = n;
    }

    fn teams(&self) -> Vec<Team> {
        vec![Team {
            name: "agents",
            n_agents: self.n_agents,
            obs_dim: self.obs_dim(),
            critic_only_dims: self.critic_only_dims(),
            field_slots: self.obs_agents,
            radius: self.agent_radius,
        }]
    }

    fn spawn(&self, rng: &mut ChaCha8Rng, b: &mut Bodies) -> Layout {
        for _ in 0..self.n_agents {
            let p = uniform_in_square(rng, self.arena);
            b.push(
                p,
                self.agent_radius,
                Some(self.agent_mass),
                self.accel,
                self.max_speed,
            );
        }
        for _ in 0..self.n_landmarks {
            let p = uniform_in_square(rng, self.arena);
            b.push(p, self.landmark_radius, None, 0.0, None);
        }
        b.n_agents = self.n_agents;
        b.n_movable = self.n_agents;
        // Drawn after the bodies, so the other variants' games stay as they were.
        let compass = self.compass.then(|| {
            let (y, x) = rng.random_range(0.0..TAU).sin_cos();
            V2::new(x, y)
        });
        Layout {
            landmarks: self.n_agents..self.n_agents + self.n_landmarks,
            compass,
            ..Layout::default()
        }
    }

    fn observe_and_reward(&self, state: &State, out: &mut Outputs) {
        let (d, k) = (self.obs_dim(), self.obs_agents);
        let (seen_d2, flagged) = (max_d2(self.view_radius), self.flagged());
        let (first_blind, bearing) = (self.first_blind(), state.compass());
        // Flags (finite radius or blind agents only) follow the agent and landmark blocks.
        let flags = 4 + 4 * (k + self.obs_landmarks);
        let l0 = state.landmarks().start;
        let [knn, knn_lm] = &mut out.knn;
        knn.reset(k);
        // At least one landmark is searched: the reward needs the nearest.
        knn_lm.reset(self.obs_landmarks.max(1));
        let (pos, vel) = (state.pos(), state.vel());
        let (grid, landmark_grid) = (state.grid(0), state.landmark_grid());
        for i in 0..state.n_agents() {
            let (pi, vi) = (pos[i], vel[i]);
            let row = &mut out.obs[0][i * d..(i + 1) * d];
            write_own(row, pi, vi);
            grid.knn(pi, seen_d2, i as u32, knn);
            let found = knn.as_slice();
            for (slot, &(_, j)) in found.iter().enumerate() {
                write_rel(row, 4 + 4 * slot, pi, vi, pos[j as usize], vel[j as usize]);
            }
            write_flags(row, flagged, flags, found.len());
            out.fields[0].set(i, found);
            // Searched at any distance: the reward's nearest landmark need not be seen.
            landmark_grid.knn(pi, f32::INFINITY, u32::MAX, knn_lm);
            let lms = knn_lm.as_slice();
            let at = 4 + 4 * k;
            let n_seen = if i >= first_blind {
                0
            } else {
                lms.iter()
                    .take(self.obs_landmarks)
                    .take_while(|e| e.0 <= seen_d2)
                    .count()
            };
            write_flags(row, flagged, flags + k, n_seen);
            for (slot, &(_, j)) in lms.iter().take(n_seen).enumerate() {
                write_rel(
                    row,
                    at + 4 * slot,
                    pi,
                    vi,
                    pos[l0 + j as usize],
                    V2::zeros(),
                );
            }
            if let (Some(u), false) = (bearing, i >= first_blind) {
                let at = self.compass_at();
                row[at..at + 2].copy_from_slice(&[u.x, u.y]);
            }
            if self.privileged_critic {
                let at = d - self.critic_only_dims();
                for (slot, &(_, j)) in lms.iter().take(self.obs_landmarks).enumerate() {
                    let rel = pos[l0 + j as usize] - pi;
                    row[at + 2 * slot..at + 2 * slot + 2].copy_from_slice(&[rel.x, rel.y]);
                }
                if let Some(u) = bearing {
                    row[d - 2..d].copy_from_slice(&[u.x, u.y]);
                }
            }
            let hit = if state.touch_count(i) > 0 {
                self.collision_penalty
            } else {
                0.0
            };
            let gain = match bearing {
                Some(u) if i >= first_blind => vi.dot(&u),
                _ => -lms.first().map_or(0.0, |e| e.0.sqrt()),
            };
            out.rewards[0][i] = gain - hit;
        }
    }

    fn tally_step(&self, state: &State, tally: &mut Tally) {
        tally.sums[ONSETS] += state.count_onsets(|_, _| true) as f64;
        if let Some(u) = state.compass() {
            let blind = &state.vel()[self.first_blind()..self.n_agents];
            tally.sums[ALONG] += blind.iter().map(|v| v.dot(&u) as f64).sum::<f64>();
        }
    }

    /// `mean_reward` (over agents and steps), `collisions` (contact onsets between agent pairs),
    /// `occupied_pct` (landmarks with an agent centre within `occupy_radius` at the end, in %);
    /// with blind agents also `blind_distance` and `scout_distance`, the mean distance from a
    /// blind agent and from a scout to its nearest landmark at the end: what the relay buys the
    /// agents that need it, apart from those that see for themselves. With the compass,
    /// `blind_speed` (the blind agents' mean speed along the bearing over agents and steps)
    /// replaces `blind_distance`.
    fn metrics(&self, state: &State, tally: &Tally) -> Vec<(&'static str, f64)> {
        let r = self.occupy_radius;
        let occupied = state.pos()[state.landmarks()]
            .iter()
            .filter(|&&l| {
                let mut hit = false;
                state.grid(0).for_each_within(l, r, |_, _| hit = true);
                hit
            })
            .count();
        let mut m = vec![
            ("mean_reward", tally.returns[0] / state.t().max(1) as f64),
            ("collisions", tally.sums[ONSETS]),
            (
                "occupied_pct",
                100.0 * occupied as f64 / self.n_landmarks as f64,
            ),
        ];
        if self.blind_agents > 0 {
            let (scouts, blind) = (0..self.first_blind(), self.first_blind()..self.n_agents);
            if self.compass {
                let agent_steps = (state.t().max(1) * self.blind_agents) as f64;
                m.push(("blind_speed", tally.sums[ALONG] / agent_steps));
            } else {
                m.push(("blind_distance", mean_nearest_landmark(state, blind)));
            }
            m.push(("scout_distance", mean_nearest_landmark(state, scouts)));
        }
        m
    }
}

/// Mean over `agents` of the distance to the nearest landmark (0 for no agents). Once an
/// episode, so a plain scan.
fn mean_nearest_landmark(state: &State, agents: Range<usize>) -> f64 {
    let (pos, n) = (state.pos(), agents.len());
    let lms = &pos[state.landmarks()];
    let sum: f64 = agents
        .map(|i| {
            let d2 = lms.iter().map(|l| (l - pos[i]).norm_squared());
            d2.fold(f32::INFINITY, f32::min).sqrt() as f64
        })
        .sum();
    if n == 0 { 0.0 } else { sum / n as f64 }
}
