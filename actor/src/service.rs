//! The actor process: puts what the core (core.rs) produces (experience, ΔQ, status) on Zenoh,
//! hands it the learner's weights and status, and sleeps while the core must wait. Never exits
//! because the learner went away.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tokio::runtime::Runtime;

use atoc_proto::zenoh::Session;
use atoc_proto::zenoh::liveliness::LivelinessToken;
use atoc_proto::zenoh::pubsub::Publisher;
use atoc_proto::{LearnerStatus, MessageQueue, SessionOptions, Weights, keys};

pub use crate::core::ActorSummary;
use crate::core::{ActorCore, CoreConfig, Outgoing};
use crate::{view, wire};

/// Everything one actor process needs: its run, its session, and what its core is built from.
#[derive(Debug, Clone)]
pub struct ActorConfig {
    pub run: String,
    pub session: SessionOptions,
    pub core: CoreConfig,
}

const STATUS_EVERY: Duration = Duration::from_secs(1);
/// Live-view pace while watched: 4 frames a second, enough to follow agents moving.
const VIEW_EVERY: Duration = Duration::from_millis(250);
/// The env the live view shows.
const VIEW_ENV: usize = 0;

struct Links {
    session: Session,
    exp: Vec<Arc<Publisher<'static>>>,
    dq: Vec<Arc<Publisher<'static>>>,
    status: Arc<Publisher<'static>>,
    /// Put on only while a subscriber matches (someone watches).
    view: Publisher<'static>,
    weights: MessageQueue<Weights>,
    learner: MessageQueue<LearnerStatus>,
    _alive: LivelinessToken,
}

impl Links {
    async fn open(cfg: &ActorConfig, teams: &[String]) -> Result<Self> {
        let session = atoc_proto::open_session(&cfg.session)
            .await
            .with_context(|| cfg.session.open_hint("actor"))?;
        let (run, id) = (&cfg.run, &cfg.core.id);
        let mut exp = Vec::new();
        let mut dq = Vec::new();
        for t in teams {
            let e = atoc_proto::reliable_publisher(&session, &keys::experience(run, t, id)).await?;
            exp.push(Arc::new(e));
            let d = atoc_proto::reliable_publisher(&session, &keys::dq(run, t, id)).await?;
            dq.push(Arc::new(d));
        }
        // Reliable: the status carries the finished episodes' reports, which the learner logs.
        let status =
            Arc::new(atoc_proto::reliable_publisher(&session, &keys::actor_status(run, id)).await?);
        let view = atoc_proto::view_publisher(&session, &keys::view(run, id)).await?;
        // Drop-oldest queues: only the newest weights and status matter, and a blocking queue here
        // could close a cycle (actor blocked putting experience, learner blocked putting weights).
        let weights = MessageQueue::subscribe_latest(&session, &keys::weights_all(run), 4).await?;
        let learner =
            MessageQueue::subscribe_latest(&session, &keys::learner_status(run), 4).await?;
        let alive = atoc_proto::declare_alive(&session, run, id).await?;
        Ok(Self {
            session,
            exp,
            dq,
            status,
            view,
            weights,
            learner,
            _alive: alive,
        })
    }
}

/// The actor process: the core plus its Zenoh links and the status timer.
struct Actor {
    cfg: ActorConfig,
    rt: Runtime,
    links: Links,
    core: ActorCore,
    last_status: Instant,
    /// Seen between steps and also while a put is blocked (a congested or cut link).
    stop: Arc<AtomicBool>,
    last_view: Instant,
    /// Weights sets refused so far (from a non-learner, or mismatched).
    refused_weights: u64,
    /// A put was abandoned at a stop: the link is blocked, a flush would only wait again.
    put_abandoned: bool,
}

/// Runs an actor until `stop` is set.
pub fn run(cfg: ActorConfig, stop: Arc<AtomicBool>) -> Result<ActorSummary> {
    cfg.core.settings.validate()?;
    atoc_proto::validate_name("actor", &cfg.core.id)?;
    let mut a = Actor::new(cfg, stop.clone())?;
    a.fetch_initial_weights();
    while !stop.load(Ordering::Relaxed) {
        a.turn()?;
    }
    // Sent if the link takes them within `atoc_proto::STOP_GRACE`; a link that already blocked a
    // put is not waited on again (`send` and `publish_status` skip it).
    let last = a.core.flush_all(Instant::now());
    a.send(last)?;
    a.publish_status()?;
    Ok(a.core.summary())
}

