//! Every wave of a group plan as one op: the bank of thoughts on one buffer.
//!
//! In burn ops each wave gathers its inputs from the bank (`select`), projects them (a batched
//! matmul and a broadcast bias add), runs the recurrence, picks its members' two states
//! (`select` twice, `cat`) and appends them to the bank (`cat` again). Every one of those is an
//! autodiff node whose backward pass allocates and zero-fills a tensor as large as its input,
//! and the bank `cat` copies the whole, growing bank once per wave; in `update_n50_overlapping`
//! that bookkeeping was a tenth of the update's samples (docs/performance.md). Here the forward
//! pass appends to one buffer and the backward pass walks the waves in reverse over one gradient
//! buffer of the same size, scatter-adding each wave's input gradient into the rows it read.
//!
//! The arithmetic is the burn path's (crate::nets, `ActorNet::integrate`): per wave
//! `proj = x · W_ih + b` per direction, the fused recurrence of crate::lstm_wave, and each
//! member's output `[h_fwd, h_bwd]`. Only f32 flex tensors take this path; [`run`] returns
//! `None` elsewhere and while crate::dispatch's reference switch is on.

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::tensor::Tensor;
use std::borrow::Cow;

use crate::channel::Channel;
use crate::dispatch::{Ad, Fused, Kernel};
use crate::fused::{Operand, gemm_into, product};
use crate::lstm_cell::values;
use crate::lstm_wave::{self, Forward, Shape, tensor};
use crate::plan::{GroupPlan, Wave};

/// The bank after every wave of `plan`, `[n_rows + members of every wave, 2H]`: rows
/// `0..n_rows` are `h`, then each wave's members' outputs in member order (the rows
/// `GroupPlan`'s `final_loc` points into). `None` when burn ops must compute it (crate::dispatch).
pub(crate) fn run(h: Tensor<2>, ch: &Channel, plan: &GroupPlan) -> Option<Tensor<2>> {
    let inputs = (h, ch.w_ih.val(), ch.w_hh.val(), ch.bias.val());
    Some(match crate::dispatch::fused(Kernel::Bank, inputs)? {
        Fused::Tracked(prims) => Tensor::from_primitive::<Ad>(tracked(prims, plan)),
        Fused::Plain((x, wi, wh, b)) => {
            let dims = Dims::of(&x, &wh);
            let weights = [&wi, &wh, &b].map(values);
            let (bank, _) = forward(&dims, &values(&x), &weights, plan.waves(), false);
            let rows = dims.bank_rows(plan.waves());
            Tensor::from_primitive::<Flex>(tensor(bank, [rows, dims.d]))
        }
    })
}

/// The bank with a backward node on the autodiff device (`x, w_ih, w_hh, bias`).
fn tracked(
    (x, wi, wh, b): (
        FloatTensor<Ad>,
        FloatTensor<Ad>,
        FloatTensor<Ad>,
        FloatTensor<Ad>,
    ),
    plan: &GroupPlan,
) -> FloatTensor<Ad> {
    let prims = [x.primitive(), wi.primitive(), wh.primitive(), b.primitive()];
    let dims = Dims::of(prims[0], prims[2]);
    let tracked = WavesBackward
        .prepare::<NoCheckpointing>([x.node(), wi.node(), wh.node(), b.node()])
        .compute_bound()
        .stateful();
    let weights = [prims[1], prims[2], prims[3]].map(values);
    let keep = matches!(tracked, OpsKind::Tracked(_));
    let (bank, forwards) = forward(&dims, &values(prims[0]), &weights, plan.waves(), keep);
    let bank = tensor(bank, [dims.bank_rows(plan.waves()), dims.d]);
    match tracked {
        OpsKind::Tracked(prep) => {
            let saved = Saved {
                dims,
                waves: std::sync::Arc::clone(plan.waves()),
                forwards,
                w_ih: prims[1].clone(),
                w_hh: prims[2].clone(),
                bank: bank.clone(),
            };
            prep.finish(saved, bank)
        }
        OpsKind::UnTracked(prep) => prep.finish(bank),
    }
}

/// `n` rows of thoughts `d = 2H` wide, and the hidden size `H`.
#[derive(Debug, Clone, Copy)]
struct Dims {
    n: usize,
    d: usize,
    h: usize,
}

