//! `atoc watch`: joins a running system over Zenoh (read-only: it only subscribes and queries)
//! and serves one page that shows it live: the world of one env of one actor with each agent
//! shaded by its attention `p` and the communication groups as edges, the learning curves as
//! the actors and the learner report them, and a table of actors and of the learner.
//!
//! Subscribing to an actor's view key is what makes that actor publish frames (it checks for a
//! matching subscriber), so only the watched actor pays, and only while this runs.

mod board;
mod http;

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tokio::sync::watch;

use atoc_proto::zenoh::Session;
use atoc_proto::{ActorStatus, LearnerStatus, MessageQueue, ViewFrame, keys};

use crate::net::NetArgs;
use board::Board;

/// How often the page's live document is rebuilt (frames arrive at about 4 per second).
const TICK: Duration = Duration::from_millis(100);
/// How often the curves document is rebuilt, and the actors' liveliness looked up.
const SLOW_TICK: Duration = Duration::from_secs(1);

#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    #[command(flatten)]
    net: NetArgs,
    /// Run name (the `<run>` key segment; `atoc train --preset small` runs `small`).
    #[arg(long, default_value = "atoc")]
    run: String,
    /// The actor whose world to show (default: the first alive actor, by name).
    #[arg(long)]
    actor: Option<String>,
    /// Address the page is served on. Anything but loopback exposes the run's state to the
    /// network: the page has no authentication.
    #[arg(long, default_value = "127.0.0.1:8080")]
    http: SocketAddr,
}

pub fn run(a: WatchArgs) -> Result<()> {
    atoc_proto::validate_name("run", &a.run)?;
    if let Some(actor) = &a.actor {
        atoc_proto::validate_name("actor", actor)?;
    }
    let mut session = a.net.session()?;
    if session.mode == atoc_proto::Mode::Peer
        && session.connect.is_empty()
        && a.net.zenoh_config.is_none()
    {
        session.connect.push(crate::DEFAULT_ENDPOINT.into());
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let stop = crate::signals::stop_flag()?;
    rt.block_on(async {
        let session = atoc_proto::open_session(&session)
            .await
            .with_context(|| session.open_hint("watcher"))?;
        let listener = tokio::net::TcpListener::bind(a.http)
            .await
            .with_context(|| format!("--http {}: cannot listen there", a.http))?;
        eprintln!(
            "atoc watch: run {} at http://{}/ (Ctrl-C to stop)",
            a.run,
            listener.local_addr()?
        );
        let mut w = Watcher::open(session, &a.run, a.actor.clone()).await?;
        let server = tokio::spawn(http::serve(listener, w.feeds()));
        while !stop.load(Ordering::Relaxed) {
            w.turn().await?;
            tokio::time::sleep(TICK).await;
        }
        server.abort();
        w.session
            .close()
            .await
            .map_err(|e| anyhow::anyhow!("closing the watcher's session: {e}"))
    })
}

/// The Zenoh side: subscriptions feeding the board, and the documents the page reads.
struct Watcher {
    session: Session,
    run: String,
    /// `--actor`, if given: never switched away from.
    pinned: Option<String>,
    actors: MessageQueue<ActorStatus>,
    learner: MessageQueue<LearnerStatus>,
    /// The watched actor and its view subscription (whose existence makes it publish).
    view: Option<(String, MessageQueue<ViewFrame>)>,
    /// Decoding failures of view subscriptions closed since (an actor switch keeps its counts).
    old_view_rejected: BTreeMap<String, u64>,
    board: Board,
    live: watch::Sender<Arc<str>>,
    curves: watch::Sender<Arc<str>>,
    last_slow: Option<Instant>,
}

impl Watcher {
    async fn open(session: Session, run: &str, pinned: Option<String>) -> Result<Self> {
        let actors =
            MessageQueue::subscribe_latest(&session, &keys::actor_status_all(run), 256).await?;
        let learner =
            MessageQueue::subscribe_latest(&session, &keys::learner_status(run), 16).await?;
        Ok(Self {
            session,
            run: run.to_owned(),
            pinned,
            actors,
            learner,
            view: None,
            old_view_rejected: BTreeMap::new(),
            board: Board::default(),
            live: watch::channel(Arc::from("{}")).0,
            curves: watch::channel(Arc::from("{}")).0,
            last_slow: None,
        })
    }

    fn feeds(&self) -> http::Feeds {
        http::Feeds {
            live: self.live.subscribe(),
            curves: self.curves.subscribe(),
        }
    }

    async fn turn(&mut self) -> Result<()> {
        let now = Instant::now();
        if self.last_slow.is_none_or(|t| now - t >= SLOW_TICK) {
            self.last_slow = Some(now);
            self.follow_actors().await?;
            self.curves
                .send_replace(Arc::from(self.board.curves_json().to_string()));
        }
        for s in self.actors.drain(256) {
            self.board.on_actor_status(s.msg, now);
        }
        for s in self.learner.drain(16) {
            self.board.on_learner_status(s.msg);
        }
        if let Some((_, q)) = &self.view {
            for f in q.drain(16) {
                let _ = self.board.on_frame(f.msg);
            }
        }
        let watching = self.view.as_ref().map(|(a, _)| a.as_str());
        let live = self.board.live_json(watching, &self.rejected());
        self.live.send_replace(Arc::from(live.to_string()));
        Ok(())
    }

    /// Marks which actors are alive and (re)subscribes to the view of the one to show: the
    /// pinned actor, or else the current one while alive, or else the first alive by name.
    async fn follow_actors(&mut self) -> Result<()> {
        let alive =
            atoc_proto::alive_actors(&self.session, &self.run, Duration::from_millis(500)).await?;
        self.board.set_alive(&alive);
        let current = self.view.as_ref().map(|(a, _)| a.clone());
        let want = match (&self.pinned, &current) {
            (Some(p), _) => Some(p.clone()),
            (None, Some(c)) if alive.contains(c) => Some(c.clone()),
            (None, _) => alive.first().cloned().or(current.clone()),
        };
        if want == current {
            return Ok(());
        }
        if let Some((_, old)) = self.view.take() {
            for (k, v) in old.rejected() {
                *self.old_view_rejected.entry(k).or_default() += v;
            }
        }
        if let Some(actor) = want {
            let q =
                MessageQueue::subscribe_latest(&self.session, &keys::view(&self.run, &actor), 16)
                    .await?;
            tracing::info!(%actor, "watching");
            self.view = Some((actor, q));
        }
        Ok(())
    }

    /// Messages that failed to decode, over every subscription, by reason.
    fn rejected(&self) -> BTreeMap<String, u64> {
        let mut all = self.old_view_rejected.clone();
        let view = self
            .view
            .as_ref()
            .map(|(_, q)| q.rejected())
            .unwrap_or_default();
        for (k, v) in view
            .into_iter()
            .chain(self.actors.rejected())
            .chain(self.learner.rejected())
        {
            *all.entry(k).or_default() += v;
        }
        all
    }
}
