//! Integer-only policies: weights format v2 (`docs/weights-format.md`), read in place from the
//! file's bytes, and the integer decision (int16 observation, int8 weights, 8-bit activations, int32 accumulators,
//! per-channel fixed-point requantisation, integer ReLU, argmax on int32 logits).
//!
//! [`IntPolicy`] borrows the file: nothing is copied but the small header tables, so its RAM
//! beyond the file is `size_of::<IntPolicy>()` (about 1 KB) and a controller adds
//! [`IntScratch`] (two int32 buffers of [`MAX_WIDTH`]: each layer's output, which is the next
//! layer's input, and at the end the logits). The layer arithmetic is in
//! [`crate::int_kernels`]. On a microcontroller the file sits in flash. The only float on the decision path is the
//! quantisation of a float observation to int16 ([`quantize_input`]);
//! [`IntPolicy::decide_quantized`] takes the int16 observation and uses none.
//!
//! Requantisation (the TFLite scheme, with a symmetric round): `y = round(acc · m / 2^shift)`,
//! the product in i64, the rounding half away from zero on the magnitude,
//! `(|acc · m| + 2^(shift-1)) >> shift` with the sign put back, so C and Rust give the same
//! integers without relying on signed shifts. Hidden layers then clamp to 8 bits: `0..=255`
//! after a ReLU (the activation is non-negative, so it uses the whole unsigned byte),
//! `-127..=127` without; the last layer's outputs are the int32 logits (saturated to the i32
//! range).

use crate::controller::{Decision, FallbackReason};
use crate::int_kernels::{
    dense, InputRange, Kernel, LayerInput, Requantization, WeightLayout, BLOCK_INPUTS, BLOCK_OUTPUTS,
};
pub use crate::int_kernels::{requantize, SHIFT_RANGE};
use crate::weights::{
    array, positive, read_control_period, read_f64s, read_header, read_layer_head, read_trailer, Activation, Field,
    HeaderCounts, Loc, Reader, WeightsError, WeightsErrorKind, CONTROL_PERIOD_OFFSET, MAX_INPUTS, MAX_LAYERS,
    MAX_LEVELS, MAX_WIDTH,
};

/// The version of the integer-only format.
pub const INT_FORMAT_VERSION: u16 = 2;
/// `weight_type` of a v2 layer with int8 weights in row-major `(out, in)` order, int32 bias
/// and per-channel multiplier and shift (the first v2 files; still read).
pub const INT8_REQUANT: u8 = 3;
/// `weight_type` of a v2 layer as [`INT8_REQUANT`] but with the weights in the blocked order
/// of [`crate::int_kernels`] (what the encoder writes).
pub const INT8_REQUANT_BLOCKED: u8 = 4;
/// Largest magnitude of a stored bias: with at most 128 inputs of `|q_w · q_x| ≤ 127 · 255` (the first layer:
/// at most 16 inputs of `127 · 32767`), an accumulator stays below `2^30 + 2^26 < 2^31` (hidden ReLU activations are
/// unsigned 8-bit), so int32 never overflows.
pub const MAX_BIAS_MAGNITUDE: i32 = 1 << 30;
/// The int16 observation value that marks an invalid sensor reading in
/// [`IntPolicy::decide_quantized`] (the quantiser itself saturates to `-32767..=32767`).
pub const INVALID_INPUT_Q: i16 = i16::MIN;
/// Largest magnitude of a quantised input (16 bits: the observation keeps its resolution; the
/// first layer's accumulator stays below `2^30 + 16 · 127 · 32767 < 2^31`).
pub const MAX_INPUT_Q: i16 = 32_767;
/// Bytes of a v2 layer's fixed part (`n_in`, `n_out`, `activation`, `weight_type`, `output_scale`).
pub const INT_LAYER_HEADER_BYTES: usize = 10;

/// Where one layer's arrays are in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IntLayer {
    /// Inputs.
    pub n_in: usize,
    /// Outputs.
    pub n_out: usize,
    /// ReLU after the requantisation.
    pub relu: bool,
    /// The order of the weights.
    pub layout: WeightLayout,
    /// Offset of `output_scale`.
    scale_at: usize,
    /// Offset of the int8 weights (in `layout` order).
    weights_at: usize,
    /// Offset of the int32 biases.
    bias_at: usize,
    /// Offset of the int32 multipliers.
    mult_at: usize,
    /// Offset of the u8 shifts.
    shift_at: usize,
}

