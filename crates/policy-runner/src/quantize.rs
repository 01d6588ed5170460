//! The integer quantiser and the v2 encoder (feature `std`): a v1 [`Policy`] plus calibration
//! observations → an integer-only file (`docs/weights-format.md`, version 2).
//!
//! * Inputs: per component the int16 step is `s_in = min(INPUT_HEADROOM · max |raw /
//!   obs_scale|, obs_limit / obs_scale) / 32767` over the calibration states: four times the
//!   range seen (a rougher road than the calibration's rarely saturates), never beyond the
//!   valid sensor range. The int16 input is `round(raw · obs_quant_mult)` with
//!   `obs_quant_mult = 1 / (obs_scale · s_in)` in f32. The per-input step is folded into the
//!   first layer's weights, whose input scale is then 1.
//! * Each layer: per output row `s_w = max |w| / 127` (1 for a zero row),
//!   `q_w = round_half_even(w / s_w)`; the output scale `s_y` is the [`CLIP_QUANTILE`] of the
//!   layer's |f64 outputs| over the calibration states (the rarer larger ones saturate; 1 when
//!   all are zero) / 255 after a ReLU (unsigned 8 bits), / 127 for a hidden layer without, and
//!   / 2^20 for the last (int32 logits keep 20 bits of resolution);
//!   the bias is `round(b / (s_x · s_w))` clamped to `±2^30`, and the requantisation multiplier
//!   `M = s_x · s_w / s_y` becomes `m / 2^shift` with `m` in `[2^30, 2^31)` (TFLite's
//!   normalised Q31 multiplier), computed in f64.

use crate::crc32::crc32;
use crate::encode::{len_u16, HeaderSpec};
use crate::int_kernels::WeightLayout;
use crate::int_policy::{
    INT8_REQUANT, INT8_REQUANT_BLOCKED, INT_FORMAT_VERSION, MAX_BIAS_MAGNITUDE, MAX_INPUT_Q, SHIFT_RANGE,
};
use crate::weights::{Activation, Policy};
use std::string::String;
use std::vec::Vec;
use std::{format, vec};

/// One v2 layer as it goes into the file.
#[derive(Debug, Clone, PartialEq)]
pub struct IntLayerSpec {
    /// Inputs.
    pub n_in: u16,
    /// Outputs.
    pub n_out: u16,
    /// ReLU after the requantisation.
    pub relu: bool,
    /// Real value of one output step.
    pub output_scale: f32,
    /// int8 weights, row-major `(out, in)`.
    pub weights: Vec<i8>,
    /// int32 biases.
    pub bias: Vec<i32>,
    /// Requantisation multipliers.
    pub multiplier: Vec<i32>,
    /// Requantisation shifts.
    pub shift: Vec<u8>,
}

/// A whole v2 file's content.
#[derive(Debug, Clone, PartialEq)]
pub struct IntPolicySpec {
    /// The header fields and tables, as in v1.
    pub header: HeaderSpec,
    /// `obs_quant_mult`: raw → int8 multipliers.
    pub obs_quant_mult: Vec<f32>,
    /// `input_scale`: scaled value of one int8 input step.
    pub input_scale: Vec<f32>,
    /// The layers.
    pub layers: Vec<IntLayerSpec>,
}

/// The weights of `layer` in the blocked order (`weight_type` 4), zero padded.
pub fn blocked_weights(layer: &IntLayerSpec) -> Vec<u8> {
    let (n_in, n_out) = (usize::from(layer.n_in), usize::from(layer.n_out));
    let mut w = vec![0u8; WeightLayout::Blocked.len(n_in, n_out)];
    for (k, &v) in layer.weights.iter().enumerate().take(n_in * n_out) {
        if let Some(slot) = w.get_mut(WeightLayout::Blocked.index(n_in, k / n_in, k % n_in)) {
            *slot = v.to_le_bytes()[0];
        }
    }
    w
}

/// The bytes of `spec` (format v2, CRC included), written as given (no validation), with the
/// weights in the blocked order (`weight_type` 4).
pub fn encode_int_weights(spec: &IntPolicySpec) -> Vec<u8> {
    encode_int_weights_in(spec, WeightLayout::Blocked)
}

