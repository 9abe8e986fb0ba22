//! The live view of one env: the world's bodies, each agent's attention `p` and the groups in
//! force, as a [`ViewFrame`] for whoever watches (`atoc watch`): with wire.rs, the actor's adapter
//! from the core's values to messages.

use atoc_proto::{F32Array, ViewFrame, ViewTeam};
use atoc_world::Disc;

pub use crate::core::FrameId;
use crate::rollout::Rollout;

/// The frame of `env` as it is now.
pub fn frame(rollout: &Rollout, env: usize, id: FrameId<'_>) -> ViewFrame {
    let world = rollout.world.env(env);
    let scene = world.scene();
    let teams = scene
        .teams
        .iter()
        .enumerate()
        .map(|(t, team)| {
            let n = team.positions.len() as u32;
            let p = rollout.attention(t, env);
            ViewTeam {
                name: team.name.clone(),
                radius: f64::from(team.radius),
                positions: F32Array {
                    shape: vec![n, 2],
                    data: team.positions.iter().flatten().copied().collect(),
                },
                attention: F32Array::vector(p.to_vec()),
                groups: rollout
                    .groups(t, env)
                    .iter()
                    .map(|g| atoc_proto::Group::from_indices(g.initiator, &g.members))
                    .collect(),
            }
        })
        .collect();
    ViewFrame {
        schema: atoc_proto::SCHEMA,
        actor: id.actor.to_owned(),
        incarnation: id.incarnation,
        seq: id.seq,
        scenario: world.config().name().to_owned(),
        env: env as u32,
        episode: id.episode,
        step: rollout.step_in_episode(env) as u32,
        policy_version: rollout.policies[atoc_proto::PACE_TEAM].version,
        arena: f64::from(scene.arena),
        teams,
        landmarks: discs(&scene.landmarks),
        ball: discs(scene.ball.as_slice()),
    }
}

fn discs(d: &[Disc]) -> F32Array {
    F32Array {
        shape: vec![d.len() as u32, 3],
        data: d.iter().flat_map(|d| [d.x, d.y, d.radius]).collect(),
    }
}
