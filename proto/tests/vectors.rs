//! Encoded test vectors any implementation can check its decoder against
//! (`tests/vectors/*.msgpack`, each with a `.json` saying what it holds and whether it is valid).
//!
//! The files are committed; this test fails if the encoder's output or the JSON drifts from them.
//! Regenerate after an intentional change with `ATOC_WRITE_VECTORS=1 cargo test -p atoc-proto --test vectors`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use atoc_proto::{
    ActorCounts, ActorStatus, DeltaQBatch, EpisodeReport, ExperienceBatch, F32Array, Group,
    LearnerStatus, Message, NamedTensor, SCHEMA, Step, ViewFrame, ViewTeam, Weights, decode,
    encode,
};
use serde_json::{Value, json};

struct Vector {
    name: &'static str,
    description: &'static str,
    message: &'static str,
    bytes: Vec<u8>,
    value: Value,
    /// `None`: decodes and validates; `Some(reason)`: refused with `ProtoError::reason() == reason`.
    error: Option<&'static str>,
    check: fn(&[u8]) -> Result<(), String>,
}

fn vector<M: Message + PartialEq + std::fmt::Debug>(
    name: &'static str,
    description: &'static str,
    m: &M,
    error: Option<&'static str>,
) -> Vector {
    Vector {
        name,
        description,
        message: M::NAME,
        bytes: encode(m),
        value: floats_as_lists(serde_json::to_value(m).unwrap()),
        error,
        check: |bytes| {
            decode::<M>(bytes)
                .map(|_| ())
                .map_err(|e| e.reason().to_owned())
        },
    }
}

/// serde_json writes a bin as a list of byte values; the JSON description lists the f32 values
/// instead (non-finite ones as the strings "NaN", "inf", "-inf").
fn floats_as_lists(v: Value) -> Value {
    match v {
        Value::Object(map) => Value::Object(
            map.into_iter()
                .map(|(k, v)| {
                    let v = if k == "data" {
                        bytes_to_floats(v)
                    } else {
                        floats_as_lists(v)
                    };
                    (k, v)
                })
                .collect(),
        ),
        Value::Array(items) => Value::Array(items.into_iter().map(floats_as_lists).collect()),
        other => other,
    }
}

fn bytes_to_floats(v: Value) -> Value {
    let bytes: Vec<u8> = serde_json::from_value(v).expect("data is a byte list");
    let floats = bytes.chunks_exact(4).map(|c| {
        let x = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        match x {
            x if x.is_nan() => json!("NaN"),
            f32::INFINITY => json!("inf"),
            f32::NEG_INFINITY => json!("-inf"),
            x => json!(x),
        }
    });
    Value::Array(floats.collect())
}

fn experience() -> ExperienceBatch {
    let a = |shape: Vec<u32>, data: Vec<f32>| F32Array::new(shape, data).unwrap();
    ExperienceBatch {
        schema: SCHEMA,
        actor: "actor-0".into(),
        seq: 17,
        env: 2,
        episode: 5,
        policy_version: 40,
        n_agents: 3,
        obs_dim: 2,
        act_dim: 2,
        steps: vec![
            Step {
                obs: a(vec![3, 2], vec![0.0, 0.5, -0.5, 1.0, 1.5, -2.0]),
                actions: a(vec![3, 2], vec![1.0, -1.0, 0.25, 0.0, -0.75, 0.5]),
                rewards: a(vec![3], vec![-0.5, -1.5, -0.25]),
                next_obs: a(vec![3, 2], vec![0.1, 0.6, -0.4, 1.1, 1.6, -1.9]),
                terminal: false,
                truncated: false,
                groups: vec![
                    Group {
                        initiator: 2,
                        members: vec![2, 0, 1],
                    },
                    Group {
                        initiator: 0,
                        members: vec![0, 2],
                    },
                ],
                neighbours: vec![],
            },
            Step {
                obs: a(vec![3, 2], vec![0.1, 0.6, -0.4, 1.1, 1.6, -1.9]),
                actions: a(vec![3, 2], vec![0.5; 6]),
                rewards: a(vec![3], vec![-0.5, -1.0, 0.0]),
                next_obs: a(vec![3, 2], vec![0.2, 0.7, -0.3, 1.2, 1.7, -1.8]),
                terminal: false,
                truncated: true,
                groups: vec![],
                neighbours: vec![],
            },
        ],
    }
}

