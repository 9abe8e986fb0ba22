//! Checkpoints under `<run>/checkpoints/ckpt-<updates>/`: per team the online and target networks
//! and the three optimiser states (burn records, exact resume), the online weights as safetensors
//! (readable from Python), and `state.json` with counters and the run config.
//!
//! Written into a temporary directory and renamed into place, with `state.json` written last, so a
//! crash mid-write never damages the newest complete checkpoint.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::store::ModuleRecord;
use serde::{Deserialize, Serialize};

use crate::trainer::TeamTrainer;

/// Kept newest checkpoints; older ones are removed after a successful write.
pub const KEEP: usize = 3;
const STATE: &str = "state.json";

/// Counters and settings restored on `--resume`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CheckpointState {
    pub updates: u64,
    pub version: u64,
    pub env_steps: u64,
    pub episodes: u64,
    pub warmup_end: Option<u64>,
    pub method: String,
    pub teams: Vec<String>,
    /// The run's config as the CLI resolved it (opaque to the learner).
    pub config: serde_json::Value,
}

/// Writes a checkpoint and prunes old ones; returns its directory.
pub fn write(root: &Path, state: &CheckpointState, trainers: &[TeamTrainer]) -> Result<PathBuf> {
    fs::create_dir_all(root).with_context(|| format!("creating {}", root.display()))?;
    let name = format!("ckpt-{:012}", state.updates);
    let tmp = root.join(format!(".{name}.tmp-{}", std::process::id()));
    if tmp.exists() {
        fs::remove_dir_all(&tmp)?;
    }
    fs::create_dir(&tmp)?;
    for t in trainers {
        write_team(&tmp, t)
            .with_context(|| format!("writing team {} into {}", t.team, tmp.display()))?;
    }
    sync_files_in(&tmp)?;
    let json = serde_json::to_vec_pretty(state)?;
    write_synced(&tmp.join(STATE), &json)?;
    sync_dir(&tmp)?;
    let dst = root.join(&name);
    // A checkpoint of the same update count is replaced only once its successor is complete: it
    // is moved aside, not deleted, until the new one is in place.
    let aside = root.join(format!(".{name}.old-{}", std::process::id()));
    let replaced = dst.exists();
    if replaced {
        fs::rename(&dst, &aside)?;
    }
    fs::rename(&tmp, &dst)
        .with_context(|| format!("moving {} to {}", tmp.display(), dst.display()))?;
    sync_dir(root)?;
    if replaced {
        fs::remove_dir_all(&aside)?;
    }
    prune(root)?;
    Ok(dst)
}

/// fsync of every file in `dir` (burn writes its records without one).
fn sync_files_in(dir: &Path) -> Result<()> {
    for e in fs::read_dir(dir)? {
        let p = e?.path();
        fs::File::open(&p)
            .and_then(|f| f.sync_all())
            .with_context(|| format!("syncing {}", p.display()))?;
    }
    Ok(())
}

fn sync_dir(dir: &Path) -> Result<()> {
    fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing directory {}", dir.display()))
}

fn write_team(dir: &Path, t: &TeamTrainer) -> Result<()> {
    let p = |what: &str| dir.join(format!("{}.{what}.bpk", t.team));
    t.actor.clone().into_record().save(p("actor"))?;
    t.critic.clone().into_record().save(p("critic"))?;
    t.attention.clone().into_record().save(p("attention"))?;
    t.target_actor
        .clone()
        .into_record()
        .save(p("target_actor"))?;
    t.target_critic
        .clone()
        .into_record()
        .save(p("target_critic"))?;
    t.opt_actor.save(p("opt_actor"))?;
    t.opt_critic.save(p("opt_critic"))?;
    t.opt_attention.save(p("opt_attention"))?;
    atoc_model::save_safetensors(dir.join(format!("{}.safetensors", t.team)), &t.export())?;
    Ok(())
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let mut f = fs::File::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()?;
    Ok(())
}

/// Complete checkpoints (those with a `state.json`), oldest first.
pub fn list(root: &Path) -> Vec<PathBuf> {
    let Ok(rd) = fs::read_dir(root) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("ckpt-"))
        })
        .filter(|p| p.join(STATE).is_file())
        .collect();
    v.sort();
    v
}

pub fn latest(root: &Path) -> Option<PathBuf> {
    list(root).pop()
}

fn prune(root: &Path) -> Result<()> {
    let all = list(root);
    for old in all.iter().take(all.len().saturating_sub(KEEP)) {
        fs::remove_dir_all(old)
            .with_context(|| format!("removing old checkpoint {}", old.display()))?;
    }
    Ok(())
}

