//! Test games: deterministic policies (no noise, thresholded attention), one episode per env, all
//! envs stepped together. What `atoc eval` reports and what the learning evidence measures.

use std::collections::BTreeMap;

use anyhow::Result;
use burn::tensor::Device;

use atoc_model::{ChannelUse, CommPlan, Group, tensor2};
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
pub fn play(
    scenario: &ScenarioConfig,
    policies: Vec<TeamPolicy>,
    comm: bool,
    settings: ActorSettings,
    episodes: usize,
    seed: u64,
    dev: Device,
) -> Result<Vec<FinishedEpisode>> {
    let mut r = test_rollout(scenario, policies, comm, settings, episodes, seed, dev)?;
    let mut done = Vec::with_capacity(episodes);
    while done.len() < episodes {
        done.extend(r.step(Mode::Eval)?.finished);
    }
    done.truncate(episodes);
    Ok(done)
}

/// [`atoc_model::channel_use()`]'s measurements for the first team over the test games of
/// [`play`] (communication on): the states the games visit and the groups in force there. Steps
/// that re-form groups are skipped, since only at the others are the groups held before the step
/// the ones it acts under. Gradients are measured when `dev` (and the policies) are autodiff.
/// `None` when no agent communicated.
pub fn channel_use(
    scenario: &ScenarioConfig,
    policies: Vec<TeamPolicy>,
    settings: ActorSettings,
    episodes: usize,
    seed: u64,
    dev: Device,
) -> Result<Option<ChannelUse>> {
    let period = settings.comm_period;
    let mut r = test_rollout(
        scenario,
        policies,
        true,
        settings,
        episodes,
        seed,
        dev.clone(),
    )?;
    let (n, obs_dim) = (r.world.teams()[0].n_agents, r.world.teams()[0].obs_dim);
    let method = r.policies[0].method;
    let (mut total, mut done, mut step) = (None::<ChannelUse>, 0, 0u64);
    while done < episodes {
        let regroups = method.uses_attention() && r.step_in_episode(0).is_multiple_of(period);
        if !regroups {
            let obs: Vec<f32> = (0..episodes)
                .flat_map(|env| r.world.obs(env, 0).to_vec())
                .collect();
            let groups: Vec<Group> = (0..episodes)
                .flat_map(|env| r.groups(0, env).iter().map(move |g| shifted(g, env * n)))
                .collect();
            let segments = (0..episodes).map(|i| i * n..(i + 1) * n).collect();
            let plan = CommPlan::for_method(method, &groups, segments, episodes * n);
            let obs = tensor2(&obs, episodes * n, obs_dim, &dev);
            let actor = &r.policies[0].nets.actor;
            if let Some(u) = atoc_model::channel_use(actor, obs, &plan, seed + step) {
                total = Some(total.map_or(u, |t| t.merge(u)));
            }
        }
        done += r.step(Mode::Eval)?.finished.len();
        step += 1;
    }
    Ok(total)
}

/// The rollout of `episodes` test games played side by side, one per env.
pub(crate) fn test_rollout(
    scenario: &ScenarioConfig,
    policies: Vec<TeamPolicy>,
    comm: bool,
    mut settings: ActorSettings,
    episodes: usize,
    seed: u64,
    dev: Device,
) -> Result<Rollout> {
    anyhow::ensure!(episodes >= 1, "episodes = 0: need at least one test game");
    settings.envs = episodes;
    Rollout::new(scenario, policies, comm, settings, seed, dev)
}

/// The first blind agent's index in `scenario`'s first team: navigation's relay and compass
/// variants make the last `blind_agents` agents blind; elsewhere nobody is (`usize::MAX`).
pub fn first_blind(scenario: &ScenarioConfig) -> usize {
    match scenario {
        ScenarioConfig::Navigation(nav) => nav.n_agents - nav.blind_agents,
        _ => usize::MAX,
    }
}

/// `g` with every member moved by `offset` rows (one env's group in a stack of envs).
pub(crate) fn shifted(g: &Group, offset: usize) -> Group {
    Group::from_members(g.members.iter().map(|m| m + offset).collect())
}

/// Per metric (the world's metrics plus `return` and `comm_rate` of the first team), mean ± std.
pub fn summarise(episodes: &[FinishedEpisode]) -> BTreeMap<String, MetricStats> {
    let mut cols: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for e in episodes {
        for (k, v) in &e.summary.metrics {
            cols.entry(k.clone()).or_default().push(*v);
        }
        cols.entry("return".into())
            .or_default()
            .push(e.summary.returns[0]);
        cols.entry("comm_rate".into())
            .or_default()
            .push(e.comm_rate[0]);
    }
    cols.into_iter()
        .map(|(k, v)| {
            let (mean, var) = mean_and_variance(&v);
            // One game has no spread to report: the table shows 0 rather than a blank.
            let std = var.unwrap_or(0.0).sqrt();
            (k, MetricStats { mean, std })
        })
        .collect()
}

