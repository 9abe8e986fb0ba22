//! `learner/update_2560`: one full learner update at B = 2560 agent samples (navigation sizes:
//! obs 32, act 2), 640 of them in 160 groups of 4 through the channel, the rest acting alone —
//! both phases (critic TD step and actor step each), soft targets, Adam.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use atoc_learner::batch::split;
use atoc_learner::replay::JointStep;
use atoc_learner::{Hyper, TeamTrainer};
use atoc_model::{Group, Method, ModelConfig};

const AGENTS: usize = 64;
const STEPS: usize = 40; // 40 joint steps x 64 agents = 2560 rows
const OBS: usize = 32;

/// Joint steps with 4 groups of 4 each: 160 groups, 640 communicating rows in all.
fn joint_steps(rng: &mut StdRng) -> Vec<JointStep> {
    (0..STEPS)
        .map(|_| {
            let mut v = |n: usize| (0..n).map(|_| rng.random_range(-1.0..1.0)).collect::<Vec<f32>>().into_boxed_slice();
            let groups = (0..4).map(|g| Group { initiator: 4 * g, members: (4 * g..4 * g + 4).collect() }).collect();
            JointStep { obs: v(AGENTS * OBS), actions: v(AGENTS * 2), rewards: v(AGENTS), next_obs: v(AGENTS * OBS), terminal: false, groups }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    // As the learner process does at start (learner::run).
    atoc_learner::allocator::keep_freed_memory();
    let mut rng = StdRng::seed_from_u64(1);
    let steps = joint_steps(&mut rng);
    let refs: Vec<&JointStep> = steps.iter().collect();
    let batch = split(&refs, Method::Atoc, AGENTS, OBS, 2);
    let dev = atoc_model::cpu_device();
    let mut t = TeamTrainer::new("agents", Method::Atoc, ModelConfig::new(OBS, 2), Hyper::default(), &dev);
    let mut g = c.benchmark_group("learner");
    g.sample_size(20).measurement_time(std::time::Duration::from_secs(15));
    g.bench_function("update_2560", |b| b.iter(|| t.update(&batch)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