const EMPTY: IntLayer = IntLayer {
    n_in: 0,
    n_out: 0,
    relu: false,
    layout: WeightLayout::Blocked,
    scale_at: 0,
    weights_at: 0,
    bias_at: 0,
    mult_at: 0,
    shift_at: 0,
};

/// A v2 (integer-only) policy read in place from its file.
#[derive(Debug, Clone)]
pub struct IntPolicy<'a> {
    bytes: &'a [u8],
    n_inputs: usize,
    n_layers: usize,
    n_levels: usize,
    fallback_level: usize,
    control_period_s: f64,
    obs_scale: [f64; MAX_INPUTS],
    obs_limit: [f64; MAX_INPUTS],
    obs_quant_mult: [f32; MAX_INPUTS],
    input_scale: [f32; MAX_INPUTS],
    levels_a: [f64; MAX_LEVELS],
    layers: [IntLayer; MAX_LAYERS],
    kernel: Kernel,
}

/// Working memory of one integer forward pass: two buffers of the widest layer the format
/// allows, each a layer's int32 outputs (the 8-bit activations, or at the end the logits) and
/// so the next layer's input: 1 KB.
#[derive(Debug, Clone)]
pub struct IntScratch {
    a: [i32; MAX_WIDTH],
    b: [i32; MAX_WIDTH],
}

impl Default for IntScratch {
    fn default() -> Self {
        Self::new()
    }
}

impl IntScratch {
    /// Zeroed buffers.
    pub const fn new() -> Self {
        Self { a: [0; MAX_WIDTH], b: [0; MAX_WIDTH] }
    }
}

fn le_i32(bytes: &[u8], at: usize) -> i32 {
    i32::from_le_bytes(array(bytes.get(at..at.saturating_add(4)).unwrap_or(&[])))
}

/// The int16 value of the raw observation component `raw`: `Err` when it is NaN, infinite or
/// beyond `limit` (compared in f64); else `v = (raw as f32) · mult` in f32, saturated to
/// `±32767` and rounded half away from zero (`t = trunc(v)`, `f = v − t` exact, `t ± 1` when
/// `|f| ≥ 0.5`).
#[inline]
pub fn quantize_input(raw: f64, limit: f64, mult: f32, input: usize) -> Result<i16, FallbackReason> {
    // One comparison passes every valid value (NaN compares false); the reason only on failure.
    let valid = raw.abs() <= limit;
    if !valid {
        return Err(if raw.is_finite() {
            FallbackReason::OutOfRange { input }
        } else {
            FallbackReason::NonFinite { input }
        });
    }
    let v = (raw as f32) * mult;
    let lim = f32::from(MAX_INPUT_Q);
    let q = if v >= lim {
        i32::from(MAX_INPUT_Q)
    } else if v <= -lim {
        -i32::from(MAX_INPUT_Q)
    } else {
        let t = v as i32;
        let f = v - t as f32;
        t + i32::from(f >= 0.5) - i32::from(f <= -0.5)
    };
    Ok(q as i16)
}

/// The first index of the largest logit (ties to the lower level); 0 for an empty slice.
pub fn argmax_i32(logits: &[i32]) -> usize {
    let mut best = 0usize;
    let mut best_value = i32::MIN;
    for (level, &v) in logits.iter().enumerate() {
        if level == 0 || v > best_value {
            best = level;
            best_value = v;
        }
    }
    best
}

impl<'a> IntPolicy<'a> {
    /// Parses and validates the v2 file `bytes` (every refusal names the field, layer and byte
    /// offset); the policy borrows them.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, WeightsError> {
        let (mut r, counts) = read_header(bytes, INT_FORMAT_VERSION)?;
        let HeaderCounts { n_inputs, n_layers, n_levels, fallback_level: fallback } = counts;
        let tables_at = r.pos;
        r.skip_array(n_inputs, 8, Loc::header(Field::ObsScale))?;
        r.skip_array(n_inputs, 8, Loc::header(Field::ObsLimit))?;
        r.skip_array(n_levels, 8, Loc::header(Field::LevelsA))?;
        r.skip_array(n_inputs, 4, Loc::header(Field::ObsQuantMult))?;
        r.skip_array(n_inputs, 4, Loc::header(Field::InputScale))?;

