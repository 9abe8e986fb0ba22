#![no_main]
//! Hostile but well-formed input: the fuzzer's bytes steer a generator of experience and ΔQ
//! messages (extreme finite values in every float field, wrong shapes, invented actor names,
//! groups with any indices, out-of-order sequence numbers). Each message goes through `encode`
//! and `decode`, so only what a real subscriber would accept reaches the learner's intake (`wire::Intake`) and
//! through it `LearnerCore::ingest_*`;
//! then the core works. Nothing may panic, the sender book stays bounded, and the networks the
//! learner would publish or checkpoint stay finite.
//!
//! The networks are tiny (3 agents, 8-wide layers) so one execution costs well under a
//! millisecond and 10^6 executions fit in one sitting (scripts/fuzz.sh).

use std::collections::BTreeMap;

use atoc_learner::senders::MAX_SENDERS;
use atoc_learner::wire::{self, Intake};
use atoc_learner::{Hyper, LearnerCore, LearnerSettings, TeamSpec};
use atoc_model::{CriticKind, LoneRule, Method, ModelConfig};
use atoc_proto::{DeltaQBatch, ExperienceBatch, F32Array, Group, Message, Step, decode, encode};
use libfuzzer_sys::arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;

const RUN: &str = "fz";
const TEAM: &str = "agents";
const N: u32 = 3;
const OBS: u32 = 4;
const ACT: u32 = 2;
const THOUGHT: u32 = 8;
const SLOTS: u32 = 2;
/// Messages per execution, and `step()` calls after them, at most.
const MAX_MESSAGES: usize = 6;
const MAX_STEPS: usize = 3;

/// Values a hostile peer would try: the learner's bounds and just past them, the extremes of
/// f32, the tiniest magnitudes. Non-finite values come from raw bits (and `decode` refuses them).
const PALETTE: [f32; 16] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    1.000_001,
    999.9,
    1e3,
    -1e3,
    1000.001,
    1e4,
    -1e4,
    3.4e38,
    -3.4e38,
    f32::MIN_POSITIVE,
    1e-45,
    0.5,
];

fn float(u: &mut Unstructured) -> Result<f32> {
    Ok(match u.int_in_range(0..=3)? {
        0 => f32::from_bits(u.arbitrary()?),
        1 => *u.choose(&PALETTE)?,
        // Ordinary values, the bulk of real traffic.
        _ => f32::from(u.int_in_range::<i16>(-1000..=1000)?) / 1000.0,
    })
}

fn floats(u: &mut Unstructured, len: u32) -> Result<Vec<f32>> {
    (0..len).map(|_| float(u)).collect()
}

/// Mostly the team's size, sometimes one off (the learner must refuse it by shape).
fn dim(u: &mut Unstructured, right: u32) -> Result<u32> {
    Ok(match u.int_in_range(0..=15)? {
        0 => right + 1,
        1 => right.saturating_sub(1).max(1),
        _ => right,
    })
}

fn actor(u: &mut Unstructured) -> Result<String> {
    Ok(match u.int_in_range(0..=7)? {
        0 => u.arbitrary::<String>()?,
        1 => format!("x{}", u.int_in_range(0..=9999u32)?),
        i => format!("a{}", i % 3),
    })
}

fn matrix(u: &mut Unstructured, rows: u32, cols: u32) -> Result<F32Array> {
    Ok(F32Array {
        shape: vec![rows, cols],
        data: floats(u, rows * cols)?,
    })
}

fn groups(u: &mut Unstructured, n: u32) -> Result<Vec<Group>> {
    let count = u.int_in_range(0..=n)?;
    (0..count)
        .map(|_| {
            let members = u.int_in_range(0..=4u32)?;
            Ok(Group {
                initiator: u.int_in_range(0..=n)?,
                members: (0..members)
                    .map(|_| u.int_in_range(0..=n))
                    .collect::<Result<_>>()?,
            })
        })
        .collect()
}

fn step(u: &mut Unstructured, n: u32, obs: u32, act: u32, slots: u32) -> Result<Step> {
    Ok(Step {
        obs: matrix(u, n, obs)?,
        actions: matrix(u, n, act)?,
        rewards: F32Array::vector(floats(u, n)?),
        next_obs: matrix(u, n, obs)?,
        terminal: u.arbitrary()?,
        truncated: u.arbitrary()?,
        groups: groups(u, n)?,
        neighbours: (0..n * slots)
            .map(|_| u.int_in_range(0..=n))
            .collect::<Result<_>>()?,
    })
}

