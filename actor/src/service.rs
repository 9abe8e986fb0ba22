//! The actor process: runs the rollout, publishes experience / ΔQ / status over Zenoh, follows the
//! learner's weights, and waits whenever the learner is absent or its samples-per-insert limiter
//! says this actor is ahead. Never exits because the learner went away.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tokio::runtime::Runtime;

use atoc_model::{Method, ModelConfig, TeamNets, team_seed};
use atoc_proto::zenoh::Session;
use atoc_proto::zenoh::liveliness::LivelinessToken;
use atoc_proto::zenoh::pubsub::Publisher;
use atoc_proto::{
    ActorStatus, DeltaQBatch, EpisodeReport, ExperienceBatch, F32Array, LearnerStatus, MessageQueue, SessionOptions, Step,
    Weights, keys,
};
use atoc_world::ScenarioConfig;

use crate::rollout::{FinishedEpisode, Mode, Rollout, TeamEnvStep, TeamPolicy};
use crate::settings::ActorSettings;

#[derive(Debug, Clone)]
pub struct ActorConfig {
    pub run: String,
    pub id: String,
    pub method: Method,
    pub scenario: ScenarioConfig,
    /// One per team, in the world's team order.
    pub models: Vec<ModelConfig>,
    pub settings: ActorSettings,
    pub seed: u64,
    pub session: SessionOptions,
    /// A learner status older than this counts as "learner gone": the actor pauses.
    pub learner_timeout: Duration,
}

#[derive(Debug, Clone, Default)]
pub struct ActorSummary {
    pub env_steps: u64,
    pub episodes: u64,
    pub batches: u64,
}

const STATUS_EVERY: Duration = Duration::from_secs(1);
const MAX_INFLIGHT: usize = 256;

struct Links {
    session: Session,
    exp: Vec<Publisher<'static>>,
    dq: Vec<Publisher<'static>>,
    status: Publisher<'static>,
    weights: MessageQueue<Weights>,
    learner: MessageQueue<LearnerStatus>,
    _alive: LivelinessToken,
}

impl Links {
    async fn open(cfg: &ActorConfig, teams: &[String]) -> Result<Self> {
        let session = atoc_proto::open_session(&cfg.session).await.with_context(|| cfg.session.open_hint("actor"))?;
        let (run, id) = (&cfg.run, &cfg.id);
        let mut exp = Vec::new();
        let mut dq = Vec::new();
        for t in teams {
            exp.push(atoc_proto::reliable_publisher(&session, &keys::experience(run, t, id)).await?);
            dq.push(atoc_proto::reliable_publisher(&session, &keys::dq(run, t, id)).await?);
        }
        // Reliable: the status carries the finished episodes' reports, which the learner logs.
        let status = atoc_proto::reliable_publisher(&session, &keys::actor_status(run, id)).await?;
        // Drop-oldest queues: only the newest weights and status matter, and a blocking queue here
        // could close a cycle (actor blocked putting experience, learner blocked putting weights).
        let weights = MessageQueue::subscribe_latest(&session, &keys::weights_all(run), 4).await?;
        let learner = MessageQueue::subscribe_latest(&session, &keys::learner_status(run), 4).await?;
        let alive = atoc_proto::declare_alive(&session, run, id).await?;
        Ok(Self { session, exp, dq, status, weights, learner, _alive: alive })
    }
}

struct Actor {
    cfg: ActorConfig,
    rt: Runtime,
    links: Links,
    rollout: Rollout,
    team_names: Vec<String>,
    /// Steps waiting to be published, `[team][env]`.
    pending: Vec<Vec<Vec<Step>>>,
    episode: Vec<u64>,
    seq: Vec<u64>,
    /// Team-0 batches the learner has not acknowledged yet: (seq, env steps).
    inflight: VecDeque<(u64, u64)>,
    learner: Option<(LearnerStatus, Instant)>,
    summary: ActorSummary,
    finished: Vec<EpisodeReport>,
    recent_returns: VecDeque<f64>,
    last_metrics: BTreeMap<String, f64>,
    waiting: bool,
    last_status: Instant,
    /// When this actor last saw its delivered count grow in the learner's status.
    delivery_seen: Instant,
    delivered: u64,
    last_delivery_warning: Option<Instant>,
}

/// How long published experience may go unacknowledged while the learner is visible before the
/// actor says so: what a router's access control denying this actor's puts looks like (Zenoh
/// drops a denied put silently; the sender's `put` still succeeds).
const DELIVERY_GRACE: Duration = Duration::from_secs(10);

/// Runs an actor until `stop` is set.
pub fn run(cfg: ActorConfig, stop: Arc<AtomicBool>) -> Result<ActorSummary> {
    cfg.settings.validate()?;
    atoc_proto::validate_name("actor", &cfg.id)?;
    let mut a = Actor::new(cfg)?;
    a.fetch_initial_weights();
    while !stop.load(Ordering::Relaxed) {
        a.turn()?;
    }
    a.flush_all()?;
    a.publish_status()?;
    Ok(a.summary.clone())
}

