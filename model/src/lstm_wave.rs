//! A whole wave of the channel's bi-LSTM recurrence as one op with one backward pass.
//!
//! Written as burn ops, each time step of a wave is a dozen tensor ops (the `narrow` of its input
//! projections, the recurrent matmul, an add, the two cell kernels, the output `stack`), each an
//! allocation and an autodiff node, and in the backward pass every `narrow` adds a zero-filled
//! tensor as large as the whole wave's projections, so memory traffic grew with the square of
//! the group size. Here the forward pass runs the recurrence on plain buffers with one `gemm`
//! per time step, the backward pass is back-propagation through time over the same buffers,
//! and the two directions run side by side on the compute pool's two threads. The forward pass
//! keeps the gates' activations and `tanh(c)` (the values the cell kernels compute anyway), so
//! backward evaluates no `exp` (with 80ae20a's scalar kernels, the cell's backward was three
//! quarters of the wave's backward samples: 8.9 % of 11.9 % of an update).
//!
//! Shapes: `proj` is `[2, steps * groups, 4H]` (direction, then time-major rows, each row the
//! gate pre-activations `x·W_ih + b` of one group at one time step, gates i, f, g, o);
//! `w_hh` is `[2, H, 4H]`. The result is the hidden states, `[2, steps * groups, H]`, in the
//! same row order. The arithmetic is the channel's step by step: `z_t = proj_t + h_{t-1}·W_hh`
//! (no recurrent term at t = 0, the zero state), then the fused cell of crate::lstm_cell.
//!
//! Only the flex backend takes this path, while crate::dispatch allows fused kernels; [`run`]
//! returns `None` otherwise.

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::tensor::{Tensor, TensorData};

use crate::dispatch::{Ad, Fused, Kernel};

use crate::fused::{Operand, gemm_into};
use crate::lstm_cell::{kernels, values};

/// The wave's hidden states from its input projections and recurrent weights, or `None` when
/// burn ops must compute them (crate::dispatch).
pub(crate) fn run(proj: Tensor<3>, w_hh: Tensor<3>, steps: usize) -> Option<Tensor<3>> {
    Some(match crate::dispatch::fused(Kernel::Wave, (proj, w_hh))? {
        Fused::Tracked((p, w)) => Tensor::from_primitive::<Ad>(tracked(p, w, steps)),
        Fused::Plain((p, w)) => {
            let shape = Shape::of(&p, &w, steps);
            let fwd = forward(&shape, values(&p).into_owned(), &values(&w));
            Tensor::from_primitive::<Flex>(tensor(fwd.h, [2, shape.rows(), shape.h]))
        }
    })
}

/// The hidden states with a backward node on the autodiff device.
fn tracked(p: FloatTensor<Ad>, w: FloatTensor<Ad>, steps: usize) -> FloatTensor<Ad> {
    let shape = Shape::of(p.primitive(), w.primitive(), steps);
    let Forward { a, c, tc, h } = forward(
        &shape,
        values(p.primitive()).into_owned(),
        &values(w.primitive()),
    );
    let (na, nh) = (a.len(), h.len());
    let h = tensor(h, [2, shape.rows(), shape.h]);
    match WaveBackward
        .prepare::<NoCheckpointing>([p.node(), w.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let saved = Saved {
                shape,
                w_hh: w.primitive().clone(),
                a: tensor(a, [na]),
                c: tensor(c, [nh]),
                tc: tensor(tc, [nh]),
                h: h.clone(),
            };
            prep.finish(saved, h)
        }
        OpsKind::UnTracked(prep) => prep.finish(h),
    }
}

pub(crate) fn tensor<const D: usize>(data: Vec<f32>, shape: [usize; D]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(data, shape))
}

/// The sizes of one wave.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    steps: usize,
    groups: usize,
    h: usize,
}

impl Shape {
    pub(crate) fn new(steps: usize, groups: usize, h: usize) -> Self {
        Self { steps, groups, h }
    }

