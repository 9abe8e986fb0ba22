//! `learner/update_2560`: one full learner update at B = 2560 agent samples (navigation sizes:
//! obs 32, act 2), 640 of them in 160 groups of 4 through the channel, the rest acting alone —
//! both phases (critic TD step and actor step each), soft targets, Adam.
//!
//! `learner/update_n50_overlapping`: the same update on a minibatch shaped like a real N=50
//! navigation run's: 52 joint steps of 50 agents, initiators drawn with p = 0.45 (where the
//! attention unit sits early in training), each taking its 3 nearest agents, so groups overlap
//! and the channel runs several waves.
//!
//! `learner/update_n50_neighbours`: that minibatch with the neighbours critic
//! (`net.critic = "neighbours"`): each agent's critic also sees its 3 nearest agents'
//! observations and actions, the same 3 that form its field.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use atoc_learner::batch::split;
use atoc_learner::replay::JointStep;
use atoc_learner::{Hyper, TeamTrainer};
use atoc_model::{CommPlan, CriticKind, Group, Method, ModelConfig, form_groups};

const AGENTS: usize = 64;
const STEPS: usize = 40; // 40 joint steps x 64 agents = 2560 rows
const OBS: usize = 32;

/// Joint steps with 4 groups of 4 each: 160 groups, 640 communicating rows in all.
fn joint_steps(rng: &mut StdRng) -> Vec<JointStep> {
    (0..STEPS)
        .map(|_| {
            let mut v = |n: usize| {
                (0..n)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect::<Vec<f32>>()
                    .into_boxed_slice()
            };
            let groups = (0..4)
                .map(|g| Group {
                    initiator: 4 * g,
                    members: (4 * g..4 * g + 4).collect(),
                })
                .collect();
            JointStep {
                obs: v(AGENTS * OBS),
                actions: v(AGENTS * 2),
                rewards: v(AGENTS),
                next_obs: v(AGENTS * OBS),
                terminal: false,
                groups,
                neighbours: Box::new([]),
            }
        })
        .collect()
}

/// Groups as an actor forms them: agents uniform in the arena, field = the 3 nearest others.
/// Also returns those fields as the neighbours critic's slots, `[n * 3]`.
fn overlapping_groups(rng: &mut StdRng, n: usize, p: f32) -> (Vec<Group>, Box<[u32]>) {
    let pos: Vec<(f32, f32)> = (0..n)
        .map(|_| (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)))
        .collect();
    let fields: Vec<Vec<(usize, f32)>> = (0..n)
        .map(|i| {
            let mut d: Vec<(usize, f32)> = (0..n)
                .filter(|&j| j != i)
                .map(|j| (j, (pos[i].0 - pos[j].0).hypot(pos[i].1 - pos[j].1)))
                .collect();
            d.sort_by(|a, b| a.1.total_cmp(&b.1));
            d.truncate(3);
            d
        })
        .collect();
    let probs = vec![p; n];
    let initiators: Vec<bool> = (0..n).map(|_| rng.random::<f32>() < p).collect();
    let slots = fields.iter().flatten().map(|&(j, _)| j as u32).collect();
    (form_groups(&probs, &initiators, &fields, 3), slots)
}

/// 52 joint steps of 50 agents, with the neighbour slots filled.
fn n50_steps(rng: &mut StdRng) -> Vec<JointStep> {
    (0..52)
        .map(|_| {
            let (groups, neighbours) = overlapping_groups(rng, 50, 0.45);
            let mut v = |k: usize| {
                (0..k)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect::<Vec<f32>>()
                    .into_boxed_slice()
            };
            JointStep {
                obs: v(50 * OBS),
                actions: v(50 * 2),
                rewards: v(50),
                next_obs: v(50 * OBS),
                terminal: false,
                groups,
                neighbours,
            }
        })
        .collect()
}

fn trainer(cfg: ModelConfig) -> TeamTrainer {
    let dev = atoc_model::cpu_device();
    TeamTrainer::new("agents", Method::Atoc, cfg, Hyper::default(), 1, &dev)
}

fn bench(c: &mut Criterion) {
    // As the learner process does at start (learner::run).
    atoc_learner::allocator::keep_freed_memory();
    let mut rng = StdRng::seed_from_u64(1);
    let steps = joint_steps(&mut rng);
    let refs: Vec<&JointStep> = steps.iter().collect();
    let batch = split(&refs, Method::Atoc, AGENTS, OBS, 2, 0);
    let mut t = trainer(ModelConfig::new(OBS, 2));
    let mut g = c.benchmark_group("learner");
    g.sample_size(20)
        .measurement_time(std::time::Duration::from_secs(15));
    g.bench_function("update_2560", |b| b.iter(|| t.update(&batch)));

    let with_slots = n50_steps(&mut rng);
    let steps: Vec<JointStep> = with_slots
        .iter()
        .map(|s| JointStep {
            neighbours: Box::new([]),
            ..s.clone()
        })
        .collect();
    let refs: Vec<&JointStep> = steps.iter().collect();
    let batch = split(&refs, Method::Atoc, 50, OBS, 2, 0);
    if let CommPlan::Groups(plan) = CommPlan::groups(&batch.comm.groups, batch.comm.rows) {
        let slots: usize = batch.comm.groups.iter().map(|g| g.members.len()).sum();
        eprintln!(
            "n50_overlapping: {} rows, {} communicating, {} groups, {slots} group slots, {} waves",
            batch.solo.rows + batch.comm.rows,
            batch.comm.rows,
            batch.comm.groups.len(),
            plan.n_waves()
        );
    }
    g.bench_function("update_n50_overlapping", |b| b.iter(|| t.update(&batch)));

    let cfg = ModelConfig {
        critic: CriticKind::Neighbours,
        ..ModelConfig::new(OBS, 2)
    };
    let slots = cfg.critic_slots();
    let mut t = trainer(cfg);
    let refs: Vec<&JointStep> = with_slots.iter().collect();
    let batch = split(&refs, Method::Atoc, 50, OBS, 2, slots);
    g.bench_function("update_n50_neighbours", |b| b.iter(|| t.update(&batch)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
