//! One v2 layer in integers: `y[o] = clamp(requantize(bias[o] + Σ_i w[o][i] · x[i], m[o],
//! shift[o]), lo, hi)`, the sum in i32, for the two weight layouts of `docs/weights-format.md`:
//!
//! * [`WeightLayout::RowMajor`] (`weight_type` 3): `(out, in)`, as the first v2 files were.
//! * [`WeightLayout::Blocked`] (`weight_type` 4): outputs in blocks of [`BLOCK_OUTPUTS`],
//!   inputs in groups of [`BLOCK_INPUTS`], so that one 32-byte load holds 4 inputs of 8
//!   outputs; the byte of `(o, i)` is at [`blocked_index`], and the padding is zero.
//!
//! Two implementations compute the same integers (integer addition is exact and associative,
//! so the order does not matter; the tests compare them on random and extreme layers):
//!
//! * [`Kernel::Portable`]: plain Rust, any target (a Cortex-M build uses it).
//! * [`Kernel::Avx2`] (x86-64 hosts whose CPU has AVX2, detected at run time, blocked layout
//!   only): per 32 weight bytes, the even bytes become `256 · w` by a 16-bit left shift and the
//!   odd bytes by a mask (a layer whose inputs are 8-bit: `|x| ≤ 255`), or exact sign
//!   extensions by arithmetic shifts (the first layer's 16-bit inputs); two `vpmaddwd` then
//!   multiply by the broadcast input pairs and add neighbours in i32. An 8-bit layer's sum
//!   is `256 ·` the true one, below `2^31` (at most 128 inputs of `|w · x| ≤ 127 · 255`), and an
//!   arithmetic shift by 8 recovers it exactly. The requantisation then runs on 8 outputs at
//!   once, on magnitudes in u64 lanes (`vpmuludq`, variable shifts, `vpsignd`), the same rounding as
//!   [`requantize`].
//! * [`Kernel::AvxVnni`] (CPUs with AVX-VNNI as well): the layers after a ReLU, whose inputs
//!   are `0..=255`, take one `vpdpbusd` per 32 weight bytes (u8 input × i8 weight, four
//!   products added into each i32 lane); the other layers as [`Kernel::Avx2`].

use crate::weights::MAX_WIDTH;

/// Outputs of one weight block.
pub const BLOCK_OUTPUTS: usize = 8;
/// Inputs of one weight group within a block.
pub const BLOCK_INPUTS: usize = 4;

/// How a layer's int8 weights are ordered in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightLayout {
    /// `(out, in)` row-major, `n_out · n_in` bytes.
    RowMajor,
    /// Blocks of [`BLOCK_OUTPUTS`] outputs × groups of [`BLOCK_INPUTS`] inputs, zero padded
    /// ([`blocked_len`] bytes).
    Blocked,
}

impl WeightLayout {
    /// Bytes of the weights of an `n_in → n_out` layer.
    pub const fn len(self, n_in: usize, n_out: usize) -> usize {
        match self {
            WeightLayout::RowMajor => n_in * n_out,
            WeightLayout::Blocked => blocked_len(n_in, n_out),
        }
    }

    /// Where the weight of output `o` and input `i` is.
    pub const fn index(self, n_in: usize, o: usize, i: usize) -> usize {
        match self {
            WeightLayout::RowMajor => o * n_in + i,
            WeightLayout::Blocked => blocked_index(n_in, o, i),
        }
    }
}

/// Bytes of a blocked `n_in → n_out` layer: `n_out` rounded up to [`BLOCK_OUTPUTS`] times
/// `n_in` rounded up to [`BLOCK_INPUTS`].
pub const fn blocked_len(n_in: usize, n_out: usize) -> usize {
    n_out.div_ceil(BLOCK_OUTPUTS) * BLOCK_OUTPUTS * n_in.div_ceil(BLOCK_INPUTS) * BLOCK_INPUTS
}

/// Byte of the weight `(o, i)` in a blocked layer of `n_in` inputs:
/// `((o / 8 · groups + i / 4) · 8 + o % 8) · 4 + i % 4`, with `groups = ⌈n_in / 4⌉`.
pub const fn blocked_index(n_in: usize, o: usize, i: usize) -> usize {
    let groups = n_in.div_ceil(BLOCK_INPUTS);
    ((o / BLOCK_OUTPUTS * groups + i / BLOCK_INPUTS) * BLOCK_OUTPUTS + o % BLOCK_OUTPUTS) * BLOCK_INPUTS
        + i % BLOCK_INPUTS
}

/// Smallest and largest `shift`.
pub const SHIFT_RANGE: (u8, u8) = (1, 62);