/// A policy that needs no networks: the floors and the ceiling of the paper's tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Baseline {
    /// Uniform actions in [-1, 1]²: what any learning must beat.
    Random,
    /// Zero actions: agents keep their start (on navigation N=50 this alone occupies ~31 % of
    /// the landmarks, so it is the table's real floor for that metric).
    StayStill,
    /// The hand-written reference of `atoc_world::scripted`, which reads the whole state: what
    /// the task allows in our physics (greedy landmark assignment; pushing from behind the ball;
    /// chasing the nearest prey and fleeing the nearest predator).
    Scripted,
}

/// The same test games with uniformly random actions.
pub fn play_random(
    scenario: &ScenarioConfig,
    episodes: usize,
    seed: u64,
) -> Result<Vec<FinishedEpisode>> {
    play_baseline(scenario, Baseline::Random, episodes, seed)
}

/// The same test games (same world seed as [`play`]) under a network-free baseline policy.
pub fn play_baseline(
    scenario: &ScenarioConfig,
    baseline: Baseline,
    episodes: usize,
    seed: u64,
) -> Result<Vec<FinishedEpisode>> {
    use rand::{Rng, SeedableRng};
    anyhow::ensure!(episodes >= 1, "episodes = 0: need at least one test game");
    let mut world = atoc_world::VecWorld::new(scenario, episodes, seed)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let sizes: Vec<usize> = world
        .teams()
        .iter()
        .map(|t| episodes * t.n_agents * t.act_dim)
        .collect();
    let mut done = Vec::with_capacity(episodes);
    while done.len() < episodes {
        let actions: Vec<Vec<f32>> = match baseline {
            Baseline::Scripted => atoc_world::scripted::actions(&world),
            Baseline::Random => sizes
                .iter()
                .map(|&n| (0..n).map(|_| rng.random_range(-1.0..=1.0)).collect())
                .collect(),
            Baseline::StayStill => sizes.iter().map(|&n| vec![0.0; n]).collect(),
        };
        for (env, es) in world.step(&actions)?.envs.into_iter().enumerate() {
            if let Some(summary) = es.finished {
                let teams = summary.returns.len();
                done.push(FinishedEpisode {
                    env,
                    summary,
                    comm_rate: vec![0.0; teams],
                    delta_q: vec![Default::default(); teams],
                });
            }
        }
    }
    done.truncate(episodes);
    Ok(done)
}

/// Mean of `a − b` per metric over games paired by env (the same start state), with the
/// half-width of its 95 % confidence interval (Student's t, n − 1 degrees of freedom).
pub fn paired_differences(
    a: &[FinishedEpisode],
    b: &[FinishedEpisode],
) -> BTreeMap<String, (f64, f64)> {
    let by_env = |eps: &[FinishedEpisode]| {
        let mut v: Vec<FinishedEpisode> = eps.to_vec();
        v.sort_by_key(|e| e.env);
        v
    };
    let (a, b) = (by_env(a), by_env(b));
    let mut cols: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (x, y) in a.iter().zip(&b) {
        debug_assert_eq!(x.env, y.env);
        let (sx, sy) = (
            summarise(std::slice::from_ref(x)),
            summarise(std::slice::from_ref(y)),
        );
        for (k, v) in &sx {
            if let Some(w) = sy.get(k) {
                cols.entry(k.clone()).or_default().push(v.mean - w.mean);
            }
        }
    }
    cols.into_iter()
        .map(|(k, d)| {
            let (mean, var) = mean_and_variance(&d);
            // One pair gives no interval: NaN says so, where 0 would claim certainty.
            let var = var.unwrap_or(f64::NAN);
            let half = t_975(d.len().saturating_sub(1)) * (var / d.len() as f64).sqrt();
            (k, (mean, half))
        })
        .collect()
}

/// The mean and the sample variance (`None` below two values, where it is undefined).
fn mean_and_variance(v: &[f64]) -> (f64, Option<f64>) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = (v.len() > 1).then(|| v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0));
    (mean, var)
}

/// The 97.5 % quantile of Student's t with `df` degrees of freedom: exact to 30, then the value
/// at the low end of each range (never narrower than the truth).
fn t_975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        31..=40 => 2.042,
        41..=60 => 2.021,
        61..=120 => 2.000,
        _ => 1.980,
    }
}
