//! Builders of valid messages shared by the integration tests.
#![allow(dead_code)]

use std::collections::BTreeMap;

use atoc_proto::zenoh::Session;
use atoc_proto::{
    ActorCounts, ActorStatus, DeltaQBatch, EpisodeReport, ExperienceBatch, F32Array, Group,
    LearnerStatus, NamedTensor, SCHEMA, SessionOptions, Step, ViewFrame, ViewTeam, Weights,
    open_session,
};

/// A deterministic float pattern: distinct per (seed, index), finite, sign-mixed.
pub fn pattern(seed: u64, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| ((seed as f32) * 0.37 + i as f32 * 0.013).sin() * 3.0)
        .collect()
}

pub fn step(n: u32, obs_dim: u32, act_dim: u32, seed: u64) -> Step {
    let (nu, od, ad) = (n as usize, obs_dim as usize, act_dim as usize);
    let mut groups = Vec::new();
    if n >= 3 {
        groups.push(Group {
            initiator: 0,
            members: vec![0, 2, 1],
        });
        groups.push(Group {
            initiator: 1,
            members: vec![1, 0],
        });
    }
    Step {
        obs: F32Array::new(vec![n, obs_dim], pattern(seed, nu * od)).unwrap(),
        actions: F32Array::new(vec![n, act_dim], pattern(seed + 1, nu * ad)).unwrap(),
        rewards: F32Array::vector(pattern(seed + 2, nu)),
        next_obs: F32Array::new(vec![n, obs_dim], pattern(seed + 3, nu * od)).unwrap(),
        terminal: false,
        truncated: seed % 2 == 1,
        groups,
        neighbours: vec![],
    }
}

pub fn experience(
    actor: &str,
    seq: u64,
    n: u32,
    obs_dim: u32,
    act_dim: u32,
    steps: usize,
) -> ExperienceBatch {
    ExperienceBatch {
        schema: SCHEMA,
        actor: actor.to_owned(),
        seq,
        env: 1,
        episode: 7,
        policy_version: 3,
        n_agents: n,
        obs_dim,
        act_dim,
        steps: (0..steps)
            .map(|s| step(n, obs_dim, act_dim, seq * 100 + s as u64))
            .collect(),
    }
}

pub fn delta_q(actor: &str, k: u32, thought_dim: u32) -> DeltaQBatch {
    DeltaQBatch {
        schema: SCHEMA,
        actor: actor.to_owned(),
        episode: 4,
        policy_version: 9,
        thought_dim,
        thoughts: F32Array::new(vec![k, thought_dim], pattern(5, (k * thought_dim) as usize))
            .unwrap(),
        delta_q: F32Array::vector(pattern(6, k as usize)),
    }
}

pub fn weights(version: u64, floats: usize) -> Weights {
    let tensors = vec![
        NamedTensor {
            name: "actor.mu1.weight".into(),
            shape: vec![floats as u32],
            data: pattern(version, floats),
        },
        NamedTensor {
            name: "actor.mu1.bias".into(),
            shape: vec![2, 2],
            data: vec![0.5, -0.25, 1.0, 2.0],
        },
    ];
    Weights::new(version, "atoc", "agents", tensors)
}

pub fn actor_status(actor: &str) -> ActorStatus {
    ActorStatus {
        schema: SCHEMA,
        actor: actor.to_owned(),
        steps: 1500,
        episodes: 30,
        recent_return: -12.5,
        metrics: BTreeMap::from([
            ("collisions".to_owned(), 3.0),
            ("landmarks_occupied".to_owned(), 0.62),
        ]),
        version_in_use: 41,
        waiting: false,
        finished: vec![EpisodeReport {
            team: "agents".into(),
            env: 1,
            episode: 29,
            policy_version: 40,
            ret: -11.0,
            comm_rate: 0.25,
            metrics: BTreeMap::from([("collisions".to_owned(), 1.0)]),
        }],
        view_frames: 0,
    }
}

pub fn learner_status() -> LearnerStatus {
    LearnerStatus {
        schema: SCHEMA,
        version: 42,
        updates: 2100,
        buffer_fill: 75_000,
        buffer_capacity: 1_000_000,
        per_actor: BTreeMap::from([(
            "a0".to_owned(),
            ActorCounts {
                batches: 60,
                steps: 1500,
                last_seq: 59,
            },
        )]),
        updates_per_s: 8.5,
        steps_per_s: 9.25,
        rejected: BTreeMap::from([("malformed".to_owned(), 1)]),
        allowed_steps: 2200,
        env_steps: 1500,
        episodes: 30,
        warming_up: false,
        seq_gaps: 0,
        attention_updates: 12,
        losses: BTreeMap::from([("critic_loss".to_owned(), 0.25)]),
    }
}

/// A port nobody listens on right now: bind :0, read it, release it.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A listening "learner" session and `n` "actor" sessions connected to it.
pub async fn sessions(n: usize) -> (Session, Vec<Session>) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let learner = open_session(&SessionOptions::peer_listen(&endpoint))
        .await
        .unwrap();
    let mut actors = Vec::new();
    for _ in 0..n {
        actors.push(
            open_session(&SessionOptions::peer_connect(&endpoint))
                .await
                .unwrap(),
        );
    }
    (learner, actors)
}

/// A live-view frame of `n` agents with two groups and two landmarks.
pub fn view_frame(actor: &str, n: u32) -> ViewFrame {
    let positions: Vec<f32> = (0..2 * n).map(|i| i as f32 * 0.1 - 0.5).collect();
    ViewFrame {
        schema: SCHEMA,
        actor: actor.to_owned(),
        incarnation: 77,
        seq: 3,
        scenario: "navigation".into(),
        env: 0,
        episode: 4,
        step: 9,
        policy_version: 41,
        arena: 1.0,
        teams: vec![ViewTeam {
            name: "agents".into(),
            radius: 0.05,
            positions: F32Array::matrix(n, 2, positions).unwrap(),
            attention: F32Array::vector((0..n).map(|i| i as f32 / n as f32).collect()),
            groups: vec![
                Group {
                    initiator: n - 1,
                    members: vec![n - 1, 0],
                },
                Group {
                    initiator: 1,
                    members: vec![1, 0],
                },
            ],
        }],
        landmarks: F32Array::matrix(2, 3, vec![0.5, 0.5, 0.05, -0.5, 0.25, 0.05]).unwrap(),
        ball: F32Array::zeros(vec![0, 3]),
    }
}
