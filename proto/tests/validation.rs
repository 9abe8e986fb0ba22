//! Each validation rule refuses what it should, with an error that names the field and the rule.

mod common;

use atoc_proto::{
    DeltaQBatch, ExperienceBatch, Group, Message, ProtoError, SCHEMA, ViewFrame, Weights, decode,
    decode_from, encode, encode_checked, keys, limits, validate_label, validate_name,
};
use common::*;

fn refuse<M: Message + std::fmt::Debug>(m: &M) -> ProtoError {
    let bytes = encode(m);
    let err = decode::<M>(&bytes).expect_err("message should be refused");
    // Compared as text: a NonFinite error holds a NaN, which is never == itself.
    assert_eq!(
        encode_checked(m)
            .expect_err("sender should refuse too")
            .to_string(),
        err.to_string()
    );
    err
}

#[test]
fn valid_messages_pass() {
    experience("a0", 0, 5, 4, 2, 3).validate().unwrap();
    delta_q("a0", 3, 8).validate().unwrap();
    delta_q("a0", 0, 8).validate().unwrap();
    weights(1, 10).validate().unwrap();
    actor_status("a0").validate().unwrap();
    learner_status().validate().unwrap();
}

#[test]
fn other_schema_names_both_versions() {
    let mut m = experience("a0", 0, 3, 2, 2, 1);
    m.schema = 2;
    let err = refuse(&m);
    assert_eq!(
        err,
        ProtoError::Schema {
            message: "ExperienceBatch",
            found: 2,
            expected: SCHEMA
        }
    );
    let text = err.to_string();
    assert!(
        text.contains("schema 2") && text.contains("schema 1"),
        "{text}"
    );
}

#[test]
fn other_schema_wins_over_missing_fields() {
    // A future schema whose fields we do not know: report the version, not a missing field.
    let bytes = rmp_map(&[("schema", 7u16)]);
    let err = decode::<Weights>(&bytes).unwrap_err();
    assert_eq!(
        err,
        ProtoError::Schema {
            message: "Weights",
            found: 7,
            expected: SCHEMA
        }
    );
}

fn rmp_map(entries: &[(&str, u16)]) -> Vec<u8> {
    let map: std::collections::BTreeMap<&str, u16> = entries.iter().copied().collect();
    rmp_serde::to_vec_named(&map).unwrap()
}

