//! One actor's rollout: E envs stepped together; per team one batched forward for all envs
//! (thoughts → every `T` steps attention and groups → channel → actions), OU exploration noise,
//! ΔQ of every group each step (the paper's Algorithm 1), and the finished `(O, A, R, O', C)`
//! steps ready to publish.

use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand::rngs::StdRng;

use atoc_model::{CommPlan, Group, Method, ModelConfig, TeamNets, form_groups, tensor2, to_vec};
use atoc_world::{EpisodeSummary, ScenarioConfig, VecWorld};

use crate::noise::OuNoise;
use crate::settings::ActorSettings;

/// A team's networks as the actor runs them, the method they were trained by, and the learner
/// version they came from (0: the actor's own seeded initial networks). Each team carries its
/// own method, so a test game can pit teams trained by different methods against each other.
pub struct TeamPolicy {
    pub nets: TeamNets,
    pub cfg: ModelConfig,
    pub method: Method,
    pub version: u64,
}

/// One env's joint step of one team, ready to become a `proto::Step`.
#[derive(Debug, Clone)]
pub struct TeamEnvStep {
    pub team: usize,
    pub env: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub terminal: bool,
    pub truncated: bool,
    pub groups: Vec<Group>,
    /// `[n_agents × K]` nearest observed teammates per agent (`n_agents`: empty slot); empty
    /// when the team's critic reads no neighbours.
    pub neighbours: Vec<u32>,
}

/// An episode that ended in one env: the world's summary and, per team, the communication rate
/// (share of agent-steps spent in a group) and the initiators' `(h_i, ΔQ_i)` samples.
#[derive(Debug, Clone)]
pub struct FinishedEpisode {
    pub env: usize,
    pub summary: EpisodeSummary,
    pub comm_rate: Vec<f64>,
    pub delta_q: Vec<DeltaQSamples>,
}

/// `(h_i, ΔQ_i)` pairs, thoughts row-major `[len, thought_dim]`.
#[derive(Debug, Clone, Default)]
pub struct DeltaQSamples {
    pub thoughts: Vec<f32>,
    pub delta_q: Vec<f32>,
}

#[derive(Debug, Default)]
pub struct RolloutOutput {
    pub steps: Vec<TeamEnvStep>,
    pub finished: Vec<FinishedEpisode>,
}

/// How the rollout acts: training (noise, sampled initiators, ΔQ) or evaluation (deterministic).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Train,
    Eval,
}

pub struct Rollout {
    pub world: VecWorld,
    pub policies: Vec<TeamPolicy>,
    /// `false` runs ATOC without communication (`h̃ = h`), the paper's ablation.
    comm: bool,
    settings: ActorSettings,
    dev: Device,
    noise: Vec<OuNoise>,
    /// Groups in force, `[team][env]`, refreshed every `T` steps.
    groups: Vec<Vec<Vec<Group>>>,
    /// Attention probabilities `p` of the last grouping, `[team][env]` (empty before the first,
    /// and for methods without an attention unit): what the live view shades agents by.
    attention: Vec<Vec<Vec<f32>>>,
    /// Step index inside the current episode, per env.
    t: Vec<usize>,
    comm_agent_steps: Vec<Vec<u64>>,
    dq: Vec<Vec<DeltaQSamples>>,
    /// This step's neighbour slots, `[team][env]` (see `neighbour_slots`).
    neighbours: Vec<Vec<Vec<u32>>>,
    rng: StdRng,
}

