//! Soft target update `θ' ← τθ + (1-τ)θ'`. Targets are `valid()` copies of the online modules, so
//! parameters pair up by `ParamId` (kept across checkpoints by burn's module records).

use std::collections::HashMap;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::Tensor;

struct Flatten {
    params: HashMap<ParamId, Tensor<1>>,
}

impl ModuleVisitor for Flatten {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val().inner();
        let n = t.shape().num_elements();
        self.params.insert(param.id, t.reshape([n]));
    }
}

struct Blend<'a> {
    online: &'a HashMap<ParamId, Tensor<1>>,
    tau: f64,
    missing: usize,
}

impl ModuleMapper for Blend<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(src) = self.online.get(&param.id).cloned() else {
            self.missing += 1;
            return param;
        };
        let tau = self.tau;
        param.map(|t| {
            let shape = t.shape();
            t.mul_scalar(1.0 - tau) + src.reshape(shape).mul_scalar(tau)
        })
    }
}

/// Moves `target` a step `tau` towards `online`. Panics if a target parameter has no online twin:
/// that would mean the target was not made from this online module, a programming error.
pub fn soft_update<M: Module, O: Module>(target: M, online: &O, tau: f64) -> M {
    let mut flat = Flatten {
        params: HashMap::new(),
    };
    online.visit(&mut flat);
    let mut blend = Blend {
        online: &flat.params,
        tau,
        missing: 0,
    };
    let out = target.map(&mut blend);
    assert_eq!(blend.missing, 0, "target parameters without an online twin");
    out
}
