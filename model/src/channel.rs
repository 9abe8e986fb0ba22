//! The communication channel `g`: a bi-directional LSTM over a group's thoughts in group order.
//!
//! Both directions and every group of a wave run as one batch: the input projection of all
//! time steps is one batched matmul, and each time step is one batched matmul for the two
//! directions together (`[2, G, H] × [2, H, 4H]`). That keeps the op count per wave at
//! O(max group size), independent of the number of groups — on CPU the per-op overhead, not the
//! arithmetic, is what costs.
//!
//! Layout (documented for readers of exported weights; gate order i, f, g, o as in PyTorch,
//! matrices stored input-major, i.e. the transpose of PyTorch's `weight_ih_l0`):
//! `w_ih [2, d_in, 4H]`, `w_hh [2, H, 4H]`, `bias [2, 4H]` (PyTorch's `b_ih + b_hh`); index 0 of
//! the first axis is the forward direction, 1 the backward one.

use burn::module::{Module, Param};
use burn::tensor::{Device, Int, Tensor, activation};

use crate::init::ParamInit;

#[derive(Module, Debug)]
pub struct Channel {
    pub w_ih: Param<Tensor<3>>,
    pub w_hh: Param<Tensor<3>>,
    pub bias: Param<Tensor<2>>,
}

impl Channel {
    /// PyTorch's LSTM initialisation: every weight uniform in ±1/√H, drawn from `init`.
    pub fn init(d_input: usize, d_hidden: usize, init: &mut ParamInit, device: &Device) -> Self {
        let k = 1.0 / (d_hidden as f32).sqrt();
        let g = 4 * d_hidden;
        Self {
            w_ih: init.uniform([2, d_input, g], k, device),
            w_hh: init.uniform([2, d_hidden, g], k, device),
            bias: init.uniform([2, g], k, device),
        }
    }

    pub fn hidden(&self) -> usize {
        self.w_hh.dims()[1]
    }

    /// Runs one wave of disjoint, padded sequences.
    ///
    /// `x` is `[2 * steps * groups, d_in]`: direction-major, then time, then group; the
    /// backward direction's rows hold each sequence reversed, and padding sits after each
    /// sequence's real end in both directions, so no real output ever depends on padding and no
    /// mask is needed. Returns the hidden states in the same row order, `[2 * steps * groups, H]`.
    pub fn run_wave(&self, x: Tensor<2>, steps: usize, groups: usize) -> Tensor<2> {
        let d_in = x.dims()[1];
        let h = self.hidden();
        let bias = self.bias.val().reshape([2, 1, 4 * h]);
        // All time steps' input projections at once.
        let proj = x.reshape([2, steps * groups, d_in]).matmul(self.w_ih.val()) + bias;
        self.run_projected(proj, steps, groups)
    }

    /// [`Self::run_wave`] from the input projections already made (`[2, steps * groups, 4H]`,
    /// bias included): for callers that share one projection among several sequences.
    pub(crate) fn run_projected(&self, proj: Tensor<3>, steps: usize, groups: usize) -> Tensor<2> {
        let w_hh = self.w_hh.val();
        let out = match crate::lstm_wave::run(proj.clone(), w_hh.clone(), steps) {
            Some(out) => out,
            None => recurrence(proj, w_hh, steps),
        };
        out.reshape([2 * steps * groups, self.hidden()])
    }

    /// Every row as a group of its own (one step from the zero state in each direction), in one
    /// batched call: `[n, d_in]` -> `[n, 2H]`. Equal to `run_single` on each row.
    pub fn run_alone(&self, x: Tensor<2>) -> Tensor<2> {
        let n = x.dims()[0];
        let out = self.run_wave(Tensor::cat(vec![x.clone(), x], 0), 1, n);
        Tensor::cat(vec![out.clone().narrow(0, 0, n), out.narrow(0, n, n)], 1)
    }

