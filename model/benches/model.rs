//! Criterion benchmarks of the two hot paths: the actor's rollout forward pass and the learner's
//! actor-loss forward+backward.

use atoc_model::{
    ActorNet, Attention, CommPlan, Critic, Group, ModelConfig, cpu_device, on_compute_pool,
    tensor2, to_vec,
};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::hint::black_box;

const OBS: usize = 32;
const ACT: usize = 2;

fn rand_vec(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// `count` disjoint groups of 4 over rows `offset..`, initiator first.
fn groups_of_four(count: usize, offset: usize) -> Vec<Group> {
    (0..count)
        .map(|g| Group::from_members((0..4).map(|k| offset + 4 * g + k).collect()))
        .collect()
}

/// One rollout step for 50 agents: thoughts, attention probabilities, channel (12 groups of 4),
/// actions back as a Vec — what the actor does every env step.
fn infer_50(c: &mut Criterion) {
    let cfg = ModelConfig::new(OBS, ACT);
    let dev = cpu_device();
    let actor = ActorNet::new(&cfg, 1, &dev);
    let attention = Attention::new(&cfg, 3, &dev);
    let mut rng = StdRng::seed_from_u64(1);
    let obs = rand_vec(&mut rng, 50 * OBS);
    let plan = CommPlan::groups(&groups_of_four(12, 0), 50);
    c.bench_function("model/infer_50", |b| {
        // On the compute pool, as the actor runs it (the hop onto the pool is part of the time).
        b.iter(|| {
            on_compute_pool(|| {
                let o = tensor2(&obs, 50, OBS, &dev);
                let h = actor.thoughts(o);
                let p = to_vec(attention.probs(h.clone()));
                let h_tilde = actor.integrate(h.clone(), &plan);
                let a = to_vec(actor.policy(h, h_tilde));
                black_box((p, a))
            })
        })
    });
}

/// The learner's actor step: -Q(o, μ(o)) over 2560 rows, 640 of them in 160 groups of 4.
fn fwd_bwd_2560(c: &mut Criterion) {
    let cfg = ModelConfig::new(OBS, ACT);
    let dev = cpu_device().autodiff();
    let actor = ActorNet::new(&cfg, 1, &dev);
    let critic = Critic::new(&cfg, 2, &dev);
    let mut rng = StdRng::seed_from_u64(2);
    let n = 2560;
    let obs = rand_vec(&mut rng, n * OBS);
    let plan = CommPlan::groups(&groups_of_four(160, 0), n);
    c.bench_function("model/fwd_bwd_2560", |b| {
        b.iter(|| {
            on_compute_pool(|| {
                let o = tensor2(&obs, n, OBS, &dev);
                let loss = critic.q(o.clone(), actor.act(o, &plan)).mean().neg();
                let grads = loss.backward();
                let g = actor
                    .channel
                    .w_hh
                    .val()
                    .grad(&grads)
                    .expect("channel gradient");
                black_box(to_vec(g.sum()))
            })
        })
    });
}

criterion_group!(benches, infer_50, fwd_bwd_2560);
criterion_main!(benches);