impl Dims {
    fn of(h: &FlexTensor, w_hh: &FlexTensor) -> Self {
        let (x, w) = (h.layout().shape(), w_hh.layout().shape());
        assert!(
            x.num_dims() == 2 && w.num_dims() == 3 && x[1] == 2 * w[1],
            "channel bank shapes: h {x:?}, w_hh {w:?}"
        );
        Self {
            n: x[0],
            d: x[1],
            h: w[1],
        }
    }

    fn bank_rows(&self, waves: &[Wave]) -> usize {
        self.n + waves.iter().map(|w| w.fwd_out.len()).sum::<usize>()
    }
}

fn shape(w: &Wave, dims: &Dims) -> Shape {
    Shape::new(w.steps, w.groups, dims.h)
}

/// The bank and (when `keep`) each wave's recurrence buffers; `weights` are `[W_ih, W_hh, b]`.
fn forward(
    dims: &Dims,
    h: &[f32],
    [w_ih, w_hh, bias]: &[Cow<[f32]>; 3],
    waves: &[Wave],
    keep: bool,
) -> (Vec<f32>, Vec<Forward>) {
    let (d, hd) = (dims.d, dims.h);
    let mut bank = Vec::with_capacity(dims.bank_rows(waves) * d);
    bank.extend_from_slice(h);
    let mut kept = Vec::with_capacity(if keep { waves.len() } else { 0 });
    for w in waves {
        let s = shape(w, dims);
        let x = gather(&bank, &w.input, d);
        let proj = project(&s, dims, &x, w_ih, bias);
        let f = lstm_wave::forward(&s, proj, w_hh);
        for (&fo, &bo) in w.fwd_out.iter().zip(&w.bwd_out) {
            bank.extend_from_slice(&f.h[fo * hd..(fo + 1) * hd]);
            bank.extend_from_slice(&f.h[bo * hd..(bo + 1) * hd]);
        }
        if keep {
            kept.push(f);
        }
    }
    (bank, kept)
}

/// Rows `idx` of a row-major matrix `d` wide, in order.
fn gather(m: &[f32], idx: &[usize], d: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * d);
    for &r in idx {
        out.extend_from_slice(&m[r * d..(r + 1) * d]);
    }
    out
}

/// `[2, R, 4H]` gate pre-activations `x_dir · W_ih[dir] + b[dir]` of a wave's `[2R, d]` inputs.
fn project(s: &Shape, dims: &Dims, x: &[f32], w_ih: &[f32], bias: &[f32]) -> Vec<f32> {
    let (r, d, g) = (s.rows(), dims.d, 4 * dims.h);
    let mut proj = Vec::with_capacity(2 * r * g);
    for dir in 0..2 {
        let b = &bias[dir * g..(dir + 1) * g];
        (0..r).for_each(|_| proj.extend_from_slice(b));
    }
    for dir in 0..2 {
        gemm_into(
            &mut proj[dir * r * g..(dir + 1) * r * g],
            (r, g, d),
            Operand::row_major(&x[dir * r * d..(dir + 1) * r * d], d),
            Operand::row_major(&w_ih[dir * d * g..(dir + 1) * d * g], g),
            true,
        );
    }
    proj
}

/// What the backward pass reads: the plan's waves, each wave's recurrence buffers, the weights
/// and the bank (each wave's inputs are gathered from it again rather than kept).
#[derive(Debug, Clone)]
struct Saved {
    dims: Dims,
    waves: std::sync::Arc<[Wave]>,
    forwards: Vec<Forward>,
    w_ih: FlexTensor,
    w_hh: FlexTensor,
    bank: FlexTensor,
}

#[derive(Debug)]
struct WavesBackward;

impl Backward<Flex, 4> for WavesBackward {
    type State = Saved;

