//! The view radius that navigation and predator–prey share: its config form, its check, and
//! the "seen" flags it adds to an observation.
//!
//! `view_radius` is an `Option<f32>`: `None` is an unlimited view, today's k nearest at any
//! distance with today's layout, bit for bit; `Some(r)` hides every agent and landmark whose
//! centre is farther than `r` from the observer's (`dx² + dy² > r²` in f32, the grid's own
//! comparison): its slot stays zero, its flag is 0, and an agent so hidden is not in the
//! observable field. A finite radius appends one 0/1 flag per entity slot after today's blocks,
//! in slot order, so every offset of today's layout keeps its meaning.
//!
//! In TOML and JSON the field reads `view_radius = 0.5` or `view_radius = "unlimited"` (also
//! the default when the field is absent, and what an unlimited view is written as): TOML has no
//! null, so a plain `Option` would be left out of `atoc print-config`, and JSON cannot carry
//! `inf`.

use crate::check::{Check, ConfigError};

/// How an unlimited view is written in a config file.
pub const UNLIMITED: &str = "unlimited";

/// The squared distance up to which an entity is seen: `r²`, or infinity for an unlimited view.
#[inline]
pub(crate) fn max_d2(view_radius: Option<f32>) -> f32 {
    view_radius.map_or(f32::INFINITY, |r| r * r)
}

/// Flag slots in an observation: `slots` for a flagged layout (a finite radius, or navigation's
/// blind agents), none otherwise.
pub(crate) fn flag_dims(flagged: bool, slots: usize) -> usize {
    if flagged { slots } else { 0 }
}

/// Writes 1 into the first `seen` of a block's flags at `row[at..]` (the rest are already zero);
/// nothing for a layout without flags (an unlimited view).
#[inline]
pub(crate) fn write_flags(row: &mut [f32], flagged: bool, at: usize, seen: usize) {
    if flagged {
        row[at..at + seen].fill(1.0);
    }
}

/// Reads a view radius as a flag gives it: `"unlimited"` or a number, finite and > 0.
pub fn parse_radius(s: &str) -> Result<Option<f32>, ConfigError> {
    let bad = || ConfigError::new("view_radius", s, ALLOWED);
    if s.trim() == UNLIMITED {
        return Ok(None);
    }
    let r: f32 = s.trim().parse().map_err(|_| bad())?;
    if r.is_finite() && r > 0.0 {
        Ok(Some(r))
    } else {
        Err(bad())
    }
}

const ALLOWED: &str = "finite and > 0, or \"unlimited\" (the default) for no limit";

impl Check<'_> {
    /// A view radius is unlimited or finite and > 0.
    pub(crate) fn view_radius(&self, field: &str, v: Option<f32>) -> Result<(), ConfigError> {
        match v {
            Some(r) if !(r.is_finite() && r > 0.0) => Err(self.err(field, r, ALLOWED)),
            _ => Ok(()),
        }
    }
}

/// `#[serde(with = "crate::view::serde_radius")]`: `None` as `"unlimited"`, `Some(r)` as `r`;
/// reads a number, `"unlimited"`, or a null / none.
pub(crate) mod serde_radius {
    use std::fmt;

    use serde::de::{self, Deserializer, Visitor};
    use serde::ser::Serializer;

    use super::UNLIMITED;

    pub(crate) fn serialize<S: Serializer>(v: &Option<f32>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(r) => s.serialize_f32(*r),
            None => s.serialize_str(UNLIMITED),
        }
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f32>, D::Error> {
        d.deserialize_any(Radius)
    }

    struct Radius;

    impl<'de> Visitor<'de> for Radius {
        type Value = Option<f32>;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "a radius (a number > 0) or \"{UNLIMITED}\"")
        }

        fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
            Ok(Some(v as f32))
        }

        fn visit_f32<E: de::Error>(self, v: f32) -> Result<Self::Value, E> {
            Ok(Some(v))
        }

        fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
            Ok(Some(v as f32))
        }

        fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
            Ok(Some(v as f32))
        }

        fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
            if v == UNLIMITED {
                Ok(None)
            } else {
                Err(E::invalid_value(de::Unexpected::Str(v), &self))
            }
        }

        fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }

        fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }

        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
            d.deserialize_any(self)
        }
    }
}
