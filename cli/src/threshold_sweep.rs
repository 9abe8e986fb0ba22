//! `atoc eval --sweep-thresholds`: the same test games at several attention thresholds, each
//! with its comm rate, its metrics and their paired difference from the run's own threshold,
//! so a reader sees what each message buys (the paper's claim: comparable reward with far
//! fewer messages than communicating always).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Result, ensure};

use atoc_actor::eval::{paired_differences, summarise};
use atoc_actor::rollout::FinishedEpisode;
use atoc_cli::config::RunConfig;

use crate::evaluate::{EvalArgs, PolicyKind, games, paired_json, table_json};

/// Checks `--sweep-thresholds` before any game is played.
pub fn validate(a: &EvalArgs, cfg: &RunConfig) -> Result<()> {
    if a.sweep_thresholds.is_empty() {
        return Ok(());
    }
    ensure!(
        matches!(a.policy, PolicyKind::Trained | PolicyKind::Untrained),
        "--sweep-thresholds needs networks (--policy trained or untrained), not --policy {:?}",
        a.policy
    );
    ensure!(
        cfg.method.uses_attention(),
        "--sweep-thresholds: the threshold decides only ATOC's initiators, and this run's method \
         is {}",
        cfg.method
    );
    for &t in &a.sweep_thresholds {
        ensure!(
            (0.0..=1.0).contains(&t),
            "--sweep-thresholds {t} is invalid: every threshold must be in [0, 1]"
        );
    }
    Ok(())
}

/// Plays the games at each threshold and prints the sweep; `own` are the games at the run's own
/// threshold (`cfg`'s), the reference of every paired difference.
pub fn sweep(
    a: &EvalArgs,
    cfg: &RunConfig,
    ckpt: Option<&Path>,
    own: &[FinishedEpisode],
) -> Result<serde_json::Value> {
    let mut rows = Vec::with_capacity(a.sweep_thresholds.len());
    for &t in &a.sweep_thresholds {
        let mut at = cfg.clone();
        at.actor.threshold = t;
        let played = games(a, &at, ckpt, &a.teams, true)?;
        rows.push((t, summarise(&played), paired_differences(&played, own)));
    }
    let metrics: Vec<String> = rows
        .first()
        .map(|(_, s, _)| s.keys().filter(|k| *k != "return").cloned().collect())
        .unwrap_or_default();
    println!(
        "threshold sweep (the same games; each metric's mean, then its paired difference from \
         the table's threshold {} with the 95 % CI half-width):",
        cfg.actor.threshold
    );
    print!("{:>9}", "threshold");
    for m in &metrics {
        print!(" {m:>24}");
    }
    println!();
    for (t, summary, diff) in &rows {
        print!("{t:>9}");
        for m in &metrics {
            let mean = summary.get(m).map_or(f64::NAN, |s| s.mean);
            let (d, h) = diff.get(m).copied().unwrap_or((f64::NAN, f64::NAN));
            print!(" {:>24}", format!("{mean:.3} ({d:+.3}±{h:.3})"));
        }
        println!();
    }
    Ok(rows
        .iter()
        .map(|(t, summary, diff)| (t.to_string(), row_json(summary, diff)))
        .collect::<serde_json::Map<_, _>>()
        .into())
}

fn row_json(
    summary: &BTreeMap<String, atoc_actor::eval::MetricStats>,
    diff: &BTreeMap<String, (f64, f64)>,
) -> serde_json::Value {
    let mut row = table_json(summary);
    row.insert("paired_difference_from_own".into(), paired_json(diff));
    row.into()
}
