//! ATOC's networks and communication for one team: actor (μ_I, bi-LSTM channel g, μ_II),
//! critic, attention unit, grouping, ΔQ and the CommNet/BiCNet/DDPG baselines, on burn 0.22.
//! Plain arrays in, tensors or arrays out; nothing here knows about Zenoh or the world.

pub mod channel;
mod channel_bank;
pub mod channel_use;
pub mod config;
pub mod delta_q;
mod dense;
pub mod device;
pub mod dispatch;
mod fused;
pub mod grouping;
pub mod init;
mod lstm_cell;
mod lstm_wave;
pub mod neighbours;
pub mod nets;
pub mod plan;
pub mod weights;

pub use burn;
pub use channel::Channel;
pub use channel_use::{ChannelUse, channel_use};
pub use config::{
    ChannelInput, ConfigError, CriticKind, LoneRule, MAX_CRITIC_NEIGHBOURS, Method, ModelConfig,
    OWN_POSITION, UnknownMethod,
};
pub use delta_q::{delta_q, delta_q_given};
#[cfg(feature = "cuda")]
pub use device::cuda_device;
pub use device::{cpu_device, on_compute_pool, tensor2, to_vec};
pub use grouping::{Group, comm_matrix, communicating, form_groups, groups_threshold};
pub use init::{ParamInit, team_seed};
pub use neighbours::{NeighbourInput, Neighbourhood, to_global_order};
pub use nets::{ActorNet, Attention, Critic, Encoder, PolicyHead, TeamNets};
pub use plan::{CommPlan, GroupPlan, MeanPlan, PlanError};
pub use weights::{
    NamedTensor, WeightsError, export_named, from_safetensors_bytes, import_named,
    load_safetensors, save_safetensors, strip_prefix, to_safetensors_bytes,
};
