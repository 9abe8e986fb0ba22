//! Publishing, subscribing and querying messages over a Zenoh session, one job per file:
//! [`publish`] (publishers and puts), [`stop`] (puts and closes that a stop request may abandon),
//! [`queue`] (subscriptions that decode into a bounded queue), [`query`] (the latest message on
//! request) and [`liveliness`] (which actors are alive).
//!
//! Experience and ΔQ are never dropped on purpose: publishers use
//! `CongestionControl::Block` (a full transmit queue makes `put` wait), and a [`MessageQueue`]
//! whose buffer is full makes the Zenoh receive callback wait, which stops reading the link,
//! which fills the sender's queue, which blocks the sender. Back-pressure thus runs end to end
//! instead of anything being discarded. Status messages and weights (latest-wins) use
//! `CongestionControl::Drop` so they never stall a rollout or the learner.

use std::sync::{Arc, Mutex};

use zenoh::key_expr::KeyExpr;

use crate::error::ProtoError;

mod liveliness;
mod publish;
mod query;
mod queue;
mod stop;

pub use liveliness::{alive_actors, declare_alive};
pub use publish::{
    put_and_store, put_message, put_message_to, reliable_publisher, status_publisher,
    view_publisher, wait_for_subscribers, watched,
};
pub use query::{fetch_latest, serve_latest, store_latest};
pub use queue::{MessageQueue, QUEUE_BYTES, Received};
pub use stop::{STOP_GRACE, close_within, put_unless_stopped};

/// The latest encoded message a queryable answers with (`None`: nothing to serve yet).
pub type LatestBytes = Arc<Mutex<Option<Vec<u8>>>>;

fn parse_key(key: &str) -> Result<KeyExpr<'static>, ProtoError> {
    KeyExpr::new(key.to_owned()).map_err(|e| ProtoError::Key {
        key: key.to_owned(),
        detail: e.to_string(),
    })
}
