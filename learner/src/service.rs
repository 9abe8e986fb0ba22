//! The learner process: moves experience and ΔQ from Zenoh into the core (core.rs), lets it work,
//! and on timers publishes its weights and status, writes metrics lines and checkpoints.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tokio::runtime::Runtime;

use atoc_model::Method;
use atoc_proto::{ActorStatus, LearnerStatus, Received, SessionOptions};

use crate::checkpoint;
pub use crate::core::TeamSpec;
use crate::core::{AttentionDone, LearnerCore, Work};
use crate::links::{Links, SMALL_QUEUE};
use crate::metrics::{DeltaQLine, EpisodeLine, IntervalLine, MetricsLog};
use crate::settings::LearnerSettings;
use crate::wire::{self, Intake, Reject};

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

/// Experience batches taken per loop turn, so updates keep flowing under a flood of data.
const INGEST_PER_TURN: usize = 64;
const STATUS_EVERY: Duration = Duration::from_millis(50);
/// How long a learner that reached its budget still waits for the actors' last episode reports.
const REPORT_WAIT: Duration = Duration::from_millis(2500);

/// What the service measures itself over a metrics interval (the core sums the rest).
#[derive(Debug)]
struct Timing {
    start: Instant,
    update_time: Duration,
    idle_time: Duration,
    /// Actor statuses received, and those that said the actor was held back by the limiter.
    statuses: u64,
    waiting: u64,
}

impl Timing {
    fn new() -> Self {
        Self {
            start: Instant::now(),
            update_time: Duration::ZERO,
            idle_time: Duration::ZERO,
            statuses: 0,
            waiting: 0,
        }
    }

    fn secs(&self) -> f64 {
        self.start.elapsed().as_secs_f64().max(1e-3)
    }
}

/// The learner process: the core plus Zenoh links, timers, metrics and checkpoints.
struct Learner {
    cfg: LearnerConfig,
    rt: Runtime,
    links: Links,
    core: LearnerCore,
    /// The core's adapter to the wire: checks, conversions and their refusal counts.
    intake: Intake,
    metrics: MetricsLog,
    timing: Timing,
    started: Instant,
    last_publish: Instant,
    updates_at_publish: u64,
    last_status: Instant,
    last_checkpoint: Instant,
    episodes_seen: BTreeMap<String, u64>,
    /// Seen between loop turns and also while a weights put is blocked.
    stop: Arc<AtomicBool>,
    /// The last metrics interval's losses, repeated in every status until the next interval.
    losses: BTreeMap<String, f64>,
}

/// Runs the learner until `stop` is set or its budget is spent; always leaves a checkpoint.
pub fn run(cfg: LearnerConfig, stop: Arc<AtomicBool>) -> Result<LearnerSummary> {
    cfg.settings.validate()?;
    for t in &cfg.teams {
        t.model
            .validate()
            .with_context(|| format!("team {}", t.name))?;
    }
    let mut l = Learner::new(cfg, stop.clone())?;
    let reason = l.run_loop(&stop)?;
    let checkpoint = l.checkpoint()?;
    l.publish_status()?;
    let c = l.core.counters();
    tracing::info!(updates = c.updates, checkpoint = %checkpoint.display(), "learner stopped: {reason}");
    Ok(LearnerSummary {
        updates: c.updates,
        env_steps: c.env_steps,
        episodes: c.episodes,
        checkpoint,
        reason,
    })
}

impl Learner {
    fn new(cfg: LearnerConfig, stop: Arc<AtomicBool>) -> Result<Self> {
        std::fs::create_dir_all(&cfg.run_dir)
            .with_context(|| format!("creating run dir {}", cfg.run_dir.display()))?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()?;
        let mut core = LearnerCore::new(
            cfg.method,
            atoc_proto::PACE_TEAM,
            cfg.teams.clone(),
            cfg.settings.clone(),
            cfg.seed,
        );
        let ckpt_root = cfg.run_dir.join("checkpoints");
        if cfg.resume {
            let (dir, s) = checkpoint::resume(
                &ckpt_root,
                core.trainers_mut(),
                cfg.method.as_str(),
                &cfg.config_json,
            )?;
            core.restore(&s);
            tracing::info!(checkpoint = %dir.display(), updates = s.updates, "resumed");
        }
        let names: Vec<String> = cfg.teams.iter().map(|t| t.name.clone()).collect();
        let links = rt.block_on(Links::open(&cfg.session, &cfg.run, &names))?;
        let metrics_path = cfg.run_dir.join("metrics.jsonl");
        let episodes_seen = MetricsLog::episodes_logged(&metrics_path)
            .with_context(|| format!("reading {}", metrics_path.display()))?;
        let metrics = MetricsLog::open(&metrics_path)?;
        let now = Instant::now();
        Ok(Self {
            intake: Intake::new(&cfg.run),
            cfg,
            rt,
            links,
            core,
            metrics,
            timing: Timing::new(),
            started: now,
            last_publish: now,
            updates_at_publish: 0,
            last_status: now,
            last_checkpoint: now,
            episodes_seen,
            stop,
            losses: BTreeMap::new(),
        })
    }