/// As [`encode_int_weights`], with the weights in `layout` (row-major is `weight_type` 3, the
/// order of the first v2 files, which readers still take).
pub fn encode_int_weights_in(spec: &IntPolicySpec, layout: WeightLayout) -> Vec<u8> {
    let mut out = spec.header.bytes(INT_FORMAT_VERSION, spec.layers.len());
    for v in spec.obs_quant_mult.iter().chain(&spec.input_scale) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for layer in &spec.layers {
        out.extend_from_slice(&layer.n_in.to_le_bytes());
        out.extend_from_slice(&layer.n_out.to_le_bytes());
        out.push(if layer.relu { Activation::Relu.code() } else { Activation::None.code() });
        match layout {
            WeightLayout::Blocked => {
                out.push(INT8_REQUANT_BLOCKED);
                out.extend_from_slice(&layer.output_scale.to_le_bytes());
                out.extend(blocked_weights(layer));
            }
            WeightLayout::RowMajor => {
                out.push(INT8_REQUANT);
                out.extend_from_slice(&layer.output_scale.to_le_bytes());
                out.extend(layer.weights.iter().map(|v| v.to_le_bytes()[0]));
            }
        }
        layer.bias.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
        layer.multiplier.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
        out.extend_from_slice(&layer.shift);
    }
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// `M` as `(m, shift)` with `M ≈ m / 2^shift`, `m` in `[2^30, 2^31)` when `M` allows it;
/// `(0, 1)` for `M <= 0`. `shift` stays in [`SHIFT_RANGE`].
pub fn quantize_multiplier(real: f64) -> (i32, u8) {
    if real.is_nan() || real <= 0.0 || !real.is_finite() {
        return (0, 1);
    }
    let (lo, hi) = (f64::from(1u32 << 30), f64::from(1u32 << 31));
    let mut shift = 0i32;
    let mut v = real;
    while v < lo && shift < i32::from(SHIFT_RANGE.1) {
        v *= 2.0;
        shift += 1;
    }
    while v >= hi && shift > i32::from(SHIFT_RANGE.0) {
        v /= 2.0;
        shift -= 1;
    }
    if shift < i32::from(SHIFT_RANGE.0) {
        return (i32::MAX, SHIFT_RANGE.0);
    }
    let mut m = v.round();
    if m >= hi {
        if shift > i32::from(SHIFT_RANGE.0) {
            m /= 2.0;
            shift -= 1;
        } else {
            m = f64::from(i32::MAX);
        }
    }
    (m as i32, shift as u8)
}

/// Largest magnitude of `values` (0 for none).
fn max_abs(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(0.0, |m, v| m.max(v.abs()))
}

/// Quantile of the magnitudes that sets an activation range (the rarer larger values saturate).
pub const CLIP_QUANTILE: f64 = 0.9999;

/// The int16 input range as a multiple of the largest calibration input (at most `obs_limit`).
pub const INPUT_HEADROOM: f64 = 4.0;

/// The [`CLIP_QUANTILE`] of `|values|` (0 for none).
fn range_of(values: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.map(f64::abs).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let k = ((v.len() - 1) as f64 * CLIP_QUANTILE.clamp(0.0, 1.0)).round() as usize;
    v[k.min(v.len() - 1)]
}

/// The integer version of the loaded v1 `policy`, calibrated on the raw observations
/// `calibration` (rows of `n_inputs` values; rows with a non-finite or out-of-range value are
/// skipped). An error names what is missing.
pub fn quantize_policy(policy: &Policy, calibration: &[Vec<f64>]) -> Result<IntPolicySpec, String> {
    if !policy.is_loaded() {
        return Err("no policy loaded".into());
    }
    let n = policy.n_inputs();
    let rows: Vec<Vec<f64>> = calibration
        .iter()
        .filter(|r| r.len() == n && r.iter().zip(policy.obs_limit()).all(|(&v, &lim)| v.is_finite() && v.abs() <= lim))
        .map(|r| r.iter().zip(policy.obs_scale()).map(|(&v, &s)| f64::from((v / s) as f32)).collect())
        .collect();
    if rows.is_empty() {
        return Err(format!("calibration: no observation of {n} valid values (got {} rows)", calibration.len()));
    }
    // The int16 input spans INPUT_HEADROOM × the calibration range (capped at the valid sensor
    // range |raw| <= obs_limit), so a reading beyond the calibration states rarely saturates
    // and the step stays fine (16 bits).
    let input_scale: Vec<f64> = (0..n)
        .map(|i| {
            let limit = policy.obs_limit()[i] / policy.obs_scale()[i];
            let seen = max_abs(rows.iter().map(|r| r[i]));
            let range = if seen > 0.0 { (INPUT_HEADROOM * seen).min(limit) } else { limit };
            f64::from((range / f64::from(MAX_INPUT_Q)) as f32)
        })
        .collect();
    let obs_quant_mult: Vec<f32> =
        policy.obs_scale().iter().zip(&input_scale).map(|(&s, &si)| (1.0 / (s * si)) as f32).collect();

    // Real weights (the first layer's columns scaled by the input step), and f64 activations of
    // the calibration set for the output scales.
    let n_layers = policy.n_layers();
    let mut acts: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            r.iter()
                .zip(&input_scale)
                .map(|(&x, &s)| (x / s).round().clamp(-f64::from(MAX_INPUT_Q), f64::from(MAX_INPUT_Q)))
                .collect()
        })
        .collect();
    let mut s_x = 1.0f64;
    let mut layers = Vec::new();
    for (l, info) in policy.layers().iter().enumerate() {
        let last = l + 1 == n_layers;
        let relu = info.activation == Activation::Relu;
        let (n_in, n_out) = (info.n_in, info.n_out);
        let mut w = vec![0f64; n_out * n_in];
        let mut b = vec![0f64; n_out];
        for o in 0..n_out {
            for i in 0..n_in {
                let v = f64::from(policy.weight(l, o, i).ok_or("weight")?);
                w[o * n_in + i] = if l == 0 { v * input_scale[i] } else { v };
            }
            b[o] = f64::from(policy.bias(l, o).ok_or("bias")?);
        }
        // f64 outputs on the calibration set, in units where the layer's input step is s_x.
        let outs: Vec<Vec<f64>> = acts
            .iter()
            .map(|x| {
                (0..n_out)
                    .map(|o| {
                        let y = b[o] + s_x * (0..n_in).map(|i| w[o * n_in + i] * x[i]).sum::<f64>();
                        if relu {
                            y.max(0.0)
                        } else {
                            y
                        }
                    })
                    .collect()
            })
            .collect();
        let y_max = range_of(outs.iter().flatten().copied());
        let steps = if last {
            f64::from(1u32 << 20)
        } else if relu {
            255.0
        } else {
            127.0
        };
        let s_y = if y_max > 0.0 { y_max / steps } else { 1.0 };
        let s_y = f64::from(s_y as f32);
        let mut spec = IntLayerSpec {
            n_in: len_u16(n_in),
            n_out: len_u16(n_out),
            relu,
            output_scale: s_y as f32,
            weights: Vec::with_capacity(n_in * n_out),
            bias: Vec::with_capacity(n_out),
            multiplier: Vec::with_capacity(n_out),
            shift: Vec::with_capacity(n_out),
        };
        for o in 0..n_out {
            let row = &w[o * n_in..(o + 1) * n_in];
            let m = max_abs(row.iter().copied());
            let s_w = if m > 0.0 { m / 127.0 } else { 1.0 };
            spec.weights.extend(row.iter().map(|v| (v / s_w).round_ties_even().clamp(-127.0, 127.0) as i8));
            let lim = f64::from(MAX_BIAS_MAGNITUDE);
            spec.bias.push((b[o] / (s_x * s_w)).round().clamp(-lim, lim) as i32);
            let (mult, sh) = quantize_multiplier(s_x * s_w / s_y);
            spec.multiplier.push(mult);
            spec.shift.push(sh);
        }
        // The next layer sees this layer's int8 outputs.
        let (lo, hi) = if relu { (0.0, 255.0) } else { (-127.0, 127.0) };
        acts = outs.iter().map(|y| y.iter().map(|v| (v / s_y).round().clamp(lo, hi)).collect()).collect();
        s_x = s_y;
        layers.push(spec);
    }
    let header = HeaderSpec {
        obs_scale: policy.obs_scale().to_vec(),
        obs_limit: policy.obs_limit().to_vec(),
        levels_a: policy.levels_a().to_vec(),
        fallback_level: u16::try_from(policy.fallback_level()).unwrap_or(0),
        control_period_s: policy.control_period_s(),
    };
    Ok(IntPolicySpec { header, obs_quant_mult, input_scale: input_scale.iter().map(|&v| v as f32).collect(), layers })
}
