//! `codec/experience_25x50`: encode + decode (with validation) of a 25-step batch of 50 agents at
//! navigation sizes (obs 32, act 2), throughput in encoded bytes.

use std::hint::black_box;

use atoc_proto::{
    ExperienceBatch, F32Array, Group, NamedTensor, SCHEMA, Step, Weights, decode, encode,
};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn floats(seed: usize, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| ((seed * 7919 + i) as f32 * 0.001).sin())
        .collect()
}

fn batch(steps: usize, n: u32, obs_dim: u32, act_dim: u32) -> ExperienceBatch {
    let (nu, od, ad) = (n as usize, obs_dim as usize, act_dim as usize);
    let step = |s: usize| Step {
        obs: F32Array::new(vec![n, obs_dim], floats(s, nu * od)).unwrap(),
        actions: F32Array::new(vec![n, act_dim], floats(s + 1, nu * ad)).unwrap(),
        rewards: F32Array::vector(floats(s + 2, nu)),
        next_obs: F32Array::new(vec![n, obs_dim], floats(s + 3, nu * od)).unwrap(),
        terminal: false,
        truncated: s + 1 == steps,
        // About a fifth of the agents initiate a group of 4, as ATOC does once trained.
        groups: (0..n / 5)
            .map(|g| {
                let init = g * 5;
                Group {
                    initiator: init,
                    members: vec![init, (init + 1) % n, (init + 2) % n, (init + 3) % n],
                }
            })
            .collect(),
        neighbours: vec![],
    };
    ExperienceBatch {
        schema: SCHEMA,
        actor: "actor-0".into(),
        seq: 1,
        env: 0,
        episode: 3,
        policy_version: 7,
        n_agents: n,
        obs_dim,
        act_dim,
        steps: (0..steps).map(step).collect(),
    }
}

fn weights(bytes: usize) -> Weights {
    let n = bytes / 4;
    Weights::new(
        1,
        "atoc",
        "agents",
        vec![NamedTensor {
            name: "w".into(),
            shape: vec![n as u32],
            data: floats(0, n),
        }],
    )
}

fn codec(c: &mut Criterion) {
    let m = batch(25, 50, 32, 2);
    let encoded = encode(&m);
    let mut group = c.benchmark_group("codec");
    group.throughput(Throughput::Bytes(encoded.len() as u64));
    group.bench_function("experience_25x50", |b| {
        b.iter(|| decode::<ExperienceBatch>(&encode(black_box(&m))).unwrap())
    });
    group.bench_function("experience_25x50_encode", |b| {
        b.iter(|| encode(black_box(&m)))
    });
    group.bench_function("experience_25x50_decode", |b| {
        b.iter(|| decode::<ExperienceBatch>(black_box(&encoded)).unwrap())
    });
    let w = weights(1 << 20);
    group.throughput(Throughput::Bytes(encode(&w).len() as u64));
    group.bench_function("weights_1mib", |b| {
        b.iter(|| decode::<Weights>(&encode(black_box(&w))).unwrap())
    });
    group.finish();
}

criterion_group!(benches, codec);
criterion_main!(benches);
