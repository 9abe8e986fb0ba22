//! The learner's logic without Zenoh: messages through the intake into the core, the core's
//! work, and what the learner would publish.

use std::collections::BTreeMap;
use std::ops::{Deref, DerefMut};

use atoc_model::{CriticKind, LoneRule, ModelConfig};
use atoc_proto::{
    DeltaQBatch, ExperienceBatch, F32Array, LearnerStatus, Message, Step, Weights, keys,
};

use super::*;
use crate::core::{LearnerCore, MAX_PENDING_DELTA_Q, TeamSpec, Work};
use crate::senders::MAX_SENDERS;
use crate::settings::LearnerSettings;
use crate::trainer::Hyper;

/// A core with its intake, as the service holds them.
struct Fed {
    core: LearnerCore,
    intake: Intake,
}

impl Fed {
    fn exp(&mut self, key: &str, b: &ExperienceBatch) -> Result<(), Reject> {
        self.intake.experience(&mut self.core, key, b)
    }

    fn dq(&mut self, key: &str, d: DeltaQBatch) -> Result<(), Reject> {
        self.intake.delta_q(&mut self.core, key, d)
    }

    fn status(&self, transport_rejected: BTreeMap<String, u64>) -> LearnerStatus {
        self.intake.status(&self.core, transport_rejected)
    }

    fn weights(&mut self) -> Vec<Weights> {
        let p = self.core.publish();
        weights(self.core.method(), self.core.teams(), p)
    }
}

impl Deref for Fed {
    type Target = LearnerCore;
    fn deref(&self) -> &LearnerCore {
        &self.core
    }
}

impl DerefMut for Fed {
    fn deref_mut(&mut self) -> &mut LearnerCore {
        &mut self.core
    }
}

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
        critic_only_dims: 0,
        channel_input: Default::default(),
    }
}

fn core(warmup_episodes: u64) -> Fed {
    core_with(warmup_episodes, Hyper::default())
}

fn core_with(warmup_episodes: u64, hyper: Hyper) -> Fed {
    core_of(
        warmup_episodes,
        hyper,
        LearnerSettings::default().overshoot_steps,
    )
}

