//! Test support (feature `std`, not part of the `no_std` API): writing weights files, the
//! spec's quantisation, and small seeded models. The encoder writes exactly what it is given,
//! without validation, so tests can also build invalid files.

use crate::crc32::crc32;
use crate::weights::{Activation, WeightType, BYTE_ORDER_MARK, FORMAT_VERSION, MAGIC};
use std::vec::Vec;

/// The weights of one layer as they go into the file (row-major `(out, in)`).
#[derive(Debug, Clone, PartialEq)]
pub enum LayerWeights {
    /// Type 0.
    F32(Vec<f32>),
    /// Type 1: one scale per output row and the integers.
    Int8 {
        /// Scale of each output row.
        scales: Vec<f32>,
        /// The integers, row-major.
        q: Vec<i8>,
    },
    /// Type 2.
    Int16 {
        /// Scale of each output row.
        scales: Vec<f32>,
        /// The integers, row-major.
        q: Vec<i16>,
    },
}

impl LayerWeights {
    /// The type code.
    pub fn weight_type(&self) -> WeightType {
        match self {
            LayerWeights::F32(_) => WeightType::F32,
            LayerWeights::Int8 { .. } => WeightType::Int8,
            LayerWeights::Int16 { .. } => WeightType::Int16,
        }
    }

    /// `w` (row-major `n_out × n_in`) stored as `weight_type`, quantised as `mrd export` does:
    /// per row `s = max|w| / 127` (`/ 32767` for int16) in f32, `q = round_half_even(w / s)`,
    /// a row of zeros gets `s = 1`.
    pub fn quantised(w: &[f32], n_in: usize, weight_type: WeightType) -> Self {
        let limit = match weight_type.quant_limit() {
            None => return LayerWeights::F32(w.to_vec()),
            Some(l) => l as f32,
        };
        let mut scales = Vec::new();
        let mut q = Vec::new();
        for row in w.chunks(n_in.max(1)) {
            let max = row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let s = if max == 0.0 { 1.0 } else { max / limit };
            scales.push(s);
            q.extend(row.iter().map(|v| (v / s).round_ties_even().clamp(-limit, limit) as i32));
        }
        match weight_type {
            WeightType::Int8 => LayerWeights::Int8 { scales, q: q.into_iter().map(|v| v as i8).collect() },
            _ => LayerWeights::Int16 { scales, q: q.into_iter().map(|v| v as i16).collect() },
        }
    }

    /// The weights as f32 (dequantised `s_o · q`, for loose checks).
    pub fn dequantised(&self, n_in: usize) -> Vec<f32> {
        match self {
            LayerWeights::F32(w) => w.clone(),
            LayerWeights::Int8 { scales, q } => q
                .iter()
                .enumerate()
                .map(|(k, &v)| scales.get(k / n_in.max(1)).copied().unwrap_or(1.0) * v as f32)
                .collect(),
            LayerWeights::Int16 { scales, q } => q
                .iter()
                .enumerate()
                .map(|(k, &v)| scales.get(k / n_in.max(1)).copied().unwrap_or(1.0) * v as f32)
                .collect(),
        }
    }
}

/// One layer record.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerSpec {
    /// `n_in` as written.
    pub n_in: u16,
    /// `n_out` as written.
    pub n_out: u16,
    /// Activation.
    pub activation: Activation,
    /// The weights.
    pub weights: LayerWeights,
    /// Bias, `n_out` values.
    pub bias: Vec<f32>,
}

/// The header fields and tables both versions declare before their own: `fallback_level`,
/// `control_period_s`, `obs_scale`, `obs_limit` and `levels_a` (the counts are the lengths of
/// the vectors).
#[derive(Debug, Clone, PartialEq)]
pub struct HeaderSpec {
    /// `obs_scale` (its length is `n_inputs`).
    pub obs_scale: Vec<f64>,
    /// `obs_limit`, raw units.
    pub obs_limit: Vec<f64>,
    /// `levels_a`, A (its length is `n_levels`).
    pub levels_a: Vec<f64>,
    /// `fallback_level`.
    pub fallback_level: u16,
    /// `control_period_s`, s.
    pub control_period_s: f64,
}

impl HeaderSpec {
    /// The bytes of the header and these tables for a file of `version` with `n_layers`
    /// layers: magic, `version`, byte order, the counts, `fallback_level`,
    /// `control_period_s`, then `obs_scale`, `obs_limit` and `levels_a`, as given (no
    /// validation).
    pub(crate) fn bytes(&self, version: u16, n_layers: usize) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&version.to_le_bytes());
        out.extend_from_slice(&BYTE_ORDER_MARK.to_le_bytes());
        for n in [self.obs_scale.len(), n_layers, self.levels_a.len()] {
            out.extend_from_slice(&len_u16(n).to_le_bytes());
        }
        out.extend_from_slice(&self.fallback_level.to_le_bytes());
        out.extend_from_slice(&self.control_period_s.to_le_bytes());
        for v in self.obs_scale.iter().chain(&self.obs_limit).chain(&self.levels_a) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }
}

/// A whole v1 file's content.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicySpec {
    /// The header fields and tables.
    pub header: HeaderSpec,
    /// The layers, input to output.
    pub layers: Vec<LayerSpec>,
}