impl Actor {
    fn new(cfg: ActorConfig) -> Result<Self> {
        cfg.scenario.validate()?;
        let dev = atoc_model::cpu_device();
        let policies: Vec<TeamPolicy> = cfg
            .models
            .iter()
            .enumerate()
            .map(|(i, m)| TeamPolicy { nets: TeamNets::new(m, team_seed(cfg.seed, i), &dev), cfg: m.clone(), version: 0 })
            .collect();
        let rollout = Rollout::new(&cfg.scenario, policies, cfg.method, true, cfg.settings.clone(), cfg.seed, dev)?;
        let team_names: Vec<String> = rollout.world.teams().iter().map(|t| t.name.clone()).collect();
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
        let links = rt.block_on(Links::open(&cfg, &team_names))?;
        let e = rollout.n_envs();
        Ok(Self {
            pending: team_names.iter().map(|_| vec![Vec::new(); e]).collect(),
            episode: vec![0; e],
            seq: vec![0; team_names.len()],
            inflight: VecDeque::new(),
            learner: None,
            summary: ActorSummary::default(),
            finished: Vec::new(),
            recent_returns: VecDeque::new(),
            last_metrics: BTreeMap::new(),
            waiting: false,
            last_status: Instant::now() - STATUS_EVERY,
            delivery_seen: Instant::now(),
            delivered: 0,
            last_delivery_warning: None,
            cfg,
            rt,
            links,
            rollout,
            team_names,
        })
    }

    fn fetch_initial_weights(&mut self) {
        for t in 0..self.team_names.len() {
            let key = keys::weights(&self.cfg.run, &self.team_names[t]);
            match self.rt.block_on(atoc_proto::fetch_latest::<Weights>(&self.links.session, &key, Duration::from_secs(2))) {
                Ok(Some(w)) => self.apply_weights(w),
                Ok(None) => tracing::info!(%key, "no weights yet: acting with this actor's own initial networks"),
                Err(e) => tracing::warn!(%key, "fetching weights failed: {e}"),
            }
        }
    }

    fn turn(&mut self) -> Result<()> {
        for w in self.links.weights.drain(8) {
            self.apply_weights(w.msg);
        }
        if let Some(s) = self.links.learner.drain(64).pop() {
            self.learner = Some((s.msg, Instant::now()));
            self.check_delivery();
        }
        self.waiting = self.must_wait();
        if self.waiting {
            std::thread::sleep(Duration::from_millis(2));
        } else {
            let out = self.rollout.step(Mode::Train)?;
            self.absorb(out.steps, out.finished)?;
        }
        if self.last_status.elapsed() >= STATUS_EVERY {
            self.publish_status()?;
        }
        Ok(())
    }

    /// Wait while no fresh learner status is known, or while this actor's delivered plus
    /// in-flight steps would pass what the limiter allows.
    fn must_wait(&mut self) -> bool {
        let Some((s, seen)) = &self.learner else { return true };
        if seen.elapsed() > self.cfg.learner_timeout {
            return true;
        }
        if let Some(c) = s.per_actor.get(&self.cfg.id) {
            while self.inflight.front().is_some_and(|&(seq, _)| seq <= c.last_seq) {
                self.inflight.pop_front();
            }
        }
        let inflight: u64 = self.inflight.iter().map(|&(_, n)| n).sum();
        s.allowed_steps != u64::MAX && s.env_steps + inflight + self.rollout.n_envs() as u64 > s.allowed_steps
    }

    /// Warns (at most every 30 s) when the learner is visible but none of this actor's recent
    /// experience shows up in its counts.
    fn check_delivery(&mut self) {
        let Some((s, _)) = &self.learner else { return };
        let got = s.per_actor.get(&self.cfg.id).map_or(0, |c| c.batches);
        if got != self.delivered || self.summary.batches == 0 {
            self.delivered = got;
            self.delivery_seen = Instant::now();
            return;
        }
        let quiet = self.delivery_seen.elapsed();
        let recently_warned = self.last_delivery_warning.is_some_and(|t| t.elapsed() < Duration::from_secs(30));
        if quiet > DELIVERY_GRACE && !self.waiting && !recently_warned {
            tracing::warn!(
                "experience from actor {} on {} is not reaching the learner ({} batches sent, the learner has counted {got} \
                 and none for {:.0} s although its status arrives): a router's access control may deny this actor's put \
                 (check the router's access_control rules for this user), or the learner rejects it (see its log)",
                self.cfg.id,
                keys::experience(&self.cfg.run, &self.team_names[0], &self.cfg.id),
                self.summary.batches,
                quiet.as_secs_f64()
            );
            self.last_delivery_warning = Some(Instant::now());
        }
    }

