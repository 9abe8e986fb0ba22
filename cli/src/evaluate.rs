//! `atoc eval`: test games with a checkpoint (or an untrained / random policy for comparison) and
//! the scenario's metrics as a table, mean ± std over the games.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use atoc_actor::TeamPolicy;
use atoc_actor::eval::{Baseline, MetricStats, paired_differences, play, play_baseline, summarise};
use atoc_actor::rollout::FinishedEpisode;
use atoc_model::TeamNets;

use crate::config::{ConfigArgs, RunConfig};

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A run directory (uses its newest checkpoint) or one checkpoint directory.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Test games.
    #[arg(long, default_value_t = 30)]
    pub episodes: usize,
    /// Switch communication off at test time ("ATOC w/o comm").
    #[arg(long)]
    pub no_comm: bool,
    /// trained (the checkpoint), untrained (fresh networks), random (uniform actions) or still
    /// (zero actions: the floor of every table).
    #[arg(long, value_enum, default_value_t = PolicyKind::Trained)]
    pub policy: PolicyKind,
    /// Play the same games with communication on and off and print each metric's paired
    /// difference (on − off) with its 95 % confidence interval.
    #[arg(long, conflicts_with_all = ["no_comm", "against"])]
    pub paired: bool,
    /// Play the same games with a second checkpoint and print the paired difference
    /// (--checkpoint − --against) with its 95 % confidence interval.
    #[arg(long)]
    pub against: Option<PathBuf>,
    /// Seed of the test worlds (the same seed gives the same games for every policy).
    #[arg(long, default_value_t = 1000)]
    pub eval_seed: u64,
    /// Also write the table as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Run config for untrained/random policies (with a checkpoint, its own config is used;
    /// --agents still applies, e.g. --agents 100 for the paper's transfer test).
    #[command(flatten)]
    pub config: ConfigArgs,
}

/// What plays the test games.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyKind {
    Trained,
    Untrained,
    Random,
    Still,
}

