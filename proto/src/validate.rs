//! Checks shared by the message validators. Paths are built lazily (`impl Fn() -> String`) so the
//! happy path allocates nothing.

use crate::error::ProtoError;
use crate::limits::{MAX_LABEL_LEN, MAX_NAME_LEN};

/// Checks a run, team, actor or method name: `[A-Za-z0-9_-]{1,64}`.
///
/// `kind` names what the string is (`"actor"`, `"run"`), and appears in the error.
pub fn validate_name(kind: &str, value: &str) -> Result<(), ProtoError> {
    check_charset(kind, value, MAX_NAME_LEN, "[A-Za-z0-9_-]", |c| {
        c.is_ascii_alphanumeric() || c == '_' || c == '-'
    })
}

/// Checks a tensor name, metric name or status-map key: `[A-Za-z0-9_.:/-]{1,128}`.
pub fn validate_label(kind: &str, value: &str) -> Result<(), ProtoError> {
    check_charset(kind, value, MAX_LABEL_LEN, "[A-Za-z0-9_.:/-]", |c| {
        c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ':' | '/')
    })
}

fn check_charset(
    kind: &str,
    value: &str,
    max_len: usize,
    class: &str,
    allowed: impl Fn(char) -> bool,
) -> Result<(), ProtoError> {
    let err = |detail: String| ProtoError::Name {
        kind: kind.to_owned(),
        value: value.chars().take(80).collect(),
        detail,
    };
    if value.is_empty() || value.len() > max_len {
        return Err(err(format!(
            "length {} is outside 1..={max_len} (allowed {class}{{1,{max_len}}})",
            value.len()
        )));
    }
    if let Some((at, c)) = value.char_indices().find(|&(_, c)| !allowed(c)) {
        return Err(err(format!(
            "character {c:?} at byte {at} is not in {class}"
        )));
    }
    Ok(())
}

pub(crate) fn check_range(
    field: impl Fn() -> String,
    value: u64,
    min: u64,
    max: u64,
) -> Result<(), ProtoError> {
    if value < min || value > max {
        return Err(ProtoError::OutOfRange {
            field: field(),
            value,
            min,
            max,
        });
    }
    Ok(())
}

pub(crate) fn check_len(
    field: impl Fn() -> String,
    len: usize,
    min: usize,
    max: usize,
) -> Result<(), ProtoError> {
    check_range(field, len as u64, min as u64, max as u64)
}

/// Every value finite. The scan is a branch-free OR over the exponent bits (vectorises); the index
/// of the first bad value is only looked for once we know there is one.
pub(crate) fn check_finite(field: impl Fn() -> String, data: &[f32]) -> Result<(), ProtoError> {
    let any_bad = data.iter().fold(false, |bad, x| {
        bad | (x.to_bits() & 0x7f80_0000 == 0x7f80_0000)
    });
    if !any_bad {
        return Ok(());
    }
    let index = data.iter().position(|x| !x.is_finite()).unwrap_or(0);
    Err(ProtoError::NonFinite {
        field: field(),
        index,
        value: f64::from(data[index]),
    })
}

pub(crate) fn check_finite_f64(field: impl Fn() -> String, value: f64) -> Result<(), ProtoError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ProtoError::NonFinite {
            field: field(),
            index: 0,
            value,
        })
    }
}

pub(crate) fn check_schema(message: &'static str, found: u16) -> Result<(), ProtoError> {
    if found == crate::limits::SCHEMA {
        Ok(())
    } else {
        Err(ProtoError::Schema {
            message,
            found,
            expected: crate::limits::SCHEMA,
        })
    }
}
