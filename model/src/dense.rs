//! A dense layer followed by ReLU, `relu(x·W + b)`, as one op with one backward pass.
//!
//! In burn ops the layer is a matmul into a zero-filled output, a broadcast add of the bias into
//! a second tensor and the ReLU into a third, each a single-threaded pass over the activations,
//! and the backward pass adds as many (the ReLU mask, the add's pass-through, the bias sum).
//! On the learner's minibatches (2,600 rows, layers up to 512 wide) those passes cost about as
//! much as the matmuls. Here the output starts as the bias rows, the matmul accumulates into it
//! and the ReLU runs in place; backward is one masked pass that also sums the bias gradient, then
//! the two matmuls. Passes over rows are split over the compute pool when large.
//!
//! Only the flex backend takes this path, while crate::dispatch allows fused kernels; otherwise
//! [`linear_relu`] is burn's `Linear` + `relu`.

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::nn::Linear;
use burn::tensor::activation::relu;
use burn::tensor::{Tensor, TensorData};
use rayon::prelude::*;

use crate::dispatch::{Ad, Fused, Kernel};
use crate::fused::{Operand, gemm_into, is_parallel, product};
use crate::lstm_cell::values;

/// `relu(x·W + b)` for a `[rows, d_in]` input.
pub fn linear_relu(layer: &Linear, x: Tensor<2>) -> Tensor<2> {
    let Some(bias) = &layer.bias else {
        return relu(layer.forward(x));
    };
    let (w, b) = (layer.weight.val(), bias.val());
    if let Some(out) = fused(x.clone(), w, b) {
        return out;
    }
    relu(layer.forward(x))
}

fn fused(x: Tensor<2>, w: Tensor<2>, b: Tensor<1>) -> Option<Tensor<2>> {
    Some(match crate::dispatch::fused(Kernel::Dense, (x, w, b))? {
        Fused::Tracked(prims) => Tensor::from_primitive::<Ad>(tracked(prims)),
        Fused::Plain((x, w, b)) => Tensor::from_primitive::<Flex>(forward(&x, &w, &b)),
    })
}

/// The layer's output with a backward node on the autodiff device.
fn tracked((x, w, b): (FloatTensor<Ad>, FloatTensor<Ad>, FloatTensor<Ad>)) -> FloatTensor<Ad> {
    let out = forward(x.primitive(), w.primitive(), b.primitive());
    match DenseReluBackward
        .prepare::<NoCheckpointing>([x.node(), w.node(), b.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let saved = Saved {
                x: x.primitive().clone(),
                w: w.primitive().clone(),
                out: out.clone(),
            };
            prep.finish(saved, out)
        }
        OpsKind::UnTracked(prep) => prep.finish(out),
    }
}

/// `(rows, d_in, d_out)` of the layer, checked.
fn dims(x: &FlexTensor, w: &FlexTensor) -> (usize, usize, usize) {
    let (xs, ws) = (x.layout().shape(), w.layout().shape());
    assert!(
        xs.num_dims() == 2 && ws.num_dims() == 2 && xs[1] == ws[0],
        "dense shapes: x {xs:?}, w {ws:?}"
    );
    (xs[0], ws[0], ws[1])
}

fn forward(x: &FlexTensor, w: &FlexTensor, b: &FlexTensor) -> FlexTensor {
    let (rows, d_in, d_out) = dims(x, w);
    let (xv, wv, bv) = (values(x), values(w), values(b));
    assert_eq!(bv.len(), d_out, "bias of {} for {d_out} outputs", bv.len());
    // The bias rows, written once (a zero fill first would be one more pass over the output).
    let mut out = Vec::with_capacity(rows * d_out);
    (0..rows).for_each(|_| out.extend_from_slice(&bv));
    gemm_into(
        &mut out,
        (rows, d_out, d_in),
        Operand::row_major(&xv, d_in),
        Operand::row_major(&wv, d_out),
        true,
    );
    by_rows(&mut out, d_out, |r| {
        r.iter_mut().for_each(|v| *v = v.max(0.0))
    });
    FlexTensor::from_data(TensorData::new(out, [rows, d_out]))
}

/// Runs `f` on every `width`-long row of `data`, over the compute pool when there is enough.
fn by_rows(data: &mut [f32], width: usize, f: impl Fn(&mut [f32]) + Sync) {
    const PARALLEL_MIN: usize = 1 << 15;
    if data.len() < PARALLEL_MIN {
        data.chunks_exact_mut(width).for_each(f);
    } else {
        let rows_per_job = (PARALLEL_MIN / width).max(1);
        data.par_chunks_mut(rows_per_job * width)
            .for_each(|c| c.chunks_exact_mut(width).for_each(&f));
    }
}

/// What the backward pass reads: the input, the weights and the output (its sign is the mask).
#[derive(Debug, Clone)]
struct Saved {
    x: FlexTensor,
    w: FlexTensor,
    out: FlexTensor,
}

#[derive(Debug)]
struct DenseReluBackward;