    fn run_loop(&mut self, stop: &AtomicBool) -> Result<String> {
        self.publish_weights()?;
        self.timing = Timing::new();
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok("stopped by signal".into());
            }
            if let Some(reason) = self.budget_spent() {
                self.log_last_reports(stop)?;
                return Ok(reason);
            }
            let idle = self.ingest()?;
            let worked = self.work();
            self.periodic()?;
            if idle && !worked {
                let t = Instant::now();
                std::thread::sleep(Duration::from_millis(1));
                self.timing.idle_time += t.elapsed();
            }
        }
    }

    /// Actors report an episode in their next status (every second), after its last batch: at
    /// the budget, waits up to `REPORT_WAIT` for the reports of the episodes counted, so the
    /// metrics hold the run's last episodes too.
    fn log_last_reports(&mut self, stop: &AtomicBool) -> Result<()> {
        let deadline = Instant::now() + REPORT_WAIT;
        let pace = self.cfg.teams[atoc_proto::PACE_TEAM].name.clone();
        while Instant::now() < deadline && !stop.load(Ordering::Relaxed) {
            let logged = self.episodes_seen.get(&pace).copied().unwrap_or(0);
            if logged >= self.core.counters().episodes {
                break;
            }
            for m in self.links.actor_status.drain(SMALL_QUEUE) {
                self.log_episodes(m)?;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    fn budget_spent(&self) -> Option<String> {
        let s = &self.cfg.settings;
        let c = self.core.counters();
        if s.max_updates > 0 && c.updates >= s.max_updates {
            return Some(format!("reached max_updates = {}", s.max_updates));
        }
        if s.max_episodes > 0 && c.episodes >= s.max_episodes {
            return Some(format!("reached max_episodes = {}", s.max_episodes));
        }
        if s.max_minutes > 0.0 && self.started.elapsed().as_secs_f64() >= s.max_minutes * 60.0 {
            return Some(format!("reached max_minutes = {}", s.max_minutes));
        }
        None
    }

    /// Hands what arrived to the core; returns whether nothing did.
    fn ingest(&mut self) -> Result<bool> {
        let exp = self.links.exp.drain(INGEST_PER_TURN);
        let dq = self.links.dq.drain(SMALL_QUEUE);
        let status = self.links.actor_status.drain(SMALL_QUEUE);
        let idle = exp.is_empty() && dq.is_empty() && status.is_empty();
        for m in exp {
            if let Err(r) = self.intake.experience(&mut self.core, &m.key, &m.msg) {
                let count = self.intake.rejected(&self.core, r.reason());
                log_refusal("experience", &r, count);
            }
        }
        for m in dq {
            if let Err(r) = self.intake.delta_q(&mut self.core, &m.key, m.msg) {
                let count = self.intake.rejected(&self.core, r.reason());
                log_refusal("ΔQ", &r, count);
            }
        }
        for m in status {
            self.log_episodes(m)?;
        }
        Ok(idle)
    }

    /// One piece of the core's work (an update or an attention step); returns whether it did any.
    fn work(&mut self) -> bool {
        let t0 = Instant::now();
        match self.core.step() {
            None => false,
            Some(Work::Update) => {
                self.timing.update_time += t0.elapsed();
                true
            }
            Some(Work::Attention(done)) => {
                self.log_attention(&done);
                true
            }
        }
    }

    fn log_attention(&mut self, d: &AttentionDone) {
        let st = &d.stats;
        let line = DeltaQLine {
            kind: "delta_q",
            time_s: self.started.elapsed().as_secs_f64(),
            updates: self.core.counters().updates,
            actor: &d.actor,
            team: &d.team,
            episode: d.episode,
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

    fn log_episodes(&mut self, m: Received<ActorStatus>) -> Result<()> {
        let time_s = self.started.elapsed().as_secs_f64();
        let updates = self.core.counters().updates;
        self.timing.statuses += 1;
        self.timing.waiting += u64::from(m.msg.waiting);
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
                updates,
                ret: ep.ret,
                comm_rate: ep.comm_rate,
                metrics: &ep.metrics,
            })?;
        }
        Ok(())
    }

    fn periodic(&mut self) -> Result<()> {
        let s = &self.cfg.settings;
        let updates = self.core.counters().updates;
        let due_updates = updates >= self.updates_at_publish + s.publish_every_updates;
        let due_time = self.last_publish.elapsed().as_secs_f64() >= s.publish_every_s
            && updates > self.updates_at_publish;
        let due_metrics = self.timing.start.elapsed().as_secs_f64() >= s.metrics_every_s;
        let due_checkpoint = self.last_checkpoint.elapsed().as_secs_f64() >= s.checkpoint_every_s;
        if due_updates || due_time {
            self.publish_weights()?;
        }
        if self.last_status.elapsed() >= STATUS_EVERY {
            self.publish_status()?;
        }
        if due_metrics {
            self.write_interval()?;
        }
        if due_checkpoint {
            self.checkpoint()?;
        }
        Ok(())
    }

    fn publish_weights(&mut self) -> Result<()> {
        let published = self.core.publish();
        let weights = wire::weights(self.core.method(), self.core.teams(), published);
        for (ti, w) in weights.iter().enumerate() {
            let latest = Some(&self.links.weights_latest[ti]);
            let pubr = &self.links.weights_pub[ti];
            if atoc_proto::put_unless_stopped(pubr, latest, w, &self.stop)?.is_none() {
                // Stopping: the loop sees the flag next and checkpoints.
                return Ok(());
            }
        }
        self.last_publish = Instant::now();
        self.updates_at_publish = self.core.counters().updates;
        Ok(())
    }

    fn status(&self) -> LearnerStatus {
        let mut rejected = self.links.exp.rejected();
        for (k, v) in self
            .links
            .dq
            .rejected()
            .into_iter()
            .chain(self.links.actor_status.rejected())
        {
            *rejected.entry(k).or_default() += v;
        }
        let mut st = self.intake.status(&self.core, rejected);
        let (iv, secs) = (self.core.interval(), self.timing.secs());
        st.updates_per_s = iv.updates as f64 / secs;
        st.steps_per_s = iv.env_steps as f64 / secs;
        st.losses = self.losses.clone();
        st
    }

    fn publish_status(&mut self) -> Result<()> {
        let st = self.status();
        atoc_proto::store_latest(&self.links.status_latest, &st)?;
        self.rt
            .block_on(atoc_proto::put_message(&self.links.status_pub, &st))?;
        self.last_status = Instant::now();
        Ok(())
    }

    fn write_interval(&mut self) -> Result<()> {
        let rejected: u64 = self.status().rejected.values().sum();
        let timing = std::mem::replace(&mut self.timing, Timing::new());
        let iv = self.core.take_interval();
        let secs = timing.secs();
        let n = iv.team_updates.max(1) as f64;
        let c = self.core.counters();
        let line = IntervalLine {
            kind: "interval",
            time_s: self.started.elapsed().as_secs_f64(),
            updates: c.updates,
            version: c.version,
            env_steps: c.env_steps,
            episodes: c.episodes,
            updates_per_s: iv.updates as f64 / secs,
            agent_steps_per_s: iv.agent_steps as f64 / secs,
            buffer_fill: self.core.buffer_fill(),
            critic_loss: (iv.updates > 0).then(|| iv.critic / n),
            actor_loss: (iv.updates > 0).then(|| iv.actor / n),
            attention_loss: (iv.attention_n > 0).then(|| iv.attention / iv.attention_n as f64),
            q_mean: (iv.updates > 0).then(|| iv.q / n),
            policy_lag: iv.lag_sum / iv.lag_n.max(1) as f64,
            rejected,
            overhead_share: overhead_share(secs, timing.update_time, timing.idle_time),
            actors_waiting: (timing.statuses > 0)
                .then(|| timing.waiting as f64 / timing.statuses as f64),
        };
        self.metrics.write(&line)?;
        self.losses = [
            ("critic_loss", line.critic_loss),
            ("actor_loss", line.actor_loss),
            ("q_mean", line.q_mean),
            ("attention_loss", line.attention_loss),
        ]
        .into_iter()
        .filter_map(|(k, v)| Some((k.to_owned(), v.filter(|v| v.is_finite())?)))
        .collect();
        Ok(())
    }

    fn checkpoint(&mut self) -> Result<PathBuf> {
        let state = self.core.checkpoint_state(self.cfg.config_json.clone());
        let path = checkpoint::write(
            &self.cfg.run_dir.join("checkpoints"),
            &state,
            self.core.finite_trainers(),
        )?;
        self.last_checkpoint = Instant::now();
        Ok(path)
    }
}

/// Share of the busy (non-idle) loop time spent outside updates: decode, replay, publishing.
fn overhead_share(secs: f64, update: Duration, idle: Duration) -> f64 {
    let busy = secs - idle.as_secs_f64();
    if busy <= 0.0 {
        0.0
    } else {
        ((busy - update.as_secs_f64()) / busy).clamp(0.0, 1.0)
    }
}

impl Drop for Learner {
    fn drop(&mut self) {
        atoc_proto::close_within(&self.links.session, atoc_proto::STOP_GRACE);
    }
}

/// Logs a refusal when [`atoc_proto::worth_logging`] says so (the transport's rule for what fails
/// to decode): a flood of refused messages is counted in the status but cannot flood the log.
fn log_refusal(what: &str, r: &Reject, count: u64) {
    if atoc_proto::worth_logging(count) {
        tracing::warn!(reason = r.reason(), count, "rejected {what}: {r}");
    }
}
