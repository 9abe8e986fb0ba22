//! Publishers for each kind of traffic, and puts that validate and encode first.

use std::sync::PoisonError;
use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

use super::{LatestBytes, parse_key};
use crate::codec::{Message, encode_checked};
use crate::error::ProtoError;

/// A publisher for experience and ΔQ: reliable, `CongestionControl::Block`.
pub async fn reliable_publisher(
    session: &Session,
    key: &str,
) -> Result<Publisher<'static>, ProtoError> {
    declare_publisher(session, key, CongestionControl::Block).await
}

/// A publisher for status reports and weights (latest-wins state): `CongestionControl::Drop`,
/// never stalls the caller.
pub async fn status_publisher(
    session: &Session,
    key: &str,
) -> Result<Publisher<'static>, ProtoError> {
    declare_publisher(session, key, CongestionControl::Drop).await
}

/// A publisher for live-view frames: `CongestionControl::Drop` and low priority, so a slow
/// watcher never holds an actor back. Put on it only while [`watched`] says so.
pub async fn view_publisher(
    session: &Session,
    key: &str,
) -> Result<Publisher<'static>, ProtoError> {
    let key = parse_key(key)?;
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Drop)
        .priority(zenoh::qos::Priority::DataLow)
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare publisher on {key}"), e))
}

/// Whether any subscriber matches `publisher` now. Zenoh knows the remote subscriptions locally
/// (they were declared to this session), so asking costs no traffic; a subscriber that closes
/// its session or loses its link is undeclared, and this turns false.
pub async fn watched(publisher: &Publisher<'_>) -> Result<bool, ProtoError> {
    publisher
        .matching_status()
        .await
        .map(|s| s.matching())
        .map_err(|e| ProtoError::zenoh(format!("matching status of {}", publisher.key_expr()), e))
}

async fn declare_publisher(
    session: &Session,
    key: &str,
    congestion: CongestionControl,
) -> Result<Publisher<'static>, ProtoError> {
    let key = parse_key(key)?;
    session
        .declare_publisher(key.clone())
        .congestion_control(congestion)
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare publisher on {key}"), e))
}

/// Validates, encodes and puts `m`; returns the payload size in bytes.
pub async fn put_message<M: Message>(
    publisher: &Publisher<'_>,
    m: &M,
) -> Result<usize, ProtoError> {
    put_encoded::<M>(publisher, encode_checked(m)?).await
}

/// Puts the encoded `M` in `bytes`; returns the payload size.
async fn put_encoded<M: Message>(
    publisher: &Publisher<'_>,
    bytes: Vec<u8>,
) -> Result<usize, ProtoError> {
    let len = bytes.len();
    publisher.put(bytes).await.map_err(|e| {
        ProtoError::zenoh(format!("put {} on {}", M::NAME, publisher.key_expr()), e)
    })?;
    Ok(len)
}

/// Like [`put_message`] without a declared publisher (blocking congestion control).
pub async fn put_message_to<M: Message>(
    session: &Session,
    key: &str,
    m: &M,
) -> Result<usize, ProtoError> {
    let bytes = encode_checked(m)?;
    let len = bytes.len();
    session
        .put(parse_key(key)?, bytes)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| ProtoError::zenoh(format!("put {} on {key}", M::NAME), e))?;
    Ok(len)
}

/// Encodes `m` once, makes it what [`super::serve_latest`] answers, and puts it: a publisher and
/// its queryable always hand out the same message. (The learner publishes weights through
/// [`super::put_unless_stopped`], which stores them the same way but may be abandoned on a stop.)
pub async fn put_and_store<M: Message>(
    publisher: &Publisher<'_>,
    latest: &LatestBytes,
    m: &M,
) -> Result<usize, ProtoError> {
    let bytes = encode_checked(m)?;
    *latest.lock().unwrap_or_else(PoisonError::into_inner) = Some(bytes.clone());
    put_encoded::<M>(publisher, bytes).await
}

/// Waits until at least one subscriber matches `publisher`. Zenoh routes a put only to
/// subscribers it already knows of, so a put made before a subscription has propagated goes
/// nowhere. Tests and benches call this before their first message; the actor and learner
/// processes do not.
pub async fn wait_for_subscribers(
    publisher: &Publisher<'_>,
    timeout: Duration,
) -> Result<(), ProtoError> {
    let start = Instant::now();
    loop {
        let status = publisher.matching_status().await.map_err(|e| {
            ProtoError::zenoh(format!("matching status of {}", publisher.key_expr()), e)
        })?;
        if status.matching() {
            return Ok(());
        }
        if start.elapsed() >= timeout {
            return Err(ProtoError::Timeout {
                operation: format!("waiting for a subscriber on {}", publisher.key_expr()),
                millis: timeout.as_millis() as u64,
            });
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}