impl Backward<Flex, 3> for DenseReluBackward {
    type State = Saved;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let s = &ops.state;
        let (rows, d_in, d_out) = dims(&s.x, &s.w);
        let dout = grads.consume::<Flex>(&ops.node);
        let [px, pw, pb] = ops.parents;
        // dz = dout where the unit was active; one pass, the bias gradient summed along.
        let mut dz = values(&dout).into_owned();
        let out = values(&s.out);
        // A select, not a conditional store, so the loop compiles to vector compare-and-mask.
        let mask = |dz: &mut [f32], out: &[f32]| {
            for (d, &o) in dz.iter_mut().zip(out) {
                *d = if o > 0.0 { *d } else { 0.0 };
            }
        };
        if dz.len() < 1 << 15 {
            mask(&mut dz, &out);
        } else {
            dz.par_chunks_mut(1 << 14)
                .zip(out.par_chunks(1 << 14))
                .for_each(|(d, o)| mask(d, o));
        }
        let tensor =
            |v: Vec<f32>, shape: [usize; 2]| FlexTensor::from_data(TensorData::new(v, shape));
        if let Some(p) = pb {
            let mut db = vec![0f32; d_out];
            for r in dz.chunks_exact(d_out) {
                db.iter_mut().zip(r).for_each(|(a, &b)| *a += b);
            }
            grads.register::<Flex>(p.id, FlexTensor::from_data(TensorData::new(db, [d_out])));
        }
        // dW = xᵀ · dz: [d_in, rows] × [rows, d_out]; dx = dz · Wᵀ: [rows, d_out] × [d_out, d_in].
        // Independent: when each is too small to be split over the pool, the two run side by
        // side; larger ones each use the whole pool, one after the other.
        let (x, w) = (values(&s.x), values(&s.w));
        let dz = Operand::row_major(&dz, d_out);
        let (dims_w, dims_x) = ((d_in, d_out, rows), (rows, d_in, d_out));
        let dw = || {
            pw.is_some()
                .then(|| product(dims_w, Operand::transposed(&x, d_in), dz))
        };
        let dx = || {
            px.is_some()
                .then(|| product(dims_x, dz, Operand::transposed(&w, d_out)))
        };
        let (dw, dx) = if is_parallel(dims_w) || is_parallel(dims_x) {
            (dw(), dx())
        } else {
            rayon::join(dw, dx)
        };
        if let (Some(p), Some(dw)) = (pw, dw) {
            grads.register::<Flex>(p.id, tensor(dw, [d_in, d_out]));
        }
        if let (Some(p), Some(dx)) = (px, dx) {
            grads.register::<Flex>(p.id, tensor(dx, [rows, d_in]));
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::activation::relu;
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use crate::init::ParamInit;

    fn random(rng: &mut StdRng, dims: [usize; 2], dev: &Device) -> Tensor<2> {
        let v: Vec<f32> = (0..dims[0] * dims[1])
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        Tensor::from_data(TensorData::new(v, dims), dev)
    }

    fn max_rel_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        let scale = b.clone().abs().max().into_scalar::<f32>().max(1.0);
        (a - b).abs().max().into_scalar::<f32>() / scale
    }

    /// Values and the gradients of input, weight and bias against `relu(Linear)` in burn ops, on
    /// a small layer (one thread) and a learner-sized one (row passes and matmuls split).
    #[test]
    fn fused_layer_matches_linear_then_relu_forward_and_backward() {
        let dev = Device::flex().autodiff();
        let mut rng = StdRng::seed_from_u64(21);
        for (rows, d_in, d_out) in [(5, 3, 4), (2600, 34, 512), (700, 512, 256)] {
            let layer = ParamInit::new(rows as u64).linear(d_in, d_out, &dev);
            let x = random(&mut rng, [rows, d_in], &dev).require_grad();
            let weight = random(&mut rng, [rows, d_out], &dev);
            let fused = super::linear_relu(&layer, x.clone());
            let reference = relu(layer.forward(x.clone()));
            let d = max_rel_diff(fused.clone(), reference.clone());
            assert!(d < 1e-5, "{rows}×{d_in}→{d_out}: values differ by {d}");
            let gf = (fused * weight.clone()).sum().backward();
            let gr = (reference * weight).sum().backward();
            let d = max_rel_diff(x.grad(&gf).expect("x"), x.grad(&gr).expect("x"));
            assert!(d < 1e-5, "{rows}×{d_in}→{d_out}: d/dx differs by {d}");
            let (w, b) = (&layer.weight, layer.bias.as_ref().expect("bias"));
            let d = max_rel_diff(w.grad(&gf).expect("w"), w.grad(&gr).expect("w"));
            assert!(d < 1e-5, "{rows}×{d_in}→{d_out}: d/dW differs by {d}");
            let d = max_rel_diff(b.grad(&gf).expect("b"), b.grad(&gr).expect("b"));
            assert!(d < 1e-5, "{rows}×{d_in}→{d_out}: d/db differs by {d}");
        }
    }

    #[test]
    fn plain_flex_takes_the_fused_path_and_equals_the_autodiff_one() {
        let mut rng = StdRng::seed_from_u64(22);
        let plain = Device::flex();
        let layer = ParamInit::new(3).linear(6, 9, &plain);
        let x = random(&mut rng, [40, 6], &plain);
        let a = super::fused(
            x.clone(),
            layer.weight.val(),
            layer.bias.as_ref().expect("b").val(),
        );
        let ad = Device::flex().autodiff();
        let layer_ad = ParamInit::new(3).linear(6, 9, &ad);
        let bias = layer_ad.bias.as_ref().expect("b").val();
        let b = super::fused(x.autodiff(), layer_ad.weight.val(), bias);
        assert_eq!(
            a.expect("plain").into_data(),
            b.expect("autodiff").into_data()
        );
    }
}
