//! The view of one env that its scenario gets (docs/architecture.md, "World"): [`State`] it
//! reads (bodies, where the scenario put its entities, neighbour grids, contacts, the step
//! count), [`Outputs`] it writes (observations, observable fields, rewards) and [`Tally`], its
//! episode sums. The world owns and advances all three; a scenario never sees `World`.

use std::ops::Range;

use crate::grid::{Grid, KBest};
use crate::physics::{self, Bodies, CUTOFF_MARGINS, PhysicsConfig, V2};

/// One team as a scenario declares it; teams are contiguous in `Bodies`, in team order.
#[derive(Debug, Clone)]
pub(crate) struct Team {
    pub(crate) name: &'static str,
    pub(crate) n_agents: usize,
    pub(crate) obs_dim: usize,
    /// Trailing observation dims only a critic reads (centralised training), part of `obs_dim`.
    pub(crate) critic_only_dims: usize,
    /// Slots of each agent's observable field.
    pub(crate) field_slots: usize,
    /// Every agent of a team has this radius (one contact cutoff per team).
    pub(crate) radius: f32,
}

/// Where a scenario's spawn put its non-agent entities in `Bodies` (agents come first).
#[derive(Debug, Clone, Default)]
pub(crate) struct Layout {
    /// Static landmarks.
    pub(crate) landmarks: Range<usize>,
    /// Non-agent entities that collide with agents.
    pub(crate) obstacles: Range<usize>,
    /// The entity `Entity::Ball` names, if the scenario has one.
    pub(crate) ball: Option<usize>,
    /// Navigation's compass variant: this episode's unit bearing, which only scouts observe.
    pub(crate) compass: Option<V2>,
}

/// Contact bookkeeping of one state: pairs of agents in soft-contact range and touching pairs.
#[derive(Debug, Clone, Default)]
struct Contacts {
    /// Agent pairs `(a, b)`, `a < b` (global indices), within the force cutoff; sorted.
    pairs: Vec<(u32, u32)>,
    /// Agent pairs whose discs overlap (`d < r_a + r_b`, MPE `is_collision`); sorted.
    touching: Vec<(u32, u32)>,
    /// Touching pairs of the previous state, for contact onsets.
    prev_touching: Vec<(u32, u32)>,
    /// Per agent (global): touching partners in the current state.
    touch_count: Vec<u32>,
    /// Candidate pairs `(a << 32 | b, d2)` of the current search, before sorting.
    found: Vec<(u64, f32)>,
}

/// The physical state of one env and what is derived from positions.
#[derive(Debug, Clone)]
pub(crate) struct State {
    phys: PhysicsConfig,
    bodies: Bodies,
    /// Global index range of each team's agents.
    team_range: Vec<Range<usize>>,
    team_radius: Vec<f32>,
    layout: Layout,
    grids: Vec<Grid>,
    landmark_grid: Grid,
    contacts: Contacts,
    /// Steps taken in the current episode.
    t: usize,
}

impl State {
    pub(crate) fn new(phys: PhysicsConfig, teams: &[Team]) -> Self {
        let mut start = 0;
        let team_range = teams
            .iter()
            .map(|t| {
                let r = start..start + t.n_agents;
                start += t.n_agents;
                r
            })
            .collect();
        Self {
            phys,
            bodies: Bodies::default(),
            team_range,
            team_radius: teams.iter().map(|t| t.radius).collect(),
            layout: Layout::default(),
            grids: vec![Grid::default(); teams.len()],
            landmark_grid: Grid::default(),
            contacts: Contacts {
                touch_count: vec![0; start],
                ..Contacts::default()
            },
            t: 0,
        }
    }

    /// Starts an episode: `spawn` fills the emptied bodies and says where it put what.
    pub(crate) fn respawn(&mut self, spawn: impl FnOnce(&mut Bodies) -> Layout) {
        self.t = 0;
        self.bodies.clear();
        self.layout = spawn(&mut self.bodies);
        self.build_landmark_grid();
    }

    fn build_landmark_grid(&mut self) {
        self.landmark_grid
            .build(&self.bodies.pos[self.layout.landmarks.clone()], 1e-3);
    }

    /// Moves entity `i` (the caller checked that a static one is given no velocity).
    pub(crate) fn place(&mut self, i: usize, pos: V2, vel: V2) {
        self.bodies.pos[i] = pos;
        self.bodies.vel[i] = vel;
        if self.layout.landmarks.contains(&i) {
            self.build_landmark_grid();
        }
    }

    /// One physics step under actions already clipped to [-1, 1], agents in global order.
    pub(crate) fn advance(&mut self, actions: impl Iterator<Item = V2>) {
        let (phys, b) = (&self.phys, &mut self.bodies);
        physics::apply_actions(b, actions);
        for &(x, y) in &self.contacts.pairs {
            physics::add_contact(phys, b, x as usize, y as usize);
        }
        for o in self.layout.obstacles.clone() {
            for i in 0..b.n_agents {
                physics::add_contact(phys, b, i, o);
            }
        }
        physics::integrate(phys, b);
        self.t += 1;
    }