        let mut layers = [EMPTY; MAX_LAYERS];
        let mut expected_in = n_inputs;
        for (l, slot) in layers.iter_mut().enumerate().take(n_layers) {
            let (n_in, n_out, activation, code, off) = read_layer_head(&mut r, l, expected_in, &counts)?;
            let layout = match code {
                INT8_REQUANT => WeightLayout::RowMajor,
                INT8_REQUANT_BLOCKED => WeightLayout::Blocked,
                _ => {
                    return Err(Loc::layer(Field::WeightType, l).err(
                        off,
                        None,
                        WeightsErrorKind::UnknownCode { value: code },
                    ))
                }
            };
            let scale_at = r.pos;
            r.skip_array(1, 4, Loc::layer(Field::OutputScale, l))?;
            let weights_at = r.pos;
            r.skip_array(layout.len(n_in, n_out), 1, Loc::layer(Field::Weights, l))?;
            let bias_at = r.pos;
            r.skip_array(n_out, 4, Loc::layer(Field::Bias, l))?;
            let mult_at = r.pos;
            r.skip_array(n_out, 4, Loc::layer(Field::Multiplier, l))?;
            let shift_at = r.pos;
            r.skip_array(n_out, 1, Loc::layer(Field::Shift, l))?;
            *slot = IntLayer {
                n_in,
                n_out,
                relu: activation == Activation::Relu,
                layout,
                scale_at,
                weights_at,
                bias_at,
                mult_at,
                shift_at,
            };
            expected_in = n_out;
        }
        read_trailer(bytes, &mut r)?;

