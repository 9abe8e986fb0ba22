//! `atoc train`: the learner and N actors as child processes of this one, connected over Zenoh on
//! loopback in peer mode, with a progress bar fed by the learner's and actors' status messages.
//! Ctrl-C (or the budget) stops the learner first, so it writes its checkpoint, then the actors.
//! An actor that dies is restarted with back-off (supervise.rs); the learner dying ends the run,
//! since it holds the replay and the networks (restart it with `atoc train --resume`).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;
use std::process::Child;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use atoc_proto::{ActorStatus, LearnerStatus, MessageQueue, SessionOptions, keys};

use atoc_cli::config::ConfigArgs;
use nix::sys::signal::Signal;
use nix::unistd::Pid;

use crate::signals;
use crate::supervise::{Event, RestartPolicy, Supervised};

#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Actor processes to start (default from the config: 2).
    #[arg(long)]
    pub actors: Option<usize>,
    /// Loopback TCP port the learner listens on; 0 picks a free one.
    #[arg(long, default_value_t = 7447)]
    pub port: u16,
    /// Continue from the newest checkpoint in the run directory.
    #[arg(long)]
    pub resume: bool,
    /// Log progress lines instead of drawing a progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// Seconds before an actor that died is started again; doubles with each death that follows
    /// a short run.
    #[arg(long, default_value_t = 1.0)]
    pub restart_backoff: f64,
    /// Longest wait, in seconds, before restarting an actor.
    #[arg(long, default_value_t = 30.0)]
    pub restart_backoff_max: f64,
    /// Seconds an actor must run for its next death to wait `--restart-backoff` again.
    #[arg(long, default_value_t = 60.0)]
    pub restart_reset_after: f64,
}

struct Children {
    learner: Child,
    actors: Vec<Supervised>,
}

pub fn run(a: TrainArgs) -> Result<()> {
    let mut cfg = a.config.resolve()?;
    if let Some(n) = a.actors {
        cfg.actors = n;
        cfg.validate()?;
    }
    let dir = cfg.run_dir();
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let cfg_path = dir.join("config.toml");
    std::fs::write(&cfg_path, cfg.to_toml()?)
        .with_context(|| format!("writing {}", cfg_path.display()))?;
    let policy = RestartPolicy::new(
        a.restart_backoff,
        a.restart_backoff_max,
        a.restart_reset_after,
    )?;
    let port = if a.port == 0 { free_port()? } else { a.port };
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let stop = signals::stop_flag()?;
    let mut kids = spawn_all(&cfg_path, &dir, &endpoint, cfg.actors, cfg.seed, a.resume)?;
    eprintln!(
        "training {} on {} with {} actors x {} envs; run dir {} (logs in {}/logs)",
        cfg.method,
        cfg.scenario.name(),
        cfg.actors,
        cfg.actor.envs,
        dir.display(),
        dir.display()
    );
    let outcome = monitor(&cfg, &endpoint, &mut kids, &policy, &stop, a.no_progress);
    shutdown(&mut kids);
    let code = outcome?;
    match atoc_learner::checkpoint::latest(&dir.join("checkpoints")) {
        Some(c) => eprintln!(
            "checkpoint: {}\nmetrics: {}/metrics.jsonl  (atoc plot {})",
            c.display(),
            dir.display(),
            dir.display()
        ),
        None => eprintln!(
            "no checkpoint was written; see {}/logs/learner.log",
            dir.display()
        ),
    }
    anyhow::ensure!(
        code == Some(0),
        "the learner exited with {code:?}; see {}/logs/learner.log",
        dir.display()
    );
    Ok(())
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn spawn_all(
    cfg: &Path,
    dir: &Path,
    endpoint: &str,
    actors: usize,
    seed: u64,
    resume: bool,
) -> Result<Children> {
    let exe = std::env::current_exe()?;
    let c = cfg.display().to_string();
    let mut largs = vec![
        "learner".into(),
        "--config".into(),
        c.clone(),
        "--listen".into(),
        endpoint.into(),
    ];
    if resume {
        largs.push("--resume".into());
    }
    // Appended to: a resumed run keeps the log of the runs before it.
    let learner = crate::supervise::spawn_appending(&exe, &largs, &dir.join("logs/learner.log"))?;
    let mut kids = Children {
        learner,
        actors: Vec::new(),
    };
    for k in 0..actors {
        let id = format!("actor-{k}");
        let args: Vec<String> = vec![
            "actor".into(),
            "--config".into(),
            c.clone(),
            "--id".into(),
            id.clone(),
            "--connect".into(),
            endpoint.into(),
            "--actor-seed".into(),
            (seed.wrapping_mul(1000) + 1 + k as u64).to_string(),
        ];
        let log = dir.join(format!("logs/{id}.log"));
        // A fresh run starts a fresh log; restarts within it append.
        File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        kids.actors.push(Supervised::start(id, &exe, args, log)?);
    }
    Ok(kids)
}

/// Shows progress and restarts dead actors until the learner exits; forwards a stop request to
/// it. Returns its exit code.
fn monitor(
    cfg: &atoc_cli::config::RunConfig,
    endpoint: &str,
    kids: &mut Children,
    policy: &RestartPolicy,
    stop: &std::sync::atomic::AtomicBool,
    quiet: bool,
) -> Result<Option<i32>> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let session = rt.block_on(atoc_proto::open_session(&SessionOptions::peer_connect(
        endpoint,
    )))?;
    // Drop-oldest: a stalled terminal must never hold back the actors' reliable status puts.
    let lq: MessageQueue<LearnerStatus> = rt.block_on(MessageQueue::subscribe_latest(
        &session,
        &keys::learner_status(&cfg.run),
        8,
    ))?;
    let aq: MessageQueue<ActorStatus> = rt.block_on(MessageQueue::subscribe_latest(
        &session,
        &keys::actor_status_all(&cfg.run),
        256,
    ))?;
    let bar = progress_bar(cfg, quiet);
    let mut actors: BTreeMap<String, ActorStatus> = BTreeMap::new();
    let mut learner: Option<LearnerStatus> = None;
    let mut forwarded = false;
    let mut last_line = Instant::now();
    let code = loop {
        if stop.load(Ordering::Relaxed) && !forwarded {
            bar.println("stopping: asking the learner to checkpoint and exit");
            signal(&kids.learner, Signal::SIGINT);
            forwarded = true;
        }
        if let Some(status) = kids.learner.try_wait()? {
            break status.code();
        }
        if !forwarded {
            supervise(&mut kids.actors, policy, &bar, quiet)?;
        }
        if let Some(s) = lq.drain(64).pop() {
            learner = Some(s.msg);
        }
        for s in aq.drain(64) {
            actors.insert(s.msg.actor.clone(), s.msg);
        }
        let msg = progress_message(learner.as_ref(), &actors);
        if let Some(l) = &learner {
            bar.set_position(progress_position(cfg, l));
        }
        if quiet && last_line.elapsed() >= Duration::from_secs(10) {
            eprintln!("{msg}");
            last_line = Instant::now();
        }
        bar.set_message(msg);
        std::thread::sleep(Duration::from_millis(100));
    };
    bar.finish();
    rt.block_on(async { session.close().await }).ok();
    Ok(code)
}