fn experience(u: &mut Unstructured, slots: u32) -> Result<ExperienceBatch> {
    let (n, obs, act) = (dim(u, N)?, dim(u, OBS)?, dim(u, ACT)?);
    let slots = if u.int_in_range(0..=15)? == 0 {
        u.int_in_range(0..=3)?
    } else {
        slots
    };
    let len = u.int_in_range(1..=3)?;
    Ok(ExperienceBatch {
        schema: atoc_proto::SCHEMA,
        actor: actor(u)?,
        seq: u.int_in_range(0..=8)?,
        env: u.arbitrary()?,
        episode: u.arbitrary()?,
        policy_version: u.arbitrary()?,
        n_agents: n,
        obs_dim: obs,
        act_dim: act,
        steps: (0..len)
            .map(|_| step(u, n, obs, act, slots))
            .collect::<Result<_>>()?,
    })
}

fn delta_q(u: &mut Unstructured) -> Result<DeltaQBatch> {
    let d = dim(u, THOUGHT)?;
    let k = u.int_in_range(0..=4)?;
    Ok(DeltaQBatch {
        schema: atoc_proto::SCHEMA,
        actor: actor(u)?,
        episode: u.arbitrary()?,
        policy_version: u.arbitrary()?,
        thought_dim: d,
        thoughts: matrix(u, k, d)?,
        delta_q: F32Array::vector(floats(u, k)?),
    })
}

/// `m` as a subscriber would hand it over: encoded, decoded and validated, or nothing.
fn over_the_wire<M: Message>(m: &M) -> Option<M> {
    decode::<M>(&encode(m)).ok()
}

fn core(critic: CriticKind, method: Method) -> LearnerCore {
    let model = ModelConfig {
        obs_dim: OBS as usize,
        act_dim: ACT as usize,
        thought_dim: THOUGHT as usize,
        encoder_hidden: 8,
        policy_hidden: [8, 8],
        critic_hidden: [8, 8],
        attention_hidden: 4,
        lstm_hidden: 4,
        lone: LoneRule::Channel,
        critic,
        critic_neighbours: SLOTS as usize,
        critic_only_dims: 0,
        channel_input: Default::default(),
    };
    let settings = LearnerSettings {
        hyper: Hyper::default(),
        batch_rows: 6,
        replay_capacity: 16,
        warmup_episodes: 0,
        updates_per_step: 1.0,
        slack_steps: 1,
        overshoot_steps: 2,
        ..LearnerSettings::default()
    };
    let team = TeamSpec {
        name: TEAM.into(),
        n_agents: N as usize,
        model,
        // m = 1: a generated group of all three agents is one too large.
        max_group: 2,
    };
    LearnerCore::new(method, atoc_proto::PACE_TEAM, vec![team], settings, 7)
}

fn run(u: &mut Unstructured) -> Result<()> {
    let critic = *u.choose(&[CriticKind::Local, CriticKind::Neighbours])?;
    let method = *u.choose(&Method::ALL)?;
    let slots = if critic == CriticKind::Neighbours {
        SLOTS
    } else {
        0
    };
    let mut c = core(critic, method);
    let mut intake = Intake::new(RUN);
    let messages = u.int_in_range(1..=MAX_MESSAGES)?;
    for _ in 0..messages {
        if u.int_in_range(0..=3)? == 0 {
            if let Some(m) = over_the_wire(&delta_q(u)?) {
                let key = atoc_proto::keys::dq(RUN, TEAM, &m.actor);
                let _ = intake.delta_q(&mut c, &key, m);
            }
        } else if let Some(m) = over_the_wire(&experience(u, slots)?) {
            let key = atoc_proto::keys::experience(RUN, TEAM, &m.actor);
            let _ = intake.experience(&mut c, &key, &m);
        }
        for _ in 0..u.int_in_range(0..=MAX_STEPS)? {
            c.step();
        }
    }
    let status = intake.status(&c, BTreeMap::new());
    assert!(status.per_actor.len() <= MAX_SENDERS);
    let published = c.publish();
    for w in wire::weights(c.method(), c.teams(), published) {
        for t in &w.tensors {
            assert!(
                t.data.iter().all(|v| v.is_finite()),
                "published weights {} not finite",
                t.name
            );
        }
    }
    for t in c.finite_trainers() {
        assert!(t.export().iter().all(|t| t.data.iter().all(|v| v.is_finite())));
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});
