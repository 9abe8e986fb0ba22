//! The learner without its transport: replay, the samples-per-insert limiter, the team trainers,
//! the counters and the attention queue. The service (service.rs) feeds it decoded messages,
//! calls `step()` whenever it may work, and publishes what `weights()` and `status()` give; so all
//! of the learner's decisions can be tested without Zenoh or processes.

use std::collections::{BTreeMap, VecDeque};

use rand::SeedableRng;
use rand::rngs::StdRng;

use atoc_model::{Method, ModelConfig};
use atoc_proto::{DeltaQBatch, ExperienceBatch, LearnerStatus, Weights};

use crate::batch::split;
use crate::checkpoint::CheckpointState;
use crate::ingest::{self, Reject};
use crate::limiter::Limiter;
use crate::replay::Replay;
use crate::senders::{MAX_SENDERS, SenderBook};
use crate::settings::LearnerSettings;
use crate::trainer::{AttentionStats, TeamTrainer, UpdateStats};

/// One team as the learner sees it.
#[derive(Debug, Clone)]
pub struct TeamSpec {
    pub name: String,
    pub n_agents: usize,
    pub model: ModelConfig,
    /// Members a communication group has at most: an initiator and its `m` collaborators.
    pub max_group: usize,
}

/// The team whose stream paces the run: env steps, episodes and sequence numbers are counted on
/// it. Every team sees every env step, so one team suffices; the first in the world's order is
/// the one every scenario has.
pub const PACE_TEAM: usize = 0;

/// ΔQ batches waiting for an attention step at most; older ones are dropped (and counted) first,
/// so a flood of ΔQ cannot grow memory or starve the DDPG updates.
pub const MAX_PENDING_DELTA_Q: usize = 64;

/// Counters that survive a resume.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Counters {
    pub updates: u64,
    pub version: u64,
    pub env_steps: u64,
    pub episodes: u64,
}

/// Sums over the current metrics interval (what the service turns into an `interval` line).
#[derive(Debug, Default, Clone)]
pub struct IntervalSums {
    pub updates: u64,
    pub env_steps: u64,
    pub agent_steps: u64,
    pub critic: f64,
    pub actor: f64,
    pub q: f64,
    /// Team-updates the three sums above average over.
    pub team_updates: u64,
    pub attention: f64,
    pub attention_n: u64,
    pub lag_sum: f64,
    pub lag_n: u64,
}

/// What one `step()` did.
#[derive(Debug, Clone)]
pub enum Work {
    /// One update of every team: Algorithm 1's critic and actor steps for both phases, then the
    /// targets.
    Update,
    /// One attention step on an actor-episode's ΔQ: Algorithm 1's "update the attention
    /// classifier by minimising log loss", done per actor-episode as each one's queue arrives.
    Attention(AttentionDone),
}

/// An attention step and the batch it learned from.
#[derive(Debug, Clone)]
pub struct AttentionDone {
    pub team: String,
    pub actor: String,
    pub episode: u64,
    pub stats: AttentionStats,
}

#[derive(Debug, Clone)]
struct PendingDeltaQ {
    team: usize,
    actor: String,
    episode: u64,
    thoughts: Vec<f32>,
    delta_q: Vec<f32>,
}

pub struct LearnerCore {
    run: String,
    method: Method,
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
    rejected: BTreeMap<String, u64>,
    attention_queue: VecDeque<PendingDeltaQ>,
    attention_updates: u64,
    interval: IntervalSums,
    rng: StdRng,
    /// Episodes counted when this core started (a resumed run's count): warm-up, which refills
    /// the replay, lasts `warmup_episodes` from here.
    episodes_at_start: u64,
}

