//! The one error type of the crate: every variant names what was wrong and where.

use thiserror::Error;

/// Why a message, name or session operation was refused.
///
/// `field` strings are paths into the message (`steps[3].groups[1].members[2]`) so a log line
/// points at the offending value without a debugger.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProtoError {
    /// The bytes are not MessagePack of the expected message shape.
    #[error("malformed {message}: {detail}")]
    Malformed {
        message: &'static str,
        detail: String,
    },
    /// The payload speaks another schema version.
    #[error("{message}: schema {found} is not supported (this build speaks schema {expected})")]
    Schema {
        message: &'static str,
        found: u16,
        expected: u16,
    },
    /// The whole payload is larger than [`crate::limits::MAX_MESSAGE_BYTES`] (or a tensor limit).
    #[error("{what} is {size} bytes, over the limit of {limit} bytes")]
    TooLarge { what: String, size: u64, limit: u64 },
    /// A count or dimension outside its documented range.
    #[error("{field} = {value} is outside the allowed range {min}..={max}")]
    OutOfRange {
        field: String,
        value: u64,
        min: u64,
        max: u64,
    },
    /// An array whose shape or length disagrees with the header fields.
    #[error("{field}: shape {found:?} does not match the expected {expected:?}")]
    Shape {
        field: String,
        found: Vec<u64>,
        expected: Vec<u64>,
    },
    /// A NaN or infinite float.
    #[error("{field}[{index}] = {value} is not finite")]
    NonFinite {
        field: String,
        index: usize,
        value: f64,
    },
    /// A value that breaks a rule not covered by the other variants.
    #[error("{field}: {detail}")]
    Invalid { field: String, detail: String },
    /// A communication group that breaks the group rules.
    #[error("{field}: {detail}")]
    Group { field: String, detail: String },
    /// A run, team, actor, method, tensor or metric name outside its character set or length.
    #[error("{kind} name {value:?} is invalid: {detail}")]
    Name {
        kind: String,
        value: String,
        detail: String,
    },
    /// Two entries that must be distinct are not (tensor names, initiators).
    #[error("{field}: {value:?} appears more than once")]
    Duplicate { field: String, value: String },
    /// A weights message whose tensors do not hash to its `checksum`.
    #[error(
        "weights checksum mismatch: message says {declared:#018x}, tensors hash to {computed:#018x}"
    )]
    Checksum { declared: u64, computed: u64 },
    /// The key expression a message arrived on disagrees with the message (e.g. another actor's id).
    #[error("key {key:?}: {detail}")]
    Key { key: String, detail: String },
    /// The Zenoh configuration could not be built.
    #[error("zenoh config {setting}: {detail}")]
    Config { setting: String, detail: String },
    /// A Zenoh session operation failed.
    #[error("zenoh {operation}: {detail}")]
    Zenoh { operation: String, detail: String },
    /// No answer within the allowed time.
    #[error("{operation}: no answer within {millis} ms")]
    Timeout { operation: String, millis: u64 },
}

impl ProtoError {
    /// A short stable label for counting rejected messages by reason (`rejected()` maps).
    pub fn reason(&self) -> &'static str {
        match self {
            ProtoError::Malformed { .. } => "malformed",
            ProtoError::Schema { .. } => "schema",
            ProtoError::TooLarge { .. } => "too_large",
            ProtoError::OutOfRange { .. } => "out_of_range",
            ProtoError::Shape { .. } => "shape",
            ProtoError::NonFinite { .. } => "non_finite",
            ProtoError::Invalid { .. } => "invalid",
            ProtoError::Group { .. } => "group",
            ProtoError::Name { .. } => "name",
            ProtoError::Duplicate { .. } => "duplicate",
            ProtoError::Checksum { .. } => "checksum",
            ProtoError::Key { .. } => "key",
            ProtoError::Config { .. } => "config",
            ProtoError::Zenoh { .. } => "zenoh",
            ProtoError::Timeout { .. } => "timeout",
        }
    }

    pub(crate) fn zenoh(operation: impl Into<String>, err: impl std::fmt::Display) -> Self {
        ProtoError::Zenoh {
            operation: operation.into(),
            detail: err.to_string(),
        }
    }
}