    fn backward(self, ops: Ops<Self::State, 4>, grads: &mut Gradients, _: &mut Checkpointer) {
        let s = &ops.state;
        let d_bank = grads.consume::<Flex>(&ops.node);
        let g = backward(s, &values(&s.bank), values(&d_bank).into_owned());
        let (dims, [p_h, p_wi, p_wh, p_b]) = (s.dims, ops.parents);
        let (d, h4) = (dims.d, 4 * dims.h);
        if let Some(p) = p_h {
            let mut dh = g.bank;
            dh.truncate(dims.n * d);
            grads.register::<Flex>(p.id, tensor(dh, [dims.n, d]));
        }
        if let Some(p) = p_wi {
            grads.register::<Flex>(p.id, tensor(g.w_ih, [2, d, h4]));
        }
        if let Some(p) = p_wh {
            grads.register::<Flex>(p.id, tensor(g.w_hh, [2, dims.h, h4]));
        }
        if let Some(p) = p_b {
            grads.register::<Flex>(p.id, tensor(g.bias, [2, h4]));
        }
    }
}

/// The gradients: of the bank (its first `n` rows are `h`'s), and of the three weights.
struct Grads {
    bank: Vec<f32>,
    w_ih: Vec<f32>,
    w_hh: Vec<f32>,
    bias: Vec<f32>,
}

/// The waves in reverse over one gradient buffer `g` (the bank's gradient on entry): each wave
/// reads its members' rows and adds its input gradient to the (earlier) rows it read.
fn backward(s: &Saved, bank: &[f32], mut g: Vec<f32>) -> Grads {
    let (d, hd) = (s.dims.d, s.dims.h);
    let h4 = 4 * hd;
    let (w_ih, w_hh) = (values(&s.w_ih), values(&s.w_hh));
    let mut grads = Grads {
        bank: Vec::new(),
        w_ih: vec![0f32; 2 * d * h4],
        w_hh: vec![0f32; 2 * hd * h4],
        bias: vec![0f32; 2 * h4],
    };
    let mut end = s.dims.bank_rows(&s.waves);
    for (w, f) in s.waves.iter().zip(&s.forwards).rev() {
        let shape = shape(w, &s.dims);
        let base = end - w.fwd_out.len();
        let dh = wave_output_grad(w, &g[base * d..end * d], 2 * shape.rows(), hd);
        let (dz, dw_hh) = lstm_wave::backward(&shape, &w_hh, [&f.a, &f.c, &f.tc], &f.h, &dh);
        add(&mut grads.w_hh, &dw_hh);
        let x = gather(bank, &w.input, d);
        let dx = project_backward(&shape, &s.dims, &x, &dz, &w_ih, &mut grads);
        for (i, &row) in w.input.iter().enumerate() {
            add(&mut g[row * d..(row + 1) * d], &dx[i * d..(i + 1) * d]);
        }
        end = base;
    }
    grads.bank = g;
    grads
}

/// The gradient of a wave's `[2R, H]` hidden states from its members' `[members, 2H]` rows.
fn wave_output_grad(w: &Wave, d_members: &[f32], rows: usize, hd: usize) -> Vec<f32> {
    let mut dh = vec![0f32; rows * hd];
    for (j, (&fo, &bo)) in w.fwd_out.iter().zip(&w.bwd_out).enumerate() {
        let m = &d_members[j * 2 * hd..(j + 1) * 2 * hd];
        add(&mut dh[fo * hd..(fo + 1) * hd], &m[..hd]);
        add(&mut dh[bo * hd..(bo + 1) * hd], &m[hd..]);
    }
    dh
}

/// Adds `x`'s share of `d W_ih` and `d b` into `grads` and returns `d x`, `[2R, d]`.
fn project_backward(
    s: &Shape,
    dims: &Dims,
    x: &[f32],
    dz: &[f32],
    w_ih: &[f32],
    grads: &mut Grads,
) -> Vec<f32> {
    let (r, d, g) = (s.rows(), dims.d, 4 * dims.h);
    let mut dx = Vec::with_capacity(2 * r * d);
    for dir in 0..2 {
        let dz_dir = &dz[dir * r * g..(dir + 1) * r * g];
        let x_dir = &x[dir * r * d..(dir + 1) * r * d];
        let w_dir = &w_ih[dir * d * g..(dir + 1) * d * g];
        let db = &mut grads.bias[dir * g..(dir + 1) * g];
        for row in dz_dir.chunks_exact(g) {
            add(db, row);
        }
        gemm_into(
            &mut grads.w_ih[dir * d * g..(dir + 1) * d * g],
            (d, g, r),
            Operand::transposed(x_dir, d),
            Operand::row_major(dz_dir, g),
            true,
        );
        dx.extend(product(
            (r, d, g),
            Operand::row_major(dz_dir, g),
            Operand::transposed(w_dir, g),
        ));
    }
    dx
}

