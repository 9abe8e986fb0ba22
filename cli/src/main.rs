//! `atoc`: train ATOC (and its baselines) with a learner and actors over Zenoh, evaluate, plot.

mod animate;
mod evaluate;
mod net;
mod plot;
mod probes;
mod render;
mod signals;
mod supervise;
mod threshold_sweep;
mod train;
mod watch;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use atoc_cli::config::ConfigArgs;
use net::NetArgs;

#[derive(Parser)]
#[command(
    name = "atoc",
    version = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("ATOC_COMMIT"), ")"),
    about = "ATOC: attentional communication for large-scale multi-agent RL, over Zenoh"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train: a learner and N actor processes on this machine, over Zenoh on loopback.
    Train(train::TrainArgs),
    /// Run the learner alone (for many machines: pair with `atoc actor --connect`).
    Learner(LearnerArgs),
    /// Run one rollout actor alone.
    Actor(ActorArgs),
    /// Run a Zenoh router from a Zenoh config file (the same file the compose demo mounts).
    Router(RouterArgs),
    /// Play test games with a checkpoint and print the paper's metrics.
    Eval(evaluate::EvalArgs),
    /// Draw learning curves from a run's metrics.jsonl as PNG.
    Plot(plot::PlotArgs),
    /// Draw one test game with a checkpoint as SVG frames or an animated GIF, groups as edges.
    Render(render::RenderArgs),
    /// Watch a running system live in the browser: the world, groups, attention, curves, tables.
    Watch(watch::WatchArgs),
    /// Print the resolved run config as TOML (every field, with defaults) and exit.
    PrintConfig {
        #[command(flatten)]
        config: ConfigArgs,
    },
}

#[derive(clap::Args)]
struct LearnerArgs {
    #[command(flatten)]
    config: ConfigArgs,
    #[command(flatten)]
    net: NetArgs,
    /// Continue from the newest checkpoint in the run directory.
    #[arg(long)]
    resume: bool,
}

#[derive(clap::Args)]
struct ActorArgs {
    #[command(flatten)]
    config: ConfigArgs,
    #[command(flatten)]
    net: NetArgs,
    /// This actor's name (`[A-Za-z0-9_-]{1,64}`), unique in the run.
    #[arg(long, default_value = "actor-0")]
    id: String,
    /// Seed of this actor's envs and noise (default: derived from the run seed and the id).
    #[arg(long)]
    actor_seed: Option<u64>,
    /// Seconds without a learner status after which the actor pauses and waits.
    #[arg(long, default_value_t = 3.0)]
    learner_timeout: f64,
}

#[derive(clap::Args)]
struct RouterArgs {
    /// Zenoh json5 config for the router (listen endpoints, access control, TLS).
    #[arg(long)]
    config: PathBuf,
    /// Parse the config and exit without starting the router.
    #[arg(long)]
    check: bool,
}

/// Zenoh logs its whole config, password included, at debug level under this target when a
/// session opens; capped here whatever RUST_LOG asks, so a password never reaches a log.
const NO_CONFIG_DUMP: &str = "zenoh::api::session=info";

/// Where a single-machine learner listens unless told otherwise.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,zenoh=warn".into())
                .add_directive(NO_CONFIG_DUMP.parse().expect("a valid directive")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Train(a) => train::run(a),
        Cmd::Learner(a) => learner(a),
        Cmd::Actor(a) => actor(a),
        Cmd::Router(a) => router(a),
        Cmd::Eval(a) => evaluate::run(a),
        Cmd::Plot(a) => plot::run(a),
        Cmd::Render(a) => render::run(a),
        Cmd::Watch(a) => watch::run(a),
        Cmd::PrintConfig { config } => config
            .resolve()
            .and_then(|c| c.to_toml())
            .map(|t| print!("{t}")),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn learner(a: LearnerArgs) -> Result<()> {
    if !atoc_learner::allocator::keep_freed_memory() {
        tracing::debug!("malloc thresholds not set (not glibc); updates pay for page faults");
    }
    let cfg = a.config.resolve()?;
    let mut session = a.net.session()?;
    if session.mode == atoc_proto::Mode::Peer
        && session.listen.is_empty()
        && a.net.zenoh_config.is_none()
    {
        session.listen.push(DEFAULT_ENDPOINT.into());
    }
    let lc = atoc_learner::LearnerConfig {
        run: cfg.run.clone(),
        run_dir: cfg.run_dir(),
        method: cfg.method,
        teams: cfg.teams()?,
        settings: cfg.learner.clone(),
        session,
        seed: cfg.seed,
        resume: a.resume,
        config_json: serde_json::to_value(&cfg)?,
    };
    let stop = signals::stop_flag()?;
    let s = atoc_learner::run(lc, stop)?;
    println!(
        "learner done ({}): {} updates, {} env steps, {} episodes; checkpoint {}",
        s.reason,
        s.updates,
        s.env_steps,
        s.episodes,
        s.checkpoint.display()
    );
    Ok(())
}

fn actor(a: ActorArgs) -> Result<()> {
    let cfg = a.config.resolve()?;
    let mut session = a.net.session()?;
    if session.mode == atoc_proto::Mode::Peer
        && session.connect.is_empty()
        && a.net.zenoh_config.is_none()
    {
        session.connect.push(DEFAULT_ENDPOINT.into());
    }
    anyhow::ensure!(
        a.learner_timeout.is_finite() && a.learner_timeout > 0.0,
        "--learner-timeout {} is invalid: must be > 0 seconds",
        a.learner_timeout
    );
    let seed = a.actor_seed.unwrap_or_else(|| derive_seed(cfg.seed, &a.id));
    let ac = atoc_actor::ActorConfig {
        run: cfg.run.clone(),
        session,
        core: atoc_actor::CoreConfig {
            id: a.id.clone(),
            method: cfg.method,
            scenario: cfg.scenario.clone(),
            models: cfg.teams()?.into_iter().map(|t| t.model).collect(),
            settings: cfg.actor.clone(),
            seed,
            learner_timeout: Duration::from_secs_f64(a.learner_timeout),
        },
    };
    let stop = signals::stop_flag()?;
    let s = atoc_actor::run(ac, stop)?;
    println!(
        "actor {} done: {} env steps, {} episodes, {} batches",
        a.id, s.env_steps, s.episodes, s.batches
    );
    Ok(())
}

/// A per-actor seed that differs between actors of one run and is stable across restarts.
fn derive_seed(run_seed: u64, id: &str) -> u64 {
    id.bytes().fold(run_seed ^ 0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

fn router(a: RouterArgs) -> Result<()> {
    let opts = atoc_proto::SessionOptions {
        mode: atoc_proto::Mode::Router,
        config_file: Some(a.config.clone()),
        ..Default::default()
    };
    let zc = opts
        .to_config()
        .with_context(|| format!("router config {}", a.config.display()))?;
    if a.check {
        println!("router config {} is valid", a.config.display());
        drop(zc);
        return Ok(());
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let stop = signals::stop_flag()?;
    rt.block_on(async {
        let session = atoc_proto::open_session(&opts).await?;
        eprintln!(
            "atoc router running (zenoh id {}); Ctrl-C to stop",
            session.zid()
        );
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        session
            .close()
            .await
            .map_err(|e| anyhow::anyhow!("closing the router session: {e}"))
    })
}
