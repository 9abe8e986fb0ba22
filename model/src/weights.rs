//! Weights as named f32 tensors (for `proto::Weights`) and as safetensors files.
//!
//! Names are module paths, e.g. `actor.encoder.l1.weight` for `TeamNets`. `Linear` weights are
//! stored `[d_in, d_out]` (burn's layout, the transpose of PyTorch's); the channel layout is
//! documented in `channel.rs`.

use std::collections::HashMap;
use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Tensor, TensorData};

use crate::device::to_vec;

/// One parameter: its path, shape and row-major values.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("weights: tensor {name:?} is missing")]
    Missing { name: String },
    #[error("weights: tensor {name:?} has shape {got:?}, the model expects {expected:?}")]
    Shape {
        name: String,
        expected: Vec<usize>,
        got: Vec<usize>,
    },
    #[error("weights: tensor {name:?} has {got} values, its shape {shape:?} needs {expected}")]
    Length {
        name: String,
        shape: Vec<usize>,
        expected: usize,
        got: usize,
    },
    #[error("weights: tensor {name:?} is not part of the model")]
    Unexpected { name: String },
    #[error("weights: tensor {name:?} appears twice")]
    Duplicate { name: String },
    #[error("weights: tensor {name:?} has dtype {dtype}, only F32 is supported")]
    Dtype { name: String, dtype: String },
    #[error("weights file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("weights file {path}: not a valid safetensors file: {reason}")]
    Format { path: String, reason: String },
}

/// Tracks the module path while burn walks the module tree.
#[derive(Default)]
struct Path_ {
    parts: Vec<String>,
}

impl Path_ {
    fn enter(&mut self, name: &str) {
        self.parts.push(name.to_string());
    }
    fn exit(&mut self) {
        self.parts.pop();
    }
    fn name(&self) -> String {
        self.parts.join(".")
    }
}

struct Exporter {
    path: Path_,
    out: Vec<NamedTensor>,
}

impl ModuleVisitor for Exporter {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.enter(name);
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.exit();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        self.out.push(NamedTensor {
            name: self.path.name(),
            shape: t.dims().to_vec(),
            data: to_vec(t),
        });
    }
}

/// Every float parameter of `m`, in the module's declaration order (deterministic).
pub fn export_named<M: Module>(m: &M) -> Vec<NamedTensor> {
    let mut e = Exporter {
        path: Path_::default(),
        out: Vec::new(),
    };
    m.visit(&mut e);
    e.out
}

struct Importer<'a> {
    path: Path_,
    by_name: HashMap<&'a str, &'a NamedTensor>,
    used: Vec<String>,
    error: Option<WeightsError>,
}

impl ModuleMapper for Importer<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.enter(name);
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.exit();
    }
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if self.error.is_some() {
            return param;
        }
        let name = self.path.name();
        let Some(src) = self.by_name.get(name.as_str()).copied() else {
            self.error = Some(WeightsError::Missing { name });
            return param;
        };
        let expected = param.dims().to_vec();
        if src.shape != expected {
            self.error = Some(WeightsError::Shape {
                name,
                expected,
                got: src.shape.clone(),
            });
            return param;
        }
        self.used.push(name);
        param.map(|old| {
            let device = old.device();
            let grad = old.is_require_grad();
            let new = Tensor::<D>::from_data(
                TensorData::new(src.data.clone(), src.shape.clone()),
                &device,
            );
            // Keep the parameter trainable exactly when it was (same ParamId, so optimiser state
            // keyed by it still applies).
            if grad { new.require_grad() } else { new }
        })
    }
}

/// Checks the list itself: lengths agree with shapes and no name repeats.
fn check_list(tensors: &[NamedTensor]) -> Result<HashMap<&str, &NamedTensor>, WeightsError> {
    let mut by_name = HashMap::with_capacity(tensors.len());
    for t in tensors {
        let expected: usize = t.shape.iter().product();
        if t.data.len() != expected {
            return Err(WeightsError::Length {
                name: t.name.clone(),
                shape: t.shape.clone(),
                expected,
                got: t.data.len(),
            });
        }
        if by_name.insert(t.name.as_str(), t).is_some() {
            return Err(WeightsError::Duplicate {
                name: t.name.clone(),
            });
        }
    }
    Ok(by_name)
}