    fn apply_weights(&mut self, w: Weights) {
        if w.method != self.cfg.method.as_str() {
            tracing::warn!(method = %w.method, "ignoring weights of another method (this actor runs {})", self.cfg.method);
            return;
        }
        let Some(t) = self.team_names.iter().position(|n| *n == w.team) else {
            tracing::warn!(team = %w.team, "ignoring weights of an unknown team");
            return;
        };
        let p = &mut self.rollout.policies[t];
        // Not `<=`: a learner restarted without --resume counts versions from 1 again, and its
        // weights must still be taken. One learner publishes in order, so "different" means "newer".
        if w.version == p.version {
            return;
        }
        let tensors: Vec<atoc_model::NamedTensor> = w
            .tensors
            .into_iter()
            .map(|t| atoc_model::NamedTensor { name: t.name, shape: t.shape.iter().map(|&d| d as usize).collect(), data: t.data })
            .collect();
        match atoc_model::import_named(p.nets.clone(), &tensors) {
            Ok(nets) => {
                p.nets = nets;
                p.version = w.version;
            }
            Err(e) => tracing::warn!(version = w.version, "ignoring weights that do not fit the networks: {e}"),
        }
    }

    fn absorb(&mut self, steps: Vec<TeamEnvStep>, finished: Vec<FinishedEpisode>) -> Result<()> {
        for s in steps {
            let (team, env) = (s.team, s.env);
            let end = s.terminal || s.truncated;
            self.pending[team][env].push(to_wire(s, &self.rollout, team));
            if end || self.pending[team][env].len() >= self.cfg.settings.chunk_steps {
                self.flush(team, env)?;
            }
        }
        self.summary.env_steps += self.rollout.n_envs() as u64;
        for f in finished {
            self.finish(f)?;
        }
        Ok(())
    }

    fn flush(&mut self, team: usize, env: usize) -> Result<()> {
        let steps = std::mem::take(&mut self.pending[team][env]);
        if steps.is_empty() {
            return Ok(());
        }
        let spec = &self.rollout.world.teams()[team];
        let batch = ExperienceBatch {
            schema: atoc_proto::SCHEMA,
            actor: self.cfg.id.clone(),
            seq: self.seq[team],
            env: env as u32,
            episode: self.episode[env],
            policy_version: self.rollout.policies[team].version,
            n_agents: spec.n_agents as u32,
            obs_dim: spec.obs_dim as u32,
            act_dim: spec.act_dim as u32,
            steps,
        };
        if team == 0 {
            self.inflight.push_back((batch.seq, batch.steps.len() as u64));
            if self.inflight.len() > MAX_INFLIGHT {
                self.inflight.pop_front();
            }
        }
        self.seq[team] += 1;
        self.summary.batches += 1;
        self.rt.block_on(atoc_proto::put_message(&self.links.exp[team], &batch))?;
        Ok(())
    }

    fn flush_all(&mut self) -> Result<()> {
        for team in 0..self.pending.len() {
            for env in 0..self.pending[team].len() {
                self.flush(team, env)?;
            }
        }
        Ok(())
    }

    fn finish(&mut self, f: FinishedEpisode) -> Result<()> {
        let d = |t: usize| self.rollout.policies[t].cfg.thought_dim;
        for (team, dq) in f.delta_q.iter().enumerate() {
            if dq.delta_q.is_empty() {
                continue;
            }
            let k = dq.delta_q.len() as u32;
            let msg = DeltaQBatch {
                schema: atoc_proto::SCHEMA,
                actor: self.cfg.id.clone(),
                episode: self.episode[f.env],
                policy_version: self.rollout.policies[team].version,
                thought_dim: d(team) as u32,
                thoughts: F32Array::matrix(k, d(team) as u32, dq.thoughts.clone())?,
                delta_q: F32Array::vector(dq.delta_q.clone()),
            };
            self.rt.block_on(atoc_proto::put_message(&self.links.dq[team], &msg))?;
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
        self.recent_returns.push_back(f.summary.returns[0]);
        if self.recent_returns.len() > 10 {
            self.recent_returns.pop_front();
        }
        self.last_metrics = metrics;
        self.episode[f.env] += 1;
        self.summary.episodes += 1;
        Ok(())
    }

    fn publish_status(&mut self) -> Result<()> {
        let n = self.recent_returns.len().max(1) as f64;
        let st = ActorStatus {
            schema: atoc_proto::SCHEMA,
            actor: self.cfg.id.clone(),
            steps: self.summary.env_steps,
            episodes: self.summary.episodes,
            recent_return: self.recent_returns.iter().sum::<f64>() / n,
            metrics: self.last_metrics.clone(),
            version_in_use: self.rollout.policies[0].version,
            waiting: self.waiting,
            finished: std::mem::take(&mut self.finished),
        };
        self.rt.block_on(atoc_proto::put_message(&self.links.status, &st))?;
        self.last_status = Instant::now();
        Ok(())
    }
}

fn to_wire(s: TeamEnvStep, rollout: &Rollout, team: usize) -> Step {
    let spec = &rollout.world.teams()[team];
    let (n, od, ad) = (spec.n_agents as u32, spec.obs_dim as u32, spec.act_dim as u32);
    let arr = |rows: u32, cols: u32, v: Vec<f32>| F32Array { shape: vec![rows, cols], data: v };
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
            .map(|g| atoc_proto::Group { initiator: g.initiator as u32, members: g.members.iter().map(|&m| m as u32).collect() })
            .collect(),
        neighbours: s.neighbours,
    }
}

impl Drop for Actor {
    fn drop(&mut self) {
        let session = &self.links.session;
        let _ = self.rt.block_on(async { session.close().await });
    }
}
