//! The one place that chooses between a fused flex kernel and burn ops.
//!
//! Every fused kernel of this crate (crate::dense, crate::lstm_wave with the row kernels of
//! crate::lstm_cell, crate::channel_bank) asks this module's `fused` first. It answers with its
//! inputs as flex primitives, tracked by autodiff or plain, when they are f32 tensors on the flex
//! backend and the reference switch is off; otherwise `None`, and the kernel's caller runs the same arithmetic in burn ops
//! (the path of other backends, and what the fused kernels are tested against).
//!
//! The switch: `ATOC_REFERENCE_OPS=1` in the environment (read once per process), or
//! [`set_reference_ops`], turns every fused kernel off, so a benchmark or a test measures both
//! paths in one binary on one host. [`fused_runs`] counts how often each kernel ran, which is how
//! a test shows that the switch reaches every kernel.

use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};

use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::tensor::{DType, Tensor};

/// The autodiff backend the fused kernels register backward nodes on.
pub(crate) type Ad = Autodiff<Flex>;

/// The fused kernels, for [`fused_runs`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// `relu(x·W + b)` (crate::dense).
    Dense,
    /// One wave's whole recurrence (crate::lstm_wave).
    Wave,
    /// Every wave of a group plan over one bank (crate::channel_bank).
    Bank,
}

impl Kernel {
    pub const ALL: [Kernel; 3] = [Kernel::Dense, Kernel::Wave, Kernel::Bank];
}

static RUNS: [AtomicU64; 3] = [const { AtomicU64::new(0) }; 3];

/// 0: not decided yet (read the environment), 1: fused kernels on, 2: reference ops.
static MODE: AtomicU8 = AtomicU8::new(0);

/// Whether burn ops run instead of the fused kernels.
pub fn reference_ops() -> bool {
    match MODE.load(Ordering::Relaxed) {
        0 => {
            let on = std::env::var_os("ATOC_REFERENCE_OPS").is_some_and(|v| v == "1");
            // A concurrent `set_reference_ops` wins over the environment.
            let _ = MODE.compare_exchange(0, 1 + on as u8, Ordering::Relaxed, Ordering::Relaxed);
            MODE.load(Ordering::Relaxed) == 2
        }
        m => m == 2,
    }
}

/// Turns the fused kernels off (`true`) or back on for the whole process, overriding
/// `ATOC_REFERENCE_OPS`. For benchmarks and tests that compare both paths in one binary.
pub fn set_reference_ops(on: bool) {
    MODE.store(1 + on as u8, Ordering::Relaxed);
}

/// How many times `kernel` has run in this process (forward calls; a backward pass is part of
/// the run that recorded it).
pub fn fused_runs(kernel: Kernel) -> u64 {
    RUNS[kernel as usize].load(Ordering::Relaxed)
}

/// A fused kernel's inputs as flex primitives.
pub(crate) enum Fused<T, P> {
    /// On `Autodiff<Flex>`: the kernel registers a backward node.
    Tracked(T),
    /// On plain `Flex`: forward only.
    Plain(P),
}

/// `Some` when `kernel` may run fused on `inputs` (counted), `None` when burn ops must.
pub(crate) fn fused<I: Inputs>(kernel: Kernel, inputs: I) -> Option<Fused<I::Tracked, I::Plain>> {
    if reference_ops() {
        return None;
    }
    let route = match inputs.tracked() {
        Some(t) => Fused::Tracked(t),
        None => Fused::Plain(inputs.plain()?),
    };
    RUNS[kernel as usize].fetch_add(1, Ordering::Relaxed);
    Some(route)
}

/// A tuple of tensors a fused kernel takes, each of any rank.
pub(crate) trait Inputs {
    type Tracked;
    type Plain;
    /// Every tensor as an f32 `Autodiff<Flex>` primitive, if all are.
    fn tracked(&self) -> Option<Self::Tracked>;
    /// Every tensor as an f32 `Flex` primitive, if all are.
    fn plain(self) -> Option<Self::Plain>;
}

fn tracked<const D: usize>(t: &Tensor<D>) -> Option<FloatTensor<Ad>> {
    let p = t.clone().try_into_primitive::<Ad>().ok()?;
    (p.primitive().dtype() == DType::F32).then_some(p)
}

fn plain<const D: usize>(t: Tensor<D>) -> Option<FlexTensor> {
    let p = t.try_into_primitive::<Flex>().ok()?;
    (p.dtype() == DType::F32).then_some(p)
}

type T2<T> = (T, T);
type T3<T> = (T, T, T);
type T4<T> = (T, T, T, T);

impl<const A: usize, const B: usize> Inputs for (Tensor<A>, Tensor<B>) {
    type Tracked = T2<FloatTensor<Ad>>;
    type Plain = T2<FlexTensor>;
    fn tracked(&self) -> Option<Self::Tracked> {
        Some((tracked(&self.0)?, tracked(&self.1)?))
    }
    fn plain(self) -> Option<Self::Plain> {
        Some((plain(self.0)?, plain(self.1)?))
    }
}

impl<const A: usize, const B: usize, const C: usize> Inputs for (Tensor<A>, Tensor<B>, Tensor<C>) {
    type Tracked = T3<FloatTensor<Ad>>;
    type Plain = T3<FlexTensor>;
    fn tracked(&self) -> Option<Self::Tracked> {
        Some((tracked(&self.0)?, tracked(&self.1)?, tracked(&self.2)?))
    }
    fn plain(self) -> Option<Self::Plain> {
        Some((plain(self.0)?, plain(self.1)?, plain(self.2)?))
    }
}

impl<const A: usize, const B: usize, const C: usize, const D: usize> Inputs
    for (Tensor<A>, Tensor<B>, Tensor<C>, Tensor<D>)
{
    type Tracked = T4<FloatTensor<Ad>>;
    type Plain = T4<FlexTensor>;
    fn tracked(&self) -> Option<Self::Tracked> {
        let (a, b, c, d) = self;
        Some((tracked(a)?, tracked(b)?, tracked(c)?, tracked(d)?))
    }
    fn plain(self) -> Option<Self::Plain> {
        let (a, b, c, d) = self;
        Some((plain(a)?, plain(b)?, plain(c)?, plain(d)?))
    }
}
