//! The learner process: takes experience and ΔQ from Zenoh, keeps the replay, runs updates under
//! the samples-per-insert limiter, publishes weights and status, writes metrics and checkpoints.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rand::SeedableRng;
use rand::rngs::StdRng;
use tokio::runtime::Runtime;

use atoc_model::{Method, ModelConfig};
use atoc_proto::zenoh::Session;
use atoc_proto::zenoh::pubsub::Publisher;
use atoc_proto::zenoh::query::Queryable;
use atoc_proto::{
    ActorCounts, ActorStatus, DeltaQBatch, ExperienceBatch, LatestBytes, LearnerStatus, MessageQueue, Received,
    SessionOptions, Weights, keys,
};

use crate::batch::split;
use crate::checkpoint::{self, CheckpointState};
use crate::ingest::{self, Reject};
use crate::limiter::Limiter;
use crate::metrics::{DeltaQLine, EpisodeLine, IntervalLine, MetricsLog};
use crate::replay::Replay;
use crate::settings::LearnerSettings;
use crate::trainer::{TeamTrainer, UpdateStats};

/// One team as the learner sees it.
#[derive(Debug, Clone)]
pub struct TeamSpec {
    pub name: String,
    pub n_agents: usize,
    pub model: ModelConfig,
}

/// Everything one learner process needs.
#[derive(Debug, Clone)]
pub struct LearnerConfig {
    pub run: String,
    pub run_dir: PathBuf,
    pub method: Method,
    pub teams: Vec<TeamSpec>,
    pub settings: LearnerSettings,
    pub session: SessionOptions,
    pub seed: u64,
    pub resume: bool,
    /// The resolved run config, stored in checkpoints.
    pub config_json: serde_json::Value,
}

/// Why the learner stopped, and where it left its last checkpoint.
#[derive(Debug, Clone)]
pub struct LearnerSummary {
    pub updates: u64,
    pub env_steps: u64,
    pub episodes: u64,
    pub checkpoint: PathBuf,
    pub reason: String,
}

/// Queue sizes: bounded so a slow learner pushes back on actors instead of growing without limit.
const EXP_QUEUE: usize = 256;
const SMALL_QUEUE: usize = 64;
/// Experience batches taken per loop turn, so updates keep flowing under a flood of data.
const INGEST_PER_TURN: usize = 64;
const STATUS_EVERY: Duration = Duration::from_millis(50);

struct Links {
    session: Session,
    exp: MessageQueue<ExperienceBatch>,
    dq: MessageQueue<DeltaQBatch>,
    actor_status: MessageQueue<ActorStatus>,
    weights_pub: Vec<Publisher<'static>>,
    weights_latest: Vec<LatestBytes>,
    status_pub: Publisher<'static>,
    status_latest: LatestBytes,
    _queryables: Vec<Queryable<()>>,
}

impl Links {
    async fn open(cfg: &LearnerConfig) -> Result<Self> {
        let session = atoc_proto::open_session(&cfg.session).await.with_context(|| cfg.session.open_hint("learner"))?;
        let run = &cfg.run;
        let exp = MessageQueue::subscribe(&session, &keys::experience_all(run), EXP_QUEUE).await?;
        let dq = MessageQueue::subscribe(&session, &keys::dq_all(run), SMALL_QUEUE).await?;
        let actor_status = MessageQueue::subscribe(&session, &keys::actor_status_all(run), SMALL_QUEUE).await?;
        let mut weights_pub = Vec::new();
        let mut weights_latest = Vec::new();
        let mut queryables = Vec::new();
        for t in &cfg.teams {
            let key = keys::weights(run, &t.name);
            weights_pub.push(atoc_proto::reliable_publisher(&session, &key).await?);
            let latest = LatestBytes::default();
            queryables.push(atoc_proto::serve_latest(&session, &key, latest.clone()).await?);
            weights_latest.push(latest);
        }
        let status_key = keys::learner_status(run);
        let status_pub = atoc_proto::status_publisher(&session, &status_key).await?;
        let status_latest = LatestBytes::default();
        queryables.push(atoc_proto::serve_latest(&session, &status_key, status_latest.clone()).await?);
        Ok(Self {
            session,
            exp,
            dq,
            actor_status,
            weights_pub,
            weights_latest,
            status_pub,
            status_latest,
            _queryables: queryables,
        })
    }
}