pub fn run(a: EvalArgs) -> Result<()> {
    anyhow::ensure!(
        (1..=10_000).contains(&a.episodes),
        "--episodes {} is invalid: must be in 1..=10000",
        a.episodes
    );
    let ckpt = a
        .checkpoint
        .as_deref()
        .map(resolve_checkpoint)
        .transpose()?;
    if a.policy == PolicyKind::Trained && ckpt.is_none() {
        bail!("--policy trained needs --checkpoint");
    }
    let cfg = eval_config(&a, ckpt.as_deref())?;
    let episodes = games(&a, &cfg, ckpt.as_deref(), !a.no_comm)?;
    let table = summarise(&episodes);
    print_table(&cfg, &a, ckpt.as_deref(), &table);
    let mut json: serde_json::Map<String, serde_json::Value> = table
        .iter()
        .map(|(k, s)| (k.clone(), serde_json::json!({"mean": s.mean, "std": s.std})))
        .collect();
    let other = if a.paired {
        Some((
            "communication off",
            games(&a, &cfg, ckpt.as_deref(), false)?,
        ))
    } else if let Some(b) = &a.against {
        let b_ckpt = resolve_checkpoint(b)?;
        let b_cfg = eval_config(&a, Some(&b_ckpt))?;
        anyhow::ensure!(
            b_cfg.scenario == cfg.scenario,
            "--against {}: its scenario differs from --checkpoint's, the games would not be the same",
            b.display()
        );
        Some(("--against", games(&a, &b_cfg, Some(&b_ckpt), !a.no_comm)?))
    } else {
        None
    };
    if let Some((label, b)) = other {
        let diff = paired_differences(&episodes, &b);
        print_paired(label, &diff);
        json.insert(
            "paired_difference".into(),
            diff.iter()
                .map(|(k, (m, h))| (k.clone(), serde_json::json!({"mean": m, "ci95": h})))
                .collect(),
        );
    }
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// The checkpoint's own run config (or the command line's, without one), with `--agents` applied.
fn eval_config(a: &EvalArgs, ckpt: Option<&Path>) -> Result<RunConfig> {
    let mut cfg = match ckpt {
        Some(dir) => run_config_of(dir)?,
        None => a.config.resolve()?,
    };
    if let Some(n) = a.config.agents {
        cfg.scenario = cfg.scenario.with_agents(n);
        cfg.scenario.validate()?;
    }
    Ok(cfg)
}

/// The test games of `a.policy`, the same worlds (`--eval-seed`) whatever plays them.
fn games(
    a: &EvalArgs,
    cfg: &RunConfig,
    ckpt: Option<&Path>,
    comm: bool,
) -> Result<Vec<FinishedEpisode>> {
    let dev = atoc_model::cpu_device();
    match a.policy {
        PolicyKind::Random => {
            play_baseline(&cfg.scenario, Baseline::Random, a.episodes, a.eval_seed)
        }
        PolicyKind::Still => {
            play_baseline(&cfg.scenario, Baseline::StayStill, a.episodes, a.eval_seed)
        }
        PolicyKind::Trained | PolicyKind::Untrained => {
            let policies =
                load_policies(cfg, ckpt.filter(|_| a.policy == PolicyKind::Trained), &dev)?;
            play(
                &cfg.scenario,
                policies,
                cfg.method,
                comm,
                cfg.actor.clone(),
                a.episodes,
                a.eval_seed,
                dev,
            )
        }
    }
}

fn print_paired(label: &str, diff: &std::collections::BTreeMap<String, (f64, f64)>) {
    println!("paired difference over the same games (this − {label}), mean ± 95 % CI half-width");
    println!("{:<22} {:>12} {:>10}", "metric", "difference", "± ci95");
    for (k, (m, h)) in diff {
        let verdict = if (m - h) > 0.0 || (m + h) < 0.0 {
            "excludes 0"
        } else {
            ""
        };
        println!("{k:<22} {m:>12.4} {h:>10.4}  {verdict}");
    }
}

/// A run directory means its newest checkpoint.
pub fn resolve_checkpoint(p: &Path) -> Result<PathBuf> {
    if p.join("state.json").is_file() {
        return Ok(p.to_path_buf());
    }
    atoc_learner::checkpoint::latest(&p.join("checkpoints")).with_context(|| {
        format!(
            "{} is neither a checkpoint nor a run directory with checkpoints",
            p.display()
        )
    })
}

pub fn run_config_of(dir: &Path) -> Result<RunConfig> {
    let state = atoc_learner::checkpoint::read_state(dir)?;
    serde_json::from_value(state.config)
        .with_context(|| format!("the run config stored in {} is invalid", dir.display()))
}

pub fn load_policies(
    cfg: &RunConfig,
    ckpt: Option<&Path>,
    dev: &burn::tensor::Device,
) -> Result<Vec<TeamPolicy>> {
    cfg.teams()?
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            let mut nets = TeamNets::new(&t.model, atoc_model::team_seed(cfg.seed, i), dev);
            if let Some(dir) = ckpt {
                let file = dir.join(format!("{}.safetensors", t.name));
                let tensors = atoc_model::load_safetensors(&file)
                    .with_context(|| format!("loading {}", file.display()))?;
                nets = atoc_model::import_named(nets, &tensors)
                    .with_context(|| format!("weights in {}", file.display()))?;
            }
            Ok(TeamPolicy {
                nets,
                cfg: t.model,
                version: 0,
            })
        })
        .collect()
}

fn print_table(
    cfg: &RunConfig,
    a: &EvalArgs,
    ckpt: Option<&Path>,
    table: &std::collections::BTreeMap<String, MetricStats>,
) {
    let what = match (a.policy, ckpt) {
        (PolicyKind::Trained, Some(c)) => format!("{} from {}", cfg.method, c.display()),
        (p, _) => format!("{} policy", format!("{p:?}").to_lowercase()),
    };
    let comm = if a.no_comm {
        " (communication off)"
    } else {
        ""
    };
    println!(
        "{} test games of {} ({} agents), {what}{comm}, seed {}",
        a.episodes,
        cfg.scenario.name(),
        agents(cfg),
        a.eval_seed
    );
    println!("{:<22} {:>12} {:>10}", "metric", "mean", "std");
    for (k, s) in table {
        println!("{k:<22} {:>12.4} {:>10.4}", s.mean, s.std);
    }
}

fn agents(cfg: &RunConfig) -> usize {
    cfg.teams()
        .map(|t| t.iter().map(|t| t.n_agents).sum())
        .unwrap_or(0)
}
