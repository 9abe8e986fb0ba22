//! The gate arithmetic of one LSTM cell as row kernels, for the channel's fused wave
//! (crate::lstm_wave):
//!
//! ```text
//! c = σ(z_i)·tanh(z_g) + σ(z_f)·c_prev      (cell state)
//! h = σ(z_o)·tanh(c)                        (output)
//! ```
//!
//! with the gate pre-activations `z = [i | f | g | o]`, each `H` wide (the channel's layout).
//! Written as burn ops, one time step is ≈ 25 tensor ops forward and as many backward, each a
//! full pass over memory, an allocation and an autodiff node, and burn-flex evaluates `exp`,
//! `sigmoid` and `tanh` one element at a time through libm. Here each kernel is one pass over
//! rows, and `exp` is a polynomial compiled for the widest vector unit of the host (AVX-512 or
//! AVX2, chosen at run time by `pulp`), accurate to a few ulp.
//!
//! (A tensor-level fused cell with its own backward nodes lived here too. It could run only
//! where the fused wave did not, and since crate::dispatch makes one choice for every kernel
//! that is nowhere: the burn-op recurrence of crate::channel is now the reference throughout.)

use burn::backend::flex::FlexTensor;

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

/// The row loops. Each runs inside `pulp`'s dispatch as the body of a `WithSimd` impl, which pulp
/// compiles once per instruction set (AVX-512, AVX2, baseline) and picks at run time, so the
/// loops vectorise for the host's widest unit; a closure would be compiled for the baseline
/// only. Every slice holds whole rows; `z` rows are `4h` wide, the others `h`. The forward pass
/// keeps the activated gates `a = [σ(z_i) | σ(z_f) | tanh(z_g) | σ(z_o)]` (over `z`, in place)
/// and `tanh(c)`, so the backward pass evaluates no `exp`.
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

    /// The cell state's backward pass over whole rows of activated gates `a` (`4h` wide).
    #[inline(always)]
    fn state_backward_rows(
        a: &[f32],
        cp: &[f32],
        dc: &[f32],
        dz: &mut [f32],
        dcp: &mut [f32],
        h: usize,
    ) {
        let ins = a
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
            state_backward_row(zi, zf, zg, pr, gr, dzi, dzf, dzg, dpr);
        }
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
    ) {
        let h = pr.len();
        let (zi, zf, zg, gr) = (&zi[..h], &zf[..h], &zg[..h], &gr[..h]);
        let (dzi, dzf, dzg, dpr) = (&mut dzi[..h], &mut dzf[..h], &mut dzg[..h], &mut dpr[..h]);
        for k in 0..h {
            let (i, f, g) = (zi[k], zf[k], zg[k]);
            let d = gr[k];
            dzi[k] = d * g * i * (1.0 - i);
            dzf[k] = d * pr[k] * f * (1.0 - f);
            dzg[k] = d * i * (1.0 - g * g);
            dpr[k] = d * f;
        }
    }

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
        state_backward_rows(a, cp, dc, dz, dcp, h)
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
    use super::kernels::exp;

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
}
