//! Single-thread step throughput in agent-steps (one agent, one step, observations and rewards
//! included), for the ids the issue names.

use std::time::Duration;

use atoc_world::{NavigationConfig, ScenarioConfig, VecStep, VecWorld};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Distinct action sets cycled through while timing.
const ACTION_SETS: usize = 64;

/// Navigation at N agents and N landmarks in an arena grown to keep the paper's density
/// (50 agents in [-1, 1]^2), so the per-agent cost shows how the step scales with N.
fn navigation_same_density(n: usize) -> ScenarioConfig {
    ScenarioConfig::Navigation(NavigationConfig {
        n_agents: n,
        n_landmarks: n,
        arena: (n as f32 / 50.0).sqrt(),
        ..NavigationConfig::default()
    })
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("world_step");
    g.sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    let cases: Vec<(&str, String, ScenarioConfig, usize)> = vec![
        (
            "navigation",
            "50".into(),
            ScenarioConfig::navigation(50, 50),
            1,
        ),
        (
            "navigation",
            "50x32envs".into(),
            ScenarioConfig::navigation(50, 50),
            32,
        ),
        ("pushball", "50".into(), ScenarioConfig::pushball(50), 1),
        (
            "predator_prey",
            "80".into(),
            ScenarioConfig::predator_prey(60, 20),
            1,
        ),
        (
            "navigation",
            "1000".into(),
            navigation_same_density(1000),
            1,
        ),
        // The paper's arena with 1000 agents: 20x the density, ~8 contacts per agent.
        (
            "navigation",
            "1000dense".into(),
            ScenarioConfig::navigation(1000, 1000),
            1,
        ),
    ];
    for (name, size, cfg, n_envs) in cases {
        let mut world = VecWorld::new(&cfg, n_envs, 1).unwrap();
        let agents: usize = world.teams().iter().map(|t| t.n_agents).sum();
        // Actions as an exploring policy makes them (uniform in [-1, 1] each step, as OU noise
        // around an untrained policy): agents random-walk, meet and collide, episodes reset.
        // A fixed table of action sets is cycled so no random numbers are drawn while timing.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let table: Vec<Vec<Vec<f32>>> = (0..ACTION_SETS)
            .map(|_| {
                world
                    .teams()
                    .iter()
                    .map(|t| {
                        (0..n_envs * t.n_agents * 2)
                            .map(|_| rng.random_range(-1.0..=1.0))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let mut out = VecStep::default();
        let mut k = 0;
        g.throughput(Throughput::Elements((agents * n_envs) as u64));
        g.bench_function(BenchmarkId::new(name, size), |b| {
            b.iter(|| {
                k = (k + 1) % ACTION_SETS;
                world.step_into(&table[k], &mut out).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
