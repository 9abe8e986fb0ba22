//! The latest message on request: a queryable that serves stored bytes, and the query that asks.

use std::sync::PoisonError;
use std::time::Duration;

use zenoh::Session;
use zenoh::Wait;
use zenoh::query::Queryable;

use super::{LatestBytes, parse_key};
use crate::codec::{Message, decode_from, encode_checked};
use crate::error::ProtoError;

/// Validates and encodes `m` into `latest` without publishing (e.g. the learner status).
pub fn store_latest<M: Message>(latest: &LatestBytes, m: &M) -> Result<usize, ProtoError> {
    let bytes = encode_checked(m)?;
    let len = bytes.len();
    *latest.lock().unwrap_or_else(PoisonError::into_inner) = Some(bytes);
    Ok(len)
}

/// Asks the queryable(s) on `key` for their latest message. `Ok(None)`: nobody answered within
/// `timeout` (or none has anything yet). With several answers the first valid one wins; if all
/// answers were invalid, the last error is returned.
pub async fn fetch_latest<M: Message>(
    session: &Session,
    key: &str,
    timeout: Duration,
) -> Result<Option<M>, ProtoError> {
    let replies = session
        .get(parse_key(key)?)
        .timeout(timeout)
        .await
        .map_err(|e| ProtoError::zenoh(format!("get {key}"), e))?;
    let mut last_err = None;
    while let Ok(reply) = replies.recv_async().await {
        match reply.result() {
            Ok(sample) => {
                match decode_from::<M>(sample.key_expr().as_str(), &sample.payload().to_bytes()) {
                    Ok(m) => return Ok(Some(m)),
                    Err(e) => last_err = Some(e),
                }
            }
            Err(e) => {
                let detail = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                last_err = Some(ProtoError::Zenoh {
                    operation: format!("get {key}"),
                    detail,
                });
            }
        }
    }
    last_err.map_or(Ok(None), Err)
}

/// Declares a queryable on `key` that answers every query with the bytes in `latest` (no answer
/// while it is `None`). Keep the returned value alive for as long as it should answer.
pub async fn serve_latest(
    session: &Session,
    key: &str,
    latest: LatestBytes,
) -> Result<Queryable<()>, ProtoError> {
    let reply_key = parse_key(key)?;
    let cb_key = reply_key.clone();
    session
        .declare_queryable(reply_key)
        .callback(move |query| {
            let bytes = latest
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .clone();
            if let Some(bytes) = bytes
                && let Err(e) = query.reply(cb_key.clone(), bytes).wait()
            {
                tracing::warn!(key = %cb_key, "reply to query failed: {e}");
            }
        })
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare queryable on {key}"), e))
}