    fn of(proj: &FlexTensor, w_hh: &FlexTensor, steps: usize) -> Self {
        let (p, w) = (proj.layout().shape(), w_hh.layout().shape());
        let h = w[1];
        assert!(
            p.num_dims() == 3 && p[0] == 2 && p[2] == 4 * h && w[0] == 2 && w[2] == 4 * h,
            "wave shapes: proj {p:?}, w_hh {w:?}"
        );
        assert!(
            steps > 0 && p[1] % steps == 0,
            "{} rows in {steps} steps",
            p[1]
        );
        Self {
            steps,
            groups: p[1] / steps,
            h,
        }
    }

    /// Rows per direction.
    pub(crate) fn rows(&self) -> usize {
        self.steps * self.groups
    }

    /// Elements of one direction's `[rows, width]` buffer, and of one time step's rows.
    fn dir(&self, width: usize) -> usize {
        self.rows() * width
    }

    fn step(&self, width: usize) -> usize {
        self.groups * width
    }
}

/// The forward pass's buffers, each direction-major like `proj`: the activated gates `a`
/// (`[2, rows, 4H]`, `[σ(z_i) | σ(z_f) | tanh(z_g) | σ(z_o)]`), cell states `c`, their `tanh`
/// and hidden states `h` (`[2, rows, H]`). Keeping the activations spares backward every `exp`.
#[derive(Debug, Clone)]
pub(crate) struct Forward {
    pub a: Vec<f32>,
    pub c: Vec<f32>,
    pub tc: Vec<f32>,
    pub h: Vec<f32>,
}

/// The recurrence over `proj` (taken over: it becomes the activated gates `a`).
pub(crate) fn forward(s: &Shape, proj: Vec<f32>, w_hh: &[f32]) -> Forward {
    let mut a = proj;
    let [mut c, mut tc, mut h] = [(); 3].map(|_| vec![0f32; 2 * s.dir(s.h)]);
    let w = w_hh.split_at(s.h * 4 * s.h);
    let (a0, a1) = a.split_at_mut(s.dir(4 * s.h));
    let nh = s.dir(s.h);
    let ((c0, c1), (t0, t1)) = (c.split_at_mut(nh), tc.split_at_mut(nh));
    let (h0, h1) = h.split_at_mut(nh);
    side_by_side(
        s,
        || forward_direction(s, w.0, a0, [c0, t0, h0]),
        || forward_direction(s, w.1, a1, [c1, t1, h1]),
    );
    Forward { a, c, tc, h }
}

/// Runs the two directions' jobs on the compute pool's two threads, or one after the other when
/// the wave is as small as a rollout's, where handing a job over costs more than it saves.
fn side_by_side(s: &Shape, a: impl FnOnce() + Send, b: impl FnOnce() + Send) {
    const PARALLEL_MIN: usize = 1 << 14;
    if s.dir(4 * s.h) < PARALLEL_MIN {
        a();
        b();
    } else {
        rayon::join(a, b);
    }
}

/// One direction's recurrence; `z` holds the input projections on entry and the activated gates
/// on return, `[c, tanh c, h]` are filled step by step.
fn forward_direction(s: &Shape, w: &[f32], z: &mut [f32], [c, tc, h]: [&mut [f32]; 3]) {
    let (g, hd) = (s.groups, s.h);
    let (n, n4) = (s.step(hd), s.step(4 * hd));
    let zero = vec![0f32; n];
    for t in 0..s.steps {
        let (zs, cs) = (t * n4, t * n);
        let (h_done, h_t) = h.split_at_mut(cs);
        let z_t = &mut z[zs..zs + n4];
        if t > 0 {
            // z_t += h_{t-1} · W_hh: [G, H] × [H, 4H].
            let h_prev = Operand::row_major(&h_done[cs - n..], hd);
            gemm_into(
                z_t,
                (g, 4 * hd, hd),
                h_prev,
                Operand::row_major(w, 4 * hd),
                true,
            );
        }
        let (c_done, c_t) = c.split_at_mut(cs);
        let c_prev = if t > 0 { &c_done[cs - n..] } else { &zero[..] };
        let (c_t, tc_t, h_t) = (&mut c_t[..n], &mut tc[cs..cs + n], &mut h_t[..n]);
        kernels::cell_forward_keeping_gates(z_t, c_prev, c_t, tc_t, h_t, hd);
    }
}