fn core_of(warmup_episodes: u64, hyper: Hyper, overshoot_steps: u64) -> Fed {
    let settings = LearnerSettings {
        hyper,
        batch_rows: 6,
        replay_capacity: 100,
        warmup_episodes,
        updates_per_step: 1.0,
        slack_steps: 5,
        overshoot_steps,
        ..LearnerSettings::default()
    };
    let team = TeamSpec {
        name: "agents".into(),
        n_agents: N,
        model: model(),
        max_group: MAX_GROUP,
    };
    Fed {
        core: LearnerCore::new(Method::Atoc, 0, vec![team], settings, 3),
        intake: Intake::new("r"),
    }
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

fn run_all(c: &mut Fed) -> Vec<Work> {
    std::iter::from_fn(|| c.step()).collect()
}

#[test]
fn warm_up_ends_after_its_episodes_then_updates_follow_the_ratio() {
    let mut c = core(2);
    c.exp(&exp_key("a0"), &batch("a0", 0, 5, true)).unwrap();
    assert!(c.step().is_none(), "one episode of two: still warming up");
    c.exp(&exp_key("a0"), &batch("a0", 1, 5, true)).unwrap();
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
    c.exp(&exp_key("a0"), &batch("a0", 2, 3, false)).unwrap();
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
    c.dq(&dq_key, delta_q("a0", 6)).unwrap();
    c.exp(&exp_key("a0"), &batch("a0", 0, 5, true)).unwrap();
    c.exp(&exp_key("a0"), &batch("a0", 1, 1, false)).unwrap();
    c.dq(&dq_key, delta_q("a0", 6)).unwrap();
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
        assert_eq!(c.exp(&key, &b).unwrap_err().reason(), reason, "{key}");
    }
    let bad_dq = DeltaQBatch {
        thought_dim: 3,
        ..delta_q("a0", 2)
    };
    assert_eq!(
        c.dq(&keys::dq("r", "agents", "a0"), bad_dq)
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
    c.exp(&exp_key("a0"), &batch("a0", 0, 2, true)).unwrap();
    for i in 0..(MAX_PENDING_DELTA_Q + 36) {
        c.dq(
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
        c.exp(&exp_key(&name), &batch(&name, 0, 1, false)).unwrap();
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
        let r = c.exp(&exp_key("a0"), &b).unwrap_err();
        assert_eq!(r.reason(), "extreme_value", "{r}");
    }
    c.exp(&exp_key("a0"), &batch("a0", 0, 2, true)).unwrap();
    let mut dq = delta_q("a0", 4);
    dq.delta_q.data[1] = -3.4e38;
    let dq_key = keys::dq("r", "agents", "a0");
    assert_eq!(c.dq(&dq_key, dq).unwrap_err().reason(), "extreme_value");
    let mut dq = delta_q("a0", 4);
    dq.thoughts.data[5] = 1e20;
    assert_eq!(c.dq(&dq_key, dq).unwrap_err().reason(), "extreme_value");
    assert_eq!(c.status(BTreeMap::new()).rejected["extreme_value"], 5);
    assert_eq!(c.counters().env_steps, 2, "only the clean batch counted");
}

#[test]
fn a_flood_past_the_allowance_is_refused_so_the_paced_actor_is_never_owed_much() {
    let mut c = core_of(1, Hyper::default(), 20);
    c.exp(&exp_key("a0"), &batch("a0", 0, 5, true)).unwrap();
    // Warm-up ended at 5 steps: 5 + 0 updates + 5 slack allowed, 20 more taken.
    let mut taken = 0;
    for seq in 0..1_000 {
        if c.exp(&exp_key("flood"), &batch("flood", seq, 5, false))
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
    c.exp(&exp_key("a0"), &batch("a0", 1, 5, false)).unwrap();
}

#[test]
fn a_resumed_core_warms_up_again_then_keeps_the_ratio_without_a_debt() {
    let mut c = core(2);
    for seq in 0..2 {
        c.exp(&exp_key("a0"), &batch("a0", seq, 5, true)).unwrap();
    }
    c.exp(&exp_key("a0"), &batch("a0", 2, 4, false)).unwrap();
    assert_eq!(run_all(&mut c).len(), 4);
    let state = c.checkpoint_state(serde_json::Value::Null);
    let mut r = core(2);
    r.restore(&state);
    assert!(r.warming_up(), "the replay is empty after a resume");
    r.exp(&exp_key("a0"), &batch("a0", 3, 5, true)).unwrap();
    assert!(
        r.step().is_none(),
        "one episode of the two that refill the replay"
    );
    r.exp(&exp_key("a0"), &batch("a0", 4, 5, true)).unwrap();
    assert!(!r.warming_up());
    assert!(
        r.step().is_none(),
        "the refill's 10 steps are not owed updates"
    );
    r.exp(&exp_key("a0"), &batch("a0", 5, 3, false)).unwrap();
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
    let r = c.exp(&exp_key("a0"), &b).unwrap_err();
    assert_eq!(r.reason(), "group_size", "{r}");
    b.steps[1].groups[0].members.pop();
    c.exp(&exp_key("a0"), &b).unwrap();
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
    c.exp(&exp_key("a0"), &batch("a0", 0, 5, true)).unwrap();
    c.exp(&exp_key("a0"), &batch("a0", 1, 20, false)).unwrap();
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

#[test]
fn keys_of_other_runs_or_actors_are_refused() {
    assert_eq!(
        stream_of("atoc/r1/exp/agents/a0", "r1", "a0").unwrap(),
        ("agents".into(), "a0".into())
    );
    assert_eq!(
        stream_of("atoc/r2/exp/agents/a0", "r1", "a0")
            .unwrap_err()
            .reason(),
        "key"
    );
    assert_eq!(
        stream_of("atoc/r1/exp/agents/a0", "r1", "a1")
            .unwrap_err()
            .reason(),
        "key"
    );
    assert_eq!(
        stream_of("atoc/r1/weights/agents", "r1", "a1")
            .unwrap_err()
            .reason(),
        "key"
    );
}
