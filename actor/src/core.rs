//! The actor without its transport: the rollout, the experience adder (steps → chunked
//! batches with sequence numbers), the weights client and the limiter view. It takes and gives
//! domain values only; the service (service.rs) converts them through its adapter (wire.rs,
//! view.rs) and moves them to and from Zenoh.

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use anyhow::Result;

use atoc_model::{Method, ModelConfig, NamedTensor, TeamNets, team_seed};
use atoc_world::{ScenarioConfig, TeamSpec};

use crate::pace::{LearnerView, Pace};
use crate::rollout::{FinishedEpisode, Mode, Rollout, TeamEnvStep, TeamPolicy};
use crate::settings::ActorSettings;

/// What the core is built from (the service's config without the run name and session).
#[derive(Debug, Clone)]
pub struct CoreConfig {
    pub id: String,
    pub method: Method,
    pub scenario: ScenarioConfig,
    /// One per team, in the world's team order.
    pub models: Vec<ModelConfig>,
    pub settings: ActorSettings,
    pub seed: u64,
    /// A learner status older than this counts as "learner gone": the actor pauses.
    pub learner_timeout: Duration,
}

/// What an actor did, for its exit line.
#[derive(Debug, Clone, Default)]
pub struct ActorSummary {
    pub env_steps: u64,
    pub episodes: u64,
    pub batches: u64,
}

/// Episode returns averaged in the status.
const RECENT_RETURNS: usize = 10;

/// One env's steps of one team, numbered on the team's stream: what becomes an experience batch.
#[derive(Debug, Clone)]
pub struct Chunk {
    pub env: usize,
    pub episode: u64,
    pub seq: u64,
    /// The weights version the steps were taken with.
    pub policy_version: u64,
    pub steps: Vec<TeamEnvStep>,
}

/// One finished episode's ΔQ samples of one team: `thoughts` row-major, `thought_dim` wide.
#[derive(Debug, Clone)]
pub struct EpisodeDeltaQ {
    pub episode: u64,
    pub policy_version: u64,
    pub thought_dim: usize,
    pub thoughts: Vec<f32>,
    pub delta_q: Vec<f32>,
}

/// Identity and position of a live-view frame in its actor's stream.
pub struct FrameId<'a> {
    pub actor: &'a str,
    /// Random per process: a watcher tells a restarted actor from a stale frame by it.
    pub incarnation: u64,
    pub seq: u64,
    pub episode: u64,
}

/// What the service is to send, on the given team's stream.
#[derive(Debug, Clone)]
pub enum Outgoing {
    Experience { team: usize, chunk: Chunk },
    DeltaQ { team: usize, samples: EpisodeDeltaQ },
}

/// One team's networks as the learner published them.
#[derive(Debug, Clone)]
pub struct TeamWeights {
    pub method: String,
    pub team: String,
    pub version: u64,
    pub tensors: Vec<NamedTensor>,
}

/// A finished episode as the status reports it, per team.
#[derive(Debug, Clone)]
pub struct EpisodeDone {
    pub team: String,
    pub env: usize,
    pub episode: u64,
    pub policy_version: u64,
    pub ret: f64,
    pub comm_rate: f64,
    pub metrics: BTreeMap<String, f64>,
}

/// What the actor's status says.
#[derive(Debug, Clone)]
pub struct Report {
    pub env_steps: u64,
    pub episodes: u64,
    /// Mean return of the pacing team over the last episodes.
    pub recent_return: f64,
    pub metrics: BTreeMap<String, f64>,
    pub version_in_use: u64,
    pub waiting: bool,
    /// The episodes finished since the last report.
    pub finished: Vec<EpisodeDone>,
    pub view_frames: u64,
}

pub struct ActorCore {
    id: String,
    method: Method,
    /// The team whose stream paces this actor (the wire's `PACE_TEAM`): its batches are the
    /// ones the learner's limiter counts.
    pace_team: usize,
    chunk_steps: usize,
    rollout: Rollout,
    team_names: Vec<String>,
    /// Steps waiting to be sent, `[team][env]`.
    pending: Vec<Vec<Vec<TeamEnvStep>>>,
    episode: Vec<u64>,
    seq: Vec<u64>,
    pace: Pace,
    waiting: bool,
    summary: ActorSummary,
    finished: Vec<EpisodeDone>,
    recent_returns: VecDeque<f64>,
    last_metrics: BTreeMap<String, f64>,
    /// Random per process: a watcher tells a restarted actor from a stale frame by it.
    view_incarnation: u64,
    /// Live-view frames made so far (the next frame's `seq`).
    view_frames: u64,
}

