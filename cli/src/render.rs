//! `atoc render`: one test game with a checkpoint, drawn as SVG frames (agents by team,
//! landmarks, ball, and the communication groups in force as edges initiator → member), or with
//! `--gif` as one animated GIF whose agents are also shaded by their attention `p`.

use std::path::PathBuf;

use anyhow::{Context, Result};

use atoc_actor::{ActorSettings, Mode, Rollout};

use crate::animate::{Picture, write_gif};
use atoc_cli::policies::{load_policies, resolve_checkpoint, run_config_of};

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// A run directory (its newest checkpoint) or one checkpoint directory.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Directory for the frames (frame-000.svg, ...).
    #[arg(long, default_value = "render")]
    pub out: PathBuf,
    /// Write one animated GIF here instead of SVG frames.
    #[arg(long)]
    pub gif: Option<PathBuf>,
    /// Milliseconds each GIF frame shows (with --gif).
    #[arg(long, default_value_t = 100)]
    pub delay_ms: u32,
    /// Draw every k-th step.
    #[arg(long, default_value_t = 5)]
    pub every: usize,
    /// Switch communication off (no groups are formed or drawn).
    #[arg(long)]
    pub no_comm: bool,
    /// Seed of the game.
    #[arg(long, default_value_t = 1000)]
    pub eval_seed: u64,
}

pub fn run(a: RenderArgs) -> Result<()> {
    anyhow::ensure!(a.every >= 1, "--every 0 is invalid: must be >= 1");
    anyhow::ensure!(
        (10..=10_000).contains(&a.delay_ms),
        "--delay-ms {} is invalid: must be in 10..=10000",
        a.delay_ms
    );
    let dir = resolve_checkpoint(&a.checkpoint)?;
    let cfg = run_config_of(&dir)?;
    let dev = atoc_model::cpu_device();
    let policies = load_policies(&cfg, Some(dir.as_path()), &dev)?;
    let settings = ActorSettings {
        envs: 1,
        ..cfg.actor.clone()
    };
    let mut r = Rollout::new(
        &cfg.scenario,
        policies,
        !a.no_comm,
        settings,
        a.eval_seed,
        dev,
    )?;
    if a.gif.is_none() {
        std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    }
    let mut pictures = Vec::new();
    let steps = cfg.scenario.episode_len();
    let mut written = 0;
    // The last step auto-resets the world, so frames stop one short of it.
    for t in 0..steps.saturating_sub(1) {
        let out = r.step(Mode::Eval)?;
        if t % a.every != 0 {
            continue;
        }
        if a.gif.is_some() {
            pictures.push(Picture {
                scene: r.world.env(0).scene(),
                groups: out
                    .steps
                    .iter()
                    .map(|s| {
                        s.groups
                            .iter()
                            .map(|g| (g.initiator, g.members.clone()))
                            .collect()
                    })
                    .collect(),
                attention: (0..out.steps.len())
                    .map(|team| r.attention(team, 0).to_vec())
                    .collect(),
            });
            continue;
        }
        let edges: Vec<(usize, usize, usize)> = out
            .steps
            .iter()
            .flat_map(|s| {
                s.groups.iter().flat_map(move |g| {
                    g.members
                        .iter()
                        .skip(1)
                        .map(move |&m| (s.team, g.initiator, m))
                })
            })
            .collect();
        let file = a.out.join(format!("frame-{t:03}.svg"));
        std::fs::write(&file, r.world.svg(0, &edges))
            .with_context(|| format!("writing {}", file.display()))?;
        written += 1;
    }
    if let Some(gif) = &a.gif {
        write_gif(gif, &pictures, a.delay_ms)?;
        println!(
            "wrote {} frames of {} to {}",
            pictures.len(),
            cfg.scenario.name(),
            gif.display()
        );
        return Ok(());
    }
    println!(
        "wrote {written} frames of {} to {}",
        cfg.scenario.name(),
        a.out.display()
    );
    Ok(())
}