        // Pass 2: the values, behind the checksum.
        let mut p = IntPolicy {
            bytes,
            n_inputs,
            n_layers,
            n_levels,
            fallback_level: fallback,
            control_period_s: 0.0,
            obs_scale: [1.0; MAX_INPUTS],
            obs_limit: [0.0; MAX_INPUTS],
            obs_quant_mult: [1.0; MAX_INPUTS],
            input_scale: [1.0; MAX_INPUTS],
            levels_a: [0.0; MAX_LEVELS],
            layers,
            kernel: Kernel::detect(),
        };
        p.control_period_s = read_control_period(&mut Reader::at(bytes, CONTROL_PERIOD_OFFSET))?;
        let mut r = Reader::at(bytes, tables_at);
        read_f64s(&mut r, &mut p.obs_scale[..n_inputs], Loc::header(Field::ObsScale), positive)?;
        read_f64s(&mut r, &mut p.obs_limit[..n_inputs], Loc::header(Field::ObsLimit), positive)?;
        read_f64s(&mut r, &mut p.levels_a[..n_levels], Loc::header(Field::LevelsA), |v, prev| {
            if v < 0.0 {
                Some(WeightsErrorKind::Negative { value: v })
            } else {
                match prev {
                    Some(q) if v <= q => Some(WeightsErrorKind::NotIncreasing { value: v, previous: q }),
                    _ => None,
                }
            }
        })?;
        read_positive_f32s(&mut r, &mut p.obs_quant_mult[..n_inputs], Loc::header(Field::ObsQuantMult))?;
        read_positive_f32s(&mut r, &mut p.input_scale[..n_inputs], Loc::header(Field::InputScale))?;
        for (l, layer) in layers.iter().enumerate().take(n_layers) {
            let mut r = Reader::at(bytes, layer.scale_at);
            let mut s = [0f32; 1];
            read_positive_f32s(&mut r, &mut s, Loc::layer(Field::OutputScale, l))?;
            let w = bytes.get(layer.weights_at..layer.bias_at).unwrap_or(&[]);
            if let Some(k) = w.iter().position(|&b| b as i8 == i8::MIN) {
                return Err(Loc::layer(Field::Weights, l).err(
                    layer.weights_at + k,
                    Some(k),
                    WeightsErrorKind::QuantOutOfRange { value: -128, limit: 127 },
                ));
            }
            if layer.layout == WeightLayout::Blocked {
                // The padding is zero, so that a network has one blocked file.
                let used = |k: usize| {
                    let (groups, b) = (layer.n_in.div_ceil(BLOCK_INPUTS), BLOCK_OUTPUTS * BLOCK_INPUTS);
                    let (block, within) = (k / b, k % b);
                    let (o, i) = (
                        block / groups * BLOCK_OUTPUTS + within / BLOCK_INPUTS,
                        block % groups * BLOCK_INPUTS + within % BLOCK_INPUTS,
                    );
                    o < layer.n_out && i < layer.n_in
                };
                if let Some(k) = w.iter().enumerate().position(|(k, &b)| b != 0 && !used(k)) {
                    return Err(Loc::layer(Field::Weights, l).err(
                        layer.weights_at + k,
                        Some(k),
                        WeightsErrorKind::NonZeroPadding { value: i64::from(w[k] as i8) },
                    ));
                }
            }
            for o in 0..layer.n_out {
                let check = |field: Field, at: usize, value: i64, min: i64, max: i64| {
                    if value < min || value > max {
                        Err(Loc::layer(field, l).err(at, Some(o), WeightsErrorKind::IntOutOfRange { value, min, max }))
                    } else {
                        Ok(())
                    }
                };
                let at = layer.bias_at + 4 * o;
                let m = i64::from(MAX_BIAS_MAGNITUDE);
                check(Field::Bias, at, i64::from(le_i32(bytes, at)), -m, m)?;
                let at = layer.mult_at + 4 * o;
                check(Field::Multiplier, at, i64::from(le_i32(bytes, at)), 0, i64::from(i32::MAX))?;
                let at = layer.shift_at + o;
                let sh = bytes.get(at).copied().unwrap_or(0);
                check(Field::Shift, at, i64::from(sh), i64::from(SHIFT_RANGE.0), i64::from(SHIFT_RANGE.1))?;
            }
        }
        Ok(p)
    }

    /// Observation components.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }
    /// Current levels.
    pub fn n_levels(&self) -> usize {
        self.n_levels
    }
    /// Dense layers.
    pub fn n_layers(&self) -> usize {
        self.n_layers
    }
    /// The level commanded when the input is invalid.
    pub fn fallback_level(&self) -> usize {
        self.fallback_level
    }
    /// The control period, s.
    pub fn control_period_s(&self) -> f64 {
        self.control_period_s
    }
    /// Divisors of the raw observation (as in v1; the quantiser folds them into `obs_quant_mult`).
    pub fn obs_scale(&self) -> &[f64] {
        &self.obs_scale[..self.n_inputs]
    }
    /// Valid sensor range, raw units.
    pub fn obs_limit(&self) -> &[f64] {
        &self.obs_limit[..self.n_inputs]
    }
    /// Raw value → int16 multipliers (`q = round(raw · obs_quant_mult)`).
    pub fn obs_quant_mult(&self) -> &[f32] {
        &self.obs_quant_mult[..self.n_inputs]
    }
    /// Scaled value (`raw / obs_scale`) of one int16 input step.
    pub fn input_scale(&self) -> &[f32] {
        &self.input_scale[..self.n_inputs]
    }
    /// Current of each level, A.
    pub fn levels_a(&self) -> &[f64] {
        &self.levels_a[..self.n_levels]
    }
    /// The layers.
    pub fn layers(&self) -> &[IntLayer] {
        &self.layers[..self.n_layers]
    }
    /// The multiply-accumulate implementation in use ([`Kernel::detect`] when parsed).
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }
    /// Uses `kernel` (the SIMD one only where the CPU has it): the same integers, another speed.
    pub fn set_kernel(&mut self, kernel: Kernel) {
        self.kernel = kernel;
    }
    /// The int8 weight of output `o` and input `i` of layer `l`, whatever the layout.
    pub fn weight(&self, l: usize, o: usize, i: usize) -> Option<i8> {
        let layer = self.layers().get(l)?;
        if o >= layer.n_out || i >= layer.n_in {
            return None;
        }
        self.bytes.get(layer.weights_at + layer.layout.index(layer.n_in, o, i)).map(|&b| b as i8)
    }
    /// The file's bytes.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }
    /// The file's CRC-32.
    pub fn crc32(&self) -> u32 {
        let n = self.bytes.len().saturating_sub(4);
        u32::from_le_bytes(array(self.bytes.get(n..).unwrap_or(&[])))
    }
    /// The int8 weights of layer `l` (row-major `(out, in)`), its int32 biases, multipliers and
    /// shifts, and its output scale (for the C generator and tests).
    pub fn layer_arrays(&self, l: usize) -> Option<LayerArrays<'a>> {
        let layer = self.layers().get(l)?;
        let b = self.bytes;
        let n = layer.n_out;
        Some(LayerArrays {
            weights: b.get(layer.weights_at..layer.bias_at)?,
            bias: b.get(layer.bias_at..layer.mult_at)?,
            multiplier: b.get(layer.mult_at..layer.shift_at)?,
            shift: b.get(layer.shift_at..layer.shift_at + n)?,
            output_scale: f32::from_le_bytes(array(b.get(layer.scale_at..layer.scale_at + 4)?)),
        })
    }

    /// The int32 logits for the int16 observation `x_q` (`n_inputs()` values).
    pub fn forward<'s>(&self, x_q: &[i16], scratch: &'s mut IntScratch) -> Option<&'s [i32]> {
        if x_q.len() != self.n_inputs {
            return None;
        }
        for (d, &q) in scratch.a.get_mut(..self.n_inputs)?.iter_mut().zip(x_q) {
            *d = i32::from(q);
        }
        self.run_layers(scratch)
    }

    /// The level for the raw observation: each component checked and quantised straight into
    /// the first layer's input (the same integers as [`IntPolicy::quantize`]).
    pub fn decide_raw(&self, raw: &[f64], scratch: &mut IntScratch) -> Result<usize, FallbackReason> {
        if raw.len() != self.n_inputs {
            return Err(FallbackReason::InputCount { given: raw.len() });
        }
        let limits = self.obs_limit.iter().zip(&self.obs_quant_mult);
        for (input, ((d, &v), (&lim, &m))) in scratch.a.iter_mut().zip(raw).zip(limits).enumerate() {
            *d = i32::from(quantize_input(v, lim, m, input)?);
        }
        let logits = self.run_layers(scratch).ok_or(FallbackReason::InputCount { given: raw.len() })?;
        Ok(argmax_i32(logits))
    }

    /// The layers on the input in `scratch.a[..n_inputs]`: the logits.
    fn run_layers<'s>(&self, scratch: &'s mut IntScratch) -> Option<&'s [i32]> {
        let IntScratch { a, b } = scratch;
        let (mut src, mut dst) = (a, b);
        // The inputs, zero padded to a whole group.
        let padded = self.n_inputs.div_ceil(BLOCK_INPUTS) * BLOCK_INPUTS;
        // (Only when there is padding: an empty `fill` still costs a `memset` call.)
        if padded > self.n_inputs {
            src.get_mut(self.n_inputs..padded)?.fill(0);
        }
        let bytes = self.bytes;
        let mut range = InputRange::Int16;
        for (l, layer) in self.layers().iter().enumerate() {
            let last = l + 1 == self.n_layers;
            let (n_in, n_out) = (layer.n_in, layer.n_out);
            let w = bytes.get(layer.weights_at..layer.bias_at)?;
            let bias = bytes.get(layer.bias_at..layer.bias_at + 4 * n_out)?;
            let mult = bytes.get(layer.mult_at..layer.mult_at + 4 * n_out)?;
            let shift = bytes.get(layer.shift_at..layer.shift_at + n_out)?;
            let x = src.get(..n_in.div_ceil(BLOCK_INPUTS) * BLOCK_INPUTS)?;
            let input = LayerInput { w, layout: layer.layout, n_in, n_out, x, range };
            let (lo, hi) = match (last, layer.relu) {
                (true, _) => (i32::MIN, i32::MAX),
                (false, true) => (0, 255),
                (false, false) => (-127, 127),
            };
            // Hidden outputs are the next layer's 8-bit inputs (in range by the clamp).
            dense(self.kernel, &input, &Requantization { bias, multiplier: mult, shift, lo, hi }, dst)?;
            let padded_out = n_out.div_ceil(BLOCK_INPUTS) * BLOCK_INPUTS;
            if !last && padded_out > n_out {
                // Zero padding to a whole group (the SIMD kernels already wrote 0 there).
                dst.get_mut(n_out..padded_out)?.fill(0);
            }
            range = if layer.relu { InputRange::Unsigned8 } else { InputRange::Signed8 };
            core::mem::swap(&mut src, &mut dst);
        }
        let logits: &'s [i32; MAX_WIDTH] = src;
        logits.get(..self.n_levels)
    }

    /// The level for the int16 observation `x_q`: [`INVALID_INPUT_Q`] in any component gives
    /// the fallback with [`FallbackReason::InvalidQuantized`].
    pub fn decide_quantized(&self, x_q: &[i16], scratch: &mut IntScratch) -> Result<usize, FallbackReason> {
        if x_q.len() != self.n_inputs {
            return Err(FallbackReason::InputCount { given: x_q.len() });
        }
        if let Some(input) = x_q.iter().position(|&q| q == INVALID_INPUT_Q) {
            return Err(FallbackReason::InvalidQuantized { input });
        }
        let logits = self.forward(x_q, scratch).ok_or(FallbackReason::InputCount { given: x_q.len() })?;
        Ok(argmax_i32(logits))
    }

    /// The int16 observation of the raw one (`raw.len()` must be `n_inputs()`).
    pub fn quantize(&self, raw: &[f64], x_q: &mut [i16]) -> Result<(), FallbackReason> {
        if raw.len() != self.n_inputs || x_q.len() < raw.len() {
            return Err(FallbackReason::InputCount { given: raw.len() });
        }
        for (input, ((q, &v), (&lim, &m))) in
            x_q.iter_mut().zip(raw).zip(self.obs_limit.iter().zip(&self.obs_quant_mult)).enumerate()
        {
            *q = quantize_input(v, lim, m, input)?;
        }
        Ok(())
    }
}