/// What the backward pass reads: the forward buffers and the recurrent weights.
#[derive(Debug, Clone)]
struct Saved {
    shape: Shape,
    w_hh: FlexTensor,
    a: FlexTensor,
    c: FlexTensor,
    tc: FlexTensor,
    h: FlexTensor,
}

#[derive(Debug)]
struct WaveBackward;

impl Backward<Flex, 2> for WaveBackward {
    type State = Saved;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let saved = &ops.state;
        let s = saved.shape;
        let dh = grads.consume::<Flex>(&ops.node);
        let (dz, dw) = backward(
            &s,
            &values(&saved.w_hh),
            [&values(&saved.a), &values(&saved.c), &values(&saved.tc)],
            &values(&saved.h),
            &values(&dh),
        );
        let [p_proj, p_w] = ops.parents;
        if let Some(p) = p_w {
            grads.register::<Flex>(p.id, tensor(dw, [2, s.h, 4 * s.h]));
        }
        if let Some(p) = p_proj {
            grads.register::<Flex>(p.id, tensor(dz, [2, s.rows(), 4 * s.h]));
        }
    }
}

/// Back-propagation through time: `(d proj, d W_hh)` from the gradient of the hidden states and
/// the forward pass's `[a, c, tanh c]` and `h`.
pub(crate) fn backward(
    s: &Shape,
    w_hh: &[f32],
    [a, c, tc]: [&[f32]; 3],
    h: &[f32],
    dh: &[f32],
) -> (Vec<f32>, Vec<f32>) {
    let mut dz = vec![0f32; a.len()];
    let mut dw = vec![0f32; w_hh.len()];
    let (nz, nh, nw) = (s.dir(4 * s.h), s.dir(s.h), s.h * 4 * s.h);
    let (dz0, dz1) = dz.split_at_mut(nz);
    let (dw0, dw1) = dw.split_at_mut(nw);
    let part = |d: usize| Direction {
        w: &w_hh[d * nw..(d + 1) * nw],
        a: &a[d * nz..(d + 1) * nz],
        c: &c[d * nh..(d + 1) * nh],
        tc: &tc[d * nh..(d + 1) * nh],
        h: &h[d * nh..(d + 1) * nh],
        dh: &dh[d * nh..(d + 1) * nh],
    };
    let (first, second) = (part(0), part(1));
    side_by_side(
        s,
        || backward_direction(s, &first, dz0, dw0),
        || backward_direction(s, &second, dz1, dw1),
    );
    (dz, dw)
}

/// One direction's saved buffers and incoming gradient.
struct Direction<'a> {
    w: &'a [f32],
    a: &'a [f32],
    c: &'a [f32],
    tc: &'a [f32],
    h: &'a [f32],
    dh: &'a [f32],
}

