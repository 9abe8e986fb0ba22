//! The actor without its transport: the rollout, the experience adder (steps → chunked
//! batches with sequence numbers), the weights client and the limiter view. The service
//! (service.rs) only moves what this produces and receives to and from Zenoh.

use std::collections::{BTreeMap, VecDeque};
use std::time::Instant;

use anyhow::Result;

use atoc_model::{Method, TeamNets, team_seed};
use atoc_proto::{
    ActorStatus, DeltaQBatch, EpisodeReport, ExperienceBatch, F32Array, LearnerStatus, Step,
    ViewFrame, Weights,
};

use crate::pace::Pace;
use crate::rollout::{FinishedEpisode, Mode, Rollout, TeamEnvStep, TeamPolicy};
use crate::service::{ActorConfig, ActorSummary};
use crate::view::{FrameId, frame};

/// The team whose stream paces this actor: its batches are the ones the learner's limiter
/// counts (every team sees every env step; the first in the world's order is in every scenario).
pub const PACE_TEAM: usize = 0;
/// Episode returns averaged in the status.
const RECENT_RETURNS: usize = 10;

/// Largest weight magnitude an actor takes (docs/protocol.md, "Value bounds"). Adam moves a
/// weight by about the learning rate per update, so trained networks stay orders of magnitude
/// below this; a set beyond it was not made by training (a hostile or broken publisher) and
/// would drive the policy to saturated or non-finite actions.
pub const WEIGHT_BOUND: f32 = 1e6;

/// Refuses weights with a value outside `±WEIGHT_BOUND`, naming the tensor and the value.
pub fn check_weight_bounds(w: &Weights) -> Result<(), String> {
    for t in &w.tensors {
        if let Some(v) = t
            .data
            .iter()
            .find(|v| !v.is_finite() || v.abs() > WEIGHT_BOUND)
        {
            return Err(format!(
                "weights v{}: {} holds {v}, outside ±{WEIGHT_BOUND}",
                w.version, t.name
            ));
        }
    }
    Ok(())
}

/// A message for the service to put, on the given team's key.
#[derive(Debug, Clone)]
pub enum Outgoing {
    Experience { team: usize, batch: ExperienceBatch },
    DeltaQ { team: usize, batch: DeltaQBatch },
}

pub struct ActorCore {
    id: String,
    method: Method,
    chunk_steps: usize,
    rollout: Rollout,
    team_names: Vec<String>,
    /// Steps waiting to be sent, `[team][env]`.
    pending: Vec<Vec<Vec<Step>>>,
    episode: Vec<u64>,
    seq: Vec<u64>,
    pace: Pace,
    waiting: bool,
    summary: ActorSummary,
    finished: Vec<EpisodeReport>,
    recent_returns: VecDeque<f64>,
    last_metrics: BTreeMap<String, f64>,
    /// Random per process: a watcher tells a restarted actor from a stale frame by it.
    view_incarnation: u64,
    /// Live-view frames made so far (the next frame's `seq`).
    view_frames: u64,
}