/// Restarts the actors that died (not while stopping: then every exit is expected).
fn supervise(
    actors: &mut [Supervised],
    policy: &RestartPolicy,
    bar: &ProgressBar,
    quiet: bool,
) -> Result<()> {
    for a in actors.iter_mut() {
        let line = match a.poll(policy)? {
            None => continue,
            Some(Event::Exited { status, ran, delay }) => format!(
                "{} exited with {status} after {:.1} s; restarting it in {:.1} s",
                a.id,
                ran.as_secs_f64(),
                delay.as_secs_f64()
            ),
            Some(Event::Restarted { restarts, pid }) => {
                format!("{} restarted (restart {restarts}, pid {pid})", a.id)
            }
        };
        // A hidden bar prints nothing: with --no-progress the line goes to stderr itself.
        if quiet {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
    }
    Ok(())
}

fn progress_bar(cfg: &atoc_cli::config::RunConfig, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let l = &cfg.learner;
    let (len, unit) = if l.max_updates > 0 {
        (l.max_updates, "updates")
    } else if l.max_episodes > 0 {
        (l.max_episodes, "episodes")
    } else {
        (0, "")
    };
    if len == 0 {
        let pb = ProgressBar::new_spinner();
        pb.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
                .expect("valid template"),
        );
        pb.enable_steady_tick(Duration::from_millis(200));
        return pb;
    }
    let pb = ProgressBar::new(len);
    let tpl =
        format!("[{{elapsed_precise}}] {{bar:30}} {{pos}}/{{len}} {unit} (eta {{eta}}) {{msg}}");
    pb.set_style(ProgressStyle::with_template(&tpl).expect("valid template"));
    pb
}

fn progress_position(cfg: &atoc_cli::config::RunConfig, l: &LearnerStatus) -> u64 {
    if cfg.learner.max_updates > 0 {
        l.updates
    } else {
        l.episodes
    }
}

fn progress_message(l: Option<&LearnerStatus>, actors: &BTreeMap<String, ActorStatus>) -> String {
    let Some(l) = l else {
        return "waiting for the learner".into();
    };
    let phase = if l.warming_up { "warm-up" } else { "training" };
    let mut s = format!(
        "{phase} | episodes {} | updates {} ({:.1}/s) | v{}",
        l.episodes, l.updates, l.updates_per_s, l.version
    );
    if !actors.is_empty() {
        let n = actors.len() as f64;
        let ret = actors.values().map(|a| a.recent_return).sum::<f64>() / n;
        s += &format!(" | return {ret:.2}");
        let mut metrics: BTreeMap<&str, f64> = BTreeMap::new();
        for a in actors.values() {
            for (k, v) in &a.metrics {
                *metrics.entry(k).or_default() += v / n;
            }
        }
        for (k, v) in metrics.iter().take(3) {
            s += &format!(" | {k} {v:.2}");
        }
    }
    let rejected: u64 = l.rejected.values().sum();
    if rejected > 0 {
        s += &format!(" | rejected {rejected}");
    }
    s
}

fn signal(child: &Child, sig: Signal) {
    // A child that already exited is fine: there is nothing left to stop.
    let _ = nix::sys::signal::kill(Pid::from_raw(child.id() as i32), sig);
}

/// Stops whatever still runs: the learner first (it checkpoints on SIGINT), then the actors.
fn shutdown(kids: &mut Children) {
    if kids.learner.try_wait().ok().flatten().is_none() {
        signal(&kids.learner, Signal::SIGINT);
        wait_or_kill(&mut kids.learner, Duration::from_secs(60));
    }
    for a in kids.actors.iter_mut() {
        if let Some(c) = a.child() {
            signal(c, Signal::SIGTERM);
        }
    }
    for a in kids.actors.iter_mut() {
        if let Some(c) = a.child() {
            wait_or_kill(c, Duration::from_secs(10));
        }
    }
}

fn wait_or_kill(c: &mut Child, grace: Duration) {
    let t = Instant::now();
    while t.elapsed() < grace {
        if c.try_wait().ok().flatten().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = c.kill();
    let _ = c.wait();
}
