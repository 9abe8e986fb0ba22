//! The element-wise half of an LSTM time step as two fused CPU kernels, each with its own
//! backward pass:
//!
//! ```text
//! c = σ(z_i)·tanh(z_g) + σ(z_f)·c_prev      (cell state)
//! h = σ(z_o)·tanh(c)                        (output)
//! ```
//!
//! with the gate pre-activations `z = [i | f | g | o]`, each `H` wide (the channel's layout).
//! Written as burn ops, one time step is ≈ 25 tensor ops forward and as many backward, each a
//! full pass over memory, an allocation and an autodiff node, and burn-flex evaluates `exp`,
//! `sigmoid` and `tanh` one element at a time through libm. On the learner's overlapping
//! batches those ops were ≈ 30 % of an update. Here each kernel is one pass, and `exp` is a
//! polynomial compiled for the widest vector unit of the host (AVX-512 or AVX2, chosen at run
//! time by `pulp`), accurate to a few ulp.
//!
//! Only the flex backend (plain, or autodiff without gradient checkpointing) takes this path;
//! [`step`] returns `None` elsewhere and the caller uses burn ops.

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::tensor::{DType, Tensor, TensorData};

/// One LSTM step's `(h, c)` from `z` (`[.., 4H]`) and `c_prev` (`[.., H]`, same leading dims),
/// or `None` when the tensors are not f32 flex tensors.
pub(crate) fn step(z: Tensor<3>, c_prev: Tensor<3>) -> Option<(Tensor<3>, Tensor<3>)> {
    type Ad = Autodiff<Flex>;
    if let (Ok(z), Ok(cp)) = (
        z.clone().try_into_primitive::<Ad>(),
        c_prev.clone().try_into_primitive::<Ad>(),
    ) {
        if !is_f32(z.primitive()) || !is_f32(cp.primitive()) {
            return None;
        }
        let c = state_tracked(z.clone(), cp);
        let h = output_tracked(z, c.clone());
        return Some((
            Tensor::from_primitive::<Ad>(h),
            Tensor::from_primitive::<Ad>(c),
        ));
    }
    let (Ok(z), Ok(cp)) = (
        z.try_into_primitive::<Flex>(),
        c_prev.try_into_primitive::<Flex>(),
    ) else {
        return None;
    };
    if !is_f32(&z) || !is_f32(&cp) {
        return None;
    }
    let c = state_forward(&z, &cp);
    let h = output_forward(&z, &c);
    Some((
        Tensor::from_primitive::<Flex>(h),
        Tensor::from_primitive::<Flex>(c),
    ))
}

fn is_f32(t: &FlexTensor) -> bool {
    t.dtype() == DType::F32
}

/// `c` with a backward node on the autodiff device.
fn state_tracked(
    z: FloatTensor<Autodiff<Flex>>,
    cp: FloatTensor<Autodiff<Flex>>,
) -> FloatTensor<Autodiff<Flex>> {
    let out = state_forward(z.primitive(), cp.primitive());
    match StateBackward
        .prepare::<NoCheckpointing>([z.node(), cp.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let state = (prep.checkpoint(&z), prep.checkpoint(&cp));
            prep.finish(state, out)
        }
        OpsKind::UnTracked(prep) => prep.finish(out),
    }
}

/// `h` with a backward node on the autodiff device.
fn output_tracked(
    z: FloatTensor<Autodiff<Flex>>,
    c: FloatTensor<Autodiff<Flex>>,
) -> FloatTensor<Autodiff<Flex>> {
    let out = output_forward(z.primitive(), c.primitive());
    match OutputBackward
        .prepare::<NoCheckpointing>([z.node(), c.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let state = (prep.checkpoint(&z), prep.checkpoint(&c));
            prep.finish(state, out)
        }
        OpsKind::UnTracked(prep) => prep.finish(out),
    }
}

#[derive(Debug)]
struct StateBackward;

impl Backward<Flex, 2> for StateBackward {
    type State = (NodeId, NodeId);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, saved: &mut Checkpointer) {
        let z: FlexTensor = saved.retrieve_node_output(ops.state.0);
        let cp: FlexTensor = saved.retrieve_node_output(ops.state.1);
        let dc = grads.consume::<Flex>(&ops.node);
        let (dz, dcp) = state_backward(&z, &cp, &dc);
        let [pz, pc] = ops.parents;
        if let Some(p) = pz {
            grads.register::<Flex>(p.id, dz);
        }
        if let Some(p) = pc {
            grads.register::<Flex>(p.id, dcp);
        }
    }
}