impl ActorCore {
    pub fn new(cfg: &ActorConfig) -> Result<Self> {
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
        Ok(Self {
            id: cfg.id.clone(),
            method: cfg.method,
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

    pub fn summary(&self) -> ActorSummary {
        self.summary.clone()
    }

    /// Takes a learner status; returns a delivery warning to log, if one is due.
    pub fn on_learner_status(&mut self, s: LearnerStatus, now: Instant) -> Option<String> {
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
    pub fn apply_weights(&mut self, w: Weights) -> Result<(), String> {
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
        check_weight_bounds(&w)?;
        let tensors: Vec<atoc_model::NamedTensor> = w
            .tensors
            .into_iter()
            .map(|t| atoc_model::NamedTensor {
                name: t.name,
                shape: t.shape.iter().map(|&d| d as usize).collect(),
                data: t.data,
            })
            .collect();
        p.nets = atoc_model::import_named(p.nets.clone(), &tensors)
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
            self.pending[team][env].push(to_wire(s, &self.rollout, team));
            if end || self.pending[team][env].len() >= self.chunk_steps {
                sends.extend(self.flush(team, env, now));
            }
        }
        self.summary.env_steps += self.rollout.n_envs() as u64;
        for f in out.finished {
            sends.extend(self.finish(f)?);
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
        let spec = &self.rollout.world.teams()[team];
        let batch = ExperienceBatch {
            schema: atoc_proto::SCHEMA,
            actor: self.id.clone(),
            seq: self.seq[team],
            env: env as u32,
            episode: self.episode[env],
            policy_version: self.rollout.policies[team].version,
            n_agents: spec.n_agents as u32,
            obs_dim: spec.obs_dim as u32,
            act_dim: spec.act_dim as u32,
            steps,
        };
        if team == PACE_TEAM {
            self.pace.sent(batch.seq, batch.steps.len() as u64, now);
        }
        self.seq[team] += 1;
        self.summary.batches += 1;
        Some(Outgoing::Experience { team, batch })
    }

    /// An episode's ΔQ batches to send; its reports go into the next status.
    fn finish(&mut self, f: FinishedEpisode) -> Result<Vec<Outgoing>> {
        let mut sends = Vec::new();
        for (team, dq) in f
            .delta_q
            .iter()
            .enumerate()
            .filter(|(_, dq)| !dq.delta_q.is_empty())
        {
            let d = self.rollout.policies[team].cfg.thought_dim as u32;
            let batch = DeltaQBatch {
                schema: atoc_proto::SCHEMA,
                actor: self.id.clone(),
                episode: self.episode[f.env],
                policy_version: self.rollout.policies[team].version,
                thought_dim: d,
                thoughts: F32Array::matrix(dq.delta_q.len() as u32, d, dq.thoughts.clone())?,
                delta_q: F32Array::vector(dq.delta_q.clone()),
            };
            sends.push(Outgoing::DeltaQ { team, batch });
        }
        let metrics: BTreeMap<String, f64> = f.summary.metrics.iter().cloned().collect();
        for (team, name) in self.team_names.iter().enumerate() {
            self.finished.push(EpisodeReport {
                team: name.clone(),
                env: f.env as u32,
                episode: self.episode[f.env],
                policy_version: self.rollout.policies[team].version,
                ret: f.summary.returns[team],
                comm_rate: f.comm_rate[team],
                metrics: metrics.clone(),
            });
        }
        self.recent_returns.push_back(f.summary.returns[PACE_TEAM]);
        if self.recent_returns.len() > RECENT_RETURNS {
            self.recent_returns.pop_front();
        }
        self.last_metrics = metrics;
        self.episode[f.env] += 1;
        self.summary.episodes += 1;
        Ok(sends)
    }

    /// The live-view frame of `env` now, counted in the status; `None` for an env this actor
    /// does not have.
    pub fn view_frame(&mut self, env: usize) -> Option<ViewFrame> {
        let episode = *self.episode.get(env)?;
        let id = FrameId {
            actor: &self.id,
            incarnation: self.view_incarnation,
            seq: self.view_frames,
            episode,
        };
        let f = frame(&self.rollout, env, id);
        self.view_frames += 1;
        Some(f)
    }

    /// The status to publish; hands over the episode reports gathered since the last one.
    pub fn status(&mut self) -> ActorStatus {
        let n = self.recent_returns.len().max(1) as f64;
        ActorStatus {
            schema: atoc_proto::SCHEMA,
            actor: self.id.clone(),
            steps: self.summary.env_steps,
            episodes: self.summary.episodes,
            recent_return: self.recent_returns.iter().sum::<f64>() / n,
            metrics: self.last_metrics.clone(),
            version_in_use: self.rollout.policies[PACE_TEAM].version,
            waiting: self.waiting,
            finished: std::mem::take(&mut self.finished),
            view_frames: self.view_frames,
        }
    }
}

fn to_wire(s: TeamEnvStep, rollout: &Rollout, team: usize) -> Step {
    let spec = &rollout.world.teams()[team];
    let (n, od, ad) = (
        spec.n_agents as u32,
        spec.obs_dim as u32,
        spec.act_dim as u32,
    );
    let arr = |rows: u32, cols: u32, v: Vec<f32>| F32Array {
        shape: vec![rows, cols],
        data: v,
    };
    Step {
        obs: arr(n, od, s.obs),
        actions: arr(n, ad, s.actions),
        rewards: F32Array::vector(s.rewards),
        next_obs: arr(n, od, s.next_obs),
        terminal: s.terminal,
        truncated: s.truncated,
        groups: s
            .groups
            .iter()
            .map(|g| atoc_proto::Group {
                initiator: g.initiator as u32,
                members: g.members.iter().map(|&m| m as u32).collect(),
            })
            .collect(),
        neighbours: s.neighbours,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights(values: Vec<f32>) -> Weights {
        let n = values.len() as u32;
        let t = atoc_proto::NamedTensor {
            name: "actor.l0.weight".into(),
            shape: vec![n],
            data: values,
        };
        Weights::new(7, "atoc", "agents", vec![t])
    }

    #[test]
    fn weights_beyond_the_bound_are_refused_with_the_tensor_and_value_named() {
        assert!(check_weight_bounds(&weights(vec![0.5, -WEIGHT_BOUND, WEIGHT_BOUND])).is_ok());
        for bad in [3.4e38, -2e6, f32::INFINITY, f32::NAN] {
            let e = check_weight_bounds(&weights(vec![0.1, bad])).unwrap_err();
            assert!(e.contains("actor.l0.weight") && e.contains("v7"), "{e}");
        }
    }
}