impl Actor {
    fn new(cfg: ActorConfig, stop: Arc<AtomicBool>) -> Result<Self> {
        let core = ActorCore::new(&cfg.core, atoc_proto::PACE_TEAM)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()?;
        let links = rt.block_on(Links::open(&cfg, core.team_names()))?;
        Ok(Self {
            cfg,
            rt,
            links,
            core,
            last_status: Instant::now() - STATUS_EVERY,
            stop,
            last_view: Instant::now(),
            refused_weights: 0,
            put_abandoned: false,
        })
    }

    fn fetch_initial_weights(&mut self) {
        for team in self.core.team_names().to_vec() {
            let key = keys::weights(&self.cfg.run, &team);
            match self.rt.block_on(atoc_proto::fetch_latest::<Weights>(
                &self.links.session,
                &key,
                Duration::from_secs(2),
            )) {
                Ok(Some(w)) => self.apply_weights(w),
                Ok(None) => {
                    tracing::info!(%key, "no weights yet: acting with this actor's own initial networks")
                }
                Err(e) => tracing::warn!(%key, "fetching weights failed: {e}"),
            }
        }
    }

    fn apply_weights(&mut self, w: Weights) {
        let applied = wire::team_weights(w).and_then(|w| self.core.apply_weights(w));
        if let Err(why) = applied {
            self.refused_weights += 1;
            if atoc_proto::worth_logging(self.refused_weights) {
                tracing::warn!(count = self.refused_weights, "ignoring {why}");
            }
        }
    }

    fn turn(&mut self) -> Result<()> {
        for w in self.links.weights.drain(8) {
            self.apply_weights(w.msg);
        }
        if let Some(s) = self.links.learner.drain(64).pop()
            && let Some(warning) = self.core.on_learner_status(
                wire::learner_view(&self.cfg.core.id, &s.msg),
                Instant::now(),
            )
        {
            tracing::warn!("{warning}");
        }
        if self.core.must_wait(Instant::now()) {
            std::thread::sleep(Duration::from_millis(2));
        } else {
            let sends = self.core.step(Instant::now())?;
            self.send(sends)?;
        }
        if self.last_status.elapsed() >= STATUS_EVERY {
            self.publish_status()?;
        }
        if self.last_view.elapsed() >= VIEW_EVERY {
            self.publish_view()?;
        }
        Ok(())
    }

    /// A live-view frame, only while a subscriber matches the view key: a run that nobody
    /// watches makes and sends none.
    fn publish_view(&mut self) -> Result<()> {
        self.last_view = Instant::now();
        if !self.rt.block_on(atoc_proto::watched(&self.links.view))? {
            return Ok(());
        }
        if let Some((rollout, id)) = self.core.view(VIEW_ENV) {
            let frame = view::frame(rollout, VIEW_ENV, id);
            self.rt
                .block_on(atoc_proto::put_message(&self.links.view, &frame))?;
        }
        Ok(())
    }

    fn send(&mut self, sends: Vec<Outgoing>) -> Result<()> {
        if self.put_abandoned {
            return Ok(()); // stopping over a blocked link: these puts would block as well
        }
        let (stop, id) = (&self.stop, &self.cfg.core.id);
        for m in sends {
            let sent = match m {
                Outgoing::Experience { team, chunk } => {
                    let batch = wire::experience(id, &self.core.teams()[team], chunk);
                    atoc_proto::put_unless_stopped(&self.links.exp[team], None, &batch, stop)?
                }
                Outgoing::DeltaQ { team, samples } => {
                    let batch = wire::delta_q(id, samples)?;
                    atoc_proto::put_unless_stopped(&self.links.dq[team], None, &batch, stop)?
                }
            };
            if sent.is_none() {
                self.put_abandoned = true;
                break;
            }
        }
        Ok(())
    }

    fn publish_status(&mut self) -> Result<()> {
        if self.put_abandoned {
            return Ok(()); // stopping over a blocked link: this put would block as well
        }
        let st = wire::status(&self.cfg.core.id, self.core.report());
        if atoc_proto::put_unless_stopped(&self.links.status, None, &st, &self.stop)?.is_none() {
            self.put_abandoned = true;
        }
        self.last_status = Instant::now();
        Ok(())
    }
}

impl Drop for Actor {
    fn drop(&mut self) {
        atoc_proto::close_within(&self.links.session, atoc_proto::STOP_GRACE);
    }
}