impl ActorCore {
    /// The core of `cfg`; team `pace_team` paces it.
    pub fn new(cfg: &CoreConfig, pace_team: usize) -> Result<Self> {
        cfg.scenario.validate()?;
        let dev = atoc_model::cpu_device();
        let policies: Vec<TeamPolicy> = cfg
            .models
            .iter()
            .enumerate()
            .map(|(i, m)| TeamPolicy {
                nets: TeamNets::new(m, team_seed(cfg.seed, i), &dev),
                cfg: m.clone(),
                method: cfg.method,
                version: 0,
            })
            .collect();
        let rollout = Rollout::new(
            &cfg.scenario,
            policies,
            true,
            cfg.settings.clone(),
            cfg.seed,
            dev,
        )?;
        let team_names: Vec<String> = rollout
            .world
            .teams()
            .iter()
            .map(|t| t.name.clone())
            .collect();
        let e = rollout.n_envs();
        anyhow::ensure!(
            pace_team < team_names.len(),
            "pace team {pace_team} of {} teams",
            team_names.len()
        );
        Ok(Self {
            id: cfg.id.clone(),
            method: cfg.method,
            pace_team,
            chunk_steps: cfg.settings.chunk_steps,
            pending: team_names.iter().map(|_| vec![Vec::new(); e]).collect(),
            episode: vec![0; e],
            seq: vec![0; team_names.len()],
            pace: Pace::new(&cfg.id, cfg.learner_timeout, Instant::now()),
            waiting: false,
            summary: ActorSummary::default(),
            finished: Vec::new(),
            recent_returns: VecDeque::new(),
            last_metrics: BTreeMap::new(),
            view_incarnation: rand::random(),
            view_frames: 0,
            rollout,
            team_names,
        })
    }

    pub fn team_names(&self) -> &[String] {
        &self.team_names
    }

    /// The teams' sizes, in the world's order.
    pub fn teams(&self) -> &[TeamSpec] {
        self.rollout.world.teams()
    }

    pub fn summary(&self) -> ActorSummary {
        self.summary.clone()
    }

    /// Takes a learner status; returns a delivery warning to log, if one is due.
    pub fn on_learner_status(&mut self, s: LearnerView, now: Instant) -> Option<String> {
        self.pace
            .on_status(s, now, self.summary.batches, self.waiting)
    }

    /// Whether the actor must wait (no learner, or ahead of the limiter) instead of stepping.
    pub fn must_wait(&mut self, now: Instant) -> bool {
        self.waiting = self.pace.must_wait(now, self.rollout.n_envs() as u64);
        self.waiting
    }

    /// Installs newer weights of one team; refuses (with a reason) weights that are not for
    /// this actor's method, team or networks.
    pub fn apply_weights(&mut self, w: TeamWeights) -> Result<(), String> {
        if w.method != self.method.as_str() {
            return Err(format!(
                "weights of method {} (this actor runs {})",
                w.method, self.method
            ));
        }
        let t = self
            .team_names
            .iter()
            .position(|n| *n == w.team)
            .ok_or_else(|| format!("weights of unknown team {:?}", w.team))?;
        let p = &mut self.rollout.policies[t];
        // Not `<=`: a learner restarted without --resume counts versions from 1 again, and its
        // weights must still be taken. One learner publishes in order, so "different" means "newer".
        if w.version == p.version {
            return Ok(());
        }
        p.nets = atoc_model::import_named(p.nets.clone(), &w.tensors)
            .map_err(|e| format!("weights v{} do not fit the networks: {e}", w.version))?;
        p.version = w.version;
        Ok(())
    }

