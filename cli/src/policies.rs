//! Trained policies from a checkpoint: where a run's newest checkpoint is, the run config it was
//! trained with, and every team's networks loaded into the actor's [`TeamPolicy`]. `atoc eval`
//! and `atoc render` load through here; so can any program that plays a trained run.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use atoc_actor::TeamPolicy;
use atoc_model::TeamNets;

use crate::config::RunConfig;

/// The checkpoint `p` names: `p` itself when it is one, else the newest under `p/checkpoints/`
/// (a run directory).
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

/// The run config checkpoint `dir` was trained with.
pub fn run_config_of(dir: &Path) -> Result<RunConfig> {
    let state = atoc_learner::checkpoint::read_state(dir)?;
    serde_json::from_value(state.config)
        .with_context(|| format!("the run config stored in {} is invalid", dir.display()))
}

/// Every team of `cfg` with its networks from checkpoint `ckpt` (fresh seeded ones without one).
pub fn load_policies(
    cfg: &RunConfig,
    ckpt: Option<&Path>,
    dev: &burn::tensor::Device,
) -> Result<Vec<TeamPolicy>> {
    (0..cfg.teams()?.len())
        .map(|i| load_team(cfg, i, ckpt, dev))
        .collect()
}

/// Team `index` of `cfg`: its networks, sizes and method, from `ckpt` or freshly seeded. The
/// sizes come from the config alone (no world is built); a checkpoint whose tensors do not fit
/// them is refused naming the file.
pub fn load_team(
    cfg: &RunConfig,
    index: usize,
    ckpt: Option<&Path>,
    dev: &burn::tensor::Device,
) -> Result<TeamPolicy> {
    let t = cfg.teams()?.swap_remove(index);
    let mut nets = TeamNets::new(&t.model, atoc_model::team_seed(cfg.seed, index), dev);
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
        method: cfg.method,
        version: 0,
    })
}