/// `round(acc · m / 2^shift)`, half away from zero, saturated to i32 (`shift` in `1..=62`).
#[inline]
pub fn requantize(acc: i32, m: i32, shift: u8) -> i32 {
    // |acc · m| < 2^62: neither the product, its magnitude nor the rounding term overflows.
    let p = i64::from(acc) * i64::from(m);
    let sh = u32::from(shift.clamp(SHIFT_RANGE.0, SHIFT_RANGE.1));
    let r = (p.unsigned_abs() + (1u64 << (sh - 1))) >> sh;
    let r = i64::try_from(r).unwrap_or(i64::MAX);
    let v = if p < 0 { -r } else { r };
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// The implementation of [`dense`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Plain Rust, any target and layout.
    Portable,
    /// AVX2 (x86-64, blocked layout); used only when the CPU has it, else portable.
    Avx2,
    /// AVX2 plus AVX-VNNI's `vpdpbusd` (u8 × i8, four products and the sum in one
    /// instruction) for the layers after a ReLU; AVX2 alone where the CPU lacks AVX-VNNI.
    AvxVnni,
}

impl Kernel {
    /// The fastest kernel this CPU runs: [`Kernel::AvxVnni`], [`Kernel::Avx2`] or
    /// [`Kernel::Portable`] (run-time detection with `std`; without it, the build's target).
    pub fn detect() -> Kernel {
        Kernel::AvxVnni.effective()
    }

    /// The kernel that actually runs on this CPU when this one is asked for (a SIMD kernel
    /// falls back to the next one down where the CPU lacks its instructions).
    pub fn effective(self) -> Kernel {
        match self {
            Kernel::AvxVnni if avx_vnni_available() => Kernel::AvxVnni,
            Kernel::AvxVnni | Kernel::Avx2 if avx2_available() => Kernel::Avx2,
            _ => Kernel::Portable,
        }
    }

    /// Its name in benchmark output.
    pub const fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::AvxVnni => "avx2+avxvnni",
        }
    }
}

/// Whether this CPU runs AVX2 code.
#[inline]
pub fn avx2_available() -> bool {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
    {
        cfg!(all(target_arch = "x86_64", target_feature = "avx2"))
    }
}

/// What the values of a layer's input can be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputRange {
    /// The int16 observation (the first layer): `-32767..=32767`.
    Int16,
    /// A hidden layer without ReLU: `-127..=127`.
    Signed8,
    /// After a ReLU: `0..=255`.
    Unsigned8,
}

/// Whether this CPU runs AVX2 and AVX-VNNI code.
#[inline]
pub fn avx_vnni_available() -> bool {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    let vnni = std::arch::is_x86_feature_detected!("avxvnni");
    #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
    let vnni = cfg!(all(target_arch = "x86_64", target_feature = "avxvnni"));
    avx2_available() && vnni
}

/// One layer's operands: weights `w` in `layout`, `n_in → n_out`, and the input `x`, whose
/// length is `n_in` rounded up to [`BLOCK_INPUTS`] with zeros past `n_in`, every value in
/// `range`.
#[derive(Debug, Clone, Copy)]
pub struct LayerInput<'a> {
    /// The weight bytes (int8).
    pub w: &'a [u8],
    /// Their order.
    pub layout: WeightLayout,
    /// Inputs.
    pub n_in: usize,
    /// Outputs.
    pub n_out: usize,
    /// The input, zero padded (each value within `range`, held as i32 so that a layer's output
    /// is the next one's input as it stands).
    pub x: &'a [i32],
    /// The range of every `x[i]`.
    pub range: InputRange,
}

/// The requantisation of one layer: per output the int32 bias, multiplier and shift
/// (little-endian bytes, as in the file, `n_out` each) and the output range `lo..=hi`.
#[derive(Debug, Clone, Copy)]
pub struct Requantization<'a> {
    /// int32 biases, 4 bytes each.
    pub bias: &'a [u8],
    /// int32 multipliers, 4 bytes each.
    pub multiplier: &'a [u8],
    /// Shifts, in [`SHIFT_RANGE`] (the reader checks).
    pub shift: &'a [u8],
    /// Smallest output (0 after a ReLU, -127 for a hidden layer without, `i32::MIN` for logits).
    pub lo: i32,
    /// Largest output.
    pub hi: i32,
}

fn le_i32(bytes: &[u8], k: usize) -> i32 {
    bytes.get(4 * k..4 * k + 4).and_then(|b| b.try_into().ok()).map_or(0, i32::from_le_bytes)
}

