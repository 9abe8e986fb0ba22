//! atoc's wire protocol: the messages actors and the learner exchange, their MessagePack codec
//! and validation, their Zenoh key expressions, and helpers to open sessions and to publish,
//! subscribe and query. Knows nothing of the model or the world. `docs/protocol.md` specifies the
//! bytes for implementations in other languages.

mod array;
pub mod bounds;
mod codec;
mod error;
mod experience;
pub mod keys;
pub mod limits;
mod log_throttle;
mod session;
mod status;
mod transport;
mod validate;
mod view;
mod weights;

pub use array::{F32Array, f32_le};
pub use codec::{Message, decode, decode_from, encode, encode_checked};
pub use error::ProtoError;
pub use experience::{DeltaQBatch, ExperienceBatch, Group, PACE_TEAM, Step};
pub use limits::{MAX_STEPS_PER_BATCH, SCHEMA};
pub use log_throttle::worth_logging;
pub use secrecy::{ExposeSecret, SecretString};
pub use session::{
    BLOCK_WAIT_BEFORE_CLOSE_US, MAX_ZENOH_MESSAGE, Mode, PEER_DEFAULT_LISTEN, SessionOptions,
    open_session,
};
pub use status::{ActorCounts, ActorStatus, EpisodeReport, LearnerStatus};
pub use transport::{
    LatestBytes, MessageQueue, QUEUE_BYTES, Received, STOP_GRACE, alive_actors, close_within,
    declare_alive, fetch_latest, put_and_store, put_message, put_message_to, put_unless_stopped,
    reliable_publisher, serve_latest, status_publisher, store_latest, view_publisher,
    wait_for_subscribers, watched,
};
pub use validate::{validate_label, validate_name};
pub use view::{ViewFrame, ViewTeam};
pub use weights::{NamedTensor, Weights};

/// The Zenoh crate this protocol is built on, so callers use the same version.
pub use zenoh;
