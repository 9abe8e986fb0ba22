//! MessagePack encoding (struct-as-map, field names as keys) and validated decoding.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::ProtoError;
use crate::limits::{MAX_DEPTH, MAX_MESSAGE_BYTES, SCHEMA};

/// A message type that crosses the wire. Each travels on its own key expression.
pub trait Message: Serialize + DeserializeOwned {
    /// Type name used in error messages.
    const NAME: &'static str;

    /// The `schema` field.
    fn schema(&self) -> u16;

    /// Every rule of `docs/protocol.md` for this message: schema, names, ranges, shapes,
    /// finiteness, group rules, checksum.
    fn validate(&self) -> Result<(), ProtoError>;

    /// The message agrees with the key expression it arrived on (default: no rule).
    fn check_key(&self, _key: &str) -> Result<(), ProtoError> {
        Ok(())
    }

    /// Expected encoded size, to allocate the output buffer once.
    fn size_hint(&self) -> usize {
        256
    }
}

/// Encodes `m` as MessagePack with named fields. Does not validate (see [`encode_checked`]).
pub fn encode<M: Message>(m: &M) -> Vec<u8> {
    let mut out = Vec::with_capacity(m.size_hint());
    // Writing into a Vec cannot fail, and every message type is a struct of sized fields with
    // string keys, which rmp-serde always accepts: an error here is a bug in this crate.
    m.serialize(&mut rmp_serde::Serializer::new(&mut out).with_struct_map())
        .expect("MessagePack encoding of a proto message into a Vec cannot fail");
    out
}

/// Validates, then encodes; refuses results over [`MAX_MESSAGE_BYTES`]. What senders use, so a bad
/// message is caught where it was made rather than counted as rejected somewhere else.
pub fn encode_checked<M: Message>(m: &M) -> Result<Vec<u8>, ProtoError> {
    m.validate()?;
    let bytes = encode(m);
    check_size::<M>(bytes.len())?;
    Ok(bytes)
}

/// Decodes and validates one message. Never panics: any byte string either yields a message that
/// passed [`Message::validate`] or a [`ProtoError`] saying what is wrong.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, ProtoError> {
    check_size::<M>(bytes.len())?;
    let m: M = match from_slice(bytes) {
        Ok(m) => m,
        // A payload of another schema may not even have our fields: report the version, which is
        // the real cause, rather than a missing field.
        Err(err) => return Err(schema_error::<M>(bytes).unwrap_or_else(|| malformed::<M>(err))),
    };
    m.validate()?;
    Ok(m)
}

/// Decodes, validates and checks the message against the key it arrived on.
pub fn decode_from<M: Message>(key: &str, bytes: &[u8]) -> Result<M, ProtoError> {
    let m: M = decode(bytes)?;
    m.check_key(key)?;
    Ok(m)
}

fn from_slice<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, rmp_serde::decode::Error> {
    let mut de = rmp_serde::Deserializer::from_read_ref(bytes);
    de.set_max_depth(MAX_DEPTH);
    T::deserialize(&mut de)
}

#[derive(Deserialize)]
struct SchemaProbe {
    schema: u16,
}

fn schema_error<M: Message>(bytes: &[u8]) -> Option<ProtoError> {
    let probe: SchemaProbe = from_slice(bytes).ok()?;
    (probe.schema != SCHEMA).then_some(ProtoError::Schema {
        message: M::NAME,
        found: probe.schema,
        expected: SCHEMA,
    })
}

fn malformed<M: Message>(err: rmp_serde::decode::Error) -> ProtoError {
    ProtoError::Malformed {
        message: M::NAME,
        detail: err.to_string(),
    }
}

fn check_size<M: Message>(len: usize) -> Result<(), ProtoError> {
    if len > MAX_MESSAGE_BYTES {
        return Err(ProtoError::TooLarge {
            what: format!("{} payload", M::NAME),
            size: len as u64,
            limit: MAX_MESSAGE_BYTES as u64,
        });
    }
    Ok(())
}