#[derive(Debug)]
struct OutputBackward;

impl Backward<Flex, 2> for OutputBackward {
    type State = (NodeId, NodeId);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, saved: &mut Checkpointer) {
        let z: FlexTensor = saved.retrieve_node_output(ops.state.0);
        let c: FlexTensor = saved.retrieve_node_output(ops.state.1);
        let dh = grads.consume::<Flex>(&ops.node);
        let (dz, dc) = output_backward(&z, &c, &dh);
        let [pz, pc] = ops.parents;
        if let Some(p) = pz {
            grads.register::<Flex>(p.id, dz);
        }
        if let Some(p) = pc {
            grads.register::<Flex>(p.id, dc);
        }
    }
}

// ---- The kernels on flex tensors -------------------------------------------------------------

/// A contiguous f32 view of `t`, copying only when `t` is strided.
pub(crate) fn values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(s) => std::borrow::Cow::Borrowed(s),
        None => std::borrow::Cow::Owned(
            t.to_contiguous()
                .as_slice::<f32>()
                .expect("a contiguous f32 tensor")
                .to_vec(),
        ),
    }
}

fn tensor_like(t: &FlexTensor, data: Vec<f32>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(data, t.layout().shape().clone()))
}

/// Width `H` of `c` (the last axis).
fn hidden(c: &FlexTensor) -> usize {
    let shape = c.layout().shape();
    shape[shape.num_dims() - 1]
}

fn state_forward(z: &FlexTensor, cp: &FlexTensor) -> FlexTensor {
    let h = hidden(cp);
    let (zv, pv) = (values(z), values(cp));
    let mut c = vec![0f32; pv.len()];
    by_rows(&mut c, h, None, |r0, c, _| {
        let rows = c.len() / h;
        kernels::state_forward(&zv[4 * h * r0..4 * h * (r0 + rows)], &pv[h * r0..], c, h)
    });
    tensor_like(cp, c)
}

fn output_forward(z: &FlexTensor, c: &FlexTensor) -> FlexTensor {
    let h = hidden(c);
    let (zv, cv) = (values(z), values(c));
    let mut out = vec![0f32; cv.len()];
    by_rows(&mut out, h, None, |r0, out, _| {
        let rows = out.len() / h;
        kernels::output_forward(&zv[4 * h * r0..4 * h * (r0 + rows)], &cv[h * r0..], out, h)
    });
    tensor_like(c, out)
}

fn state_backward(z: &FlexTensor, cp: &FlexTensor, dc: &FlexTensor) -> (FlexTensor, FlexTensor) {
    let h = hidden(cp);
    let (zv, pv, gv) = (values(z), values(cp), values(dc));
    let mut dz = vec![0f32; zv.len()];
    let mut dcp = vec![0f32; pv.len()];
    by_rows(&mut dcp, h, Some((&mut dz, 4 * h)), |r0, dcp, dz| {
        let rows = dcp.len() / h;
        let (lo, hi) = (h * r0, h * (r0 + rows));
        kernels::state_backward(
            &zv[4 * lo..4 * hi],
            &pv[lo..hi],
            &gv[lo..hi],
            dz.expect("dz rows"),
            dcp,
            h,
        )
    });
    (tensor_like(z, dz), tensor_like(cp, dcp))
}

fn output_backward(z: &FlexTensor, c: &FlexTensor, dh: &FlexTensor) -> (FlexTensor, FlexTensor) {
    let h = hidden(c);
    let (zv, cv, gv) = (values(z), values(c), values(dh));
    let mut dz = vec![0f32; zv.len()];
    let mut dc = vec![0f32; cv.len()];
    by_rows(&mut dc, h, Some((&mut dz, 4 * h)), |r0, dc, dz| {
        let rows = dc.len() / h;
        let (lo, hi) = (h * r0, h * (r0 + rows));
        kernels::output_backward(
            &zv[4 * lo..4 * hi],
            &cv[lo..hi],
            &gv[lo..hi],
            dz.expect("dz rows"),
            dc,
            h,
        )
    });
    (tensor_like(z, dz), tensor_like(c, dc))
}

