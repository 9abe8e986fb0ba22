//! The learner without its transport: replay, the samples-per-insert limiter, the team trainers,
//! the counters and the attention queue. It takes and gives domain values only: the service
//! (service.rs) turns what arrives into [`Experience`] and [`DeltaQSamples`] through its adapter
//! (wire.rs), calls `step()` whenever it may work, and publishes what [`LearnerCore::publish`]
//! and [`LearnerCore::health`] give, converted back; so every decision of the learner can be
//! tested without Zenoh or processes, and none of it knows a message format.

use std::collections::{BTreeMap, VecDeque};

use rand::SeedableRng;
use rand::rngs::StdRng;

use atoc_model::{Method, ModelConfig, NamedTensor};

use crate::batch::split;
use crate::checkpoint::CheckpointState;
use crate::limiter::Limiter;
use crate::replay::Replay;
use crate::senders::{MAX_SENDERS, SenderBook};
use crate::settings::LearnerSettings;
use crate::trainer::{TeamTrainer, UpdateStats};

mod values;

pub use values::{
    AttentionDone, BACKLOG, Counters, DeltaQSamples, Experience, Health, IntervalSums, Published,
    Refusal, Work,
};

/// One team as the learner sees it.
#[derive(Debug, Clone)]
pub struct TeamSpec {
    pub name: String,
    pub n_agents: usize,
    pub model: ModelConfig,
    /// Members a communication group has at most: an initiator and its `m` collaborators.
    pub max_group: usize,
}

/// ΔQ batches waiting for an attention step at most; older ones are dropped (and counted) first,
/// so a flood of ΔQ cannot grow memory or starve the DDPG updates.
pub const MAX_PENDING_DELTA_Q: usize = 64;

#[derive(Debug, Clone)]
struct PendingDeltaQ {
    team: usize,
    actor: String,
    episode: u64,
    thoughts: Vec<f32>,
    delta_q: Vec<f32>,
}

pub struct LearnerCore {
    method: Method,
    /// The team whose stream paces the run (the wire's `PACE_TEAM`): env steps, episodes and
    /// sequence numbers are counted on its batches.
    pace: usize,
    teams: Vec<TeamSpec>,
    settings: LearnerSettings,
    trainers: Vec<TeamTrainer>,
    /// The trainers as they were when their weights were last found finite: what a non-finite
    /// update or attention step is rolled back to.
    last_good: Vec<TeamTrainer>,
    replays: Vec<Replay>,
    limiter: Limiter,
    counters: Counters,
    senders: SenderBook,
    refused: BTreeMap<&'static str, u64>,
    rollbacks: BTreeMap<&'static str, u64>,
    attention_queue: VecDeque<PendingDeltaQ>,
    attention_updates: u64,
    interval: IntervalSums,
    rng: StdRng,
    /// Episodes counted when this core started (a resumed run's count): warm-up, which refills
    /// the replay, lasts `warmup_episodes` from here.
    episodes_at_start: u64,
}