fn backward_direction(s: &Shape, d: &Direction, dz: &mut [f32], dw: &mut [f32]) {
    let (g, hd) = (s.groups, s.h);
    let (n, n4) = (s.step(hd), s.step(4 * hd));
    let zero = vec![0f32; n];
    // Gradients flowing into step t from step t + 1: through h (dh_next) and through c (dc_next).
    let mut dh_next = vec![0f32; n];
    let mut dc_next = vec![0f32; n];
    let mut dh_t = vec![0f32; n];
    let mut dc_t = vec![0f32; n];
    for t in (0..s.steps).rev() {
        let (lo, lo4) = (t * n, t * n4);
        for ((x, &a), &b) in dh_t.iter_mut().zip(&d.dh[lo..lo + n]).zip(&dh_next) {
            *x = a + b;
        }
        let a_t = &d.a[lo4..lo4 + n4];
        let dz_t = &mut dz[lo4..lo4 + n4];
        kernels::output_backward_from_gates(a_t, &d.tc[lo..lo + n], &dh_t, dz_t, &mut dc_t, hd);
        for (x, &b) in dc_t.iter_mut().zip(&dc_next) {
            *x += b;
        }
        let c_prev = if t > 0 { &d.c[lo - n..lo] } else { &zero[..] };
        kernels::state_backward_from_gates(a_t, c_prev, &dc_t, dz_t, &mut dc_next, hd);
        if t > 0 {
            // dh_{t-1} = dz_t · W_hhᵀ: [G, 4H] × [4H, H].
            let (dz_t, w) = (
                Operand::row_major(dz_t, 4 * hd),
                Operand::transposed(d.w, 4 * hd),
            );
            gemm_into(&mut dh_next, (g, hd, 4 * hd), dz_t, w, false);
        }
    }
    if s.steps > 1 {
        // dW_hh = Σ_t h_{t-1}ᵀ · dz_t, all steps at once: [H, R] × [R, 4H], R = (steps-1)·G.
        let r = (s.steps - 1) * g;
        let h_prev = Operand::transposed(&d.h[..r * hd], hd);
        gemm_into(
            dw,
            (hd, 4 * hd, r),
            h_prev,
            Operand::row_major(&dz[n4..], 4 * hd),
            false,
        );
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use crate::channel::recurrence;

    fn random(rng: &mut StdRng, dims: [usize; 3], scale: f32, dev: &Device) -> Tensor<3> {
        let n = dims.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-scale..scale)).collect();
        Tensor::from_data(TensorData::new(v, dims), dev)
    }

    fn max_diff(a: Tensor<3>, b: Tensor<3>) -> f32 {
        (a - b).abs().max().into_scalar::<f32>()
    }

    /// Values and the gradients of both inputs against the step-by-step recurrence in burn ops,
    /// for one step (no recurrent term), short and long waves, with saturating gates.
    #[test]
    fn fused_wave_matches_the_step_by_step_recurrence_forward_and_backward() {
        let dev = Device::flex().autodiff();
        let mut rng = StdRng::seed_from_u64(11);
        for (steps, groups, h) in [(1, 70, 16), (3, 5, 8), (7, 40, 64)] {
            let rows = steps * groups;
            let proj = random(&mut rng, [2, rows, 4 * h], 6.0, &dev).require_grad();
            let w_hh = random(&mut rng, [2, h, 4 * h], 0.5, &dev).require_grad();
            let weight = random(&mut rng, [2, rows, h], 1.0, &dev);

            let fused = super::run(proj.clone(), w_hh.clone(), steps).expect("flex autodiff");
            let reference = recurrence(proj.clone(), w_hh.clone(), steps);
            let d = max_diff(fused.clone(), reference.clone());
            assert!(d < 1e-5, "{steps}×{groups}, H {h}: values differ by {d}");

            let gf = (fused * weight.clone()).sum().backward();
            let gr = (reference * weight.clone()).sum().backward();
            for (name, t) in [("proj", &proj), ("w_hh", &w_hh)] {
                let a = t.grad(&gf).expect(name);
                let Some(b) = t.grad(&gr) else {
                    // One step: the reference never touches w_hh, the fused gradient is zero.
                    assert_eq!(a.abs().max().into_scalar::<f32>(), 0.0, "{name}");
                    continue;
                };
                let scale = b.clone().abs().max().into_scalar::<f32>().max(1.0);
                let d = max_diff(a, b) / scale;
                assert!(
                    d < 1e-5,
                    "{steps}×{groups}, H {h}: d/d {name} differs by {d}"
                );
            }
        }
    }

    #[test]
    fn plain_flex_takes_the_fused_path_and_equals_the_autodiff_one() {
        let mut rng = StdRng::seed_from_u64(12);
        let plain = Device::flex();
        let proj = random(&mut rng, [2, 12, 32], 3.0, &plain);
        let w_hh = random(&mut rng, [2, 8, 32], 0.5, &plain);
        let a = super::run(proj.clone(), w_hh.clone(), 4).expect("plain flex");
        let b = super::run(proj.autodiff(), w_hh.autodiff(), 4).expect("autodiff flex");
        assert_eq!(a.into_data(), b.into_data());
    }
}
