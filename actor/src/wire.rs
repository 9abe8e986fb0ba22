//! The actor's adapter to the wire (docs/protocol.md): every conversion between the core's
//! domain values and the messages, and the checks on what arrives beyond decoding. With
//! view.rs (the live-view frame) it is the only part of the actor that knows a message format.

use atoc_proto::{
    ActorStatus, DeltaQBatch, EpisodeReport, ExperienceBatch, F32Array, LearnerStatus, Step,
    Weights, bounds,
};
use atoc_world::TeamSpec;

use crate::core::{Chunk, EpisodeDeltaQ, Report, TeamWeights};
use crate::pace::{LearnerView, Received};
use crate::rollout::TeamEnvStep;

/// The experience batch of `actor` for a chunk of a team of `spec`'s sizes.
pub fn experience(actor: &str, spec: &TeamSpec, c: Chunk) -> ExperienceBatch {
    ExperienceBatch {
        schema: atoc_proto::SCHEMA,
        actor: actor.to_owned(),
        seq: c.seq,
        env: c.env as u32,
        episode: c.episode,
        policy_version: c.policy_version,
        n_agents: spec.n_agents as u32,
        obs_dim: spec.obs_dim as u32,
        act_dim: spec.act_dim as u32,
        steps: c.steps.into_iter().map(|s| step(s, spec)).collect(),
    }
}

fn step(s: TeamEnvStep, spec: &TeamSpec) -> Step {
    let (n, od, ad) = (
        spec.n_agents as u32,
        spec.obs_dim as u32,
        spec.act_dim as u32,
    );
    let arr = |rows: u32, cols: u32, v: Vec<f32>| F32Array {
        shape: vec![rows, cols],
        data: v,
    };
    Step {
        obs: arr(n, od, s.obs),
        actions: arr(n, ad, s.actions),
        rewards: F32Array::vector(s.rewards),
        next_obs: arr(n, od, s.next_obs),
        terminal: s.terminal,
        truncated: s.truncated,
        groups: s
            .groups
            .iter()
            .map(|g| atoc_proto::Group::from_indices(g.initiator, &g.members))
            .collect(),
        neighbours: s.neighbours,
    }
}

/// The ΔQ batch of `actor` for one episode's samples.
pub fn delta_q(actor: &str, d: EpisodeDeltaQ) -> Result<DeltaQBatch, atoc_proto::ProtoError> {
    let dim = d.thought_dim as u32;
    Ok(DeltaQBatch {
        schema: atoc_proto::SCHEMA,
        actor: actor.to_owned(),
        episode: d.episode,
        policy_version: d.policy_version,
        thought_dim: dim,
        thoughts: F32Array::matrix(d.delta_q.len() as u32, dim, d.thoughts)?,
        delta_q: F32Array::vector(d.delta_q),
    })
}

/// A team's weights from the learner, refused (naming the tensor and value) when a value lies
/// outside `±bounds::WEIGHT` (docs/protocol.md, "Value bounds"): a set beyond it was not made by
/// training (a hostile or broken publisher) and would drive the policy to saturated or
/// non-finite actions.
pub fn team_weights(w: Weights) -> Result<TeamWeights, String> {
    check_weight_bounds(&w)?;
    Ok(TeamWeights {
        method: w.method,
        team: w.team,
        version: w.version,
        tensors: w
            .tensors
            .into_iter()
            .map(|t| atoc_model::NamedTensor {
                shape: t.dims(),
                name: t.name,
                data: t.data,
            })
            .collect(),
    })
}

/// Refuses weights with a value outside `±bounds::WEIGHT`, naming the tensor and the value.
pub fn check_weight_bounds(w: &Weights) -> Result<(), String> {
    for t in &w.tensors {
        if let Some((_, v)) = bounds::first_outside(&t.data, bounds::WEIGHT) {
            return Err(format!(
                "weights v{}: {} holds {v}, outside ±{}",
                w.version,
                t.name,
                bounds::WEIGHT
            ));
        }
    }
    Ok(())
}

/// What `actor` needs of a learner status.
pub fn learner_view(actor: &str, s: &LearnerStatus) -> LearnerView {
    LearnerView {
        env_steps: s.env_steps,
        allowed_steps: s.allowed_steps,
        mine: s.per_actor.get(actor).map(|c| Received {
            batches: c.batches,
            last_seq: c.last_seq,
        }),
    }
}

/// The status message of `actor` for a report of its core.
pub fn status(actor: &str, r: Report) -> ActorStatus {
    ActorStatus {
        schema: atoc_proto::SCHEMA,
        actor: actor.to_owned(),
        steps: r.env_steps,
        episodes: r.episodes,
        recent_return: r.recent_return,
        metrics: r.metrics,
        version_in_use: r.version_in_use,
        waiting: r.waiting,
        finished: r
            .finished
            .into_iter()
            .map(|e| EpisodeReport {
                team: e.team,
                env: e.env as u32,
                episode: e.episode,
                policy_version: e.policy_version,
                ret: e.ret,
                comm_rate: e.comm_rate,
                metrics: e.metrics,
            })
            .collect(),
        view_frames: r.view_frames,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights(values: Vec<f32>) -> Weights {
        let n = values.len() as u32;
        let t = atoc_proto::NamedTensor {
            name: "actor.l0.weight".into(),
            shape: vec![n],
            data: values,
        };
        Weights::new(7, "atoc", "agents", vec![t])
    }

    #[test]
    fn weights_beyond_the_bound_are_refused_with_the_tensor_and_value_named() {
        assert!(check_weight_bounds(&weights(vec![0.5, -bounds::WEIGHT, bounds::WEIGHT])).is_ok());
        for bad in [3.4e38, -2e6, f32::INFINITY, f32::NAN] {
            let e = team_weights(weights(vec![0.1, bad])).unwrap_err();
            assert!(e.contains("actor.l0.weight") && e.contains("v7"), "{e}");
        }
    }
}