impl Rollout {
    pub fn new(
        scenario: &ScenarioConfig,
        policies: Vec<TeamPolicy>,
        comm: bool,
        settings: ActorSettings,
        seed: u64,
        dev: Device,
    ) -> anyhow::Result<Self> {
        let world = VecWorld::new(scenario, settings.envs, seed)?;
        let teams = world.teams().to_vec();
        anyhow::ensure!(
            teams.len() == policies.len(),
            "scenario {} has {} teams, got {} policies",
            scenario.name(),
            teams.len(),
            policies.len()
        );
        for (t, p) in teams.iter().zip(&policies) {
            anyhow::ensure!(
                t.obs_dim == p.cfg.obs_dim && t.act_dim == p.cfg.act_dim,
                "team {}: world gives obs {} act {}, networks expect obs {} act {}",
                t.name,
                t.obs_dim,
                t.act_dim,
                p.cfg.obs_dim,
                p.cfg.act_dim
            );
        }
        let e = world.n_envs();
        Ok(Self {
            noise: teams
                .iter()
                .map(|t| {
                    OuNoise::new(
                        e * t.n_agents * t.act_dim,
                        settings.ou_theta,
                        settings.ou_sigma,
                    )
                })
                .collect(),
            groups: teams.iter().map(|_| vec![Vec::new(); e]).collect(),
            attention: teams.iter().map(|_| vec![Vec::new(); e]).collect(),
            comm_agent_steps: teams.iter().map(|_| vec![0; e]).collect(),
            dq: teams
                .iter()
                .map(|_| vec![DeltaQSamples::default(); e])
                .collect(),
            neighbours: teams.iter().map(|_| vec![Vec::new(); e]).collect(),
            t: vec![0; e],
            rng: StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15),
            world,
            policies,
            comm,
            settings,
            dev,
        })
    }

    pub fn n_envs(&self) -> usize {
        self.world.n_envs()
    }

    /// The groups in force in one env of one team.
    pub fn groups(&self, team: usize, env: usize) -> &[Group] {
        &self.groups[team][env]
    }

    /// The attention probabilities of one env of one team at its last grouping (empty when the
    /// method has none, or before the first grouping).
    pub fn attention(&self, team: usize, env: usize) -> &[f32] {
        &self.attention[team][env]
    }

    /// Step index inside the current episode of one env.
    pub fn step_in_episode(&self, env: usize) -> usize {
        self.t[env]
    }

    /// Steps every env once (on the compute pool, where burn's parallel matmuls run best).
    pub fn step(&mut self, mode: Mode) -> anyhow::Result<RolloutOutput> {
        atoc_model::on_compute_pool(|| self.step_here(mode))
    }

    fn step_here(&mut self, mode: Mode) -> anyhow::Result<RolloutOutput> {
        let n_teams = self.policies.len();
        let mut obs_before = Vec::with_capacity(n_teams);
        let mut taken = Vec::with_capacity(n_teams);
        for team in 0..n_teams {
            let obs = self.stacked_obs(team);
            taken.push(self.act_team(team, &obs, mode));
            obs_before.push(obs);
        }
        let out = self.world.step(&taken)?;
        Ok(self.collect(out, obs_before, taken))
    }

    fn stacked_obs(&self, team: usize) -> Vec<f32> {
        let mut v = Vec::new();
        for e in 0..self.n_envs() {
            v.extend_from_slice(self.world.obs(e, team));
        }
        v
    }

    /// The actions taken by `team` in every env (with noise when training), clipped to [-1, 1].
    fn act_team(&mut self, team: usize, obs: &[f32], mode: Mode) -> Vec<f32> {
        let spec = self.world.teams()[team].clone();
        let (n, e) = (spec.n_agents, self.n_envs());
        let rows = n * e;
        let obs_t = tensor2(obs, rows, spec.obs_dim, &self.dev);
        let h = self.policies[team].nets.actor.thoughts(obs_t.clone());
        let plan = self.plan(team, &h, n, mode);
        let actor = &self.policies[team].nets.actor;
        let h_tilde = actor.integrate_from(&obs_t, h.clone(), &plan);
        let a = actor.policy(h.clone(), h_tilde.clone());
        let mut taken = to_vec(a);
        self.neighbours[team] = self.neighbour_slots(team);
        if mode == Mode::Train && matches!(plan, CommPlan::Groups(_)) {
            self.record_delta_q(team, n, &obs_t, &h, &h_tilde);
        }
        if mode == Mode::Train {
            self.noise[team].perturb(&mut taken, &mut self.rng);
        }
        taken.iter_mut().for_each(|x| *x = x.clamp(-1.0, 1.0));
        taken
    }

    /// The communication structure for this step; re-forms ATOC groups in envs at a `T` boundary.
    fn plan(&mut self, team: usize, h: &Tensor<2>, n: usize, mode: Mode) -> CommPlan {
        let e = self.n_envs();
        let segments = || (0..e).map(|i| i * n..(i + 1) * n).collect::<Vec<_>>();
        if !self.comm {
            return CommPlan::none();
        }
        let method = self.policies[team].method;
        let mut groups = Vec::new();
        if method.uses_attention() {
            if (0..e).any(|env| self.t[env].is_multiple_of(self.settings.comm_period)) {
                self.regroup(team, h, n, mode);
            }
            groups = self.stacked_groups(team, n);
        }
        CommPlan::for_method(method, &groups, segments(), e * n)
    }

    fn regroup(&mut self, team: usize, h: &Tensor<2>, n: usize, mode: Mode) {
        let probs = to_vec(self.policies[team].nets.attention.probs(h.clone()));
        for env in 0..self.n_envs() {
            if !self.t[env].is_multiple_of(self.settings.comm_period) {
                continue;
            }
            let p = &probs[env * n..(env + 1) * n];
            self.attention[team][env] = p.to_vec();
            let initiators = self
                .settings
                .initiators(p, mode == Mode::Train, &mut self.rng);
            let fields: Vec<Vec<(usize, f32)>> = self
                .world
                .fields(env, team)
                .into_iter()
                .map(|f| f.into_iter().map(|nb| (nb.index, nb.dist)).collect())
                .collect();
            self.groups[team][env] =
                form_groups(p, &initiators, &fields, self.settings.max_collaborators);
        }
    }

    /// The groups in force in every env, as rows of the stacked `[envs × n]` batch.
    fn stacked_groups(&self, team: usize, n: usize) -> Vec<Group> {
        (0..self.n_envs())
            .flat_map(|env| {
                self.groups[team][env]
                    .iter()
                    .map(move |g| offset(g, env * n))
            })
            .collect()
    }

    /// Each agent's K nearest observed teammates in every env, `[envs][n_agents × K]`
    /// (`n_agents`: empty slot), for the neighbours critic; empty vectors when it reads none.
    fn neighbour_slots(&self, team: usize) -> Vec<Vec<u32>> {
        let k = self.policies[team].cfg.critic_slots();
        if k == 0 {
            return vec![Vec::new(); self.n_envs()];
        }
        let n = self.world.teams()[team].n_agents;
        (0..self.n_envs())
            .map(|env| {
                let mut slots = vec![n as u32; n * k];
                for (i, field) in self.world.fields(env, team).into_iter().enumerate() {
                    for (s, nb) in field.into_iter().take(k).enumerate() {
                        slots[i * k + s] = nb.index as u32;
                    }
                }
                slots
            })
            .collect()
    }

    /// ΔQ of every group in force (the model's definition, noise-free), stored with the
    /// initiator's thought.
    fn record_delta_q(
        &mut self,
        team: usize,
        n: usize,
        obs: &Tensor<2>,
        h: &Tensor<2>,
        h_tilde: &Tensor<2>,
    ) {
        let global = self.stacked_groups(team, n);
        if global.is_empty() {
            return;
        }
        let k = self.policies[team].cfg.critic_slots();
        let nb = (k > 0).then(|| stacked_neighbourhood(&self.neighbours[team], n, k));
        let dq = atoc_model::delta_q_given(
            &self.policies[team].nets,
            obs,
            h,
            h_tilde,
            &global,
            nb.as_ref(),
        );
        let h_rows = to_vec(h.clone());
        let d = self.policies[team].cfg.thought_dim;
        for (g, dq) in global.iter().zip(dq) {
            let (env, row) = (g.initiator / n, g.initiator);
            let acc = &mut self.dq[team][env];
            acc.thoughts
                .extend_from_slice(&h_rows[row * d..(row + 1) * d]);
            acc.delta_q.push(dq);
        }
    }

    /// Agents of `team` in one env that take part in communication this step: ATOC's group
    /// members, or all of them for a method whose channel spans the team (none with comm off).
    fn communicating_agents(&self, team: usize, groups: &[Group], n: usize) -> u64 {
        let method = self.policies[team].method;
        if !self.comm {
            0
        } else if method.communicates_with_all() {
            n as u64
        } else {
            atoc_model::communicating(groups, n)
                .iter()
                .filter(|&&c| c)
                .count() as u64
        }
    }

    fn collect(
        &mut self,
        out: atoc_world::VecStep,
        obs_before: Vec<Vec<f32>>,
        taken: Vec<Vec<f32>>,
    ) -> RolloutOutput {
        let mut res = RolloutOutput::default();
        let teams = self.world.teams().to_vec();
        for (env, es) in out.envs.into_iter().enumerate() {
            for (team, spec) in teams.iter().enumerate() {
                let (n, od, ad) = (spec.n_agents, spec.obs_dim, spec.act_dim);
                let groups = self.groups[team][env].clone();
                self.comm_agent_steps[team][env] += self.communicating_agents(team, &groups, n);
                res.steps.push(TeamEnvStep {
                    team,
                    env,
                    obs: obs_before[team][env * n * od..(env + 1) * n * od].to_vec(),
                    actions: taken[team][env * n * ad..(env + 1) * n * ad].to_vec(),
                    rewards: es.rewards[team].clone(),
                    next_obs: es.next_obs[team].clone(),
                    terminal: es.terminal,
                    truncated: es.truncated,
                    groups,
                    neighbours: self.neighbours[team][env].clone(),
                });
            }
            match es.finished {
                Some(summary) => res.finished.push(self.finish_env(env, summary)),
                None => self.t[env] += 1,
            }
        }
        res
    }

    fn finish_env(&mut self, env: usize, summary: EpisodeSummary) -> FinishedEpisode {
        let teams = self.world.teams().to_vec();
        let steps = (self.t[env] + 1) as f64;
        let mut comm_rate = Vec::new();
        let mut delta_q = Vec::new();
        for (team, spec) in teams.iter().enumerate() {
            comm_rate
                .push(self.comm_agent_steps[team][env] as f64 / (steps * spec.n_agents as f64));
            self.comm_agent_steps[team][env] = 0;
            delta_q.push(std::mem::take(&mut self.dq[team][env]));
            self.groups[team][env].clear();
            let per_env = spec.n_agents * spec.act_dim;
            self.noise[team].reset(env * per_env..(env + 1) * per_env);
        }
        self.t[env] = 0;
        FinishedEpisode {
            env,
            summary,
            comm_rate,
            delta_q,
        }
    }
}

/// One team's neighbour slots of every env (`[env][n × k]`, env-local, `n`: empty) as a
/// neighbourhood over the rows of the stacked `[envs × n]` batch.
pub(crate) fn stacked_neighbourhood(
    slots: &[Vec<u32>],
    n: usize,
    k: usize,
) -> atoc_model::Neighbourhood {
    let rows = n * slots.len();
    let index = slots
        .iter()
        .enumerate()
        .flat_map(|(env, s)| {
            s.iter().map(move |&j| {
                if j as usize >= n {
                    rows
                } else {
                    env * n + j as usize
                }
            })
        })
        .collect();
    atoc_model::Neighbourhood::new(k, rows, index)
}

fn offset(g: &Group, by: usize) -> Group {
    Group {
        initiator: g.initiator + by,
        members: g.members.iter().map(|m| m + by).collect(),
    }
}