/// Loads every parameter of `m` from `tensors` by name (bit-exact), keeping parameter ids and
/// gradient requirements. Every model tensor must be present with its exact shape, and every
/// given tensor must belong to the model (a mismatch usually means another method or config).
pub fn import_named<M: Module>(m: M, tensors: &[NamedTensor]) -> Result<M, WeightsError> {
    let by_name = check_list(tensors)?;
    let mut imp = Importer {
        path: Path_::default(),
        by_name,
        used: Vec::new(),
        error: None,
    };
    let m = m.map(&mut imp);
    if let Some(e) = imp.error {
        return Err(e);
    }
    if imp.used.len() != tensors.len() {
        let used: std::collections::HashSet<&str> = imp.used.iter().map(String::as_str).collect();
        let extra = tensors.iter().find(|t| !used.contains(t.name.as_str()));
        if let Some(t) = extra {
            return Err(WeightsError::Unexpected {
                name: t.name.clone(),
            });
        }
    }
    Ok(m)
}

/// The tensors whose names start with `prefix.`, with the prefix removed (e.g. the actor's
/// weights out of a `TeamNets` export: `strip_prefix(&all, "actor")`).
pub fn strip_prefix(tensors: &[NamedTensor], prefix: &str) -> Vec<NamedTensor> {
    let p = format!("{prefix}.");
    tensors
        .iter()
        .filter_map(|t| {
            t.name.strip_prefix(&p).map(|rest| NamedTensor {
                name: rest.to_string(),
                ..t.clone()
            })
        })
        .collect()
}

fn f32_bytes(data: &[f32]) -> Vec<u8> {
    data.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// The tensors as safetensors bytes (F32, little-endian), readable by Python's `safetensors`.
pub fn to_safetensors_bytes(tensors: &[NamedTensor]) -> Result<Vec<u8>, WeightsError> {
    check_list(tensors)?;
    let bytes: Vec<Vec<u8>> = tensors.iter().map(|t| f32_bytes(&t.data)).collect();
    let views = tensors
        .iter()
        .zip(&bytes)
        .map(|(t, b)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, t.shape.clone(), b)
                .map(|v| (t.name.clone(), v))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| WeightsError::Format {
            path: "<memory>".into(),
            reason: e.to_string(),
        })?;
    safetensors::serialize(views, None).map_err(|e| WeightsError::Format {
        path: "<memory>".into(),
        reason: e.to_string(),
    })
}

/// Parses safetensors bytes; tensors come back sorted by name. `origin` names the source in
/// errors.
pub fn from_safetensors_bytes(
    bytes: &[u8],
    origin: &str,
) -> Result<Vec<NamedTensor>, WeightsError> {
    let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| WeightsError::Format {
        path: origin.into(),
        reason: e.to_string(),
    })?;
    let mut out: Vec<NamedTensor> = Vec::with_capacity(st.len());
    for (name, view) in st.tensors() {
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(WeightsError::Dtype {
                name,
                dtype: format!("{:?}", view.dtype()),
            });
        }
        let data = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        out.push(NamedTensor {
            name,
            shape: view.shape().to_vec(),
            data,
        });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

/// Writes the tensors as a safetensors file.
pub fn save_safetensors(
    path: impl AsRef<Path>,
    tensors: &[NamedTensor],
) -> Result<(), WeightsError> {
    let path = path.as_ref();
    let bytes = to_safetensors_bytes(tensors)?;
    std::fs::write(path, bytes).map_err(|source| WeightsError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Reads a safetensors file of F32 tensors, sorted by name.
pub fn load_safetensors(path: impl AsRef<Path>) -> Result<Vec<NamedTensor>, WeightsError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| WeightsError::Io {
        path: path.display().to_string(),
        source,
    })?;
    from_safetensors_bytes(&bytes, &path.display().to_string())
}
