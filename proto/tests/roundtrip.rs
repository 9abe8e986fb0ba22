//! Property tests: every message survives encode → decode unchanged, and no byte string makes
//! decoding panic.

mod common;

use atoc_proto::{
    ActorCounts, ActorStatus, DeltaQBatch, ExperienceBatch, F32Array, Group, LearnerStatus,
    Message, NamedTensor, SCHEMA, Step, Weights, decode, encode,
};
use proptest::prelude::*;

fn floats(n: usize) -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(
        prop::num::f32::NORMAL | prop::num::f32::ZERO | prop::num::f32::SUBNORMAL,
        n,
    )
}

fn name() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_-]{1,64}"
}

/// Valid groups for `n` agents: distinct initiators, each group initiator-first with distinct members.
fn groups(n: u32) -> impl Strategy<Value = Vec<Group>> {
    let n = n as usize;
    prop::sample::subsequence((0..n as u32).collect::<Vec<_>>(), 0..=n.min(6)).prop_flat_map(
        move |initiators| {
            let per_group: Vec<_> = initiators
                .into_iter()
                .map(|init| {
                    let others: Vec<u32> = (0..n as u32).filter(|&a| a != init).collect();
                    let k = others.len().min(4);
                    prop::sample::subsequence(others, 0..=k)
                        .prop_shuffle()
                        .prop_map(move |rest| {
                            let mut members = vec![init];
                            members.extend(rest);
                            Group {
                                initiator: init,
                                members,
                            }
                        })
                })
                .collect();
            per_group
        },
    )
}

fn step(n: u32, od: u32, ad: u32) -> impl Strategy<Value = Step> {
    let (nu, odu, adu) = (n as usize, od as usize, ad as usize);
    (
        floats(nu * odu),
        floats(nu * adu),
        floats(nu),
        floats(nu * odu),
        any::<bool>(),
        any::<bool>(),
        groups(n),
    )
        .prop_map(
            move |(obs, actions, rewards, next_obs, terminal, truncated, groups)| Step {
                obs: F32Array {
                    shape: vec![n, od],
                    data: obs,
                },
                actions: F32Array {
                    shape: vec![n, ad],
                    data: actions,
                },
                rewards: F32Array {
                    shape: vec![n],
                    data: rewards,
                },
                next_obs: F32Array {
                    shape: vec![n, od],
                    data: next_obs,
                },
                terminal,
                truncated,
                groups,
                neighbours: vec![],
            },
        )
}

fn experience() -> impl Strategy<Value = ExperienceBatch> {
    (1u32..12, 1u32..8, 1u32..4, 1usize..4).prop_flat_map(|(n, od, ad, k)| {
        (
            name(),
            any::<u64>(),
            any::<u32>(),
            any::<u64>(),
            any::<u64>(),
            prop::collection::vec(step(n, od, ad), k),
        )
            .prop_map(move |(actor, seq, env, episode, policy_version, steps)| {
                ExperienceBatch {
                    schema: SCHEMA,
                    actor,
                    seq,
                    env,
                    episode,
                    policy_version,
                    n_agents: n,
                    obs_dim: od,
                    act_dim: ad,
                    steps,
                }
            })
    })
}

fn delta_q() -> impl Strategy<Value = DeltaQBatch> {
    (0u32..10, 1u32..16).prop_flat_map(|(k, d)| {
        (
            name(),
            any::<u64>(),
            any::<u64>(),
            floats((k * d) as usize),
            floats(k as usize),
        )
            .prop_map(
                move |(actor, episode, policy_version, thoughts, dq)| DeltaQBatch {
                    schema: SCHEMA,
                    actor,
                    episode,
                    policy_version,
                    thought_dim: d,
                    thoughts: F32Array {
                        shape: vec![k, d],
                        data: thoughts,
                    },
                    delta_q: F32Array {
                        shape: vec![k],
                        data: dq,
                    },
                },
            )
    })
}

fn tensor() -> impl Strategy<Value = NamedTensor> {
    prop::collection::vec(1u32..5, 1..4).prop_flat_map(|shape| {
        let n = shape.iter().product::<u32>() as usize;
        ("[A-Za-z0-9_.:/-]{1,40}", floats(n)).prop_map(move |(name, data)| NamedTensor {
            name,
            shape: shape.clone(),
            data,
        })
    })
}

fn weights() -> impl Strategy<Value = Weights> {
    (
        any::<u64>(),
        name(),
        name(),
        prop::collection::vec(tensor(), 1..5),
    )
        .prop_map(|(v, method, team, tensors)| {
            let mut seen = std::collections::HashSet::new();
            let tensors = tensors
                .into_iter()
                .filter(|t| seen.insert(t.name.clone()))
                .collect();
            Weights::new(v, method, team, tensors)
        })
}

fn finite() -> impl Strategy<Value = f64> {
    prop::num::f64::NORMAL | prop::num::f64::ZERO
}

fn actor_status() -> impl Strategy<Value = ActorStatus> {
    (
        name(),
        any::<u64>(),
        any::<u64>(),
        finite(),
        prop::collection::btree_map("[a-z_.]{1,20}", finite(), 0..5),
        any::<u64>(),
        any::<bool>(),
    )
        .prop_map(
            |(actor, steps, episodes, recent_return, metrics, version_in_use, waiting)| {
                ActorStatus {
                    schema: SCHEMA,
                    actor,
                    steps,
                    episodes,
                    recent_return,
                    metrics,
                    version_in_use,
                    waiting,
                    finished: vec![],
                    view_frames: steps / 7,
                }
            },
        )
}

