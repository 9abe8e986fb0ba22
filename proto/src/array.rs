//! Float arrays on the wire: a MessagePack `bin` of little-endian f32, row-major, next to a shape.

use std::borrow::Cow;
use std::fmt;

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize, Serializer};

use crate::error::ProtoError;
use crate::validate::check_finite;

/// A dense row-major f32 array with its shape. On the wire: `{shape: [u32...], data: bin}` where
/// `data` holds `product(shape)` little-endian f32 values.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct F32Array {
    pub shape: Vec<u32>,
    #[serde(with = "f32_le")]
    pub data: Vec<f32>,
}

impl F32Array {
    /// Builds an array, refusing data whose length is not the product of `shape`.
    pub fn new(shape: Vec<u32>, data: Vec<f32>) -> Result<Self, ProtoError> {
        let array = F32Array { shape, data };
        array.check_len("array")?;
        Ok(array)
    }

    /// A zero-filled array of `shape`.
    pub fn zeros(shape: Vec<u32>) -> Self {
        let n = shape.iter().map(|&d| d as usize).product();
        F32Array {
            shape,
            data: vec![0.0; n],
        }
    }

    /// A 1-D array.
    pub fn vector(data: Vec<f32>) -> Self {
        F32Array {
            shape: vec![data.len() as u32],
            data,
        }
    }

    /// A 2-D `[rows, cols]` array; errors when `data.len() != rows * cols`.
    pub fn matrix(rows: u32, cols: u32, data: Vec<f32>) -> Result<Self, ProtoError> {
        Self::new(vec![rows, cols], data)
    }

    /// Row `i` of a 2-D array (or element block `i` along the first axis), `None` out of range.
    pub fn row(&self, i: usize) -> Option<&[f32]> {
        let rows = *self.shape.first()? as usize;
        if i >= rows {
            return None;
        }
        let width = self.data.len() / rows;
        self.data.get(i * width..(i + 1) * width)
    }

    /// Number of elements the shape implies, `None` if it overflows `u64`.
    pub fn shape_len(&self) -> Option<u64> {
        self.shape
            .iter()
            .try_fold(1u64, |acc, &d| acc.checked_mul(u64::from(d)))
    }

    fn check_len(&self, field: &str) -> Result<(), ProtoError> {
        if self.shape_len() != Some(self.data.len() as u64) {
            return Err(ProtoError::Shape {
                field: format!("{field}.data"),
                found: vec![self.data.len() as u64],
                expected: vec![self.shape_len().unwrap_or(u64::MAX)],
            });
        }
        Ok(())
    }

    /// Shape equals `expected`, data length agrees with it, every value finite.
    pub(crate) fn check(
        &self,
        field: impl Fn() -> String,
        expected: &[u64],
    ) -> Result<(), ProtoError> {
        let same_shape = self.shape.len() == expected.len()
            && self
                .shape
                .iter()
                .zip(expected)
                .all(|(&a, &b)| u64::from(a) == b);
        if !same_shape {
            return Err(ProtoError::Shape {
                field: format!("{}.shape", field()),
                found: self.shape.iter().map(|&d| u64::from(d)).collect(),
                expected: expected.to_vec(),
            });
        }
        self.check_len(&field())?;
        check_finite(|| format!("{}.data", field()), &self.data)
    }
}

/// The wire bytes of `data`. On a little-endian target these are the in-memory bytes, borrowed,
/// so encoding a float array is a single memcpy into the output buffer.
pub(crate) fn le_bytes(data: &[f32]) -> Cow<'_, [u8]> {
    #[cfg(target_endian = "little")]
    {
        Cow::Borrowed(bytemuck::cast_slice(data))
    }
    #[cfg(not(target_endian = "little"))]
    {
        Cow::Owned(data.iter().flat_map(|x| x.to_le_bytes()).collect())
    }
}

/// Serde adapter: `Vec<f32>` as a `bin` of little-endian f32 bytes.
///
/// Use as `#[serde(with = "atoc_proto::f32_le")]` on a `Vec<f32>` field.
pub mod f32_le {
    use super::*;

    pub fn serialize<S: Serializer>(data: &[f32], serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_bytes(&le_bytes(data))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<f32>, D::Error> {
        deserializer.deserialize_bytes(LeBytesVisitor)
    }

    struct LeBytesVisitor;

    impl<'de> Visitor<'de> for LeBytesVisitor {
        type Value = Vec<f32>;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a bin of little-endian f32 values (length a multiple of 4)")
        }

        fn visit_bytes<E: de::Error>(self, bytes: &[u8]) -> Result<Vec<f32>, E> {
            if !bytes.len().is_multiple_of(4) {
                return Err(E::custom(format_args!(
                    "f32 data is {} bytes, not a multiple of 4",
                    bytes.len()
                )));
            }
            Ok(bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect())
        }

        // A bin that the reader had to copy arrives as a seq of u8 in some serde paths; an
        // array of numbers is refused rather than guessed at.
        fn visit_seq<A: SeqAccess<'de>>(self, _seq: A) -> Result<Vec<f32>, A::Error> {
            Err(de::Error::custom(
                "f32 data must be a MessagePack bin of little-endian bytes, not an array",
            ))
        }
    }
}
