//! The scripted reference policies against the floors (still, random) at the paper's sizes:
//! each script must clear its floors by a wide margin, or the ceiling it stands for is wrong.
//! `cargo test -p atoc-world --release --test scripted -- --nocapture` prints every table.

use atoc_world::{Entity, EpisodeSummary, ScenarioConfig, VecWorld, scripted};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Episodes (envs) per seed, and the seeds: 10 x 3 = 30 episodes per row.
const EPISODES: usize = 10;
const SEEDS: [u64; 3] = [1, 2, 3];

#[derive(Debug, Clone, Copy, PartialEq)]
enum Policy {
    Still,
    Random,
    Scripted,
}

/// Plays one episode in each of `EPISODES` envs seeded `seed`, team `t` acting by
/// `policies[t]`; returns the episode summaries and each env's ball distance at the start
/// (pushball only).
fn play(cfg: &ScenarioConfig, seed: u64, policies: &[Policy]) -> (Vec<EpisodeSummary>, Vec<f64>) {
    let mut world = VecWorld::new(cfg, EPISODES, seed).unwrap();
    let start = (0..EPISODES)
        .filter_map(|e| world.env(e).ball().map(|(p, _)| p.norm() as f64))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut done = Vec::new();
    while done.len() < EPISODES {
        let script = scripted::actions(&world);
        let actions: Vec<Vec<f32>> = script
            .into_iter()
            .zip(policies)
            .map(|(s, p)| match p {
                Policy::Scripted => s,
                Policy::Still => vec![0.0; s.len()],
                Policy::Random => (0..s.len()).map(|_| rng.random_range(-1.0..=1.0)).collect(),
            })
            .collect();
        let out = world.step(&actions).unwrap();
        done.extend(out.envs.into_iter().filter_map(|s| s.finished));
    }
    (done, start)
}

fn metric(e: &EpisodeSummary, name: &str) -> f64 {
    e.metrics.iter().find(|(k, _)| k == name).unwrap().1
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

/// Prints `label: mean ± std` per metric over every seed, and returns the means.
fn report(cfg: &ScenarioConfig, label: &str, policies: &[Policy], names: &[&str]) -> Vec<f64> {
    let runs: Vec<EpisodeSummary> = SEEDS
        .iter()
        .flat_map(|&s| play(cfg, s, policies).0)
        .collect();
    let cells: Vec<(f64, f64)> = names
        .iter()
        .map(|n| mean_std(&runs.iter().map(|e| metric(e, n)).collect::<Vec<_>>()))
        .collect();
    let text: Vec<String> = names
        .iter()
        .zip(&cells)
        .map(|(n, (m, s))| format!("{n} {m:.3} ± {s:.3}"))
        .collect();
    println!(
        "{} {label:>22} ({} episodes): {}",
        cfg.name(),
        runs.len(),
        text.join(", ")
    );
    cells.into_iter().map(|c| c.0).collect()
}

/// The scripts' actions are what `VecWorld::step` takes (one array per team, env-major), finite
/// and inside `[-1, 1]`, in odd cases too: more agents than landmarks, fewer, a ball on target.
#[test]
fn actions_have_the_step_layout_and_range() {
    let cases = [
        ScenarioConfig::navigation(5, 3),
        ScenarioConfig::navigation(3, 5),
        ScenarioConfig::pushball(7),
        ScenarioConfig::predator_prey(4, 2),
    ];
    for cfg in cases {
        let mut world = VecWorld::new(&cfg, 3, 9).unwrap();
        if cfg.name() == "pushball" {
            world
                .env_mut(1)
                .place(Entity::Ball, [0.0, 0.0], [0.0, 0.0])
                .unwrap();
        }
        for _ in 0..cfg.episode_len() + 2 {
            let a = scripted::actions(&world);
            assert_eq!(a.len(), world.teams().len());
            for (team, spec) in a.iter().zip(world.teams()) {
                assert_eq!(team.len(), 3 * spec.n_agents * spec.act_dim);
                assert!(
                    team.iter().all(|x| x.is_finite() && x.abs() <= 1.0),
                    "{team:?}"
                );
            }
            world.step(&a).unwrap();
        }
    }
}

#[test]
fn navigation_script_occupies_most_landmarks_at_n50() {
    let cfg = ScenarioConfig::navigation(50, 50);
    let names = ["occupied_pct", "collisions", "mean_reward"];
    let still = report(&cfg, "still", &[Policy::Still], &names)[0];
    let random = report(&cfg, "random", &[Policy::Random], &names)[0];
    let script = report(&cfg, "scripted", &[Policy::Scripted], &names)[0];
    assert!(script > 90.0, "scripted occupies {script:.1} %");
    assert!(
        script > still.max(random) + 50.0,
        "{script} vs {still}, {random}"
    );
}

#[test]
fn pushball_script_brings_the_ball_to_the_centre_at_n50() {
    let cfg = ScenarioConfig::pushball(50);
    let names = ["score", "final_distance"];
    for p in [Policy::Still, Policy::Random] {
        report(&cfg, &format!("{p:?}").to_lowercase(), &[p], &names);
    }
    let means = report(&cfg, "scripted", &[Policy::Scripted], &names);
    assert!(means[0] > 0.3, "scripted score {:.3}", means[0]);
    for seed in SEEDS {
        let (eps, start) = play(&cfg, seed, &[Policy::Scripted]);
        for (e, d0) in eps.iter().zip(start) {
            let end = metric(e, "final_distance");
            assert!(end < 0.5 * d0, "seed {seed}: ball from {d0:.2} to {end:.2}");
        }
    }
}

#[test]
fn chasing_predators_catch_more_than_random_ones_at_60v20() {
    let cfg = ScenarioConfig::predator_prey(60, 20);
    let names = ["catches", "contact_steps", "predator_score", "prey_score"];
    let all = [Policy::Still, Policy::Random, Policy::Scripted];
    for prey in all {
        let catches: Vec<f64> = all
            .iter()
            .map(|&pred| {
                let label = format!("{pred:?} v {prey:?}").to_lowercase();
                report(&cfg, &label, &[pred, prey], &names)[0]
            })
            .collect();
        let (random, chase) = (catches[1], catches[2]);
        assert!(
            chase > 2.0 * random.max(1.0),
            "prey {prey:?}: chase {chase:.1} vs random {random:.1}"
        );
    }
}