fn delta_q() -> DeltaQBatch {
    DeltaQBatch {
        schema: SCHEMA,
        actor: "actor-0".into(),
        episode: 5,
        policy_version: 40,
        thought_dim: 4,
        thoughts: F32Array::new(vec![2, 4], vec![0.0, 1.0, 2.0, 3.0, -1.0, -0.5, 0.5, 1.0])
            .unwrap(),
        delta_q: F32Array::vector(vec![0.125, -0.25]),
    }
}

fn weights() -> Weights {
    Weights::new(
        40,
        "atoc",
        "agents",
        vec![
            NamedTensor {
                name: "actor.mu1.weight".into(),
                shape: vec![2, 3],
                data: vec![0.5, -0.5, 1.0, -1.0, 2.0, -2.0],
            },
            NamedTensor {
                name: "actor.mu1.bias".into(),
                shape: vec![2],
                data: vec![0.0, 0.25],
            },
        ],
    )
}

fn actor_status() -> ActorStatus {
    ActorStatus {
        schema: SCHEMA,
        actor: "actor-0".into(),
        steps: 1500,
        episodes: 30,
        recent_return: -12.5,
        metrics: BTreeMap::from([
            ("collisions".into(), 3.0),
            ("landmarks_occupied".into(), 0.5),
        ]),
        version_in_use: 40,
        waiting: false,
        finished: vec![EpisodeReport {
            team: "agents".into(),
            env: 2,
            episode: 5,
            policy_version: 39,
            ret: -12.5,
            comm_rate: 0.25,
            metrics: BTreeMap::from([("collisions".into(), 3.0)]),
        }],
        view_frames: 12,
    }
}

fn learner_status() -> LearnerStatus {
    LearnerStatus {
        schema: SCHEMA,
        version: 40,
        updates: 2000,
        buffer_fill: 75_000,
        buffer_capacity: 1_000_000,
        per_actor: BTreeMap::from([(
            "actor-0".into(),
            ActorCounts {
                batches: 60,
                steps: 1500,
                last_seq: 59,
            },
        )]),
        updates_per_s: 8.5,
        steps_per_s: 9.25,
        rejected: BTreeMap::from([("malformed".into(), 1)]),
        allowed_steps: 2100,
        env_steps: 1500,
        episodes: 30,
        warming_up: false,
        seq_gaps: 0,
        attention_updates: 12,
        losses: BTreeMap::from([("actor_loss".into(), -0.5), ("critic_loss".into(), 0.25)]),
    }
}

fn view_frame() -> ViewFrame {
    ViewFrame {
        schema: SCHEMA,
        actor: "actor-0".into(),
        incarnation: 9_876_543_210,
        seq: 3,
        scenario: "navigation".into(),
        env: 0,
        episode: 5,
        step: 7,
        policy_version: 40,
        arena: 1.0,
        teams: vec![ViewTeam {
            name: "agents".into(),
            radius: 0.05,
            positions: F32Array::new(vec![3, 2], vec![0.0, 0.5, -0.5, 0.25, 0.75, -1.0]).unwrap(),
            attention: F32Array::vector(vec![0.75, 0.25, 0.5]),
            groups: vec![Group {
                initiator: 0,
                members: vec![0, 2],
            }],
        }],
        landmarks: F32Array::new(vec![1, 3], vec![0.5, -0.5, 0.05]).unwrap(),
        ball: F32Array::zeros(vec![0, 3]),
    }
}