#[test]
fn obs_shape_must_match_header() {
    let mut m = experience("a0", 0, 3, 4, 2, 2);
    m.steps[1].obs = atoc_proto::F32Array::new(vec![3, 5], vec![0.0; 15]).unwrap();
    match refuse(&m) {
        ProtoError::Shape {
            field,
            found,
            expected,
        } => {
            assert_eq!(field, "steps[1].obs.shape");
            assert_eq!(found, vec![3, 5]);
            assert_eq!(expected, vec![3, 4]);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn data_length_must_match_shape() {
    let mut m = experience("a0", 0, 3, 4, 2, 1);
    m.steps[0].rewards.data.pop();
    assert!(
        matches!(refuse(&m), ProtoError::Shape { field, .. } if field == "steps[0].rewards.data")
    );
}

#[test]
fn nan_and_inf_are_refused_with_position() {
    let mut m = experience("a0", 0, 3, 4, 2, 2);
    m.steps[1].next_obs.data[5] = f32::NAN;
    match refuse(&m) {
        ProtoError::NonFinite { field, index, .. } => {
            assert_eq!(field, "steps[1].next_obs.data");
            assert_eq!(index, 5);
        }
        other => panic!("{other:?}"),
    }
    let mut d = delta_q("a0", 3, 2);
    d.delta_q.data[2] = f32::NEG_INFINITY;
    assert!(
        matches!(refuse(&d), ProtoError::NonFinite { field, index: 2, .. } if field == "delta_q.data")
    );
}

fn with_groups(groups: Vec<Group>) -> ExperienceBatch {
    let mut m = experience("a0", 0, 4, 2, 2, 1);
    m.steps[0].groups = groups;
    m
}

#[test]
fn group_rules() {
    let g = |initiator, members: &[u32]| Group {
        initiator,
        members: members.to_vec(),
    };
    let cases = [
        (vec![g(1, &[0, 1])], "initiator must come first"),
        (vec![g(0, &[0, 4])], "members[1] = 4 is not < n_agents = 4"),
        (vec![g(4, &[4])], "initiator 4 is not < n_agents = 4"),
        (vec![g(0, &[0, 2, 2])], "agent 2 appears twice"),
        (
            vec![g(0, &[0, 1]), g(0, &[0, 3])],
            "agent 0 already initiated",
        ),
    ];
    for (groups, needle) in cases {
        match refuse(&with_groups(groups.clone())) {
            ProtoError::Group { field, detail } => {
                assert!(field.starts_with("steps[0].groups["), "{field}");
                assert!(detail.contains(needle), "{groups:?}: {detail}");
            }
            other => panic!("{groups:?}: {other:?}"),
        }
    }
    let empty = with_groups(vec![g(2, &[])]);
    assert!(
        matches!(refuse(&empty), ProtoError::OutOfRange { field, value: 0, .. } if field.ends_with("members.len"))
    );
    // Overlapping groups with distinct initiators are legal: agents can be in several groups.
    with_groups(vec![g(0, &[0, 1, 2]), g(3, &[3, 1, 0])])
        .validate()
        .unwrap();
}

#[test]
fn counts_outside_limits() {
    let mut m = experience("a0", 0, 3, 2, 2, 1);
    m.n_agents = limits::MAX_AGENTS + 1;
    assert!(
        matches!(refuse(&m), ProtoError::OutOfRange { field, max, .. } if field == "n_agents" && max == 4096)
    );
    let mut m = experience("a0", 0, 3, 2, 2, 1);
    m.steps.clear();
    assert!(matches!(refuse(&m), ProtoError::OutOfRange { field, .. } if field == "steps.len"));
    let mut m = experience("a0", 0, 1, 1, 1, 1);
    m.steps = vec![m.steps[0].clone(); limits::MAX_STEPS_PER_BATCH + 1];
    assert!(
        matches!(refuse(&m), ProtoError::OutOfRange { field, value: 1025, .. } if field == "steps.len")
    );
    let mut m = experience("a0", 0, 3, 2, 2, 1);
    m.obs_dim = 0;
    assert!(
        matches!(refuse(&m), ProtoError::OutOfRange { field, min: 1, .. } if field == "obs_dim")
    );
}

#[test]
fn names_follow_the_charset() {
    validate_name("actor", "actor-0_A").unwrap();
    for bad in ["", "a/b", "a*", "a b", "é", &"x".repeat(65)] {
        let err = validate_name("actor", bad).unwrap_err();
        assert!(
            matches!(&err, ProtoError::Name { kind, .. } if kind == "actor"),
            "{bad:?}"
        );
        assert!(err.to_string().contains("[A-Za-z0-9_-]"), "{err}");
    }
    validate_label("tensor", "actor.mu1/weight:0").unwrap();
    assert!(validate_label("tensor", "w eight").is_err());
    let mut m = experience("bad actor", 0, 3, 2, 2, 1);
    assert!(matches!(refuse(&m), ProtoError::Name { kind, .. } if kind == "actor"));
    m.actor = "ok".into();
    m.validate().unwrap();
}

#[test]
fn weights_rules() {
    let mut w = weights(1, 6);
    w.checksum ^= 1;
    assert!(matches!(refuse(&w), ProtoError::Checksum { .. }));
    let mut w = weights(1, 6);
    w.tensors[1].name = w.tensors[0].name.clone();
    w.checksum = Weights::compute_checksum(&w.tensors);
    assert!(
        matches!(refuse(&w), ProtoError::Duplicate { value, .. } if value == "actor.mu1.weight")
    );
    let mut w = weights(1, 6);
    w.tensors[0].shape = vec![3, 3];
    assert!(
        matches!(refuse(&w), ProtoError::Shape { field, .. } if field.starts_with("tensors[0]"))
    );
    let mut w = weights(1, 6);
    w.tensors[0].data[1] = f32::INFINITY;
    w.checksum = Weights::compute_checksum(&w.tensors);
    assert!(matches!(refuse(&w), ProtoError::NonFinite { index: 1, .. }));
    let w = Weights::new(1, "atoc", "agents", vec![]);
    assert!(matches!(refuse(&w), ProtoError::OutOfRange { field, .. } if field == "tensors.len"));
}

#[test]
fn checksum_is_zlib_crc32_of_the_data_bytes() {
    // crc32("123456789") = 0xCBF43926 is the standard check value; as LE f32 bytes we can only
    // feed multiples of 4, so check the empty stream and a known 4-byte value instead.
    assert_eq!(Weights::compute_checksum(&[]), 0);
    let t = atoc_proto::NamedTensor {
        name: "t".into(),
        shape: vec![1],
        data: vec![f32::from_le_bytes(*b"1234")],
    };
    // zlib.crc32(b"1234") == 0x9be3e0a3
    assert_eq!(Weights::compute_checksum(&[t]), 0x9be3_e0a3);
}

#[test]
fn status_rules() {
    let mut s = actor_status("a0");
    s.recent_return = f64::NAN;
    assert!(matches!(refuse(&s), ProtoError::NonFinite { field, .. } if field == "recent_return"));
    let mut s = actor_status("a0");
    s.metrics.insert("bad metric".into(), 1.0);
    assert!(matches!(refuse(&s), ProtoError::Name { kind, .. } if kind == "metric"));
    let mut l = learner_status();
    l.buffer_fill = l.buffer_capacity + 1;
    assert!(matches!(refuse(&l), ProtoError::OutOfRange { field, .. } if field == "buffer_fill"));
    let mut l = learner_status();
    l.steps_per_s = -1.0;
    assert!(matches!(refuse(&l), ProtoError::Invalid { field, .. } if field == "steps_per_s"));
}

#[test]
fn message_must_match_its_key() {
    let m = experience("a0", 0, 3, 2, 2, 1);
    let bytes = encode(&m);
    decode_from::<ExperienceBatch>(&keys::experience("run", "agents", "a0"), &bytes).unwrap();
    let err = decode_from::<ExperienceBatch>(&keys::experience("run", "agents", "a1"), &bytes)
        .unwrap_err();
    assert_eq!(err.reason(), "key");
    let d = delta_q("a0", 1, 2);
    assert!(decode_from::<DeltaQBatch>(&keys::dq("run", "agents", "a9"), &encode(&d)).is_err());
}

#[test]
fn garbage_is_malformed_and_names_the_message() {
    let err = decode::<ExperienceBatch>(b"\xc1garbage").unwrap_err();
    assert_eq!(err.reason(), "malformed");
    assert!(err.to_string().contains("ExperienceBatch"), "{err}");
    // A weights payload is not an experience batch.
    let err = decode::<ExperienceBatch>(&encode(&weights(1, 3))).unwrap_err();
    assert_eq!(err.reason(), "malformed");
}

#[test]
fn f32_data_must_be_bin_of_whole_floats() {
    // Hand-built {shape: [1], data: bin(3 bytes)} inside a DeltaQBatch is refused, not truncated.
    let mut d = delta_q("a0", 1, 1);
    d.thoughts.data = vec![1.0];
    let mut bytes = encode(&d);
    let needle = [0xc4u8, 4, 0, 0, 0x80, 0x3f]; // bin8 len 4 = 1.0f32 LE
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("thoughts bin present");
    bytes[at + 1] = 3;
    bytes.remove(at + 2);
    let err = decode::<DeltaQBatch>(&bytes).unwrap_err();
    assert!(err.to_string().contains("multiple of 4"), "{err}");
}

#[test]
fn stream_keys_parse_back() {
    let key = keys::experience("run-1", "prey", "actor_3");
    let k = keys::parse_stream_key(&key).unwrap();
    assert_eq!(
        (k.run, k.stream, k.team, k.actor),
        ("run-1", "exp", "prey", "actor_3")
    );
    assert_eq!(
        keys::parse_stream_key(&keys::dq("r", "t", "a"))
            .unwrap()
            .stream,
        "dq"
    );
    assert!(keys::parse_stream_key("atoc/r/weights/t").is_err());
    assert!(keys::parse_stream_key("atoc/r/exp/t/a/extra").is_err());
    assert_eq!(keys::experience_all("r"), "atoc/r/exp/**");
    assert_eq!(keys::weights("r", "agents"), "atoc/r/weights/agents");
    assert_eq!(keys::actor_status("r", "a0"), "atoc/r/status/actor/a0");
    assert_eq!(keys::learner_status("r"), "atoc/r/status/learner");
    assert_eq!(keys::alive("r", "a0"), "atoc/r/alive/a0");
    assert!(keys::checked(&[("run", "bad/run")], || keys::learner_status("bad/run")).is_err());
}

#[test]
fn neighbour_slots_are_whole_rows_of_other_agents() {
    // experience(actor, seq, n_agents, obs_dim, act_dim, steps): 5 agents, K = 2.
    let mut m = experience("a0", 0, 5, 4, 2, 1);
    m.steps[0].neighbours = vec![1, 2, 0, 5, 4, 1, 2, 0, 3, 5];
    m.validate().unwrap();
    assert_eq!(m.steps[0].neighbour_slots(5), 2);
    let round = decode::<ExperienceBatch>(&encode(&m)).unwrap();
    assert_eq!(round.steps[0].neighbours, m.steps[0].neighbours);

    let mut ragged = m.clone();
    ragged.steps[0].neighbours.pop();
    assert!(refuse(&ragged).to_string().contains("steps[0].neighbours"));
    let mut own = m.clone();
    own.steps[0].neighbours[2] = 1; // agent 1 naming itself
    assert!(refuse(&own).to_string().contains("steps[0].neighbours[2]"));
    let mut past = m.clone();
    past.steps[0].neighbours[0] = 6;
    assert_eq!(refuse(&past).reason(), "invalid");
    let mut wide = m;
    wide.steps[0].neighbours = vec![5; 5 * (limits::MAX_NEIGHBOUR_SLOTS + 1)];
    assert!(refuse(&wide).to_string().contains("K in 0..="));
}

#[test]
fn view_frame_rules() {
    view_frame("a0", 5).validate().unwrap();
    let bad = |f: fn(&mut ViewFrame)| {
        let mut m = view_frame("a0", 5);
        f(&mut m);
        refuse(&m)
    };
    // A method without an attention unit sends no p at all: still valid.
    let mut no_p = view_frame("a0", 5);
    no_p.teams[0].attention = atoc_proto::F32Array::vector(vec![]);
    no_p.validate().unwrap();
    // (how to spoil the frame, the expected reason, the field the error must name)
    type Case = (fn(&mut ViewFrame), &'static str, &'static str);
    let cases: [Case; 9] = [
        (
            |m| m.teams[0].attention.data[2] = 1.5,
            "invalid",
            "teams[0].attention[2]",
        ),
        (
            |m| m.teams[0].attention = atoc_proto::F32Array::vector(vec![0.5; 4]),
            "shape",
            "teams[0].attention",
        ),
        (
            |m| m.teams[0].positions.data[3] = f32::NAN,
            "non_finite",
            "teams[0].positions",
        ),
        (
            |m| m.teams[0].positions.data[0] = 2e4,
            "invalid",
            "teams[0].positions[0]",
        ),
        (
            |m| m.teams[0].groups[0].members = vec![4, 5],
            "group",
            "teams[0].groups[0]",
        ),
        (|m| m.teams[0].radius = 0.0, "invalid", "teams[0].radius"),
        (|m| m.teams.clear(), "out_of_range", "teams.len"),
        (
            |m| m.ball = atoc_proto::F32Array::zeros(vec![2, 3]),
            "out_of_range",
            "ball.shape[0]",
        ),
        (
            |m| m.landmarks.data[5] = -1.0,
            "invalid",
            "landmarks[1].radius",
        ),
    ];
    for (make, reason, field) in cases {
        let err = bad(make);
        assert_eq!(err.reason(), reason, "{err}");
        assert!(err.to_string().contains(field), "{err} should name {field}");
    }
    let m = view_frame("a0", 5);
    let bytes = encode(&m);
    decode_from::<ViewFrame>(&keys::view("r", "a0"), &bytes).unwrap();
    let err = decode_from::<ViewFrame>(&keys::view("r", "a1"), &bytes).unwrap_err();
    assert_eq!(err.reason(), "key");
}