impl LearnerCore {
    /// Fresh networks for each team, seeded per team from `seed` as the actors seed theirs;
    /// team `pace` paces the run.
    pub fn new(
        method: Method,
        pace: usize,
        teams: Vec<TeamSpec>,
        settings: LearnerSettings,
        seed: u64,
    ) -> Self {
        let dev = atoc_model::cpu_device();
        let trainers: Vec<TeamTrainer> = teams
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let team_seed = atoc_model::team_seed(seed, i);
                TeamTrainer::new(
                    &t.name,
                    method,
                    t.model.clone(),
                    settings.hyper.clone(),
                    team_seed,
                    &dev,
                )
            })
            .collect();
        let replays = teams
            .iter()
            .map(|t| Replay::new(t.n_agents, settings.replay_capacity))
            .collect();
        assert!(
            pace < teams.len(),
            "pace team {pace} of {} teams",
            teams.len()
        );
        Self {
            method,
            pace,
            limiter: Limiter::new(settings.updates_per_step, settings.slack_steps),
            last_good: trainers.clone(),
            trainers,
            replays,
            teams,
            settings,
            counters: Counters::default(),
            senders: SenderBook::new(MAX_SENDERS),
            refused: BTreeMap::new(),
            rollbacks: BTreeMap::new(),
            attention_queue: VecDeque::new(),
            attention_updates: 0,
            interval: IntervalSums::default(),
            rng: StdRng::seed_from_u64(seed),
            episodes_at_start: 0,
        }
    }

    /// Counters as a checkpoint left them (load the networks with `trainers_mut` first: they
    /// become the last good copy). The replay is not checkpointed, so warm-up starts over: no
    /// update until `warmup_episodes` more episodes have refilled it, and the steps of the
    /// refill are not owed updates (the ratio resumes where it was).
    pub fn restore(&mut self, s: &CheckpointState) {
        self.last_good = self.trainers.clone();
        self.counters = Counters {
            updates: s.updates,
            version: s.version,
            env_steps: s.env_steps,
            episodes: s.episodes,
        };
        self.limiter.restart_warmup();
        self.episodes_at_start = s.episodes;
    }

    /// The checkpoint's counters and limiter state; `config` is the run's resolved config.
    pub fn checkpoint_state(&self, config: serde_json::Value) -> CheckpointState {
        let c = self.counters;
        CheckpointState {
            updates: c.updates,
            version: c.version,
            env_steps: c.env_steps,
            episodes: c.episodes,
            warmup_end: self.limiter.warmup_end(),
            method: self.method.as_str().into(),
            teams: self.teams.iter().map(|t| t.name.clone()).collect(),
            config,
        }
    }

    /// The trainers, rolled back to the last good copy first if any weight is not finite:
    /// what a checkpoint stores (a non-finite network is never written).
    pub fn finite_trainers(&mut self) -> &[TeamTrainer] {
        self.ensure_finite();
        &self.trainers
    }

    /// Checks every weight; keeps the trainers as the new good copy if all are finite, else rolls
    /// back to the last good copy (counted as `non_finite_weights`). Returns the exports.
    fn ensure_finite(&mut self) -> Vec<Vec<NamedTensor>> {
        let exports: Vec<_> = self.trainers.iter().map(|t| t.export()).collect();
        if exports
            .iter()
            .flatten()
            .all(|t| t.data.iter().all(|v| v.is_finite()))
        {
            self.last_good = self.trainers.clone();
            return exports;
        }
        self.roll_back("non_finite_weights");
        self.trainers.iter().map(|t| t.export()).collect()
    }

    fn roll_back(&mut self, cause: &'static str) {
        tracing::warn!("{cause}: rolling the networks back to their last finite copy");
        *self.rollbacks.entry(cause).or_default() += 1;
        self.trainers = self.last_good.clone();
    }

    pub fn trainers_mut(&mut self) -> &mut [TeamTrainer] {
        &mut self.trainers
    }

    pub fn counters(&self) -> Counters {
        self.counters
    }

    pub fn warming_up(&self) -> bool {
        self.limiter.warming_up()
    }

    /// The teams, in the world's order (what batches are checked against).
    pub fn teams(&self) -> &[TeamSpec] {
        &self.teams
    }

    /// Times `reason` was refused so far (a [`Refusal::reason`] or [`BACKLOG`]).
    pub fn refused(&self, reason: &str) -> u64 {
        self.refused.get(reason).copied().unwrap_or(0)
    }

    fn count(&mut self, reason: &'static str) {
        *self.refused.entry(reason).or_default() += 1;
    }

    /// Takes a batch into its team's replay, unless the limiter refuses it (counted).
    pub fn ingest_experience(&mut self, e: Experience) -> Result<(), Refusal> {
        let n_steps = e.steps.len() as u64;
        let paced = e.team == self.pace;
        if paced
            && !self.limiter.takes(
                self.counters.env_steps,
                n_steps,
                self.counters.updates,
                self.settings.overshoot_steps,
            )
        {
            self.count(Refusal::OverLimit.reason());
            return Err(Refusal::OverLimit);
        }
        self.interval.agent_steps += n_steps * self.teams[e.team].n_agents as u64;
        for s in e.steps {
            self.replays[e.team].push(s);
        }
        self.interval.lag_sum += self.counters.version.saturating_sub(e.policy_version) as f64;
        self.interval.lag_n += 1;
        self.senders.record(&e.actor, e.seq, n_steps, paced);
        if paced {
            self.counters.env_steps += n_steps;
            self.interval.env_steps += n_steps;
            self.counters.episodes += e.episodes_ended;
            self.maybe_end_warmup();
        }
        Ok(())
    }

    /// Warm-up (Algorithm 1's random exploration before training) ends once enough episodes
    /// arrived and every team's replay holds something to sample.
    fn maybe_end_warmup(&mut self) {
        if self.limiter.warming_up()
            && self.counters.episodes - self.episodes_at_start >= self.settings.warmup_episodes
            && self.replays.iter().all(|r| !r.is_empty())
        {
            self.limiter
                .end_warmup(self.counters.env_steps, self.counters.updates);
            tracing::info!(
                env_steps = self.counters.env_steps,
                episodes = self.counters.episodes,
                "warm-up done, training starts"
            );
        }
    }

    /// Queues an actor-episode's ΔQ for an attention step (ignored in warm-up, when the critic
    /// that made it is untrained); past [`MAX_PENDING_DELTA_Q`] the oldest is dropped (counted).
    pub fn ingest_delta_q(&mut self, d: DeltaQSamples) {
        if self.limiter.warming_up() {
            return;
        }
        if self.attention_queue.len() >= MAX_PENDING_DELTA_Q {
            self.attention_queue.pop_front();
            self.count(BACKLOG);
        }
        self.attention_queue.push_back(PendingDeltaQ {
            team: d.team,
            actor: d.actor,
            episode: d.episode,
            thoughts: d.thoughts,
            delta_q: d.delta_q,
        });
    }

    /// Does the next piece of work, if any: an attention step on a waiting actor-episode's ΔQ
    /// first (it is cheap, and stale ΔQ teaches less), otherwise a DDPG update of every team if
    /// the limiter allows one.
    pub fn step(&mut self) -> Option<Work> {
        if let Some(done) = self.attention_step() {
            return Some(Work::Attention(done));
        }
        if !self
            .limiter
            .may_update(self.counters.env_steps, self.counters.updates)
        {
            return None;
        }
        let stats: Vec<UpdateStats> = (0..self.trainers.len())
            .map(|ti| self.update_team(ti))
            .collect();
        // Counted as done either way, so the update ratio advances and no actor waits on it.
        self.counters.updates += 1;
        if stats.iter().any(|s| {
            !(s.critic_loss.is_finite() && s.actor_loss.is_finite() && s.q_mean.is_finite())
        }) {
            self.roll_back("non_finite_update");
            return Some(Work::Update);
        }
        for s in stats {
            self.interval.critic += s.critic_loss;
            self.interval.actor += s.actor_loss;
            self.interval.q += s.q_mean;
            self.interval.team_updates += 1;
        }
        self.interval.updates += 1;
        Some(Work::Update)
    }

    fn attention_step(&mut self) -> Option<AttentionDone> {
        while let Some(p) = self.attention_queue.pop_front() {
            let Some(stats) = self.trainers[p.team].train_attention(&p.thoughts, &p.delta_q) else {
                continue; // empty or mis-sized: nothing to learn from
            };
            if !stats.loss.is_finite() {
                self.roll_back("non_finite_update");
                continue;
            }
            self.attention_updates += 1;
            self.interval.attention += stats.loss;
            self.interval.attention_n += 1;
            return Some(AttentionDone {
                team: self.teams[p.team].name.clone(),
                actor: p.actor,
                episode: p.episode,
                stats,
            });
        }
        None
    }

    fn update_team(&mut self, ti: usize) -> UpdateStats {
        let spec = &self.teams[ti];
        let sample = self.replays[ti].sample(&mut self.rng, self.settings.batch_rows);
        let m = &spec.model;
        let batch = split(
            &sample,
            self.method,
            spec.n_agents,
            m.obs_dim,
            m.act_dim,
            m.critic_slots(),
        );
        self.trainers[ti].update(&batch)
    }

    /// Every team's online networks under a new version number: what the service publishes.
    /// Never non-finite: a network that went non-finite is rolled back first.
    pub fn publish(&mut self) -> Published {
        let teams = self.ensure_finite();
        self.counters.version += 1;
        Published {
            version: self.counters.version,
            teams,
        }
    }

    /// The method every team trains with.
    pub fn method(&self) -> Method {
        self.method
    }

    pub fn health(&self) -> Health {
        let (buffer_fill, buffer_capacity) = self.replays[self.pace].fill();
        let c = self.counters;
        Health {
            counters: c,
            buffer_fill,
            buffer_capacity,
            senders: self.senders.counts().clone(),
            seq_gaps: self.senders.seq_gaps(),
            allowed_steps: self.limiter.allowed_steps(c.updates),
            warming_up: self.limiter.warming_up(),
            attention_updates: self.attention_updates,
            refused: self.refused.clone(),
            rollbacks: self.rollbacks.clone(),
        }
    }

    /// The current interval's sums so far.
    pub fn interval(&self) -> &IntervalSums {
        &self.interval
    }

    /// The interval's sums, starting a new interval.
    pub fn take_interval(&mut self) -> IntervalSums {
        std::mem::take(&mut self.interval)
    }

    /// The pacing team's replay fill (joint steps).
    pub fn buffer_fill(&self) -> u64 {
        self.replays[self.pace].fill().0
    }
}