/// `y[o] = clamp(requantize(bias[o] + Σ_i w[o][i] · x[i], m[o], shift[o]), lo, hi)` for
/// `o < n_out` (`y` holds [`MAX_WIDTH`] values; the SIMD kernels write whole blocks of 8, and
/// the padded outputs of a blocked layer come out 0; the portable one writes `n_out`).
/// `None` when a slice is shorter than the layer needs. The sums are exact (the reader's limits
/// keep them below `2^31`), so every kernel gives the same integers.
#[inline]
pub fn dense(kernel: Kernel, layer: &LayerInput<'_>, rq: &Requantization<'_>, y: &mut [i32; MAX_WIDTH]) -> Option<()> {
    let (n_in, n_out) = (layer.n_in, layer.n_out);
    if layer.w.len() < layer.layout.len(n_in, n_out)
        || layer.x.len() < n_in.div_ceil(BLOCK_INPUTS) * BLOCK_INPUTS
        || n_out > MAX_WIDTH
        || n_in > MAX_WIDTH
        || rq.bias.len() < 4 * n_out
        || rq.multiplier.len() < 4 * n_out
        || rq.shift.len() < n_out
    {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    if kernel != Kernel::Portable && layer.layout == WeightLayout::Blocked && x86::dense_blocked(kernel, layer, rq, y) {
        return Some(());
    }
    let _ = kernel;
    dense_portable(layer, rq, y);
    Some(())
}

/// The plain-Rust layer (the reference for the SIMD kernels, and the kernel of other targets).
fn dense_portable(layer: &LayerInput<'_>, rq: &Requantization<'_>, y: &mut [i32; MAX_WIDTH]) {
    let LayerInput { w, layout, n_in, n_out, .. } = *layer;
    // Every input is within i16 (`InputRange`).
    let mut x16 = [0i16; MAX_WIDTH];
    for (d, &v) in x16.iter_mut().zip(layer.x) {
        *d = v as i16;
    }
    let x = &x16[..layer.x.len().min(MAX_WIDTH)];
    match layout {
        WeightLayout::RowMajor => {
            for ((out, row), o) in y.iter_mut().zip(w.chunks_exact(n_in.max(1))).zip(0..n_out) {
                // |acc| < 2^30 + 2^26 < 2^31 (the reader's limits): no overflow.
                *out = requantize_one(rq, o, dot(row, x.get(..n_in).unwrap_or(x), |b| i16::from(b as i8)));
            }
        }
        WeightLayout::Blocked => {
            let groups = n_in.div_ceil(BLOCK_INPUTS);
            let block_bytes = groups * BLOCK_INPUTS * BLOCK_OUTPUTS;
            let width = groups * BLOCK_INPUTS;
            let blocks = w.chunks_exact(block_bytes.max(1)).zip(y.chunks_exact_mut(BLOCK_OUTPUTS));
            // Each block's 8 rows gathered row-major (4 bytes per output and group), so that
            // each output is one contiguous dot product, which the compiler vectorises.
            let mut rows = [[0i16; MAX_WIDTH]; BLOCK_OUTPUTS];
            for (b, (wb, yb)) in blocks.enumerate().take(n_out.div_ceil(BLOCK_OUTPUTS)) {
                for (g, w32) in wb.chunks_exact(BLOCK_OUTPUTS * BLOCK_INPUTS).enumerate() {
                    for (row, w4) in rows.iter_mut().zip(w32.chunks_exact(BLOCK_INPUTS)) {
                        if let Some(d) = row.get_mut(BLOCK_INPUTS * g..BLOCK_INPUTS * (g + 1)) {
                            for (d, &v) in d.iter_mut().zip(w4) {
                                *d = i16::from(v as i8);
                            }
                        }
                    }
                }
                for (lane, (out, row)) in yb.iter_mut().zip(&rows).enumerate() {
                    let o = b * BLOCK_OUTPUTS + lane;
                    if o < n_out {
                        *out = requantize_one(rq, o, dot(&row[..width], &x[..width], |v| v));
                    }
                }
            }
        }
    }
}

/// `Σ widen(w_i) · x_i` of int8 weights (`widen` reads one: a file byte or an already
/// sign-extended i16) and inputs that fit i16, in eight independent sums (exact: integer
/// addition is associative, so the compiler may vectorise it in any order; i16 operands let it
/// use 16-bit multiply-adds).
#[inline]
fn dot<W: Copy>(w: &[W], x: &[i16], widen: impl Fn(W) -> i16) -> i32 {
    debug_assert_eq!(w.len(), x.len());
    let term = |wv: W, xv: i16| i32::from(widen(wv)) * i32::from(xv);
    let mut acc = [0i32; 8];
    let (mut wc, mut xc) = (w.chunks_exact(8), x.chunks_exact(8));
    for (w8, x8) in (&mut wc).zip(&mut xc) {
        for ((a, &wv), &xv) in acc.iter_mut().zip(w8).zip(x8) {
            *a += term(wv, xv);
        }
    }
    let tail: i32 = wc.remainder().iter().zip(xc.remainder()).map(|(&wv, &xv)| term(wv, xv)).sum();
    acc.iter().sum::<i32>() + tail
}

/// Output `o` of a layer whose sum is `dot`.
#[inline]
fn requantize_one(rq: &Requantization<'_>, o: usize, dot: i32) -> i32 {
    let sh = rq.shift.get(o).copied().unwrap_or(SHIFT_RANGE.0);
    requantize(le_i32(rq.bias, o) + dot, le_i32(rq.multiplier, o), sh).clamp(rq.lo, rq.hi)
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod x86 {
    //! The AVX2 kernel. Its only `unsafe` is calling a `#[target_feature(enable = "avx2")]`
    //! function after checking that the CPU has AVX2, unaligned 32-byte loads and stores on
    //! arrays of exactly 32 bytes, and a masked load whose enabled lanes lie inside a slice.

    use super::{
        avx2_available, avx_vnni_available, InputRange, Kernel, LayerInput, Requantization, BLOCK_INPUTS, BLOCK_OUTPUTS,
    };
    use crate::weights::MAX_WIDTH;
    use core::arch::x86_64::{
        __m256i, _mm256_abs_epi32, _mm256_add_epi32, _mm256_add_epi64, _mm256_and_si256, _mm256_blend_epi32,
        _mm256_blendv_epi8, _mm256_cmpeq_epi32, _mm256_cmpgt_epi32, _mm256_cmpgt_epi64, _mm256_cvtepu8_epi32,
        _mm256_dpbusd_avx_epi32, _mm256_loadu_si256, _mm256_madd_epi16, _mm256_maskload_epi32, _mm256_max_epi32,
        _mm256_min_epi32, _mm256_mul_epu32, _mm256_packus_epi16, _mm256_packus_epi32, _mm256_permutevar8x32_epi32,
        _mm256_set1_epi16, _mm256_set1_epi32, _mm256_set1_epi64x, _mm256_setr_epi32, _mm256_setzero_si256,
        _mm256_shuffle_epi32, _mm256_sign_epi32, _mm256_slli_epi16, _mm256_srai_epi16, _mm256_srai_epi32,
        _mm256_srli_epi32, _mm256_srli_epi64, _mm256_srlv_epi64, _mm256_storeu_si256, _mm256_sub_epi32,
        _mm_cvtsi64_si128,
    };

    /// Runs the SIMD layer when the CPU has what `kernel` needs (`true`), else leaves `y` alone
    /// (`false`). The caller has checked the slice lengths.
    pub(super) fn dense_blocked(
        kernel: Kernel,
        layer: &LayerInput<'_>,
        rq: &Requantization<'_>,
        y: &mut [i32; MAX_WIDTH],
    ) -> bool {
        if kernel == Kernel::AvxVnni && layer.range == InputRange::Unsigned8 && avx_vnni_available() {
            // SAFETY: `dense_unsigned8_vnni` requires only that the CPU supports AVX2 and
            // AVX-VNNI, which `avx_vnni_available` (run-time CPUID detection, or the build's
            // target features) has just confirmed; its body is otherwise safe Rust.
            unsafe { dense_unsigned8_vnni(layer, rq, y) };
            return true;
        }
        if !avx2_available() {
            return false;
        }
        // SAFETY: `dense_blocked_avx2` requires only that the CPU supports AVX2, which
        // `avx2_available` (run-time CPUID detection, or the build's target features) has just
        // confirmed; its body is otherwise safe Rust.
        unsafe { dense_blocked_avx2(layer, rq, y) };
        true
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn load(bytes: &[u8; 32]) -> __m256i {
        // SAFETY: `bytes` refers to 32 initialised bytes, exactly the 32 that
        // `_mm256_loadu_si256` reads; the unaligned load has no alignment requirement.
        unsafe { _mm256_loadu_si256(bytes.as_ptr().cast()) }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn store(v: __m256i, out: &mut [i32; 8]) {
        // SAFETY: `out` is an exclusive reference to 8 i32 = 32 bytes, exactly what
        // `_mm256_storeu_si256` writes; the unaligned store has no alignment requirement.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), v) }
    }

    /// The 8 little-endian i32 values at `bytes[at..]` (biases or multipliers), 0 in the lanes
    /// past the end of `bytes`.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn load_padded(bytes: &[u8], at: usize) -> __m256i {
        if let Some(b) = bytes.get(at..at + 32).and_then(|b| <&[u8; 32]>::try_from(b).ok()) {
            return load(b);
        }
        // A last, partial block: a masked load of the whole i32 values left.
        let rest = bytes.get(at..).unwrap_or(&[]);
        let lanes = _mm256_set1_epi32((rest.len() / 4) as i32);
        let mask = _mm256_cmpgt_epi32(lanes, _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
        // SAFETY: `rest` is a live slice of `rest.len()` bytes (< 32, as the 32-byte `get`
        // failed); the mask enables lane `k` only if `4k + 4 <= rest.len()`, and `vpmaskmovd`
        // reads no byte of a disabled lane (and cannot fault on one), so every byte read is
        // inside `rest`; no alignment is required.
        unsafe { _mm256_maskload_epi32(rest.as_ptr().cast(), mask) }
    }

    /// One block's sum (`WIDE`: exact sign extension for 16-bit inputs; else `256 ·` the sum,
    /// for 8-bit inputs), over four independent accumulators (groups `g mod 4`).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn block_sum<const WIDE: bool>(wb: &[u8], even: &[i32], odd: &[i32]) -> __m256i {
        let high_bytes = _mm256_set1_epi16(0xFF00u16 as i16);
        let term = |w32: &[u8], xe: i32, xo: i32| {
            let Ok(w32) = <&[u8; 32]>::try_from(w32) else { return _mm256_setzero_si256() };
            let v = load(w32);
            let (we, wo) = if WIDE {
                (_mm256_srai_epi16::<8>(_mm256_slli_epi16::<8>(v)), _mm256_srai_epi16::<8>(v))
            } else {
                // 256 · w_even and 256 · w_odd, exact in i16.
                (_mm256_slli_epi16::<8>(v), _mm256_and_si256(v, high_bytes))
            };
            _mm256_add_epi32(_mm256_madd_epi16(we, _mm256_set1_epi32(xe)), _mm256_madd_epi16(wo, _mm256_set1_epi32(xo)))
        };
        let mut s = [_mm256_setzero_si256(); 4];
        let (mut wc, mut ec, mut oc) = (wb.chunks_exact(128), even.chunks_exact(4), odd.chunks_exact(4));
        for ((w4, e4), o4) in (&mut wc).zip(&mut ec).zip(&mut oc) {
            for (k, sk) in s.iter_mut().enumerate() {
                *sk = _mm256_add_epi32(*sk, term(&w4[32 * k..32 * k + 32], e4[k], o4[k]));
            }
        }
        for ((w32, &xe), &xo) in wc.remainder().chunks_exact(32).zip(ec.remainder()).zip(oc.remainder()) {
            s[0] = _mm256_add_epi32(s[0], term(w32, xe, xo));
        }
        let sum = _mm256_add_epi32(_mm256_add_epi32(s[0], s[1]), _mm256_add_epi32(s[2], s[3]));
        if WIDE {
            sum
        } else {
            _mm256_srai_epi32::<8>(sum)
        }
    }

    /// One block's sum for inputs in `0..=255`: per group, the four input bytes broadcast and
    /// one `vpdpbusd`, over four independent accumulators.
    #[target_feature(enable = "avx2,avxvnni")]
    #[inline]
    fn block_sum_vnni(wb: &[u8], quads: &[i32]) -> __m256i {
        let term = |s: __m256i, w32: &[u8], q: i32| match <&[u8; 32]>::try_from(w32) {
            Ok(w32) => _mm256_dpbusd_avx_epi32(s, _mm256_set1_epi32(q), load(w32)),
            Err(_) => s,
        };
        let mut s = [_mm256_setzero_si256(); 4];
        let (mut wc, mut qc) = (wb.chunks_exact(128), quads.chunks_exact(4));
        for (w4, q4) in (&mut wc).zip(&mut qc) {
            for (k, sk) in s.iter_mut().enumerate() {
                *sk = term(*sk, &w4[32 * k..32 * k + 32], q4[k]);
            }
        }
        for (k, (w32, &q)) in wc.remainder().chunks_exact(32).zip(qc.remainder()).enumerate() {
            s[k] = term(s[k], w32, q);
        }
        _mm256_add_epi32(_mm256_add_epi32(s[0], s[1]), _mm256_add_epi32(s[2], s[3]))
    }

    /// The output range in i32 lanes, and whether it is within `0..`.
    #[derive(Clone, Copy)]
    struct Range {
        lo32: __m256i,
        hi32: __m256i,
        /// `lo >= 0` (after a ReLU).
        non_negative: bool,
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn output_range(rq: &Requantization<'_>) -> Range {
        Range { lo32: _mm256_set1_epi32(rq.lo), hi32: _mm256_set1_epi32(rq.hi), non_negative: rq.lo >= 0 }
    }

    /// Block `b`'s outputs from its sum `s`: bias, requantisation, clamp, stored in `y`.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn finish_block(s: __m256i, b: usize, rq: &Requantization<'_>, range: Range, y: &mut [i32; MAX_WIDTH]) {
        let first = b * BLOCK_OUTPUTS;
        // bias + sum (|.| < 2^31).
        let acc = _mm256_add_epi32(s, load_padded(rq.bias, 4 * first));
        let m = load_padded(rq.multiplier, 4 * first);
        let sh8 = match rq.shift.get(first..first + 8).and_then(|b| <[u8; 8]>::try_from(b).ok()) {
            Some(b) => b,
            None => {
                let mut b = [0u8; 8];
                for (d, v) in b.iter_mut().zip(rq.shift.get(first..).unwrap_or(&[])) {
                    *d = *v;
                }
                b
            }
        };
        let sh32 = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(i64::from_le_bytes(sh8)));
        // On magnitudes (|acc| <= 2^31 and m >= 0 fit u32): t = (|acc| · m) >> (sh - 1) in u64
        // lanes (the product is below 2^62), even lanes and odd lanes (moved by shuffles, which
        // run on another port than the multiplies and shifts). `& 63` changes no count (the
        // shifts are 1..=62) but tells the compiler each is below 64, so that it emits the
        // plain `vpsrlvq` without the select it otherwise adds for larger counts.
        // After a ReLU (`lo >= 0`) `max(acc, 0)` serves: a negative sum rounds to <= 0, which the
        // clamp turns into `lo` as it does 0, so no sign need come back.
        let a = if range.non_negative { _mm256_max_epi32(acc, _mm256_setzero_si256()) } else { _mm256_abs_epi32(acc) };
        let h32 = _mm256_and_si256(_mm256_sub_epi32(sh32, _mm256_set1_epi32(1)), _mm256_set1_epi32(63));
        let h_even = _mm256_and_si256(h32, _mm256_set1_epi64x(0xFFFF_FFFF));
        let h_odd = _mm256_srli_epi64::<32>(h32);
        let odd = |v: __m256i| _mm256_shuffle_epi32::<0b11_11_01_01>(v);
        let t_even = _mm256_srlv_epi64(_mm256_mul_epu32(a, m), h_even);
        let t_odd = _mm256_srlv_epi64(_mm256_mul_epu32(odd(a), odd(m)), h_odd);
        // The low dword of each u64 lane, the outputs back in order.
        let interleave =
            |e: __m256i, o: __m256i| _mm256_blend_epi32::<0b1010_1010>(e, _mm256_shuffle_epi32::<0b10_10_00_00>(o));
        // Every shift >= 31 (each byte + 97 reaches 128; the shifts are <= 62, so no byte
        // carries): |v| <= (|acc| · m + 2^(sh-1)) / 2^sh < 2^31, as (2^31 - 1)^2 + 2^61 < 2^62.
        let all_at_least_31 =
            (u64::from_le_bytes(sh8) + 0x6161_6161_6161_6161) & 0x8080_8080_8080_8080 == 0x8080_8080_8080_8080;
        let v = if all_at_least_31 {
            // t < 2^32 - 3: r = (t + 1) >> 1 = (|acc| · m + 2^(sh-1)) >> sh in u32 lanes, and
            // acc's sign back on (`vpsignd`; 0 stays 0).
            let r = _mm256_srli_epi32::<1>(_mm256_add_epi32(interleave(t_even, t_odd), _mm256_set1_epi32(1)));
            if range.non_negative {
                r
            } else {
                _mm256_sign_epi32(r, acc)
            }
        } else {
            // Any shift: r = (t + 1) >> 1 in u64 lanes, saturated to 2^31 (a signed 64-bit
            // compare is exact below 2^63), then acc's sign: -2^31 is i32::MIN, as the
            // saturation of a negative sum must be. A positive sum's 2^31 (read as i32::MIN)
            // becomes i32::MAX by adding the all-ones mask of (acc > 0 and the value is i32::MIN).
            let (one, cap) = (_mm256_set1_epi64x(1), _mm256_set1_epi64x(1 << 31));
            let round = |t: __m256i| {
                let r = _mm256_srli_epi64::<1>(_mm256_add_epi64(t, one));
                _mm256_blendv_epi8(r, cap, _mm256_cmpgt_epi64(r, cap))
            };
            let v = _mm256_sign_epi32(interleave(round(t_even), round(t_odd)), acc);
            let positive_saturated = _mm256_and_si256(
                _mm256_cmpgt_epi32(acc, _mm256_setzero_si256()),
                _mm256_cmpeq_epi32(v, _mm256_set1_epi32(i32::MIN)),
            );
            _mm256_add_epi32(v, positive_saturated)
        };
        let yv = _mm256_min_epi32(_mm256_max_epi32(v, range.lo32), range.hi32);
        if let Some(out) = y.get_mut(first..first + 8).and_then(|o| <&mut [i32; 8]>::try_from(o).ok()) {
            store(yv, out);
        }
    }

    #[target_feature(enable = "avx2")]
    fn dense_blocked_avx2(layer: &LayerInput<'_>, rq: &Requantization<'_>, y: &mut [i32; MAX_WIDTH]) {
        let groups = layer.n_in.div_ceil(BLOCK_INPUTS);
        // The input pairs of each group: (x0, x2) for the even weight bytes, (x1, x3) for the odd.
        let mut even = [0i32; MAX_WIDTH / BLOCK_INPUTS];
        let mut odd = [0i32; MAX_WIDTH / BLOCK_INPUTS];
        for ((e, o), x) in even.iter_mut().zip(odd.iter_mut()).zip(layer.x.chunks_exact(BLOCK_INPUTS)).take(groups) {
            // The values are within i16 (`range`): their low 16 bits are the values.
            let pair = |lo: i32, hi: i32| i32::from(lo as u16) | (i32::from(hi as u16) << 16);
            *e = pair(x[0], x[2]);
            *o = pair(x[1], x[3]);
        }
        let (even, odd) = (&even[..groups], &odd[..groups]);
        let block_bytes = groups * BLOCK_INPUTS * BLOCK_OUTPUTS;
        let r = output_range(rq);
        let wide = layer.range == InputRange::Int16;
        for (b, wb) in layer.w.chunks_exact(block_bytes).enumerate().take(layer.n_out.div_ceil(BLOCK_OUTPUTS)) {
            let s = if wide { block_sum::<true>(wb, even, odd) } else { block_sum::<false>(wb, even, odd) };
            finish_block(s, b, rq, r, y);
        }
    }

    /// The inputs `x` (each in `0..=255`, so its low byte is its value) as bytes, four per
    /// i32 (group `g` is `quads[g]`): 32 at a time by saturating packs (exact in range) and a
    /// dword permutation back into order, the rest one by one.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn input_bytes(x: &[i32], groups: usize) -> [i32; MAX_WIDTH / BLOCK_INPUTS] {
        let mut quads = [0i32; MAX_WIDTH / BLOCK_INPUTS];
        let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
        let n = (groups * BLOCK_INPUTS).min(x.len());
        let mut done = 0;
        for (x32, q8) in x[..n].chunks_exact(32).zip(quads.chunks_exact_mut(8)) {
            let part = |k: usize| match <&[i32; 8]>::try_from(&x32[8 * k..8 * k + 8]) {
                Ok(v) => load_i32(v),
                Err(_) => _mm256_setzero_si256(),
            };
            let lo = _mm256_packus_epi32(part(0), part(1));
            let hi = _mm256_packus_epi32(part(2), part(3));
            let bytes = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(lo, hi), order);
            if let Ok(q8) = <&mut [i32; 8]>::try_from(q8) {
                store(bytes, q8);
            }
            done += 32;
        }
        for (q, x) in quads.iter_mut().zip(x[..n].chunks_exact(BLOCK_INPUTS)).skip(done / BLOCK_INPUTS) {
            *q = i32::from_le_bytes([x[0] as u8, x[1] as u8, x[2] as u8, x[3] as u8]);
        }
        quads
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn load_i32(v: &[i32; 8]) -> __m256i {
        // SAFETY: `v` refers to 8 initialised i32 = 32 bytes, exactly the 32 that
        // `_mm256_loadu_si256` reads; the unaligned load has no alignment requirement.
        unsafe { _mm256_loadu_si256(v.as_ptr().cast()) }
    }

    /// A layer whose inputs are `0..=255`: per group, the four input bytes broadcast and one
    /// `vpdpbusd` (u8 · i8, the four products summed into each i32 lane; the sums stay below
    /// `2^31`, so the wrapping add never wraps).
    #[target_feature(enable = "avx2,avxvnni")]
    fn dense_unsigned8_vnni(layer: &LayerInput<'_>, rq: &Requantization<'_>, y: &mut [i32; MAX_WIDTH]) {
        let groups = layer.n_in.div_ceil(BLOCK_INPUTS);
        let quads = input_bytes(layer.x, groups);
        let quads = &quads[..groups];
        let block_bytes = groups * BLOCK_INPUTS * BLOCK_OUTPUTS;
        let r = output_range(rq);
        for (b, wb) in layer.w.chunks_exact(block_bytes).enumerate().take(layer.n_out.div_ceil(BLOCK_OUTPUTS)) {
            finish_block(block_sum_vnni(wb, quads), b, rq, r, y);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    fn lcg(state: &mut u64) -> u64 {
        *state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        *state >> 33
    }

    fn blocked_from(rows: &[i8], n_in: usize, n_out: usize) -> Vec<u8> {
        let mut w = std::vec![0u8; blocked_len(n_in, n_out)];
        for o in 0..n_out {
            for i in 0..n_in {
                w[blocked_index(n_in, o, i)] = rows[o * n_in + i] as u8;
            }
        }
        w
    }

    #[test]
    fn blocked_index_is_a_bijection_onto_the_unpadded_slots() {
        for (n_in, n_out) in [(1, 1), (4, 8), (6, 64), (64, 7), (13, 17), (128, 128)] {
            let mut seen = std::vec![false; blocked_len(n_in, n_out)];
            for o in 0..n_out {
                for i in 0..n_in {
                    let k = blocked_index(n_in, o, i);
                    assert!(!seen[k], "{n_in}x{n_out}: ({o},{i}) collides");
                    seen[k] = true;
                }
            }
            assert_eq!(seen.iter().filter(|&&s| s).count(), n_in * n_out);
        }
    }

    #[test]
    fn every_kernel_and_layout_gives_the_same_outputs() {
        let mut st = 7u64;
        use InputRange::{Int16, Signed8, Unsigned8};
        for (n_in, n_out, range) in [
            (6usize, 64usize, Int16),
            (64, 64, Unsigned8),
            (64, 64, Signed8),
            (64, 7, Unsigned8),
            (13, 17, Signed8),
            (13, 17, Unsigned8),
            (16, 128, Int16),
            (128, 16, Unsigned8),
            (128, 40, Signed8),
        ] {
            for extreme in [false, true] {
                let rows: Vec<i8> =
                    (0..n_in * n_out)
                        .map(|_| {
                            if extreme {
                                [-127i8, 127][(lcg(&mut st) & 1) as usize]
                            } else {
                                (lcg(&mut st) % 255) as i8
                            }
                        })
                        .map(|v| v.max(-127))
                        .collect();
                let (min, max): (i64, i64) = match range {
                    Int16 => (-32767, 32767),
                    Signed8 => (-127, 127),
                    Unsigned8 => (0, 255),
                };
                let mut x: Vec<i32> = (0..n_in)
                    .map(|_| {
                        let v = if extreme {
                            [min, max][(lcg(&mut st) & 1) as usize]
                        } else {
                            min + lcg(&mut st) as i64 % (max - min + 1)
                        };
                        v as i32
                    })
                    .collect();
                x.resize(n_in.div_ceil(BLOCK_INPUTS) * BLOCK_INPUTS, 0);
                let bias: Vec<i32> = (0..n_out).map(|_| (lcg(&mut st) as i32 % (1 << 30)) - (1 << 29)).collect();
                let mult: Vec<i32> = (0..n_out).map(|_| (1 << 30) + (lcg(&mut st) as i32 % (1 << 30))).collect();
                for shifts in 0..3 {
                    // Mixed shifts 20..=49; the extremes 1 and 62; only 31..=62 (the SIMD fast path).
                    let shift: Vec<u8> = (0..n_out)
                        .map(|_| match (shifts, extreme) {
                            (0, _) => 20 + (lcg(&mut st) % 30) as u8,
                            (1, _) => [1u8, 62][(lcg(&mut st) & 1) as usize],
                            (_, true) => [31u8, 62][(lcg(&mut st) & 1) as usize],
                            (_, false) => 31 + (lcg(&mut st) % 32) as u8,
                        })
                        .collect();
                    let bytes = |v: &[i32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
                    let (bias_b, mult_b) = (bytes(&bias), bytes(&mult));
                    for (lo, hi) in [(0, 255), (5, 200), (-127, 127), (i32::MIN, i32::MAX)] {
                        let expect: Vec<i32> = (0..n_out)
                            .map(|o| {
                                let acc =
                                    bias[o] + (0..n_in).map(|i| i32::from(rows[o * n_in + i]) * x[i]).sum::<i32>();
                                requantize(acc, mult[o], shift[o]).clamp(lo, hi)
                            })
                            .collect();
                        let rq = Requantization { bias: &bias_b, multiplier: &mult_b, shift: &shift, lo, hi };
                        let row_bytes: Vec<u8> = rows.iter().map(|&v| v as u8).collect();
                        let blocked = blocked_from(&rows, n_in, n_out);
                        for (w, layout) in [(&row_bytes, WeightLayout::RowMajor), (&blocked, WeightLayout::Blocked)] {
                            for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::AvxVnni] {
                                let mut y = [0i32; MAX_WIDTH];
                                let layer = LayerInput { w, layout, n_in, n_out, x: &x, range };
                                dense(kernel, &layer, &rq, &mut y).unwrap();
                                assert_eq!(
                                &y[..n_out],
                                &expect[..],
                                "{n_in}->{n_out} {layout:?} {kernel:?} extreme {extreme} shifts {shifts} {lo}..{hi}"
                            );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn every_kernel_requantizes_edge_sums_and_every_shift_alike() {
        // One input of weight 1 (x = 1, valid in every input range), so each output's sum is
        // its bias plus 1: sums at zero, ±1, around the rounding half and up to the reader's 2^30 limit,
        // multipliers 0, 1, 2^30 and 2^31 - 1, every shift 1..=62 (positive and negative
        // saturation, exact halves), for the fast path (all shifts of a block >= 31) and the
        // other one, in each output range.
        let sums = [0i32, 1, -1, 2, -2, 3, -3, 1 << 20, -(1 << 20), (1 << 30) - 1, -(1 << 30) + 1, 1 << 30, -(1 << 30)];
        let mults = [0i32, 1, 1 << 30, i32::MAX];
        let (n_in, n_out) = (1usize, 64usize);
        let rows = std::vec![1i8; n_out];
        let w = blocked_from(&rows, n_in, n_out);
        let x = [1i32, 0, 0, 0];
        let bytes = |v: &[i32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let mut case = 0usize;
        for low_shifts in [false, true] {
            for _ in 0..40 {
                let bias: Vec<i32> = (0..n_out).map(|o| sums[(case + 7 * o) % sums.len()]).collect();
                let mult: Vec<i32> = (0..n_out).map(|o| mults[(case + 3 * o) % mults.len()]).collect();
                let shift: Vec<u8> = (0..n_out)
                    .map(|o| {
                        let k = ((case + 5 * o) % 62) as u8 + 1;
                        if low_shifts {
                            k
                        } else {
                            31 + k % 32
                        }
                    })
                    .collect();
                case += 1;
                let (bias_b, mult_b) = (bytes(&bias), bytes(&mult));
                for (lo, hi) in [(0, 255), (5, 200), (-127, 127), (i32::MIN, i32::MAX)] {
                    let rq = Requantization { bias: &bias_b, multiplier: &mult_b, shift: &shift, lo, hi };
                    let expect: Vec<i32> =
                        (0..n_out).map(|o| requantize(bias[o] + 1, mult[o], shift[o]).clamp(lo, hi)).collect();
                    for range in [InputRange::Int16, InputRange::Signed8, InputRange::Unsigned8] {
                        for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::AvxVnni] {
                            let layer = LayerInput { w: &w, layout: WeightLayout::Blocked, n_in, n_out, x: &x, range };
                            let mut y = [0i32; MAX_WIDTH];
                            dense(kernel, &layer, &rq, &mut y).unwrap();
                            assert_eq!(
                                &y[..n_out],
                                &expect[..],
                                "{kernel:?} {range:?} {lo}..{hi} low shifts {low_shifts}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn requantize_rounds_half_away_from_zero() {
        assert_eq!(requantize(3, 1, 1), 2); // 1.5 -> 2
        assert_eq!(requantize(-3, 1, 1), -2);
        assert_eq!(requantize(5, 1, 2), 1); // 1.25 -> 1
        assert_eq!(requantize(i32::MAX, i32::MAX, 1), i32::MAX); // saturates
    }

    #[test]
    fn short_slices_are_refused() {
        let x = [0i32; 4];
        let w = [0u8; 31];
        let layer =
            LayerInput { w: &w, layout: WeightLayout::Blocked, n_in: 4, n_out: 8, x: &x, range: InputRange::Unsigned8 };
        let (b, s) = ([0u8; 32], [1u8; 8]);
        let rq = Requantization { bias: &b, multiplier: &b, shift: &s, lo: 0, hi: 255 };
        assert_eq!(dense(Kernel::Avx2, &layer, &rq, &mut [0; MAX_WIDTH]), None);
    }
}
