//! Key expressions: everything of one run lives under `atoc/<run>/`.
//!
//! The builders take names that passed [`validate_name`] (`[A-Za-z0-9_-]{1,64}`, so never a `/`,
//! `*` or `$`); [`checked`] builds a key after validating its parts, for names from users.

use crate::error::ProtoError;
pub use crate::validate::validate_name;

/// `atoc/<run>/exp/<team>/<actor>`: [`crate::ExperienceBatch`] stream of one actor.
pub fn experience(run: &str, team: &str, actor: &str) -> String {
    format!("atoc/{run}/exp/{team}/{actor}")
}

/// `atoc/<run>/exp/**`: every actor's experience, every team.
pub fn experience_all(run: &str) -> String {
    format!("atoc/{run}/exp/**")
}

/// `atoc/<run>/dq/<team>/<actor>`: [`crate::DeltaQBatch`] stream of one actor.
pub fn dq(run: &str, team: &str, actor: &str) -> String {
    format!("atoc/{run}/dq/{team}/{actor}")
}

/// `atoc/<run>/dq/**`.
pub fn dq_all(run: &str) -> String {
    format!("atoc/{run}/dq/**")
}

/// `atoc/<run>/weights/<team>`: [`crate::Weights`], put by the learner and served for `get`.
pub fn weights(run: &str, team: &str) -> String {
    format!("atoc/{run}/weights/{team}")
}

/// `atoc/<run>/weights/*`.
pub fn weights_all(run: &str) -> String {
    format!("atoc/{run}/weights/*")
}

/// `atoc/<run>/status/actor/<actor>`: [`crate::ActorStatus`].
pub fn actor_status(run: &str, actor: &str) -> String {
    format!("atoc/{run}/status/actor/{actor}")
}

/// `atoc/<run>/status/actor/*`.
pub fn actor_status_all(run: &str) -> String {
    format!("atoc/{run}/status/actor/*")
}

/// `atoc/<run>/status/learner`: [`crate::LearnerStatus`], a queryable.
pub fn learner_status(run: &str) -> String {
    format!("atoc/{run}/status/learner")
}

/// `atoc/<run>/alive/<actor>`: the actor's liveliness token.
pub fn alive(run: &str, actor: &str) -> String {
    format!("atoc/{run}/alive/{actor}")
}

/// `atoc/<run>/alive/*`.
pub fn alive_all(run: &str) -> String {
    format!("atoc/{run}/alive/*")
}

/// `atoc/<run>/view/<actor>`: [`crate::ViewFrame`]s of one actor, put only while subscribed.
pub fn view(run: &str, actor: &str) -> String {
    format!("atoc/{run}/view/{actor}")
}

/// `atoc/<run>/view/*`.
pub fn view_all(run: &str) -> String {
    format!("atoc/{run}/view/*")
}

/// Validates `(kind, name)` pairs, then joins them with `build`; e.g.
/// `checked(&[("run", run), ("team", team), ("actor", actor)], || experience(run, team, actor))`.
pub fn checked(
    parts: &[(&str, &str)],
    build: impl FnOnce() -> String,
) -> Result<String, ProtoError> {
    for (kind, name) in parts {
        validate_name(kind, name)?;
    }
    Ok(build())
}

/// The parts of a per-actor stream key (`exp` or `dq`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamKey<'a> {
    pub run: &'a str,
    /// `"exp"` or `"dq"`
    pub stream: &'a str,
    pub team: &'a str,
    pub actor: &'a str,
}

/// Splits `atoc/<run>/<exp|dq>/<team>/<actor>`; the learner takes the team from here since the
/// messages themselves do not repeat it.
pub fn parse_stream_key(key: &str) -> Result<StreamKey<'_>, ProtoError> {
    let bad = |detail: &str| ProtoError::Key {
        key: key.to_owned(),
        detail: detail.to_owned(),
    };
    let parts: Vec<&str> = key.split('/').collect();
    let [atoc, run, stream, team, actor] = parts[..] else {
        return Err(bad("expected atoc/<run>/<exp|dq>/<team>/<actor>"));
    };
    if atoc != "atoc" || !matches!(stream, "exp" | "dq") {
        return Err(bad("expected atoc/<run>/<exp|dq>/<team>/<actor>"));
    }
    for (kind, name) in [("run", run), ("team", team), ("actor", actor)] {
        validate_name(kind, name)?;
    }
    Ok(StreamKey {
        run,
        stream,
        team,
        actor,
    })
}

/// The message's own id (`actor`, `team`) must be the key's last segment, so one actor cannot
/// speak for another by mistake.
pub(crate) fn last_segment_is(key: &str, kind: &str, expected: &str) -> Result<(), ProtoError> {
    let last = key.rsplit('/').next().unwrap_or(key);
    if last == expected {
        Ok(())
    } else {
        Err(ProtoError::Key {
            key: key.to_owned(),
            detail: format!("last segment {last:?} differs from the message's {kind} {expected:?}"),
        })
    }
}
