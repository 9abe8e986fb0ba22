//! Documented bounds every decoded message is checked against.
//!
//! They exist so that a hostile or buggy peer cannot make a receiver allocate without bound or
//! index out of range; they are far above what the paper's experiments need (N ≤ 1000 agents,
//! obs ≤ 48 dims, 100-step episodes), so legitimate traffic never meets them.

/// The schema version this build writes and accepts.
pub const SCHEMA: u16 = 1;

/// Largest encoded payload accepted by `decode` (and produced by `encode_checked`).
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;
/// Agents per env (`n_agents`): the paper's largest test is 1000.
pub const MAX_AGENTS: u32 = 4096;
/// `obs_dim`, `act_dim`, `thought_dim`.
pub const MAX_DIM: u32 = 1024;
/// Joint steps in one `ExperienceBatch`.
pub const MAX_STEPS_PER_BATCH: usize = 1024;
/// Groups in one step: each agent initiates at most one group.
pub const MAX_GROUPS_PER_STEP: usize = MAX_AGENTS as usize;
/// Neighbour slots per agent in a `Step` (the neighbours critic's K).
pub const MAX_NEIGHBOUR_SLOTS: usize = 16;
/// Samples `k` in one `DeltaQBatch` (initiators over one actor-episode).
pub const MAX_DQ_SAMPLES: usize = 1 << 16;
/// Tensors in one `Weights` message.
pub const MAX_TENSORS: usize = 4096;
/// Bytes of one tensor's f32 data.
pub const MAX_TENSOR_BYTES: usize = 64 << 20;
/// Rank of one tensor.
pub const MAX_RANK: usize = 8;
/// Entries in a status map (metrics, per-actor counts, rejected reasons).
pub const MAX_MAP_ENTRIES: usize = 1024;
/// Run, team, actor and method names: `[A-Za-z0-9_-]{1,MAX_NAME_LEN}`.
pub const MAX_NAME_LEN: usize = 64;
/// Tensor names, metric names and map keys: `[A-Za-z0-9_.:/-]{1,MAX_LABEL_LEN}`.
pub const MAX_LABEL_LEN: usize = 128;
/// Nesting depth the MessagePack reader follows (our messages nest 6 deep; unknown fields are
/// skipped recursively, so this bounds the stack a crafted payload can use).
pub const MAX_DEPTH: usize = 16;
/// Teams in one `ViewFrame` (the scenarios have one or two).
pub const MAX_VIEW_TEAMS: usize = 16;
/// Largest coordinate or radius magnitude in a `ViewFrame` (the arenas are a few units wide).
pub const MAX_VIEW_COORD: f64 = 1e4;
