//! Liveliness: each actor holds a token while it runs; the learner lists who holds one.

use std::time::Duration;

use zenoh::Session;
use zenoh::liveliness::LivelinessToken;

use super::parse_key;
use crate::error::ProtoError;
use crate::keys;

/// Declares the actor's liveliness token `atoc/<run>/alive/<actor>`; it vanishes when dropped or
/// when the process dies.
pub async fn declare_alive(
    session: &Session,
    run: &str,
    actor: &str,
) -> Result<LivelinessToken, ProtoError> {
    let key = keys::checked(&[("run", run), ("actor", actor)], || {
        keys::alive(run, actor)
    })?;
    session
        .liveliness()
        .declare_token(parse_key(&key)?)
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare liveliness token {key}"), e))
}

/// The actors of `run` whose liveliness tokens are visible now, sorted.
pub async fn alive_actors(
    session: &Session,
    run: &str,
    timeout: Duration,
) -> Result<Vec<String>, ProtoError> {
    let key = keys::alive_all(run);
    let replies = session
        .liveliness()
        .get(parse_key(&key)?)
        .timeout(timeout)
        .await
        .map_err(|e| ProtoError::zenoh(format!("liveliness get {key}"), e))?;
    let mut actors = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result()
            && let Some(actor) = sample.key_expr().as_str().rsplit('/').next()
        {
            actors.push(actor.to_owned());
        }
    }
    actors.sort();
    actors.dedup();
    Ok(actors)
}