impl LearnerCore {
    /// Fresh networks for each team, seeded per team from `seed` as the actors seed theirs.
    pub fn new(
        run: &str,
        method: Method,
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
        Self {
            run: run.to_string(),
            method,
            limiter: Limiter::new(settings.updates_per_step, settings.slack_steps),
            last_good: trainers.clone(),
            trainers,
            replays,
            teams,
            settings,
            counters: Counters::default(),
            senders: SenderBook::new(MAX_SENDERS),
            rejected: BTreeMap::new(),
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
    fn ensure_finite(&mut self) -> Vec<Vec<atoc_model::NamedTensor>> {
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

    fn roll_back(&mut self, reason: &str) {
        tracing::warn!("{reason}: rolling the networks back to their last finite copy");
        *self.rejected.entry(reason.to_string()).or_default() += 1;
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

    /// Takes an experience batch that arrived under `key`; a refusal is counted under its reason.
    pub fn ingest_experience(&mut self, key: &str, msg: &ExperienceBatch) -> Result<(), Reject> {
        self.try_ingest_experience(key, msg)
            .inspect_err(|r| self.count_reject(r))
    }

    /// Queues an actor-episode's ΔQ for an attention step; a refusal is counted under its reason.
    pub fn ingest_delta_q(&mut self, key: &str, msg: DeltaQBatch) -> Result<(), Reject> {
        self.try_ingest_delta_q(key, msg)
            .inspect_err(|r| self.count_reject(r))
    }

    /// Messages refused so far for `reason` (a `Reject::reason()` or a roll-back reason).
    pub fn rejected(&self, reason: &str) -> u64 {
        self.rejected.get(reason).copied().unwrap_or(0)
    }

    fn count_reject(&mut self, r: &Reject) {
        *self.rejected.entry(r.reason().to_string()).or_default() += 1;
    }

    fn team_of(&self, key: &str, actor: &str) -> Result<(usize, String), Reject> {
        let (team, actor) = ingest::stream_of(key, &self.run, actor)?;
        let ti = self
            .teams
            .iter()
            .position(|t| t.name == team)
            .ok_or(Reject::UnknownTeam(team))?;
        Ok((ti, actor))
    }

    fn try_ingest_experience(&mut self, key: &str, m: &ExperienceBatch) -> Result<(), Reject> {
        let (ti, actor) = self.team_of(key, &m.actor)?;
        let spec = &self.teams[ti];
        let steps = ingest::joint_steps(
            m,
            ingest::Fit {
                n_agents: spec.n_agents,
                obs_dim: spec.model.obs_dim,
                act_dim: spec.model.act_dim,
                slots: spec.model.critic_slots(),
                max_group: spec.max_group,
            },
        )?;
        let n_steps = steps.len() as u64;
        let paced = ti == PACE_TEAM;
        if paced
            && !self.limiter.takes(
                self.counters.env_steps,
                n_steps,
                self.counters.updates,
                self.settings.overshoot_steps,
            )
        {
            return Err(Reject::OverLimit);
        }
        self.interval.agent_steps += n_steps * spec.n_agents as u64;
        for s in steps {
            self.replays[ti].push(s);
        }
        self.interval.lag_sum += self.counters.version.saturating_sub(m.policy_version) as f64;
        self.interval.lag_n += 1;
        self.senders.record(&actor, m.seq, n_steps, paced);
        if paced {
            self.counters.env_steps += n_steps;
            self.interval.env_steps += n_steps;
            self.counters.episodes +=
                m.steps.iter().filter(|s| s.terminal || s.truncated).count() as u64;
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

    fn try_ingest_delta_q(&mut self, key: &str, m: DeltaQBatch) -> Result<(), Reject> {
        let (ti, actor) = self.team_of(key, &m.actor)?;
        let want = self.teams[ti].model.thought_dim;
        if m.thought_dim as usize != want {
            return Err(Reject::Shape(format!(
                "ΔQ thought_dim {} but team {} thinks in {want}",
                m.thought_dim, self.teams[ti].name
            )));
        }
        ingest::within("thoughts", &m.thoughts.data, ingest::bounds::THOUGHT)?;
        ingest::within("delta_q", &m.delta_q.data, ingest::bounds::DELTA_Q)?;
        if self.limiter.warming_up() {
            return Ok(()); // ΔQ from an untrained critic carries no signal yet
        }
        if self.attention_queue.len() >= MAX_PENDING_DELTA_Q {
            self.attention_queue.pop_front();
            self.count_reject(&Reject::Backlog);
        }
        self.attention_queue.push_back(PendingDeltaQ {
            team: ti,
            actor,
            episode: m.episode,
            thoughts: m.thoughts.data,
            delta_q: m.delta_q.data,
        });
        Ok(())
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

    /// The online networks of every team under a new version: what the service publishes.
    /// Never non-finite: a network that went non-finite is rolled back first.
    pub fn weights(&mut self) -> Vec<Weights> {
        let exports = self.ensure_finite();
        self.counters.version += 1;
        let v = self.counters.version;
        self.trainers
            .iter()
            .zip(exports)
            .map(|(t, e)| {
                Weights::new(
                    v,
                    self.method.as_str(),
                    &t.team,
                    e.into_iter().map(to_wire).collect(),
                )
            })
            .collect()
    }

    /// The status actors pace themselves by; `transport_rejected` adds what the subscribers
    /// refused before decoding finished. `updates_per_s`/`steps_per_s` are the service's to fill.
    pub fn status(&self, transport_rejected: BTreeMap<String, u64>) -> LearnerStatus {
        let mut rejected = transport_rejected;
        for (k, v) in &self.rejected {
            *rejected.entry(k.clone()).or_default() += v;
        }
        let (fill, cap) = self.replays[PACE_TEAM].fill();
        let c = self.counters;
        LearnerStatus {
            schema: atoc_proto::SCHEMA,
            version: c.version,
            updates: c.updates,
            buffer_fill: fill,
            buffer_capacity: cap,
            per_actor: self.senders.counts().clone(),
            updates_per_s: 0.0,
            steps_per_s: 0.0,
            rejected,
            allowed_steps: self.limiter.allowed_steps(c.updates),
            env_steps: c.env_steps,
            episodes: c.episodes,
            warming_up: self.limiter.warming_up(),
            seq_gaps: self.senders.seq_gaps(),
            attention_updates: self.attention_updates,
            losses: BTreeMap::new(),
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
        self.replays[PACE_TEAM].fill().0
    }
}

fn to_wire(t: atoc_model::NamedTensor) -> atoc_proto::NamedTensor {
    atoc_proto::NamedTensor {
        name: t.name,
        shape: t.shape.iter().map(|&d| d as u32).collect(),
        data: t.data,
    }
}

#[cfg(test)]
mod tests {
    use atoc_model::{CriticKind, LoneRule};
    use atoc_proto::{F32Array, Message, Step, keys};

    use super::*;
    use crate::trainer::Hyper;

    const N: usize = 3;
    const OBS: usize = 4;
    const THOUGHT: usize = 8;
    const MAX_GROUP: usize = 2;

    fn model() -> ModelConfig {
        ModelConfig {
            obs_dim: OBS,
            act_dim: 2,
            thought_dim: THOUGHT,
            encoder_hidden: 8,
            policy_hidden: [8, 8],
            critic_hidden: [8, 8],
            attention_hidden: 4,
            lstm_hidden: 4,
            lone: LoneRule::Channel,
            critic: CriticKind::Local,
            critic_neighbours: 3,
        }
    }

    fn core(warmup_episodes: u64) -> LearnerCore {
        core_with(warmup_episodes, Hyper::default())
    }

    fn core_with(warmup_episodes: u64, hyper: Hyper) -> LearnerCore {
        let settings = LearnerSettings {
            hyper,
            batch_rows: 6,
            replay_capacity: 100,
            warmup_episodes,
            updates_per_step: 1.0,
            slack_steps: 5,
            ..LearnerSettings::default()
        };
        let team = TeamSpec {
            name: "agents".into(),
            n_agents: N,
            model: model(),
            max_group: MAX_GROUP,
        };
        LearnerCore::new("r", Method::Atoc, vec![team], settings, 3)
    }

    /// `len` steps of one env from actor `a`; the last ends the episode when `ends`.
    fn batch(actor: &str, seq: u64, len: usize, ends: bool) -> ExperienceBatch {
        let m = |rows: usize, cols: usize| F32Array {
            shape: vec![rows as u32, cols as u32],
            data: vec![0.1; rows * cols],
        };
        let step = |i: usize| Step {
            obs: m(N, OBS),
            actions: m(N, 2),
            rewards: F32Array::vector(vec![-0.5; N]),
            next_obs: m(N, OBS),
            terminal: false,
            truncated: ends && i + 1 == len,
            groups: Vec::new(),
            neighbours: Vec::new(),
        };
        ExperienceBatch {
            schema: atoc_proto::SCHEMA,
            actor: actor.into(),
            seq,
            env: 0,
            episode: 0,
            policy_version: 0,
            n_agents: N as u32,
            obs_dim: OBS as u32,
            act_dim: 2,
            steps: (0..len).map(step).collect(),
        }
    }

    fn delta_q(actor: &str, k: usize) -> DeltaQBatch {
        DeltaQBatch {
            schema: atoc_proto::SCHEMA,
            actor: actor.into(),
            episode: 0,
            policy_version: 0,
            thought_dim: THOUGHT as u32,
            thoughts: F32Array::matrix(
                k as u32,
                THOUGHT as u32,
                (0..k * THOUGHT).map(|i| (i % 7) as f32 / 7.0).collect(),
            )
            .unwrap(),
            delta_q: F32Array::vector(
                (0..k)
                    .map(|i| if i % 2 == 0 { 0.3 } else { -0.2 })
                    .collect(),
            ),
        }
    }

    fn exp_key(actor: &str) -> String {
        keys::experience("r", "agents", actor)
    }

    fn run_all(c: &mut LearnerCore) -> Vec<Work> {
        std::iter::from_fn(|| c.step()).collect()
    }

    #[test]
    fn warm_up_ends_after_its_episodes_then_updates_follow_the_ratio() {
        let mut c = core(2);
        c.ingest_experience(&exp_key("a0"), &batch("a0", 0, 5, true))
            .unwrap();
        assert!(c.step().is_none(), "one episode of two: still warming up");
        c.ingest_experience(&exp_key("a0"), &batch("a0", 1, 5, true))
            .unwrap();
        assert!(!c.warming_up());
        assert!(
            c.step().is_none(),
            "no step collected since warm-up ended: no update owed"
        );
        assert_eq!(
            c.status(BTreeMap::new()).allowed_steps,
            10 + 5,
            "warm-up end + slack"
        );
        c.ingest_experience(&exp_key("a0"), &batch("a0", 2, 3, false))
            .unwrap();
        let work = run_all(&mut c);
        assert_eq!(work.len(), 3, "one update per collected step");
        assert!(work.iter().all(|w| matches!(w, Work::Update)));
        let st = c.status(BTreeMap::new());
        assert_eq!((st.updates, st.env_steps, st.episodes), (3, 13, 2));
        assert_eq!(st.allowed_steps, 10 + 3 + 5);
        assert_eq!(st.per_actor["a0"].last_seq, 2);
    }

    #[test]
    fn delta_q_is_ignored_in_warm_up_then_trains_the_attention_before_the_next_update() {
        let mut c = core(1);
        let dq_key = keys::dq("r", "agents", "a0");
        c.ingest_delta_q(&dq_key, delta_q("a0", 6)).unwrap();
        c.ingest_experience(&exp_key("a0"), &batch("a0", 0, 5, true))
            .unwrap();
        c.ingest_experience(&exp_key("a0"), &batch("a0", 1, 1, false))
            .unwrap();
        c.ingest_delta_q(&dq_key, delta_q("a0", 6)).unwrap();
        let work = run_all(&mut c);
        assert_eq!(work.len(), 2, "{work:?}");
        let Work::Attention(done) = &work[0] else {
            panic!("attention first: {work:?}")
        };
        assert_eq!(
            (done.team.as_str(), done.actor.as_str(), done.stats.samples),
            ("agents", "a0", 6)
        );
        assert!((done.stats.dq_positive - 0.5).abs() < 1e-9);
        assert!(matches!(work[1], Work::Update));
        assert_eq!(
            c.status(BTreeMap::new()).attention_updates,
            1,
            "the warm-up batch was not trained on"
        );
    }

    #[test]
    fn refusals_are_counted_by_reason_and_change_nothing() {
        let mut c = core(1);
        let refused = [
            (
                keys::experience("other-run", "agents", "a0"),
                batch("a0", 0, 2, true),
                "key",
            ),
            (exp_key("a1"), batch("a0", 0, 2, true), "key"),
            (
                keys::experience("r", "wolves", "a0"),
                batch("a0", 0, 2, true),
                "unknown_team",
            ),
            (
                exp_key("a0"),
                ExperienceBatch {
                    obs_dim: 9,
                    ..batch("a0", 0, 2, true)
                },
                "shape_mismatch",
            ),
        ];
        for (key, b, reason) in refused {
            assert_eq!(
                c.ingest_experience(&key, &b).unwrap_err().reason(),
                reason,
                "{key}"
            );
        }
        let bad_dq = DeltaQBatch {
            thought_dim: 3,
            ..delta_q("a0", 2)
        };
        assert_eq!(
            c.ingest_delta_q(&keys::dq("r", "agents", "a0"), bad_dq)
                .unwrap_err()
                .reason(),
            "shape_mismatch"
        );
        let st = c.status(BTreeMap::from([("decode".to_string(), 2)]));
        assert_eq!(
            st.rejected,
            BTreeMap::from([
                ("decode".into(), 2),
                ("key".into(), 2),
                ("shape_mismatch".into(), 2),
                ("unknown_team".into(), 1)
            ])
        );
        assert_eq!((st.env_steps, st.episodes, st.buffer_fill), (0, 0, 0));
        assert!(st.per_actor.is_empty());
    }

    #[test]
    fn floods_of_delta_q_and_of_sender_names_stay_bounded() {
        let mut c = core(1);
        c.ingest_experience(&exp_key("a0"), &batch("a0", 0, 2, true))
            .unwrap();
        for i in 0..(MAX_PENDING_DELTA_Q + 36) {
            c.ingest_delta_q(
                &keys::dq("r", "agents", "a0"),
                DeltaQBatch {
                    episode: i as u64,
                    ..delta_q("a0", 2)
                },
            )
            .unwrap();
        }
        assert_eq!(c.status(BTreeMap::new()).rejected["delta_q_backlog"], 36);
        let Some(Work::Attention(first)) = c.step() else {
            panic!("an attention step")
        };
        assert_eq!(
            first.episode, 36,
            "the oldest batches were the ones dropped"
        );
        for i in 0..(MAX_SENDERS + 100) {
            let name = format!("n{i}");
            c.ingest_experience(&exp_key(&name), &batch(&name, 0, 1, false))
                .unwrap();
        }
        let st = c.status(BTreeMap::new());
        assert_eq!(st.per_actor.len(), MAX_SENDERS);
        st.validate()
            .expect("the status stays within the protocol's limits");
    }

    #[test]
    fn extreme_finite_values_are_refused_before_they_reach_training() {
        let mut c = core(1);
        let poisons: [fn(&mut ExperienceBatch); 3] = [
            |b| b.steps[1].obs.data[3] = 3.4e38,
            |b| b.steps[0].actions.data[0] = 1.5,
            |b| b.steps[0].rewards.data[2] = -1e9,
        ];
        for poison in poisons {
            let mut b = batch("a0", 0, 2, true);
            poison(&mut b);
            let r = c.ingest_experience(&exp_key("a0"), &b).unwrap_err();
            assert_eq!(r.reason(), "extreme_value", "{r}");
        }
        c.ingest_experience(&exp_key("a0"), &batch("a0", 0, 2, true))
            .unwrap();
        let mut dq = delta_q("a0", 4);
        dq.delta_q.data[1] = -3.4e38;
        let dq_key = keys::dq("r", "agents", "a0");
        assert_eq!(
            c.ingest_delta_q(&dq_key, dq).unwrap_err().reason(),
            "extreme_value"
        );
        let mut dq = delta_q("a0", 4);
        dq.thoughts.data[5] = 1e20;
        assert_eq!(
            c.ingest_delta_q(&dq_key, dq).unwrap_err().reason(),
            "extreme_value"
        );
        assert_eq!(c.status(BTreeMap::new()).rejected["extreme_value"], 5);
        assert_eq!(c.counters().env_steps, 2, "only the clean batch counted");
    }

    #[test]
    fn a_flood_past_the_allowance_is_refused_so_the_paced_actor_is_never_owed_much() {
        let mut c = core(1);
        c.settings.overshoot_steps = 20;
        c.ingest_experience(&exp_key("a0"), &batch("a0", 0, 5, true))
            .unwrap();
        // Warm-up ended at 5 steps: 5 + 0 updates + 5 slack allowed, 20 more taken.
        let mut taken = 0;
        for seq in 0..1_000 {
            if c.ingest_experience(&exp_key("flood"), &batch("flood", seq, 5, false))
                .is_ok()
            {
                taken += 1;
            }
        }
        let st = c.status(BTreeMap::new());
        assert_eq!(
            taken, 5,
            "the allowance (10) plus the overshoot (20) holds 25 steps past warm-up"
        );
        assert_eq!(st.rejected["over_limit"], 995);
        assert_eq!(st.env_steps, 30);
        // The learner works off what it took, and the paced actor may step again.
        let updates = run_all(&mut c).len();
        assert_eq!(updates, 25);
        let st = c.status(BTreeMap::new());
        assert!(st.env_steps < st.allowed_steps, "{st:?}");
        c.ingest_experience(&exp_key("a0"), &batch("a0", 1, 5, false))
            .unwrap();
    }

    #[test]
    fn a_resumed_core_warms_up_again_then_keeps_the_ratio_without_a_debt() {
        let mut c = core(2);
        for seq in 0..2 {
            c.ingest_experience(&exp_key("a0"), &batch("a0", seq, 5, true))
                .unwrap();
        }
        c.ingest_experience(&exp_key("a0"), &batch("a0", 2, 4, false))
            .unwrap();
        assert_eq!(run_all(&mut c).len(), 4);
        let state = c.checkpoint_state(serde_json::Value::Null);
        let mut r = core(2);
        r.restore(&state);
        assert!(r.warming_up(), "the replay is empty after a resume");
        r.ingest_experience(&exp_key("a0"), &batch("a0", 3, 5, true))
            .unwrap();
        assert!(
            r.step().is_none(),
            "one episode of the two that refill the replay"
        );
        r.ingest_experience(&exp_key("a0"), &batch("a0", 4, 5, true))
            .unwrap();
        assert!(!r.warming_up());
        assert!(
            r.step().is_none(),
            "the refill's 10 steps are not owed updates"
        );
        r.ingest_experience(&exp_key("a0"), &batch("a0", 5, 3, false))
            .unwrap();
        assert_eq!(run_all(&mut r).len(), 3, "one update per step again");
        let st = r.status(BTreeMap::new());
        assert_eq!((st.updates, st.env_steps), (4 + 3, 14 + 13));
        assert_eq!(st.allowed_steps, st.env_steps + 5, "caught up: slack ahead");
    }

    #[test]
    fn groups_larger_than_the_runs_m_plus_one_are_refused() {
        let mut c = core(1);
        let mut b = batch("a0", 0, 2, true);
        b.steps[1].groups = vec![atoc_proto::Group {
            initiator: 0,
            members: vec![0, 1, 2],
        }];
        let r = c.ingest_experience(&exp_key("a0"), &b).unwrap_err();
        assert_eq!(r.reason(), "group_size", "{r}");
        b.steps[1].groups[0].members.pop();
        c.ingest_experience(&exp_key("a0"), &b).unwrap();
    }

    #[test]
    fn updates_that_go_non_finite_are_rolled_back_and_never_published() {
        // An absurd learning rate drives the weights to ±inf within a few Adam steps.
        let mut c = core_with(
            1,
            Hyper {
                lr_critic: 1e38,
                lr_actor: 1e38,
                ..Hyper::default()
            },
        );
        c.ingest_experience(&exp_key("a0"), &batch("a0", 0, 5, true))
            .unwrap();
        c.ingest_experience(&exp_key("a0"), &batch("a0", 1, 20, false))
            .unwrap();
        let work = run_all(&mut c);
        assert_eq!(
            work.len(),
            20,
            "every owed update ran (or was skipped) and the ratio advanced"
        );
        for w in c.weights() {
            assert!(
                w.tensors
                    .iter()
                    .all(|t| t.data.iter().all(|v| v.is_finite())),
                "published weights are finite"
            );
        }
        let rejected = c.status(BTreeMap::new()).rejected;
        let rolled: u64 = ["non_finite_update", "non_finite_weights"]
            .iter()
            .filter_map(|r| rejected.get(*r))
            .sum();
        assert!(rolled > 0, "the blow-up was seen and counted: {rejected:?}");
        assert!(c.finite_trainers().iter().all(|t| {
            t.export()
                .iter()
                .all(|n| n.data.iter().all(|v| v.is_finite()))
        }));
    }
}