    /// Rebuilds the team grids and the contacts from the current positions.
    pub(crate) fn refresh(&mut self) {
        let margin = CUTOFF_MARGINS * self.phys.contact_margin;
        for (team, range) in self.team_range.iter().enumerate() {
            // Strictly wider than the pair cutoff, as `for_each_pair_within` needs.
            let min_cell = (2.0 * self.team_radius[team] + margin) * 1.001;
            self.grids[team].build(&self.bodies.pos[range.clone()], min_cell);
        }
        self.find_contacts(margin);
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
        c.touch_count.fill(0);
        for &(k, d2) in &c.found {
            let (a, b) = ((k >> 32) as u32, k as u32);
            c.pairs.push((a, b));
            let dmin = radius[a as usize] + radius[b as usize];
            if d2 < dmin * dmin {
                c.touching.push((a, b));
                c.touch_count[a as usize] += 1;
                c.touch_count[b as usize] += 1;
            }
        }
    }

    /// The current contacts count as existing ones: none of them is an onset later.
    pub(crate) fn keep_contacts(&mut self) {
        let c = &mut self.contacts;
        c.prev_touching.clone_from(&c.touching);
    }

    /// `keep_contacts` at the end of a step without the copy: the touching pairs are stale
    /// until the next `refresh`, which every step and reset starts with.
    pub(crate) fn roll_contacts(&mut self) {
        let c = &mut self.contacts;
        std::mem::swap(&mut c.prev_touching, &mut c.touching);
    }

    pub(crate) fn t(&self) -> usize {
        self.t
    }

    /// Positions of every entity, agents first (team order), then what the layout names.
    pub(crate) fn pos(&self) -> &[V2] {
        &self.bodies.pos
    }

    pub(crate) fn vel(&self) -> &[V2] {
        &self.bodies.vel
    }

    pub(crate) fn radius(&self) -> &[f32] {
        &self.bodies.radius
    }

    pub(crate) fn n_agents(&self) -> usize {
        self.bodies.n_agents
    }

    /// Entities from here on are static.
    pub(crate) fn n_movable(&self) -> usize {
        self.bodies.n_movable
    }

    /// Global index range of each team's agents.
    pub(crate) fn team_ranges(&self) -> &[Range<usize>] {
        &self.team_range
    }

    pub(crate) fn team_radii(&self) -> &[f32] {
        &self.team_radius
    }

    pub(crate) fn landmarks(&self) -> Range<usize> {
        self.layout.landmarks.clone()
    }

    pub(crate) fn ball(&self) -> Option<usize> {
        self.layout.ball
    }

    pub(crate) fn compass(&self) -> Option<V2> {
        self.layout.compass
    }

    /// Neighbour grid of a team's agents (indices within the team).
    pub(crate) fn grid(&self, team: usize) -> &Grid {
        &self.grids[team]
    }

    /// Neighbour grid of the landmarks (indices within the landmarks).
    pub(crate) fn landmark_grid(&self) -> &Grid {
        &self.landmark_grid
    }

    /// Agent pairs `(a, b)`, `a < b` (global indices), whose discs overlap; sorted.
    pub(crate) fn touching(&self) -> &[(u32, u32)] {
        &self.contacts.touching
    }

    /// Touching partners of agent `i` (global index).
    pub(crate) fn touch_count(&self, i: usize) -> u32 {
        self.contacts.touch_count[i]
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

/// What a scenario writes each time the state changes, per team.
#[derive(Debug, Clone)]
pub(crate) struct Outputs {
    /// `n_agents * obs_dim` f32, row-major.
    pub(crate) obs: Vec<Vec<f32>>,
    pub(crate) fields: Vec<Field>,
    pub(crate) rewards: Vec<Vec<f32>>,
    /// Scratch for k-nearest queries; two, so one agent can search two kinds at once.
    pub(crate) knn: [KBest; 2],
}

impl Outputs {
    pub(crate) fn new(teams: &[Team]) -> Self {
        Self {
            obs: teams
                .iter()
                .map(|t| vec![0.0; t.n_agents * t.obs_dim])
                .collect(),
            fields: teams
                .iter()
                .map(|t| Field::new(t.n_agents, t.field_slots))
                .collect(),
            rewards: teams.iter().map(|t| vec![0.0; t.n_agents]).collect(),
            knn: Default::default(),
        }
    }
}

/// The observable field of every agent of a team: the same-team agents in its observation
/// (within the view radius, where one is set), nearest first, `k` slots each.
#[derive(Debug, Clone)]
pub(crate) struct Field {
    k: usize,
    idx: Vec<u32>,
    dist: Vec<f32>,
    len: Vec<u32>,
}

impl Field {
    fn new(n_agents: usize, k: usize) -> Self {
        Self {
            k,
            idx: vec![0; n_agents * k],
            dist: vec![0.0; n_agents * k],
            len: vec![0; n_agents],
        }
    }

    /// Records agent `i`'s field from a k-nearest result (at most `k` entries).
    #[inline]
    pub(crate) fn set(&mut self, i: usize, found: &[(f32, u32)]) {
        let at = i * self.k;
        for (s, &(d2, j)) in found.iter().enumerate() {
            self.idx[at + s] = j;
            self.dist[at + s] = d2.sqrt();
        }
        self.len[i] = found.len() as u32;
    }

    /// Agent `i`'s field as (index within the team, centre distance), nearest first.
    pub(crate) fn get(&self, i: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let at = i * self.k;
        (at..at + self.len[i] as usize).map(|s| (self.idx[s] as usize, self.dist[s]))
    }
}

/// Running sums of one episode: the world's per-team returns and the scenario's own sums.
#[derive(Debug, Clone, Default)]
pub(crate) struct Tally {
    pub(crate) returns: Vec<f64>,
    /// What each slot sums is the scenario's (named by constants in its file).
    pub(crate) sums: [f64; 4],
}