    /// One rollout step of every env; returns the batches and ΔQ that became ready.
    pub fn step(&mut self, now: Instant) -> Result<Vec<Outgoing>> {
        let out = self.rollout.step(Mode::Train)?;
        let mut sends = Vec::new();
        for s in out.steps {
            let (team, env) = (s.team, s.env);
            let end = s.terminal || s.truncated;
            self.pending[team][env].push(s);
            if end || self.pending[team][env].len() >= self.chunk_steps {
                sends.extend(self.flush(team, env, now));
            }
        }
        self.summary.env_steps += self.rollout.n_envs() as u64;
        for f in out.finished {
            sends.extend(self.finish(f));
        }
        Ok(sends)
    }

    /// Every pending step as batches (at shutdown).
    pub fn flush_all(&mut self, now: Instant) -> Vec<Outgoing> {
        let mut sends = Vec::new();
        for team in 0..self.pending.len() {
            for env in 0..self.pending[team].len() {
                sends.extend(self.flush(team, env, now));
            }
        }
        sends
    }

    fn flush(&mut self, team: usize, env: usize, now: Instant) -> Option<Outgoing> {
        let steps = std::mem::take(&mut self.pending[team][env]);
        if steps.is_empty() {
            return None;
        }
        let chunk = Chunk {
            env,
            episode: self.episode[env],
            seq: self.seq[team],
            policy_version: self.rollout.policies[team].version,
            steps,
        };
        if team == self.pace_team {
            self.pace.sent(chunk.seq, chunk.steps.len() as u64, now);
        }
        self.seq[team] += 1;
        self.summary.batches += 1;
        Some(Outgoing::Experience { team, chunk })
    }

    /// An episode's ΔQ batches to send; its reports go into the next status.
    fn finish(&mut self, f: FinishedEpisode) -> Vec<Outgoing> {
        let mut sends = Vec::new();
        for (team, dq) in f
            .delta_q
            .iter()
            .enumerate()
            .filter(|(_, dq)| !dq.delta_q.is_empty())
        {
            let samples = EpisodeDeltaQ {
                episode: self.episode[f.env],
                policy_version: self.rollout.policies[team].version,
                thought_dim: self.rollout.policies[team].cfg.thought_dim,
                thoughts: dq.thoughts.clone(),
                delta_q: dq.delta_q.clone(),
            };
            sends.push(Outgoing::DeltaQ { team, samples });
        }
        let metrics: BTreeMap<String, f64> = f.summary.metrics.iter().cloned().collect();
        for (team, name) in self.team_names.iter().enumerate() {
            self.finished.push(EpisodeDone {
                team: name.clone(),
                env: f.env,
                episode: self.episode[f.env],
                policy_version: self.rollout.policies[team].version,
                ret: f.summary.returns[team],
                comm_rate: f.comm_rate[team],
                metrics: metrics.clone(),
            });
        }
        self.recent_returns
            .push_back(f.summary.returns[self.pace_team]);
        if self.recent_returns.len() > RECENT_RETURNS {
            self.recent_returns.pop_front();
        }
        self.last_metrics = metrics;
        self.episode[f.env] += 1;
        self.summary.episodes += 1;
        sends
    }

    /// What the live view of `env` shows now: the rollout and the frame's identity (the next
    /// frame, counted in the status); `None` for an env this actor does not have.
    pub fn view(&mut self, env: usize) -> Option<(&Rollout, FrameId<'_>)> {
        let episode = *self.episode.get(env)?;
        self.view_frames += 1;
        let id = FrameId {
            actor: &self.id,
            incarnation: self.view_incarnation,
            seq: self.view_frames - 1,
            episode,
        };
        Some((&self.rollout, id))
    }

    /// What the status says now; hands over the episode reports gathered since the last one.
    pub fn report(&mut self) -> Report {
        let n = self.recent_returns.len().max(1) as f64;
        Report {
            env_steps: self.summary.env_steps,
            episodes: self.summary.episodes,
            recent_return: self.recent_returns.iter().sum::<f64>() / n,
            metrics: self.last_metrics.clone(),
            version_in_use: self.rollout.policies[self.pace_team].version,
            waiting: self.waiting,
            finished: std::mem::take(&mut self.finished),
            view_frames: self.view_frames,
        }
    }
}