    /// Runs one group on its own, unpadded: `[n, d_in]` thoughts in group order -> `[n, 2H]`.
    /// The reference the batched path is tested against, and readable as the definition.
    pub fn run_single(&self, x: Tensor<2>) -> Tensor<2> {
        let n = x.dims()[0];
        let device = x.device();
        let rev: Vec<usize> = (0..n).rev().collect();
        let rev_idx = crate::device::index_tensor(&rev, &device);
        let both = Tensor::cat(vec![x.clone(), x.select(0, rev_idx.clone())], 0);
        let out = self.run_wave(both, n, 1);
        let h = self.hidden();
        let fwd = out.clone().narrow(0, 0, n);
        let bwd = out.narrow(0, n, n).select(0, rev_idx);
        Tensor::cat(vec![fwd, bwd], 1).reshape([n, 2 * h])
    }
}

/// The recurrence of a wave in burn ops, time step by time step: hidden states `[2, rows, H]`
/// from the input projections `proj` (`[2, rows, 4H]`, rows time-major) and `w_hh`. The
/// definition crate::lstm_wave's fused op is tested against, and the path of other backends.
pub(crate) fn recurrence(proj: Tensor<3>, w_hh: Tensor<3>, steps: usize) -> Tensor<3> {
    let [_, rows, g4] = proj.dims();
    let (groups, h) = (rows / steps, g4 / 4);
    let proj = proj.reshape([2, steps, groups, g4]);
    let mut outputs = Vec::with_capacity(steps);
    let mut state: Option<(Tensor<3>, Tensor<3>)> = None;
    for t in 0..steps {
        let mut z: Tensor<3> = proj.clone().narrow(1, t, 1).reshape([2, groups, g4]);
        if let Some((h_prev, _)) = &state {
            z = z + h_prev.clone().matmul(w_hh.clone());
        }
        let (h_t, c) = cell(z, state.map(|(_, c)| c), h);
        outputs.push(h_t.clone());
        state = Some((h_t, c));
    }
    Tensor::stack::<4>(outputs, 1).reshape([2, rows, h])
}

/// One LSTM step's `(h, c)` from the gate pre-activations `z` (`[2, G, 4H]`, gates i, f, g, o)
/// and the previous cell state (`None`: the zero state), in burn ops.
fn cell(z: Tensor<3>, c_prev: Option<Tensor<3>>, h: usize) -> (Tensor<3>, Tensor<3>) {
    let o = activation::sigmoid(z.clone().narrow(2, 3 * h, h));
    let cand = activation::tanh(z.clone().narrow(2, 2 * h, h));
    let c = match c_prev {
        Some(c_prev) => {
            let i_f = activation::sigmoid(z.narrow(2, 0, 2 * h));
            let (i, f) = (i_f.clone().narrow(2, 0, h), i_f.narrow(2, h, h));
            f * c_prev + i * cand
        }
        // Zero initial state: the forget term vanishes, so f is never needed.
        None => activation::sigmoid(z.narrow(2, 0, h)) * cand,
    };
    (o * activation::tanh(c.clone()), c)
}

/// Index tensors of one wave, built once per plan and device.
#[derive(Debug, Clone)]
pub(crate) struct WaveTensors {
    /// Rows of the thought bank feeding each padded position, `[2 * steps * groups]`.
    pub input: Tensor<1, Int>,
    /// Rows of `run_wave`'s output holding each member's forward / backward state, `[members]`.
    pub fwd_out: Tensor<1, Int>,
    pub bwd_out: Tensor<1, Int>,
    pub steps: usize,
    pub groups: usize,
}

impl Channel {
    /// One wave on the bank of thoughts: returns the integrated thoughts of the wave's members,
    /// in member order, `[members, 2H]`.
    pub(crate) fn integrate_wave(&self, bank: Tensor<2>, w: &WaveTensors) -> Tensor<2> {
        let x = bank.select(0, w.input.clone());
        let out = self.run_wave(x, w.steps, w.groups);
        let fwd = out.clone().select(0, w.fwd_out.clone());
        let bwd = out.select(0, w.bwd_out.clone());
        Tensor::cat(vec![fwd, bwd], 1)
    }
}
