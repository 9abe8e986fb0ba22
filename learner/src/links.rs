//! The learner's Zenoh side: the subscriptions experience, ΔQ and actor statuses arrive on, the
//! weights and status publishers, and the queryables that answer `get` for the latest of each.

use std::sync::Arc;

use anyhow::{Context, Result};

use atoc_proto::zenoh::Session;
use atoc_proto::zenoh::pubsub::Publisher;
use atoc_proto::zenoh::query::Queryable;
use atoc_proto::{
    ActorStatus, DeltaQBatch, ExperienceBatch, LatestBytes, MessageQueue, SessionOptions, keys,
};

/// Queue sizes: bounded so a slow learner pushes back on actors instead of growing without limit.
const EXP_QUEUE: usize = 256;
pub const SMALL_QUEUE: usize = 64;

/// What the learner process holds open on its session.
pub struct Links {
    pub session: Session,
    pub exp: MessageQueue<ExperienceBatch>,
    pub dq: MessageQueue<DeltaQBatch>,
    pub actor_status: MessageQueue<ActorStatus>,
    pub weights_pub: Vec<Arc<Publisher<'static>>>,
    pub weights_latest: Vec<LatestBytes>,
    pub status_pub: Publisher<'static>,
    pub status_latest: LatestBytes,
    _queryables: Vec<Queryable<()>>,
}

impl Links {
    /// Opens the session of `options` and everything run `run` with teams `teams` needs.
    pub async fn open(options: &SessionOptions, run: &str, teams: &[String]) -> Result<Self> {
        let session = atoc_proto::open_session(options)
            .await
            .with_context(|| options.open_hint("learner"))?;
        let exp = MessageQueue::subscribe(&session, &keys::experience_all(run), EXP_QUEUE).await?;
        let dq = MessageQueue::subscribe(&session, &keys::dq_all(run), SMALL_QUEUE).await?;
        let actor_status =
            MessageQueue::subscribe(&session, &keys::actor_status_all(run), SMALL_QUEUE).await?;
        let mut weights_pub = Vec::new();
        let mut weights_latest = Vec::new();
        let mut queryables = Vec::new();
        for team in teams {
            let key = keys::weights(run, team);
            // Drop, not Block: weights are latest-wins state (actors keep only the newest and the
            // next set follows within `publish_every_s`), and with Block one actor's cut or
            // congested link stalled the whole learner in this put (tests/faults.rs, link cut).
            weights_pub.push(Arc::new(
                atoc_proto::status_publisher(&session, &key).await?,
            ));
            let latest = LatestBytes::default();
            queryables.push(atoc_proto::serve_latest(&session, &key, latest.clone()).await?);
            weights_latest.push(latest);
        }
        let status_key = keys::learner_status(run);
        let status_pub = atoc_proto::status_publisher(&session, &status_key).await?;
        let status_latest = LatestBytes::default();
        queryables
            .push(atoc_proto::serve_latest(&session, &status_key, status_latest.clone()).await?);
        Ok(Self {
            session,
            exp,
            dq,
            actor_status,
            weights_pub,
            weights_latest,
            status_pub,
            status_latest,
            _queryables: queryables,
        })
    }
}
