//! Rollout actors: vectorised particle worlds driven by the team policies (thoughts, attention,
//! groups, channel, OU noise), publishing experience and ΔQ over Zenoh and following the
//! learner's weights. Also the deterministic test games behind `atoc eval`.

pub mod comm_roles;
pub mod core;
pub mod critic_aim;
pub mod eval;
pub mod noise;
pub mod pace;
pub mod relay_probe;
pub mod rollout;
pub mod service;
pub mod settings;
pub mod view;
pub mod wire;

pub use crate::core::{ActorCore, CoreConfig, Outgoing};
/// The world crate, so the CLI can build scenarios without depending on it directly.
pub use atoc_world as world;
pub use rollout::{Mode, Rollout, TeamPolicy};
pub use service::{ActorConfig, ActorSummary, run};
pub use settings::{ActorSettings, InitiatorRule};