fn vectors() -> Vec<Vector> {
    let mut bad_schema = experience();
    bad_schema.schema = 2;
    let mut bad_group = experience();
    bad_group.steps[0].groups[0].members = vec![2, 0, 0];
    let mut nan = experience();
    nan.steps[1].rewards.data[1] = f32::NAN;
    let mut bad_checksum = weights();
    bad_checksum.checksum += 1;
    let mut bad_shape = delta_q();
    bad_shape.thoughts.shape = vec![2, 3];
    let mut bad_view = view_frame();
    bad_view.teams[0].attention.data[1] = 1.5;
    vec![
        vector(
            "experience_batch",
            "2 joint steps of 3 agents, obs_dim 2, act_dim 2, two overlapping groups",
            &experience(),
            None,
        ),
        vector(
            "delta_q_batch",
            "2 initiators, thought_dim 4",
            &delta_q(),
            None,
        ),
        vector(
            "weights",
            "two tensors; checksum = zlib.crc32 of both tensors' data bytes",
            &weights(),
            None,
        ),
        vector(
            "actor_status",
            "actor status with metrics and one finished episode",
            &actor_status(),
            None,
        ),
        vector(
            "learner_status",
            "learner status with one actor",
            &learner_status(),
            None,
        ),
        vector(
            "view_frame",
            "live-view frame: 3 agents shaded by p, one group, one landmark, no ball",
            &view_frame(),
            None,
        ),
        vector(
            "bad_schema",
            "ExperienceBatch with schema 2: refused naming both versions",
            &bad_schema,
            Some("schema"),
        ),
        vector(
            "bad_group",
            "ExperienceBatch whose first group has agent 0 twice",
            &bad_group,
            Some("group"),
        ),
        vector(
            "bad_nan",
            "ExperienceBatch with a NaN reward (steps[1].rewards[1])",
            &nan,
            Some("non_finite"),
        ),
        vector(
            "bad_checksum",
            "Weights whose checksum is off by one",
            &bad_checksum,
            Some("checksum"),
        ),
        vector(
            "bad_shape",
            "DeltaQBatch whose thoughts shape [2,3] disagrees with thought_dim 4",
            &bad_shape,
            Some("shape"),
        ),
        vector(
            "bad_view_attention",
            "ViewFrame whose teams[0].attention[1] = 1.5 is not a probability",
            &bad_view,
            Some("invalid"),
        ),
    ]
}

fn description(v: &Vector) -> Value {
    json!({
        "file": format!("{}.msgpack", v.name),
        "message": v.message,
        "description": v.description,
        "valid": v.error.is_none(),
        "error_reason": v.error,
        "bytes": v.bytes.len(),
        "value": v.value,
    })
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/vectors")
}

#[test]
fn vectors_match_files() {
    let write = std::env::var_os("ATOC_WRITE_VECTORS").is_some();
    for v in vectors() {
        assert_eq!(
            (v.check)(&v.bytes).err().as_deref(),
            v.error,
            "{}: decoder verdict",
            v.name
        );
        let bin = dir().join(format!("{}.msgpack", v.name));
        let desc = dir().join(format!("{}.json", v.name));
        let json_text = serde_json::to_string_pretty(&description(&v)).unwrap() + "\n";
        if write {
            std::fs::write(&bin, &v.bytes).unwrap();
            std::fs::write(&desc, &json_text).unwrap();
            continue;
        }
        let on_disk = std::fs::read(&bin).unwrap_or_else(|e| panic!("{}: {e}", bin.display()));
        assert_eq!(
            on_disk,
            v.bytes,
            "{} differs from what the encoder writes",
            bin.display()
        );
        assert_eq!(
            (v.check)(&on_disk).err().as_deref(),
            v.error,
            "{}: verdict on the file",
            v.name
        );
        let disk_json: Value =
            serde_json::from_str(&std::fs::read_to_string(&desc).unwrap()).unwrap();
        assert_eq!(disk_json, description(&v), "{} differs", desc.display());
    }
}