/// Counters that survive a resume.
#[derive(Debug, Default, Clone)]
struct Counters {
    updates: u64,
    version: u64,
    env_steps: u64,
    episodes: u64,
}

/// Rolling statistics of the current metrics interval.
#[derive(Debug, Default)]
struct Interval {
    start: Option<Instant>,
    updates: u64,
    env_steps: u64,
    agent_steps: u64,
    update_time: Duration,
    idle_time: Duration,
    critic: f64,
    actor: f64,
    q: f64,
    attention: f64,
    attention_n: u64,
    lag_sum: f64,
    lag_n: u64,
}

struct Learner {
    cfg: LearnerConfig,
    rt: Runtime,
    links: Links,
    trainers: Vec<TeamTrainer>,
    replays: Vec<Replay>,
    limiter: Limiter,
    c: Counters,
    per_actor: BTreeMap<String, ActorCounts>,
    seq_gaps: u64,
    attention_updates: u64,
    rejected: BTreeMap<String, u64>,
    metrics: MetricsLog,
    interval: Interval,
    rng: StdRng,
    started: Instant,
    last_publish: Instant,
    updates_at_publish: u64,
    last_status: Instant,
    last_checkpoint: Instant,
    episodes_seen: BTreeMap<String, u64>,
}

/// Runs the learner until `stop` is set or its budget is spent; always leaves a checkpoint.
pub fn run(cfg: LearnerConfig, stop: Arc<AtomicBool>) -> Result<LearnerSummary> {
    cfg.settings.validate()?;
    for t in &cfg.teams {
        t.model.validate().with_context(|| format!("team {}", t.name))?;
    }
    if !crate::allocator::keep_freed_memory() {
        tracing::debug!("malloc thresholds not set (not glibc); updates pay for page faults");
    }
    let mut l = Learner::new(cfg)?;
    let reason = l.run_loop(&stop)?;
    let checkpoint = l.checkpoint()?;
    l.publish_status()?;
    tracing::info!(updates = l.c.updates, checkpoint = %checkpoint.display(), "learner stopped: {reason}");
    Ok(LearnerSummary { updates: l.c.updates, env_steps: l.c.env_steps, episodes: l.c.episodes, checkpoint, reason })
}

