//! The learner: replay of joint steps, the ATOC/DDPG updates, attention training on ΔQ, weight
//! publishing, checkpoints and metrics, as one process that talks to actors only through Zenoh.

pub mod allocator;
pub mod attention;
pub mod batch;
pub mod checkpoint;
pub mod core;
pub mod limiter;
mod links;
pub mod metrics;
mod phase_steps;
pub mod replay;
pub mod senders;
pub mod service;
pub mod settings;
mod targets;
pub mod trainer;
pub mod wire;

pub use crate::core::{LearnerCore, TeamSpec, Work};
pub use attention::{AttentionLabels, AttentionStats};
pub use service::{LearnerConfig, LearnerSummary, run};
pub use settings::LearnerSettings;
pub use trainer::{Hyper, PhaseUpdate, TeamTrainer};