fn add(acc: &mut [f32], x: &[f32]) {
    for (a, &b) in acc.iter_mut().zip(x) {
        *a += b;
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use crate::{ActorNet, CommPlan, Group, ModelConfig};

    fn random(rng: &mut StdRng, dims: [usize; 2], dev: &Device) -> Tensor<2> {
        let v: Vec<f32> = (0..dims[0] * dims[1])
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        Tensor::from_data(TensorData::new(v, dims), dev)
    }

    /// Overlapping groups of 1–6 members over `n` rows (several waves).
    fn groups(rng: &mut StdRng, n: usize, count: usize) -> Vec<Group> {
        (0..count)
            .map(|_| {
                let mut rows: Vec<usize> = (0..n).collect();
                let size = rng.random_range(1..=6.min(n));
                for k in 0..size {
                    rows.swap(k, rng.random_range(k..n));
                }
                rows.truncate(size);
                Group::from_members(rows)
            })
            .collect()
    }

    fn max_rel_diff(a: Tensor<2>, b: Tensor<2>) -> f32 {
        let scale = b.clone().abs().max().into_scalar::<f32>().max(1.0);
        (a - b).abs().max().into_scalar::<f32>() / scale
    }

    /// The bank and the gradients of `h` and of every channel weight against the wave-by-wave
    /// burn ops, on overlapping groups; and the plain-flex path equals the autodiff one.
    #[test]
    fn fused_bank_matches_the_burn_ops_forward_and_backward() {
        let dev = Device::flex().autodiff();
        let cfg = ModelConfig {
            thought_dim: 16,
            lstm_hidden: 8,
            ..ModelConfig::new(4, 2)
        };
        let net = ActorNet::new(&cfg, 3, &dev);
        let mut rng = StdRng::seed_from_u64(21);
        for (n, count) in [(5, 1), (12, 9), (40, 60)] {
            let CommPlan::Groups(plan) = CommPlan::groups(&groups(&mut rng, n, count), n) else {
                unreachable!("a group plan")
            };
            let h = random(&mut rng, [n, 16], &dev).require_grad();
            let fused = super::run(h.clone(), &net.channel, &plan).expect("flex autodiff");
            let reference = net.bank_in_burn_ops(h.clone(), &plan.tensors(&dev));
            let d = max_rel_diff(fused.clone(), reference.clone());
            assert!(
                d < 1e-5,
                "n {n}, {} waves: bank differs by {d}",
                plan.n_waves()
            );

            let weight = random(&mut rng, fused.dims(), &dev);
            let gf = (fused.clone() * weight.clone()).sum().backward();
            let gr = (reference * weight).sum().backward();
            let ch = &net.channel;
            let pairs: [(&str, Tensor<2>, Tensor<2>); 4] = [
                ("h", h.grad(&gf).unwrap(), h.grad(&gr).unwrap()),
                (
                    "w_ih",
                    ch.w_ih.val().grad(&gf).unwrap().flatten(0, 1),
                    ch.w_ih.val().grad(&gr).unwrap().flatten(0, 1),
                ),
                (
                    "w_hh",
                    ch.w_hh.val().grad(&gf).unwrap().flatten(0, 1),
                    ch.w_hh.val().grad(&gr).unwrap().flatten(0, 1),
                ),
                (
                    "bias",
                    ch.bias.val().grad(&gf).unwrap(),
                    ch.bias.val().grad(&gr).unwrap(),
                ),
            ];
            for (name, a, b) in pairs {
                let d = max_rel_diff(a, b);
                assert!(d < 1e-5, "n {n}: d/d {name} differs by {d}");
            }

            let plain = ActorNet::new(&cfg, 3, &Device::flex());
            let h_plain = Tensor::<2>::from_data(h.to_data(), &Device::flex());
            let p = super::run(h_plain, &plain.channel, &plan).expect("plain flex");
            assert_eq!(p.into_data(), fused.into_data(), "n {n}: plain flex");
        }
    }
}