fn read_positive_f32s(r: &mut Reader<'_>, dst: &mut [f32], loc: Loc) -> Result<(), WeightsError> {
    for (i, slot) in dst.iter_mut().enumerate() {
        let off = r.pos;
        let v = f32::from_le_bytes(array(r.take(4, loc, Some(i))?));
        if !v.is_finite() {
            return Err(loc.err(off, Some(i), WeightsErrorKind::NonFinite { value: f64::from(v) }));
        }
        if v <= 0.0 {
            return Err(loc.err(off, Some(i), WeightsErrorKind::NotPositive { value: f64::from(v) }));
        }
        *slot = v;
    }
    Ok(())
}

/// The raw arrays of one v2 layer, little-endian as in the file.
#[derive(Debug, Clone, Copy)]
pub struct LayerArrays<'a> {
    /// int8 weights, in the layer's [`WeightLayout`] order ([`IntPolicy::weight`] reads one).
    pub weights: &'a [u8],
    /// int32 biases (4 bytes each).
    pub bias: &'a [u8],
    /// int32 multipliers.
    pub multiplier: &'a [u8],
    /// u8 shifts.
    pub shift: &'a [u8],
    /// Real value of one output step.
    pub output_scale: f32,
}

/// A v2 policy with its scratch and counters: one [`IntController::decide`] per control period,
/// no allocation, no float past the input quantiser.
#[derive(Debug, Clone)]
pub struct IntController<'p, 'a> {
    policy: &'p IntPolicy<'a>,
    scratch: IntScratch,
    decisions: u64,
    fallbacks: u64,
}