pub(crate) fn len_u16(n: usize) -> u16 {
    u16::try_from(n).unwrap_or(u16::MAX)
}

/// The weights file of `spec` (format v1, CRC included).
pub fn encode_weights(spec: &PolicySpec) -> Vec<u8> {
    let mut out = spec.header.bytes(FORMAT_VERSION, spec.layers.len());
    for layer in &spec.layers {
        out.extend_from_slice(&layer.n_in.to_le_bytes());
        out.extend_from_slice(&layer.n_out.to_le_bytes());
        out.push(layer.activation.code());
        out.push(layer.weights.weight_type().code());
        match &layer.weights {
            LayerWeights::F32(w) => w.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes())),
            LayerWeights::Int8 { scales, q } => {
                scales.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
                q.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
            }
            LayerWeights::Int16 { scales, q } => {
                scales.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
                q.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
            }
        }
        layer.bias.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    }
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Rewrites the last four bytes of `file` with the CRC-32 of the bytes before them (after a
/// test has patched a field on purpose).
pub fn fix_crc(file: &mut [u8]) {
    let n = file.len().saturating_sub(4);
    let crc = crc32(file.get(..n).unwrap_or(&[])).to_le_bytes();
    if let Some(tail) = file.get_mut(n..) {
        for (d, s) in tail.iter_mut().zip(crc) {
            *d = s;
        }
    }
}

/// SplitMix64: a small seeded generator for test data and the fuzzer.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }
    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Uniform in `0..n` (`0` when `n == 0`).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }
}

/// The control period test files declare, s (mrd-core's default 1 ms).
pub const DEFAULT_CONTROL_PERIOD_S: f64 = 0.001;

/// The scaling of the env (`mrd_core::env::OBSERVATION_SCALE`) for the input count of an
/// observation kind, 1 otherwise.
fn default_scale(n_inputs: usize) -> Vec<f64> {
    match mrd_core::env::ObservationKind::from_len(n_inputs) {
        Some(_) => mrd_core::env::OBSERVATION_SCALE[..n_inputs].to_vec(),
        None => std::vec![1.0; n_inputs],
    }
}

/// `n` levels evenly spaced from 0 to 3 A (the env's default table for `n = 7`).
pub fn default_levels(n: usize) -> Vec<f64> {
    (0..n).map(|k| 3.0 * k as f64 / (n.max(2) - 1) as f64).collect()
}

/// A model with layer widths `sizes` (`[n_inputs, hidden..., n_levels]`), ReLU hidden layers,
/// uniform random weights of scale `1/sqrt(n_in)` and small random biases, stored as
/// `weight_type`; the env's observation scaling, limits of `1e6 · scale`, levels 0..3 A,
/// fallback level 0, control period [`DEFAULT_CONTROL_PERIOD_S`].
pub fn random_policy(sizes: &[usize], weight_type: WeightType, seed: u64) -> PolicySpec {
    let mut rng = SplitMix64::new(seed);
    let n_inputs = sizes.first().copied().unwrap_or(1);
    let n_levels = sizes.last().copied().unwrap_or(1);
    let layers = sizes
        .windows(2)
        .enumerate()
        .map(|(l, w)| {
            let (n_in, n_out) = (w[0], w[1]);
            let bound = 1.0 / (n_in as f64).sqrt() * 1.7;
            let weights: Vec<f32> = (0..n_in * n_out).map(|_| rng.uniform(-bound, bound) as f32).collect();
            let bias: Vec<f32> = (0..n_out).map(|_| rng.uniform(-0.1, 0.1) as f32).collect();
            let last = l + 2 == sizes.len();
            LayerSpec {
                n_in: len_u16(n_in),
                n_out: len_u16(n_out),
                activation: if last { Activation::None } else { Activation::Relu },
                weights: LayerWeights::quantised(&weights, n_in, weight_type),
                bias,
            }
        })
        .collect();
    let obs_scale = default_scale(n_inputs);
    let obs_limit = obs_scale.iter().map(|s| f64::from(mrd_core::env::OBSERVATION_LIMIT) * s).collect();
    let header = HeaderSpec {
        obs_scale,
        obs_limit,
        levels_a: default_levels(n_levels),
        fallback_level: 0,
        control_period_s: DEFAULT_CONTROL_PERIOD_S,
    };
    PolicySpec { header, layers }
}

/// A model of widths `sizes` whose weights are all zero and whose last bias is 1 at `level`
/// and 0 elsewhere, so it picks `level` for every valid input.
pub fn constant_policy(sizes: &[usize], level: usize) -> PolicySpec {
    let mut spec = random_policy(sizes, WeightType::F32, 0);
    let n_layers = spec.layers.len();
    for (l, layer) in spec.layers.iter_mut().enumerate() {
        layer.weights = LayerWeights::F32(std::vec![0.0; usize::from(layer.n_in) * usize::from(layer.n_out)]);
        layer.bias =
            (0..usize::from(layer.n_out)).map(|o| if l + 1 == n_layers && o == level { 1.0 } else { 0.0 }).collect();
    }
    spec
}
