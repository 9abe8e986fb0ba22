//! What the learner publishes: the policy's parameters as named f32 tensors.

use serde::{Deserialize, Serialize};

use crate::array::{f32_le, le_bytes};
use crate::codec::Message;
use crate::error::ProtoError;
use crate::keys::last_segment_is;
use crate::limits::{MAX_MESSAGE_BYTES, MAX_RANK, MAX_TENSOR_BYTES, MAX_TENSORS};
use crate::validate::{
    check_finite, check_len, check_range, check_schema, validate_label, validate_name,
};

/// One parameter tensor, row-major. On the wire `{name, shape, data: bin of LE f32}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedTensor {
    pub name: String,
    pub shape: Vec<u32>,
    #[serde(with = "f32_le")]
    pub data: Vec<f32>,
}

impl NamedTensor {
    /// A tensor of `shape` given in host sizes (each dimension is far below u32's range: a
    /// tensor holds at most [`MAX_TENSOR_BYTES`]).
    pub fn from_dims(name: String, shape: &[usize], data: Vec<f32>) -> Self {
        NamedTensor {
            name,
            shape: shape.iter().map(|&d| d as u32).collect(),
            data,
        }
    }

    /// The shape in host sizes.
    pub fn dims(&self) -> Vec<usize> {
        self.shape.iter().map(|&d| d as usize).collect()
    }
}

/// A full set of a team's network parameters at one learner version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    pub schema: u16,
    /// Learner update counter when these weights were taken; increases strictly.
    pub version: u64,
    /// `atoc`, `ddpg`, `commnet`, `bicnet`, ... (a name: `[A-Za-z0-9_-]{1,64}`)
    pub method: String,
    pub team: String,
    pub tensors: Vec<NamedTensor>,
    /// [`Weights::compute_checksum`] of `tensors`.
    pub checksum: u64,
}

impl Weights {
    /// Builds a message at the current schema with its checksum filled in.
    pub fn new(
        version: u64,
        method: impl Into<String>,
        team: impl Into<String>,
        tensors: Vec<NamedTensor>,
    ) -> Self {
        let checksum = Self::compute_checksum(&tensors);
        Weights {
            schema: crate::SCHEMA,
            version,
            method: method.into(),
            team: team.into(),
            tensors,
            checksum,
        }
    }

    /// CRC-32 (IEEE, as zlib's `crc32`) over every tensor's little-endian data bytes, in order,
    /// zero-extended to u64. In Python: `zlib.crc32(b"".join(t["data"] for t in tensors))`.
    pub fn compute_checksum(tensors: &[NamedTensor]) -> u64 {
        let mut hasher = crc32fast::Hasher::new();
        for t in tensors {
            hasher.update(&le_bytes(&t.data));
        }
        u64::from(hasher.finalize())
    }

    /// The tensor called `name`.
    pub fn tensor(&self, name: &str) -> Option<&NamedTensor> {
        self.tensors.iter().find(|t| t.name == name)
    }

    /// Total f32 values over all tensors.
    pub fn parameter_count(&self) -> usize {
        self.tensors.iter().map(|t| t.data.len()).sum()
    }
}

impl Message for Weights {
    const NAME: &'static str = "Weights";

    fn schema(&self) -> u16 {
        self.schema
    }

    fn validate(&self) -> Result<(), ProtoError> {
        check_schema(Self::NAME, self.schema)?;
        validate_name("method", &self.method)?;
        validate_name("team", &self.team)?;
        check_len(|| "tensors.len".into(), self.tensors.len(), 1, MAX_TENSORS)?;
        let mut names: Vec<&str> = Vec::with_capacity(self.tensors.len());
        let mut total_bytes = 0u64;
        for (i, t) in self.tensors.iter().enumerate() {
            validate_tensor(i, t)?;
            names.push(&t.name);
            total_bytes += t.data.len() as u64 * 4;
        }
        if total_bytes > MAX_MESSAGE_BYTES as u64 {
            return Err(ProtoError::TooLarge {
                what: "weights tensors".into(),
                size: total_bytes,
                limit: MAX_MESSAGE_BYTES as u64,
            });
        }
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(ProtoError::Duplicate {
                field: "tensors[].name".into(),
                value: w[0].to_owned(),
            });
        }
        let computed = Self::compute_checksum(&self.tensors);
        if computed != self.checksum {
            return Err(ProtoError::Checksum {
                declared: self.checksum,
                computed,
            });
        }
        Ok(())
    }

    fn check_key(&self, key: &str) -> Result<(), ProtoError> {
        last_segment_is(key, "team", &self.team)
    }

    fn size_hint(&self) -> usize {
        256 + self
            .tensors
            .iter()
            .map(|t| 64 + t.name.len() + t.data.len() * 4)
            .sum::<usize>()
    }
}

fn validate_tensor(i: usize, t: &NamedTensor) -> Result<(), ProtoError> {
    validate_label("tensor", &t.name)?;
    check_len(
        || format!("tensors[{i}].shape.len"),
        t.shape.len(),
        1,
        MAX_RANK,
    )?;
    for (d, &dim) in t.shape.iter().enumerate() {
        check_range(
            || format!("tensors[{i}].shape[{d}]"),
            dim.into(),
            1,
            u32::MAX.into(),
        )?;
    }
    let bytes = t.data.len() as u64 * 4;
    if bytes > MAX_TENSOR_BYTES as u64 {
        return Err(ProtoError::TooLarge {
            what: format!("tensors[{i}] ({})", t.name),
            size: bytes,
            limit: MAX_TENSOR_BYTES as u64,
        });
    }
    let expected = t
        .shape
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d.into()));
    if expected != Some(t.data.len() as u64) {
        return Err(ProtoError::Shape {
            field: format!("tensors[{i}] ({}).data", t.name),
            found: vec![t.data.len() as u64],
            expected: vec![expected.unwrap_or(u64::MAX)],
        });
    }
    check_finite(|| format!("tensors[{i}] ({}).data", t.name), &t.data)
}