pub fn read_state(dir: &Path) -> Result<CheckpointState> {
    let p = dir.join(STATE);
    let bytes = fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not a valid checkpoint state", p.display()))
}

/// `--resume`: restores the trainers from the newest checkpoint under `root` that reads back,
/// falling back to older ones (with a warning naming what was wrong) when the newest is truncated
/// or corrupt. A checkpoint of another method, scenario or network sizes is refused outright,
/// naming both (an older one would not fit either). `config` is this run's resolved config.
pub fn resume(
    root: &Path,
    trainers: &mut [TeamTrainer],
    method: &str,
    config: &serde_json::Value,
) -> Result<(PathBuf, CheckpointState)> {
    let all = list(root);
    if all.is_empty() {
        bail!("--resume: no checkpoint under {}", root.display());
    }
    let mut problems = Vec::new();
    for dir in all.iter().rev() {
        let state = match read_state(dir) {
            Ok(s) => s,
            Err(e) => {
                problems.push(format!("{e:#}"));
                continue;
            }
        };
        check_fits(dir, &state, method, config)?;
        match load(dir, trainers) {
            Ok(s) => {
                if !problems.is_empty() {
                    tracing::warn!(
                        "resuming from the older checkpoint {}: newer ones are unreadable: {}",
                        dir.display(),
                        problems.join("; ")
                    );
                }
                return Ok((dir.clone(), s));
            }
            Err(e) => problems.push(format!("{e:#}")),
        }
    }
    bail!(
        "--resume: no readable checkpoint under {}: {}",
        root.display(),
        problems.join("; ")
    )
}

/// The run being resumed must be the checkpoint's: same method, and the same `scenario` and `net`
/// entries of the resolved config (checked where both configs have them).
fn check_fits(
    dir: &Path,
    state: &CheckpointState,
    method: &str,
    config: &serde_json::Value,
) -> Result<()> {
    if state.method != method {
        bail!(
            "checkpoint {} was trained with method {}, this run is {method}",
            dir.display(),
            state.method
        );
    }
    for key in ["scenario", "net"] {
        if let (Some(was), Some(now)) = (state.config.get(key), config.get(key))
            && was != now
        {
            bail!(
                "checkpoint {} was trained with {key} = {was}, this run has {key} = {now}",
                dir.display()
            );
        }
    }
    Ok(())
}

/// Restores every trainer from `dir`; the teams must match the checkpoint's.
pub fn load(dir: &Path, trainers: &mut [TeamTrainer]) -> Result<CheckpointState> {
    let state = read_state(dir)?;
    let names: Vec<&str> = trainers.iter().map(|t| t.team.as_str()).collect();
    if state.teams != names {
        bail!(
            "checkpoint {} holds teams {:?}, this run has {:?}",
            dir.display(),
            state.teams,
            names
        );
    }
    for t in trainers.iter_mut() {
        load_team(dir, t).with_context(|| {
            format!(
                "checkpoint {} is corrupt or incompatible (team {})",
                dir.display(),
                t.team
            )
        })?;
    }
    Ok(state)
}

fn load_team(dir: &Path, t: &mut TeamTrainer) -> Result<()> {
    let rec = |what: &str| -> Result<ModuleRecord> {
        let p = dir.join(format!("{}.{what}.bpk", t.team));
        ModuleRecord::load(&p).map_err(|e| anyhow::anyhow!("{}: {e:?}", p.display()))
    };
    let ld = |e: burn::store::RecordError| anyhow::anyhow!("{e:?}");
    t.actor = t.actor.clone().try_load_record(rec("actor")?).map_err(ld)?;
    t.critic = t
        .critic
        .clone()
        .try_load_record(rec("critic")?)
        .map_err(ld)?;
    t.attention = t
        .attention
        .clone()
        .try_load_record(rec("attention")?)
        .map_err(ld)?;
    t.target_actor = t
        .target_actor
        .clone()
        .try_load_record(rec("target_actor")?)
        .map_err(ld)?;
    t.target_critic = t
        .target_critic
        .clone()
        .try_load_record(rec("target_critic")?)
        .map_err(ld)?;
    let opt = |what: &str| dir.join(format!("{}.{what}.bpk", t.team));
    let ol = |e: burn::store::RecordError| anyhow::anyhow!("{e:?}");
    t.opt_actor = t.opt_actor.clone().load(opt("opt_actor")).map_err(ol)?;
    t.opt_critic = t.opt_critic.clone().load(opt("opt_critic")).map_err(ol)?;
    t.opt_attention = t
        .opt_attention
        .clone()
        .load(opt("opt_attention"))
        .map_err(ol)?;
    Ok(())
}
