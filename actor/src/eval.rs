//! Test games: deterministic policies (no noise, thresholded attention), one episode per env, all
//! envs stepped together. What `atoc eval` reports and what the learning evidence measures.

use std::collections::BTreeMap;

use anyhow::Result;
use burn::tensor::Device;

use atoc_model::Method;
use atoc_world::ScenarioConfig;

use crate::rollout::{FinishedEpisode, Mode, Rollout, TeamPolicy};
use crate::settings::ActorSettings;

/// Mean and sample standard deviation of each metric over the test games.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricStats {
    pub mean: f64,
    pub std: f64,
}

/// Plays `episodes` test games and returns each finished episode.
// The arguments are the independent knobs of a test game; a struct would only rename them.
#[allow(clippy::too_many_arguments)]
pub fn play(
    scenario: &ScenarioConfig,
    policies: Vec<TeamPolicy>,
    method: Method,
    comm: bool,
    mut settings: ActorSettings,
    episodes: usize,
    seed: u64,
    dev: Device,
) -> Result<Vec<FinishedEpisode>> {
    anyhow::ensure!(episodes >= 1, "episodes = 0: need at least one test game");
    settings.envs = episodes;
    let mut r = Rollout::new(scenario, policies, method, comm, settings, seed, dev)?;
    let mut done = Vec::with_capacity(episodes);
    while done.len() < episodes {
        done.extend(r.step(Mode::Eval)?.finished);
    }
    done.truncate(episodes);
    Ok(done)
}

/// Per metric (the world's metrics plus `return` and `comm_rate` of the first team), mean ± std.
pub fn summarise(episodes: &[FinishedEpisode]) -> BTreeMap<String, MetricStats> {
    let mut cols: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for e in episodes {
        for (k, v) in &e.summary.metrics {
            cols.entry(k.clone()).or_default().push(*v);
        }
        cols.entry("return".into()).or_default().push(e.summary.returns[0]);
        cols.entry("comm_rate".into()).or_default().push(e.comm_rate[0]);
    }
    cols.into_iter()
        .map(|(k, v)| {
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let var = if v.len() > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
            (k, MetricStats { mean, std: var.sqrt() })
        })
        .collect()
}

/// The same test games with uniformly random actions: the floor any learning must beat.
pub fn play_random(scenario: &ScenarioConfig, episodes: usize, seed: u64) -> Result<Vec<FinishedEpisode>> {
    use rand::{Rng, SeedableRng};
    anyhow::ensure!(episodes >= 1, "episodes = 0: need at least one test game");
    let mut world = atoc_world::VecWorld::new(scenario, episodes, seed)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let sizes: Vec<usize> = world.teams().iter().map(|t| episodes * t.n_agents * t.act_dim).collect();
    let mut done = Vec::with_capacity(episodes);
    while done.len() < episodes {
        let actions: Vec<Vec<f32>> = sizes.iter().map(|&n| (0..n).map(|_| rng.random_range(-1.0..=1.0)).collect()).collect();
        for (env, es) in world.step(&actions)?.envs.into_iter().enumerate() {
            if let Some(summary) = es.finished {
                let teams = summary.returns.len();
                done.push(FinishedEpisode { env, summary, comm_rate: vec![0.0; teams], delta_q: vec![Default::default(); teams] });
            }
        }
    }
    done.truncate(episodes);
    Ok(done)
}