fn learner_status() -> impl Strategy<Value = LearnerStatus> {
    let counts =
        (any::<u64>(), any::<u64>(), any::<u64>()).prop_map(|(batches, steps, last_seq)| {
            ActorCounts {
                batches,
                steps,
                last_seq,
            }
        });
    (
        any::<[u64; 4]>(),
        prop::collection::btree_map(name(), counts, 0..4),
        0.0f64..1e6,
        0.0f64..1e6,
        prop::collection::btree_map("[a-z_]{1,12}", any::<u64>(), 0..4),
        any::<u64>(),
        any::<[u64; 4]>(),
        any::<bool>(),
    )
        .prop_map(
            |(
                [version, updates, a, b],
                per_actor,
                updates_per_s,
                steps_per_s,
                rejected,
                allowed_steps,
                [env_steps, episodes, seq_gaps, attention_updates],
                warming_up,
            )| LearnerStatus {
                schema: SCHEMA,
                version,
                updates,
                buffer_fill: a.min(b),
                buffer_capacity: a.max(b),
                per_actor,
                updates_per_s,
                steps_per_s,
                rejected,
                allowed_steps,
                env_steps,
                episodes,
                warming_up,
                seq_gaps,
                attention_updates,
                losses: std::collections::BTreeMap::from([(
                    "critic_loss".to_owned(),
                    steps_per_s / 3.0,
                )]),
            },
        )
}

fn round_trips<M: Message + PartialEq + std::fmt::Debug>(m: &M) -> Result<(), TestCaseError> {
    m.validate()
        .map_err(|e| TestCaseError::fail(format!("generated message invalid: {e}")))?;
    let bytes = encode(m);
    let back: M = decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&back, m);
    prop_assert_eq!(encode(&back), bytes);
    Ok(())
}

/// Decoding `bytes` as every message type returns, never panics, and whatever it accepts is valid
/// and re-encodes to something that decodes the same.
fn decode_all(bytes: &[u8]) -> Result<(), TestCaseError> {
    fn one<M: Message + PartialEq + std::fmt::Debug>(bytes: &[u8]) -> Result<(), TestCaseError> {
        if let Ok(m) = decode::<M>(bytes) {
            prop_assert!(m.validate().is_ok());
            prop_assert_eq!(decode::<M>(&encode(&m)).ok(), Some(m));
        }
        Ok(())
    }
    one::<ExperienceBatch>(bytes)?;
    one::<DeltaQBatch>(bytes)?;
    one::<Weights>(bytes)?;
    one::<ActorStatus>(bytes)?;
    one::<LearnerStatus>(bytes)
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip(usize, u8),
    Insert(usize, u8),
    Remove(usize),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(i, b)| Mutation::Flip(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        any::<usize>().prop_map(Mutation::Remove),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn mutate(mut bytes: Vec<u8>, mutations: &[Mutation]) -> Vec<u8> {
    for m in mutations {
        if bytes.is_empty() {
            break;
        }
        let len = bytes.len();
        match *m {
            Mutation::Flip(i, b) => bytes[i % len] ^= b,
            Mutation::Insert(i, b) => bytes.insert(i % (len + 1), b),
            Mutation::Remove(i) => {
                bytes.remove(i % len);
            }
            Mutation::Truncate(i) => bytes.truncate(i % len),
        }
    }
    bytes
}

fn any_valid_encoded() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        experience().prop_map(|m| encode(&m)),
        delta_q().prop_map(|m| encode(&m)),
        weights().prop_map(|m| encode(&m)),
        actor_status().prop_map(|m| encode(&m)),
        learner_status().prop_map(|m| encode(&m)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn experience_round_trips(m in experience()) { round_trips(&m)?; }

    #[test]
    fn delta_q_round_trips(m in delta_q()) { round_trips(&m)?; }

    #[test]
    fn weights_round_trip(m in weights()) { round_trips(&m)?; }

    #[test]
    fn actor_status_round_trips(m in actor_status()) { round_trips(&m)?; }

    #[test]
    fn learner_status_round_trips(m in learner_status()) { round_trips(&m)?; }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        decode_all(&bytes)?;
    }

    #[test]
    fn mutated_messages_never_panic(bytes in any_valid_encoded(), mutations in prop::collection::vec(mutation(), 1..6)) {
        decode_all(&mutate(bytes, &mutations))?;
    }
}

#[test]
fn msgpack_prefixes_of_huge_lengths_fail_fast() {
    // array32 / map32 / bin32 headers claiming 4 GiB with nothing behind them must not allocate it.
    for head in [
        &[0xddu8, 0xff, 0xff, 0xff, 0xff][..],
        &[0xdf, 0xff, 0xff, 0xff, 0xff],
        &[0xc6, 0xff, 0xff, 0xff, 0xff],
    ] {
        decode_all(head).unwrap();
        assert!(decode::<ExperienceBatch>(head).is_err());
    }
    // Deep nesting inside an unknown field is cut off by the depth limit, not the stack.
    let mut deep = vec![0x81, 0xa1, b'x'];
    deep.extend(std::iter::repeat_n(0x91u8, 100_000));
    deep.push(0xc0);
    assert_eq!(
        decode::<ActorStatus>(&deep).unwrap_err().reason(),
        "malformed"
    );
}