/// Below this many output elements one thread does the pass: splitting costs more than it saves.
const PARALLEL_MIN: usize = 1 << 13;

/// Calls `f(first_row, rows of out, rows of extra)` on `out` (rows `width` wide) and, when given,
/// the same rows of a second output; in two halves side by side on the compute pool when large.
fn by_rows(
    out: &mut [f32],
    width: usize,
    extra: Option<(&mut [f32], usize)>,
    f: impl Fn(usize, &mut [f32], Option<&mut [f32]>) + Sync,
) {
    let rows = out.len() / width;
    if out.len() < PARALLEL_MIN || rows < 2 {
        return f(0, out, extra.map(|(e, _)| e));
    }
    let mid = rows / 2;
    let (a, b) = out.split_at_mut(mid * width);
    match extra {
        None => {
            rayon::join(|| f(0, a, None), || f(mid, b, None));
        }
        Some((e, w)) => {
            let (ea, eb) = e.split_at_mut(mid * w);
            rayon::join(|| f(0, a, Some(ea)), || f(mid, b, Some(eb)));
        }
    }
}

/// The row loops. Each runs inside `pulp`'s dispatch as the body of a `WithSimd` impl, which pulp
/// compiles once per instruction set (AVX-512, AVX2, baseline) and picks at run time, so the
/// loops vectorise for the host's widest unit; a closure would be compiled for the baseline
/// only. Every slice holds whole rows; `z` rows are `4h` wide, the others `h`.
pub(crate) mod kernels {
    use pulp::{Arch, Simd, WithSimd};