impl<'p, 'a> IntController<'p, 'a> {
    /// A controller of `policy`.
    pub fn new(policy: &'p IntPolicy<'a>) -> Self {
        Self { policy, scratch: IntScratch::new(), decisions: 0, fallbacks: 0 }
    }

    /// The policy.
    pub fn policy(&self) -> &'p IntPolicy<'a> {
        self.policy
    }

    fn finish(&mut self, result: Result<usize, FallbackReason>) -> Decision {
        self.decisions = self.decisions.saturating_add(1);
        let (level, fallback) = match result {
            Ok(level) => (level, None),
            Err(reason) => {
                self.fallbacks = self.fallbacks.saturating_add(1);
                (self.policy.fallback_level, Some(reason))
            }
        };
        let current_a = self.policy.levels_a().get(level).copied().unwrap_or(0.0);
        Decision { level, current_a, fallback }
    }

    /// The decision for the raw observation.
    pub fn decide(&mut self, raw: &[f64]) -> Decision {
        let result = self.policy.decide_raw(raw, &mut self.scratch);
        self.finish(result)
    }

    /// The decision for an int16 observation (no float at all).
    pub fn decide_quantized(&mut self, x_q: &[i16]) -> Decision {
        let result = self.policy.decide_quantized(x_q, &mut self.scratch);
        self.finish(result)
    }

    /// Decisions so far.
    pub fn decisions(&self) -> u64 {
        self.decisions
    }

    /// Fallbacks so far.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }
}
