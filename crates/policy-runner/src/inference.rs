//! The forward pass of a loaded [`Policy`], in f32, deterministic on every build and target.
//!
//! For each output `o` of a layer the sum `Σ_i w_{o,i} · x_i` runs over `i` in increasing
//! order, starting from 0.0, one multiply and one add per term (Rust never fuses them into an
//! FMA); the dequantisation scale multiplies the finished sum, then the bias is added, then the
//! activation. The weights are stored in blocks of [`LANES`] outputs (`[block][input][lane]`),
//! so the loop body `acc[lane] += w[i][lane] · x[i]` is the same scalar recurrence for every
//! lane and the compiler vectorises it across outputs (SSE2 on x86-64, or AVX2 where the CPU
//! has it, chosen at run time) without changing any output's order of operations.

use crate::weights::{Activation, Policy, MAX_WIDTH};

/// Outputs computed together by the forward pass (the weight pool is padded to multiples).
pub const LANES: usize = 32;

/// Working memory of one forward pass (two activation buffers, 1 KB); keep one per
/// controller so that deciding never allocates.
#[derive(Debug, Clone)]
pub struct Scratch {
    a: [f32; MAX_WIDTH],
    b: [f32; MAX_WIDTH],
}

impl Default for Scratch {
    fn default() -> Self {
        Self::new()
    }
}

impl Scratch {
    /// Zeroed buffers.
    pub const fn new() -> Self {
        Self { a: [0.0; MAX_WIDTH], b: [0.0; MAX_WIDTH] }
    }
}

/// One dense layer: `y = act(bias + scale · W x)` (`scale` only when `quantised`).
///
/// `w` holds `ceil(n_out / LANES)` blocks of `n_in × LANES` weights; `y`, `scale` and `bias`
/// hold `n_out` values. Lanes beyond `n_out` are computed on zero padding and dropped.
#[inline(always)]
fn dense(w: &[f32], x: &[f32], quantised: bool, scale: &[f32], bias: &[f32], relu: bool, y: &mut [f32]) {
    let n_in = x.len();
    if n_in == 0 {
        return;
    }
    let blocks = w.chunks_exact(n_in * LANES).zip(y.chunks_mut(LANES)).zip(scale.chunks(LANES).zip(bias.chunks(LANES)));
    for ((wb, yb), (sb, bb)) in blocks {
        let mut acc = [0.0f32; LANES];
        for (wr, &xi) in wb.chunks_exact(LANES).zip(x) {
            for (a, &wv) in acc.iter_mut().zip(wr) {
                *a += wv * xi;
            }
        }
        for (((yo, &sum), &s), &b) in yb.iter_mut().zip(&acc).zip(sb).zip(bb) {
            let v = if quantised { b + s * sum } else { b + sum };
            // ReLU keeps NaN (a NaN logit makes the controller fall back).
            *yo = if relu && v < 0.0 { 0.0 } else { v };
        }
    }
}

impl<const SLOTS: usize> Policy<SLOTS> {
    /// The logits (one per level) for the scaled observation `x`, or `None` when no policy is
    /// loaded or `x` does not have `n_inputs()` components.
    pub fn forward<'s>(&self, x: &[f32], scratch: &'s mut Scratch) -> Option<&'s [f32]> {
        if !self.is_loaded() || x.len() != self.n_inputs {
            return None;
        }
        let Scratch { a, b } = scratch;
        let (mut src, mut dst) = (a, b);
        for (s, &v) in src.iter_mut().zip(x) {
            *s = v;
        }
        for ((info, &start), (scale, bias)) in
            self.layers.iter().zip(&self.layer_start).zip(self.scales.iter().zip(&self.biases)).take(self.n_layers)
        {
            let (n_in, n_out) = (info.n_in, info.n_out);
            let size = n_out.div_ceil(LANES).checked_mul(LANES)?.checked_mul(n_in)?;
            let w = self.weights.get(start..start.checked_add(size)?)?;
            dense_dispatch(
                w,
                src.get(..n_in)?,
                info.weight_type.is_quantised(),
                scale.get(..n_out)?,
                bias.get(..n_out)?,
                info.activation == Activation::Relu,
                dst.get_mut(..n_out)?,
            );
            core::mem::swap(&mut src, &mut dst);
        }
        let out: &'s [f32; MAX_WIDTH] = src;
        out.get(..self.n_levels)
    }
}

/// [`dense`] compiled for AVX2 when the CPU has it (run-time detection, with `std`), else for
/// the build's target. Both compute the same bits: each output is the same scalar recurrence
/// whatever the vector width, and Rust never fuses the multiply and the add.
#[allow(unsafe_code)]
#[inline]
fn dense_dispatch(w: &[f32], x: &[f32], quantised: bool, scale: &[f32], bias: &[f32], relu: bool, y: &mut [f32]) {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if crate::int_kernels::avx2_available() {
        #[target_feature(enable = "avx2")]
        fn dense_avx2(w: &[f32], x: &[f32], quantised: bool, scale: &[f32], bias: &[f32], relu: bool, y: &mut [f32]) {
            dense(w, x, quantised, scale, bias, relu, y);
        }
        // SAFETY: `dense_avx2` requires only that the CPU supports AVX2, which
        // `avx2_available` (run-time CPUID detection) has just confirmed; its body is safe Rust.
        unsafe { dense_avx2(w, x, quantised, scale, bias, relu, y) };
        return;
    }
    dense(w, x, quantised, scale, bias, relu, y);
}

/// The f32 forward pass's instruction set on this CPU: `avx2` or the build's target (`baseline`).
pub fn f32_kernel_name() -> &'static str {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if crate::int_kernels::avx2_available() {
        return "f32 avx2";
    }
    "f32 baseline"
}