impl Learner {
    fn new(cfg: LearnerConfig) -> Result<Self> {
        std::fs::create_dir_all(&cfg.run_dir).with_context(|| format!("creating run dir {}", cfg.run_dir.display()))?;
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
        let dev = atoc_model::cpu_device();
        let mut trainers: Vec<TeamTrainer> = cfg
            .teams
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let seed = atoc_model::team_seed(cfg.seed, i);
                TeamTrainer::new(&t.name, cfg.method, t.model.clone(), cfg.settings.hyper.clone(), seed, &dev)
            })
            .collect();
        let mut c = Counters::default();
        let mut limiter = Limiter::new(cfg.settings.updates_per_step, cfg.settings.slack_steps);
        let ckpt_root = cfg.run_dir.join("checkpoints");
        if cfg.resume {
            let dir = checkpoint::latest(&ckpt_root)
                .with_context(|| format!("--resume: no checkpoint under {}", ckpt_root.display()))?;
            let s = checkpoint::load(&dir, &mut trainers)?;
            c = Counters { updates: s.updates, version: s.version, env_steps: s.env_steps, episodes: s.episodes };
            limiter.restore(s.warmup_end);
            tracing::info!(checkpoint = %dir.display(), updates = c.updates, "resumed");
        }
        let replays = cfg.teams.iter().map(|t| Replay::new(t.n_agents, cfg.settings.replay_capacity)).collect();
        let links = rt.block_on(Links::open(&cfg))?;
        let metrics = MetricsLog::open(&cfg.run_dir.join("metrics.jsonl"))?;
        let now = Instant::now();
        Ok(Self {
            rng: StdRng::seed_from_u64(cfg.seed),
            cfg,
            rt,
            links,
            trainers,
            replays,
            limiter,
            c,
            per_actor: BTreeMap::new(),
            seq_gaps: 0,
            attention_updates: 0,
            rejected: BTreeMap::new(),
            metrics,
            interval: Interval::default(),
            started: now,
            last_publish: now,
            updates_at_publish: 0,
            last_status: now,
            last_checkpoint: now,
            episodes_seen: BTreeMap::new(),
        })
    }

    fn run_loop(&mut self, stop: &AtomicBool) -> Result<String> {
        self.publish_weights()?;
        self.interval.start = Some(Instant::now());
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok("stopped by signal".into());
            }
            if let Some(reason) = self.budget_spent() {
                return Ok(reason);
            }
            let idle = self.ingest()?;
            let updated = self.maybe_update();
            self.periodic()?;
            if idle && !updated {
                let t = Instant::now();
                std::thread::sleep(Duration::from_millis(1));
                self.interval.idle_time += t.elapsed();
            }
        }
    }

    fn budget_spent(&self) -> Option<String> {
        let s = &self.cfg.settings;
        if s.max_updates > 0 && self.c.updates >= s.max_updates {
            return Some(format!("reached max_updates = {}", s.max_updates));
        }
        if s.max_episodes > 0 && self.c.episodes >= s.max_episodes {
            return Some(format!("reached max_episodes = {}", s.max_episodes));
        }
        if s.max_minutes > 0.0 && self.started.elapsed().as_secs_f64() >= s.max_minutes * 60.0 {
            return Some(format!("reached max_minutes = {}", s.max_minutes));
        }
        None
    }

    /// Takes what arrived; returns whether nothing did.
    fn ingest(&mut self) -> Result<bool> {
        let exp = self.links.exp.drain(INGEST_PER_TURN);
        let dq = self.links.dq.drain(SMALL_QUEUE);
        let status = self.links.actor_status.drain(SMALL_QUEUE);
        let idle = exp.is_empty() && dq.is_empty() && status.is_empty();
        for m in exp {
            if let Err(r) = self.ingest_experience(m) {
                self.reject(r);
            }
        }
        for m in dq {
            if let Err(r) = self.ingest_delta_q(m) {
                self.reject(r);
            }
        }
        for m in status {
            self.log_episodes(m)?;
        }
        Ok(idle)
    }

    fn reject(&mut self, r: Reject) {
        tracing::warn!("rejected message: {r}");
        *self.rejected.entry(r.reason().to_string()).or_default() += 1;
    }

    fn team_index(&self, team: &str) -> Option<usize> {
        self.cfg.teams.iter().position(|t| t.name == team)
    }

    fn ingest_experience(&mut self, m: Received<ExperienceBatch>) -> Result<(), Reject> {
        let (team, actor) = ingest::stream_of(&m.key, &self.cfg.run, &m.msg.actor)?;
        let ti = self.team_index(&team).ok_or_else(|| Reject::UnknownTeam(team.clone()))?;
        let spec = &self.cfg.teams[ti];
        let steps = ingest::joint_steps(&m.msg, spec.n_agents, spec.model.obs_dim, spec.model.act_dim, spec.model.critic_slots())?;
        let n_steps = steps.len() as u64;
        let episodes_ended = m.msg.steps.iter().filter(|s| s.terminal || s.truncated).count() as u64;
        for s in steps {
            self.replays[ti].push(s);
        }
        self.interval.agent_steps += n_steps * spec.n_agents as u64;
        self.interval.lag_sum += self.c.version.saturating_sub(m.msg.policy_version) as f64;
        self.interval.lag_n += 1;
        let counts = self.per_actor.entry(actor).or_default();
        if counts.batches > 0 && m.msg.seq != counts.last_seq + 1 && ti == 0 {
            self.seq_gaps += 1;
        }
        counts.batches += 1;
        if ti == 0 {
            // Env steps and seq are followed on the first team's stream (each stream has its own seq).
            counts.last_seq = m.msg.seq;
            counts.steps += n_steps;
            self.c.env_steps += n_steps;
            self.interval.env_steps += n_steps;
            self.c.episodes += episodes_ended;
            if self.limiter.warming_up()
                && self.c.episodes >= self.cfg.settings.warmup_episodes
                && self.replays.iter().all(|r| !r.is_empty())
            {
                self.limiter.end_warmup(self.c.env_steps);
                tracing::info!(env_steps = self.c.env_steps, episodes = self.c.episodes, "warm-up done, training starts");
            }
        }
        Ok(())
    }

    fn ingest_delta_q(&mut self, m: Received<DeltaQBatch>) -> Result<(), Reject> {
        let (team, actor) = ingest::stream_of(&m.key, &self.cfg.run, &m.msg.actor)?;
        let ti = self.team_index(&team).ok_or_else(|| Reject::UnknownTeam(team.clone()))?;
        let want = self.cfg.teams[ti].model.thought_dim;
        if m.msg.thought_dim as usize != want {
            return Err(Reject::Shape(format!("ΔQ thought_dim {} but team {team} thinks in {want}", m.msg.thought_dim)));
        }
        if self.limiter.warming_up() {
            return Ok(()); // ΔQ from an untrained critic carries no signal yet
        }
        if let Some(st) = self.trainers[ti].train_attention(&m.msg.thoughts.data, &m.msg.delta_q.data) {
            self.attention_updates += 1;
            self.interval.attention += st.loss;
            self.interval.attention_n += 1;
            let line = DeltaQLine {
                kind: "delta_q",
                time_s: self.started.elapsed().as_secs_f64(),
                updates: self.c.updates,
                actor: &actor,
                team: &team,
                episode: m.msg.episode,
                samples: st.samples,
                dq_mean: st.dq_mean,
                dq_std: st.dq_std,
                dq_positive: st.dq_positive,
                auc_before: st.auc_before,
                attention_loss: st.loss,
            };
            if let Err(e) = self.metrics.write(&line) {
                tracing::warn!("metrics.jsonl: {e}");
            }
        }
        Ok(())
    }

    fn log_episodes(&mut self, m: Received<ActorStatus>) -> Result<()> {
        let time_s = self.started.elapsed().as_secs_f64();
        for ep in &m.msg.finished {
            let total = self.episodes_seen.entry(ep.team.clone()).or_default();
            *total += 1;
            self.metrics.write(&EpisodeLine {
                kind: "episode",
                time_s,
                actor: &m.msg.actor,
                team: &ep.team,
                episode: ep.episode,
                policy_version: ep.policy_version,
                episodes_total: *total,
                updates: self.c.updates,
                ret: ep.ret,
                comm_rate: ep.comm_rate,
                metrics: &ep.metrics,
            })?;
        }
        Ok(())
    }

    fn maybe_update(&mut self) -> bool {
        if !self.limiter.may_update(self.c.env_steps, self.c.updates) {
            return false;
        }
        let t0 = Instant::now();
        for ti in 0..self.trainers.len() {
            let stats = self.update_team(ti);
            self.interval.critic += stats.critic_loss;
            self.interval.actor += stats.actor_loss;
            self.interval.q += stats.q_mean;
        }
        self.c.updates += 1;
        self.interval.updates += 1;
        self.interval.update_time += t0.elapsed();
        true
    }

    fn update_team(&mut self, ti: usize) -> UpdateStats {
        let spec = &self.cfg.teams[ti];
        let sample = self.replays[ti].sample(&mut self.rng, self.cfg.settings.batch_rows);
        let batch = split(&sample, self.cfg.method, spec.n_agents, spec.model.obs_dim, spec.model.act_dim, spec.model.critic_slots());
        self.trainers[ti].update(&batch)
    }

    fn periodic(&mut self) -> Result<()> {
        let s = self.cfg.settings.clone();
        let due_updates = self.c.updates >= self.updates_at_publish + s.publish_every_updates;
        let due_time = self.last_publish.elapsed().as_secs_f64() >= s.publish_every_s && self.c.updates > self.updates_at_publish;
        if due_updates || due_time {
            self.publish_weights()?;
        }
        if self.last_status.elapsed() >= STATUS_EVERY {
            self.publish_status()?;
        }
        if self.interval.start.is_some_and(|t| t.elapsed().as_secs_f64() >= s.metrics_every_s) {
            self.write_interval()?;
        }
        if self.last_checkpoint.elapsed().as_secs_f64() >= s.checkpoint_every_s {
            self.checkpoint()?;
        }
        Ok(())
    }

    fn publish_weights(&mut self) -> Result<()> {
        self.c.version += 1;
        for (ti, t) in self.trainers.iter().enumerate() {
            let tensors = t.export().into_iter().map(to_wire).collect();
            let w = Weights::new(self.c.version, self.cfg.method.as_str(), &t.team, tensors);
            self.rt.block_on(atoc_proto::put_and_store(&self.links.weights_pub[ti], &self.links.weights_latest[ti], &w))?;
        }
        self.last_publish = Instant::now();
        self.updates_at_publish = self.c.updates;
        Ok(())
    }

    fn status(&self) -> LearnerStatus {
        let elapsed = self.interval.start.map_or(1.0, |t| t.elapsed().as_secs_f64().max(1e-3));
        let mut rejected = self.links.exp.rejected();
        for (k, v) in self.links.dq.rejected().into_iter().chain(self.links.actor_status.rejected()) {
            *rejected.entry(k).or_default() += v;
        }
        for (k, v) in &self.rejected {
            *rejected.entry(k.clone()).or_default() += v;
        }
        let (fill, cap) = self.replays[0].fill();
        LearnerStatus {
            schema: atoc_proto::SCHEMA,
            version: self.c.version,
            updates: self.c.updates,
            buffer_fill: fill,
            buffer_capacity: cap,
            per_actor: self.per_actor.clone(),
            updates_per_s: self.interval.updates as f64 / elapsed,
            steps_per_s: self.interval.env_steps as f64 / elapsed,
            rejected,
            allowed_steps: self.limiter.allowed_steps(self.c.updates),
            env_steps: self.c.env_steps,
            episodes: self.c.episodes,
            warming_up: self.limiter.warming_up(),
            seq_gaps: self.seq_gaps,
            attention_updates: self.attention_updates,
        }
    }

    fn publish_status(&mut self) -> Result<()> {
        let st = self.status();
        atoc_proto::store_latest(&self.links.status_latest, &st)?;
        self.rt.block_on(atoc_proto::put_message(&self.links.status_pub, &st))?;
        self.last_status = Instant::now();
        Ok(())
    }

    fn write_interval(&mut self) -> Result<()> {
        let iv = std::mem::take(&mut self.interval);
        let secs = iv.start.map_or(1.0, |t| t.elapsed().as_secs_f64().max(1e-3));
        let n = (iv.updates * self.trainers.len() as u64).max(1) as f64;
        let rejected: u64 = self.status().rejected.values().sum();
        self.metrics.write(&IntervalLine {
            kind: "interval",
            time_s: self.started.elapsed().as_secs_f64(),
            updates: self.c.updates,
            version: self.c.version,
            env_steps: self.c.env_steps,
            episodes: self.c.episodes,
            updates_per_s: iv.updates as f64 / secs,
            agent_steps_per_s: iv.agent_steps as f64 / secs,
            buffer_fill: self.replays[0].fill().0,
            critic_loss: (iv.updates > 0).then(|| iv.critic / n),
            actor_loss: (iv.updates > 0).then(|| iv.actor / n),
            attention_loss: (iv.attention_n > 0).then(|| iv.attention / iv.attention_n as f64),
            q_mean: (iv.updates > 0).then(|| iv.q / n),
            policy_lag: iv.lag_sum / iv.lag_n.max(1) as f64,
            rejected,
            overhead_share: overhead_share(secs, iv.update_time, iv.idle_time),
        })?;
        self.interval.start = Some(Instant::now());
        Ok(())
    }

    fn checkpoint(&mut self) -> Result<PathBuf> {
        let state = CheckpointState {
            updates: self.c.updates,
            version: self.c.version,
            env_steps: self.c.env_steps,
            episodes: self.c.episodes,
            warmup_end: self.limiter.warmup_end(),
            method: self.cfg.method.as_str().into(),
            teams: self.cfg.teams.iter().map(|t| t.name.clone()).collect(),
            config: self.cfg.config_json.clone(),
        };
        let path = checkpoint::write(&self.cfg.run_dir.join("checkpoints"), &state, &self.trainers)?;
        self.last_checkpoint = Instant::now();
        Ok(path)
    }
}

/// Share of the busy (non-idle) loop time spent outside updates: decode, replay, publishing.
fn overhead_share(secs: f64, update: Duration, idle: Duration) -> f64 {
    let busy = secs - idle.as_secs_f64();
    if busy <= 0.0 { 0.0 } else { ((busy - update.as_secs_f64()) / busy).clamp(0.0, 1.0) }
}

fn to_wire(t: atoc_model::NamedTensor) -> atoc_proto::NamedTensor {
    atoc_proto::NamedTensor { name: t.name, shape: t.shape.iter().map(|&d| d as u32).collect(), data: t.data }
}

impl Drop for Learner {
    fn drop(&mut self) {
        let session = &self.links.session;
        let _ = self.rt.block_on(async { session.close().await });
    }
}