    /// Declares a kernel: a struct of its slices, its `WithSimd` body, and a function running it.
    macro_rules! kernel {
        ($name:ident, $ty:ident { $($arg:ident: $t:ty),* }, $body:block) => {
            struct $ty<'a> { $($arg: $t),* }
            impl WithSimd for $ty<'_> {
                type Output = ();
                #[inline(always)]
                fn with_simd<S: Simd>(self, _: S) {
                    let $ty { $($arg),* } = self;
                    $body
                }
            }
            pub fn $name<'a>($($arg: $t),*) {
                Arch::new().dispatch($ty { $($arg),* })
            }
        };
    }

    kernel!(state_forward, StateForwardRows {
        z: &'a [f32], cp: &'a [f32], c: &'a mut [f32], h: usize
    }, {
        let rows = z.chunks_exact(4 * h).zip(cp.chunks_exact(h)).zip(c.chunks_exact_mut(h));
        for ((zr, pr), cr) in rows {
            let (zi, rest) = zr.split_at(h);
            let (zf, zg) = rest.split_at(h);
            for ((((c, &i), &f), &g), &p) in cr.iter_mut().zip(zi).zip(zf).zip(zg).zip(pr) {
                *c = sigmoid(f) * p + sigmoid(i) * tanh(g);
            }
        }
    });

    kernel!(output_forward, OutputForwardRows {
        z: &'a [f32], c: &'a [f32], out: &'a mut [f32], h: usize
    }, {
        let rows = z.chunks_exact(4 * h).zip(c.chunks_exact(h)).zip(out.chunks_exact_mut(h));
        for ((zr, cr), or) in rows {
            for ((o, &zo), &c) in or.iter_mut().zip(&zr[3 * h..]).zip(cr) {
                *o = sigmoid(zo) * tanh(c);
            }
        }
    });

    kernel!(state_backward, StateBackwardRows {
        z: &'a [f32], cp: &'a [f32], dc: &'a [f32], dz: &'a mut [f32], dcp: &'a mut [f32], h: usize
    }, {
        state_backward_rows(z, cp, dc, dz, dcp, h, Activate::Yes)
    });

    /// `state_backward` over whole rows, the gates `z` taken as `act` says.
    #[inline(always)]
    fn state_backward_rows(
        z: &[f32],
        cp: &[f32],
        dc: &[f32],
        dz: &mut [f32],
        dcp: &mut [f32],
        h: usize,
        act: Activate,
    ) {
        let ins = z
            .chunks_exact(4 * h)
            .zip(cp.chunks_exact(h))
            .zip(dc.chunks_exact(h));
        let outs = dz.chunks_exact_mut(4 * h).zip(dcp.chunks_exact_mut(h));
        for (((zr, pr), gr), (dzr, dpr)) in ins.zip(outs) {
            let (zi, rest) = zr.split_at(h);
            let (zf, zg) = rest.split_at(h);
            let (dzi, rest) = dzr.split_at_mut(h);
            let (dzf, rest) = rest.split_at_mut(h);
            let (zg, dzg) = (&zg[..h], &mut rest[..h]);
            state_backward_row(zi, zf, zg, pr, gr, dzi, dzf, dzg, dpr, act);
        }
    }

    /// Whether a row kernel's gate inputs are pre-activations (σ and tanh to apply) or the
    /// activations themselves, kept from the forward pass.
    #[derive(Clone, Copy, PartialEq)]
    pub enum Activate {
        Yes,
        Kept,
    }

    /// One row of the cell state's backward pass: `(dz_i, dz_f, dz_g, dc_prev)` from the gates
    /// `i, f, g`, `c_prev` and `dc`. Every slice is a parameter of its own, which is what lets
    /// the compiler vectorise the loop: it may assume parameters do not overlap, while slices
    /// held in a struct or an array need a run-time overlap check per pair (here 26), more than
    /// LLVM emits, and the loop stayed scalar (7 % of an update's samples, measured with perf).
    #[allow(clippy::too_many_arguments)] // one slice per stream, see above
    #[inline(always)]
    fn state_backward_row(
        zi: &[f32],
        zf: &[f32],
        zg: &[f32],
        pr: &[f32],
        gr: &[f32],
        dzi: &mut [f32],
        dzf: &mut [f32],
        dzg: &mut [f32],
        dpr: &mut [f32],
        act: Activate,
    ) {
        let h = pr.len();
        let (zi, zf, zg, gr) = (&zi[..h], &zf[..h], &zg[..h], &gr[..h]);
        let (dzi, dzf, dzg, dpr) = (&mut dzi[..h], &mut dzf[..h], &mut dzg[..h], &mut dpr[..h]);
        for k in 0..h {
            let (i, f, g) = match act {
                Activate::Yes => (sigmoid(zi[k]), sigmoid(zf[k]), tanh(zg[k])),
                Activate::Kept => (zi[k], zf[k], zg[k]),
            };
            let d = gr[k];
            dzi[k] = d * g * i * (1.0 - i);
            dzf[k] = d * pr[k] * f * (1.0 - f);
            dzg[k] = d * i * (1.0 - g * g);
            dpr[k] = d * f;
        }
    }

    kernel!(output_backward, OutputBackwardRows {
        z: &'a [f32], c: &'a [f32], dh: &'a [f32], dz: &'a mut [f32], dc: &'a mut [f32], h: usize
    }, {
        let ins = z.chunks_exact(4 * h).zip(c.chunks_exact(h)).zip(dh.chunks_exact(h));
        let outs = dz.chunks_exact_mut(4 * h).zip(dc.chunks_exact_mut(h));
        for (((zr, cr), gr), (dzr, dcr)) in ins.zip(outs) {
            let zo = &zr[3 * h..];
            let dzo = &mut dzr[3 * h..4 * h];
            let (zo, cr, gr, dcr) = (&zo[..h], &cr[..h], &gr[..h], &mut dcr[..h]);
            for k in 0..h {
                let (o, t) = (sigmoid(zo[k]), tanh(cr[k]));
                let d = gr[k];
                dzo[k] = d * t * o * (1.0 - o);
                dcr[k] = d * o * (1.0 - t * t);
            }
        }
    });

    // The channel wave's kernels (crate::lstm_wave). Its forward pass keeps the activated
    // gates `a = [σ(z_i) | σ(z_f) | tanh(z_g) | σ(z_o)]` (over `z`, in place) and `tanh(c)`, so
    // its backward pass evaluates no `exp`; every value is the one the kernels above compute.

    kernel!(cell_forward_keeping_gates, CellForwardRows {
        z: &'a mut [f32], cp: &'a [f32], c: &'a mut [f32], tc: &'a mut [f32], out: &'a mut [f32],
        h: usize
    }, {
        let rows = z.chunks_exact_mut(4 * h).zip(cp.chunks_exact(h));
        let outs = c.chunks_exact_mut(h).zip(tc.chunks_exact_mut(h)).zip(out.chunks_exact_mut(h));
        for ((zr, pr), ((cr, tr), or)) in rows.zip(outs) {
            let (zi, rest) = zr.split_at_mut(h);
            let (zf, rest) = rest.split_at_mut(h);
            let (zg, zo) = rest.split_at_mut(h);
            cell_forward_row(zi, zf, zg, zo, pr, cr, tr, or);
        }
    });

    /// One row of the wave's forward step: activates the gates in place, then `c`, `tanh(c)`
    /// and `h` (one parameter per slice, as in [`state_backward_row`]).
    #[allow(clippy::too_many_arguments)] // one slice per stream
    #[inline(always)]
    fn cell_forward_row(
        zi: &mut [f32],
        zf: &mut [f32],
        zg: &mut [f32],
        zo: &mut [f32],
        pr: &[f32],
        cr: &mut [f32],
        tr: &mut [f32],
        or: &mut [f32],
    ) {
        let h = pr.len();
        let (zi, zf, zg, zo) = (&mut zi[..h], &mut zf[..h], &mut zg[..h], &mut zo[..h]);
        let (cr, tr, or) = (&mut cr[..h], &mut tr[..h], &mut or[..h]);
        for k in 0..h {
            let (i, f, g, o) = (sigmoid(zi[k]), sigmoid(zf[k]), tanh(zg[k]), sigmoid(zo[k]));
            let c = f * pr[k] + i * g;
            let t = tanh(c);
            (zi[k], zf[k], zg[k], zo[k]) = (i, f, g, o);
            (cr[k], tr[k], or[k]) = (c, t, o * t);
        }
    }

    kernel!(output_backward_from_gates, OutputBackwardKept {
        a: &'a [f32], tc: &'a [f32], dh: &'a [f32], dz: &'a mut [f32], dc: &'a mut [f32], h: usize
    }, {
        let ins = a.chunks_exact(4 * h).zip(tc.chunks_exact(h)).zip(dh.chunks_exact(h));
        let outs = dz.chunks_exact_mut(4 * h).zip(dc.chunks_exact_mut(h));
        for (((ar, tr), gr), (dzr, dcr)) in ins.zip(outs) {
            output_backward_row(&ar[3 * h..], tr, gr, &mut dzr[3 * h..], dcr);
        }
    });

    /// `(dz_o, dc)` of one row from `o = σ(z_o)`, `tanh(c)` and `dh`.
    #[inline(always)]
    fn output_backward_row(o: &[f32], t: &[f32], gr: &[f32], dzo: &mut [f32], dcr: &mut [f32]) {
        let h = t.len();
        let (o, gr, dzo, dcr) = (&o[..h], &gr[..h], &mut dzo[..h], &mut dcr[..h]);
        for k in 0..h {
            let d = gr[k];
            dzo[k] = d * t[k] * o[k] * (1.0 - o[k]);
            dcr[k] = d * o[k] * (1.0 - t[k] * t[k]);
        }
    }

    kernel!(state_backward_from_gates, StateBackwardKept {
        a: &'a [f32], cp: &'a [f32], dc: &'a [f32], dz: &'a mut [f32], dcp: &'a mut [f32], h: usize
    }, {
        state_backward_rows(a, cp, dc, dz, dcp, h, Activate::Kept)
    });

    #[inline(always)]
    fn sigmoid(x: f32) -> f32 {
        1.0 / (1.0 + exp(-x))
    }

    #[inline(always)]
    fn tanh(x: f32) -> f32 {
        1.0 - 2.0 / (1.0 + exp(2.0 * x))
    }

    /// `e^x` for x in [-87, 88] (clamped outside, where σ and tanh are saturated to far below
    /// f32 precision; NaN stays NaN). Cody–Waite reduction `x = n·ln 2 + r`, |r| ≤ ln 2 / 2,
    /// a degree-7 Taylor polynomial for `e^r` (truncation error < 1e-8 relative) and `2^n`
    /// built in the exponent bits. Branch-free, so the loops above vectorise.
    #[inline(always)]
    pub(super) fn exp(x: f32) -> f32 {
        const LOG2_E: f32 = std::f32::consts::LOG2_E;
        // ln 2 split so that n·LN2_HI is exact for the n in range.
        const LN2_HI: f32 = 0.693_359_4;
        const LN2_LO: f32 = -2.121_944_4e-4;
        // 1.5·2^23: adding it rounds to the nearest integer, kept in the low mantissa bits.
        const ROUND: f32 = 12_582_912.0;
        let x = x.clamp(-87.0, 88.0);
        let t = x * LOG2_E + ROUND;
        let n = t - ROUND;
        let r = x - n * LN2_HI - n * LN2_LO;
        let p = 1.0
            + r * (1.0
                + r * (0.5
                    + r * (1.0 / 6.0
                        + r * (1.0 / 24.0
                            + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
        let n_int = t.to_bits() as i32 - ROUND.to_bits() as i32;
        p * f32::from_bits(((n_int + 127) << 23) as u32)
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::activation::{sigmoid, tanh};
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use super::kernels::exp;
    use super::step;

    #[test]
    fn exp_is_within_a_few_ulp_of_libm_over_the_range() {
        let mut worst = 0f64;
        let mut x = -87.0f32;
        while x <= 88.0 {
            let want = (x as f64).exp();
            worst = worst.max(((exp(x) as f64 - want) / want).abs());
            x += 0.001_7;
        }
        assert!(worst < 5e-7, "worst relative error {worst}");
        assert_eq!(exp(-1000.0), exp(-87.0));
        assert_eq!(exp(1000.0), exp(88.0));
        assert!(exp(88.0).is_finite() && exp(-87.0) > 0.0);
        assert!(exp(f32::NAN).is_nan());
    }

    fn random(rng: &mut StdRng, dims: [usize; 3], scale: f32, dev: &Device) -> Tensor<3> {
        let n = dims.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-scale..scale)).collect();
        Tensor::from_data(TensorData::new(v, dims), dev)
    }

    fn max_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        (a - b).abs().max().into_scalar::<f32>()
    }

    /// Forward values and both inputs' gradients against the same step written in burn ops, on
    /// a batch large enough to take the two-thread path, with gates driven into saturation.
    #[test]
    fn fused_step_matches_burn_ops_forward_and_backward() {
        let dev = Device::flex().autodiff();
        let mut rng = StdRng::seed_from_u64(7);
        let (groups, h) = (70, 64);
        let z = random(&mut rng, [2, groups, 4 * h], 12.0, &dev).require_grad();
        let cp = random(&mut rng, [2, groups, h], 3.0, &dev).require_grad();
        let wh = random(&mut rng, [2, groups, h], 1.0, &dev);
        let wc = random(&mut rng, [2, groups, h], 1.0, &dev);

        let (hf, cf) = step(z.clone(), cp.clone()).expect("flex autodiff takes the fused path");
        let gate = |k: usize| z.clone().narrow(2, k * h, h);
        let cr = sigmoid(gate(1)) * cp.clone() + sigmoid(gate(0)) * tanh(gate(2));
        let hr = sigmoid(gate(3)) * tanh(cr.clone());
        assert!(max_diff(hf.clone(), hr.clone()) < 1e-6);
        assert!(max_diff(cf.clone(), cr.clone()) < 1e-6);

        let loss = |h: Tensor<3>, c: Tensor<3>| (h * wh.clone() + c * wc.clone()).sum();
        let gf = loss(hf, cf).backward();
        let gr = loss(hr, cr).backward();
        for (name, t) in [("z", &z), ("c_prev", &cp)] {
            let (a, b) = (t.grad(&gf).expect(name), t.grad(&gr).expect(name));
            let d = (a - b).abs().max().into_scalar::<f32>();
            assert!(d < 1e-5, "d loss / d {name}: max |diff| {d}");
        }
    }

    #[test]
    fn plain_flex_takes_the_fused_path_and_equals_the_autodiff_one() {
        let mut rng = StdRng::seed_from_u64(8);
        let plain = Device::flex();
        let z = random(&mut rng, [2, 3, 16], 4.0, &plain);
        let cp = random(&mut rng, [2, 3, 4], 1.0, &plain);
        let (h, c) = step(z.clone(), cp.clone()).expect("plain flex takes the fused path");
        let (ha, ca) = step(z.autodiff(), cp.autodiff()).expect("fused");
        assert_eq!(h.into_data(), ha.into_data());
        assert_eq!(c.into_data(), ca.into_data());
    }
}
