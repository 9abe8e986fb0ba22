//! What the fused flex kernels (crate::dense, crate::lstm_wave, crate::channel_bank) share for
//! their matrix products: a safe wrapper around the `gemm` call that burn-flex itself multiplies
//! with. (Whether a fused kernel runs at all is crate::dispatch's choice.)

/// A matrix operand of [`gemm_into`]: a slice with its row and column strides.
#[derive(Clone, Copy)]
pub(crate) struct Operand<'a> {
    data: &'a [f32],
    row_stride: usize,
    col_stride: usize,
}

impl<'a> Operand<'a> {
    /// A row-major matrix `cols` wide.
    pub(crate) fn row_major(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose of a row-major matrix `cols` wide (read in place, not copied).
    pub(crate) fn transposed(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            row_stride: 1,
            col_stride: cols,
        }
    }

    /// Whether a `rows × cols` matrix read through the strides stays inside the slice.
    fn fits(&self, rows: usize, cols: usize) -> bool {
        (rows - 1) * self.row_stride + (cols - 1) * self.col_stride < self.data.len()
    }
}

/// Below this many multiply-adds one thread does the product (burn-flex's own threshold).
const PARALLEL_MIN: usize = 192 * 192 * 192;

/// `dst = a · b`, or `dst += a · b` when `accumulate`, for a row-major `dst` of `m × n`, `a` of
/// `m × k` and `b` of `k × n`; over the current rayon pool when the product is large.
#[allow(unsafe_code)] // gemm, burn-flex's own kernel, has no safe entry point
pub(crate) fn gemm_into(
    dst: &mut [f32],
    (m, n, k): (usize, usize, usize),
    a: Operand,
    b: Operand,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(dst.len() >= m * n, "dst of {} for {m}×{n}", dst.len());
    if k == 0 {
        if !accumulate {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    assert!(a.fits(m, k) && b.fits(k, n), "gemm operand out of bounds");
    let parallelism = if is_parallel((m, n, k)) {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    let s = |x: usize| x as isize;
    // SAFETY: every index gemm reads or writes is inside the slices (checked above), and `dst`
    // is borrowed mutably, so it aliases neither operand.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            s(n),
            accumulate,
            a.data.as_ptr(),
            s(a.col_stride),
            s(a.row_stride),
            b.data.as_ptr(),
            s(b.col_stride),
            s(b.row_stride),
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// Whether a `(m, n, k)` product is split over the compute pool (else one thread does it).
pub(crate) fn is_parallel((m, n, k): (usize, usize, usize)) -> bool {
    m.saturating_mul(n).saturating_mul(k) >= PARALLEL_MIN
}

/// `a · b` as a fresh row-major `m × n` matrix.
pub(crate) fn product(dims: (usize, usize, usize), a: Operand, b: Operand) -> Vec<f32> {
    let mut out = vec![0f32; dims.0 * dims.1];
    gemm_into(&mut out, dims, a, b, false);
    out
}
