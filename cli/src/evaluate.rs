//! `atoc eval`: test games with a checkpoint (or an untrained / random policy for comparison) and
//! the scenario's metrics as a table, mean ± std over the games.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use atoc_actor::eval::{MetricStats, play, play_random, summarise};
use atoc_actor::{ActorSettings, TeamPolicy};
use atoc_model::TeamNets;

use crate::config::{ConfigArgs, RunConfig, with_agents};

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
    /// trained (the checkpoint), untrained (fresh networks) or random (uniform actions).
    #[arg(long, default_value = "trained")]
    pub policy: String,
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

pub fn run(a: EvalArgs) -> Result<()> {
    anyhow::ensure!((1..=10_000).contains(&a.episodes), "--episodes {} is invalid: must be in 1..=10000", a.episodes);
    let ckpt = a.checkpoint.as_deref().map(resolve_checkpoint).transpose()?;
    let mut cfg = match &ckpt {
        Some(dir) => run_config_of(dir)?,
        None => a.config.resolve()?,
    };
    if let Some(n) = a.config.agents {
        cfg.scenario = with_agents(&cfg.scenario, n);
        cfg.scenario.validate()?;
    }
    let method = cfg.method()?;
    let dev = atoc_model::cpu_device();
    let settings = ActorSettings { ..cfg.actor.clone() };
    let episodes = match a.policy.as_str() {
        "random" => play_random(&cfg.scenario, a.episodes, a.eval_seed)?,
        "trained" | "untrained" => {
            let policies = load_policies(&cfg, ckpt.as_deref().filter(|_| a.policy == "trained"), &dev)?;
            if a.policy == "trained" && ckpt.is_none() {
                bail!("--policy trained needs --checkpoint");
            }
            play(&cfg.scenario, policies, method, !a.no_comm, settings, a.episodes, a.eval_seed, dev)?
        }
        other => bail!("--policy {other:?} is unknown: expected trained, untrained or random"),
    };
    let table = summarise(&episodes);
    print_table(&cfg, &a, ckpt.as_deref(), &table);
    if let Some(p) = &a.json {
        let v: serde_json::Value = table.iter().map(|(k, s)| (k.clone(), serde_json::json!({"mean": s.mean, "std": s.std}))).collect();
        std::fs::write(p, serde_json::to_string_pretty(&v)?).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// A run directory means its newest checkpoint.
pub fn resolve_checkpoint(p: &Path) -> Result<PathBuf> {
    if p.join("state.json").is_file() {
        return Ok(p.to_path_buf());
    }
    atoc_learner::checkpoint::latest(&p.join("checkpoints"))
        .with_context(|| format!("{} is neither a checkpoint nor a run directory with checkpoints", p.display()))
}

pub fn run_config_of(dir: &Path) -> Result<RunConfig> {
    let state = atoc_learner::checkpoint::read_state(dir)?;
    serde_json::from_value(state.config).with_context(|| format!("the run config stored in {} is invalid", dir.display()))
}

pub fn load_policies(cfg: &RunConfig, ckpt: Option<&Path>, dev: &burn::tensor::Device) -> Result<Vec<TeamPolicy>> {
    dev.seed(cfg.seed);
    cfg.teams()?
        .into_iter()
        .map(|t| {
            let mut nets = TeamNets::new(&t.model, dev);
            if let Some(dir) = ckpt {
                let file = dir.join(format!("{}.safetensors", t.name));
                let tensors = atoc_model::load_safetensors(&file).with_context(|| format!("loading {}", file.display()))?;
                nets = atoc_model::import_named(nets, &tensors).with_context(|| format!("weights in {}", file.display()))?;
            }
            Ok(TeamPolicy { nets, cfg: t.model, version: 0 })
        })
        .collect()
}

fn print_table(cfg: &RunConfig, a: &EvalArgs, ckpt: Option<&Path>, table: &std::collections::BTreeMap<String, MetricStats>) {
    let what = match (a.policy.as_str(), ckpt) {
        ("trained", Some(c)) => format!("{} from {}", cfg.method, c.display()),
        (p, _) => format!("{p} policy"),
    };
    let comm = if a.no_comm { " (communication off)" } else { "" };
    println!("{} test games of {} ({} agents), {what}{comm}, seed {}", a.episodes, cfg.scenario.name(), agents(cfg), a.eval_seed);
    println!("{:<22} {:>12} {:>10}", "metric", "mean", "std");
    for (k, s) in table {
        println!("{k:<22} {:>12.4} {:>10.4}", s.mean, s.std);
    }
}

fn agents(cfg: &RunConfig) -> usize {
    cfg.teams().map(|t| t.iter().map(|t| t.n_agents).sum()).unwrap_or(0)
}
