//! The weights file of docs/weights-format.md, written and run by the runner's own code: the
//! encoder and quantiser of `policy_runner::encode`, the parser (every limit of the format) and
//! the forward pass of `policy_runner::Policy`. Python has no second writer.

use crate::errors::value_error;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use policy_runner::encode::{HeaderSpec, LayerSpec, LayerWeights, PolicySpec};
use policy_runner::weights::{Activation, WeightType};
use policy_runner::{IntController, IntPolicy, Policy, Scratch};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

/// One layer from Python: `(weight (n_out, n_in) float32, bias (n_out,) float32, relu, type)`.
type PyLayer<'py> = (PyReadonlyArray2<'py, f32>, PyReadonlyArray1<'py, f32>, bool, String);

fn weight_type(name: &str, k: usize) -> PyResult<WeightType> {
    match name {
        "f32" => Ok(WeightType::F32),
        "int8" => Ok(WeightType::Int8),
        "int16" => Ok(WeightType::Int16),
        _ => Err(value_error(format!("layer {k}: weight type must be f32, int8 or int16, got {name:?}"))),
    }
}

fn loaded(bytes: &[u8], what: &str) -> PyResult<Box<Policy>> {
    let mut policy = Box::new(Policy::new());
    policy.load(bytes).map_err(|e| value_error(format!("{what}: weights file refused: {e}")))?;
    Ok(policy)
}

/// The bytes of a weights file (format v1): each layer stored as its type (int8 and int16
/// quantised per output row by the runner's quantiser), then parsed back by the runner, so a
/// file that violates any limit of the format is an `InputError` naming the field.
#[pyfunction]
#[pyo3(signature = (layers, obs_scale, obs_limit, levels_a, fallback_level, control_period_s))]
pub fn encode_weights<'py>(
    py: Python<'py>,
    layers: Vec<PyLayer<'py>>,
    obs_scale: Vec<f64>,
    obs_limit: Vec<f64>,
    levels_a: Vec<f64>,
    fallback_level: u16,
    control_period_s: f64,
) -> PyResult<Bound<'py, PyBytes>> {
    let mut specs = Vec::with_capacity(layers.len());
    for (k, (w, b, relu, kind)) in layers.iter().enumerate() {
        let shape = w.shape();
        let (n_out, n_in) = (shape[0], shape[1]);
        let too_wide = |n: usize| u16::try_from(n).map_err(|_| value_error(format!("layer {k}: width {n} too large")));
        let weights = w.as_array().iter().copied().collect::<Vec<f32>>();
        specs.push(LayerSpec {
            n_in: too_wide(n_in)?,
            n_out: too_wide(n_out)?,
            activation: if *relu { Activation::Relu } else { Activation::None },
            weights: LayerWeights::quantised(&weights, n_in, weight_type(kind, k)?),
            bias: b.as_array().iter().copied().collect(),
        });
    }
    let header = HeaderSpec { obs_scale, obs_limit, levels_a, fallback_level, control_period_s };
    let spec = PolicySpec { header, layers: specs };
    let bytes = policy_runner::encode::encode_weights(&spec);
    loaded(&bytes, "encode_weights")?;
    Ok(PyBytes::new(py, &bytes))
}

/// The logits `(N, n_levels)` float32 of the weights file `weights` for the scaled
/// observations `x` `(N, n_inputs)` float32: the runner's forward pass, bit for bit.
#[pyfunction]
pub fn policy_logits<'py>(
    py: Python<'py>,
    weights: &[u8],
    x: PyReadonlyArray2<'py, f32>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let policy = loaded(weights, "policy_logits")?;
    let (n, width) = (x.shape()[0], x.shape()[1]);
    if width != policy.n_inputs() {
        return Err(value_error(format!("x: {width} columns, the policy has {} inputs", policy.n_inputs())));
    }
    let rows: Vec<f32> = x.as_array().iter().copied().collect();
    let levels = policy.n_levels();
    let out = py.detach(|| {
        let mut scratch = Box::new(Scratch::new());
        let mut out = vec![0f32; n * levels];
        for (row, dst) in rows.chunks_exact(width.max(1)).zip(out.chunks_exact_mut(levels.max(1))) {
            if let Some(logits) = policy.forward(row, &mut scratch) {
                dst.copy_from_slice(logits);
            }
        }
        out
    });
    let arr = PyArray2::<f32>::zeros(py, [n, levels], false);
    arr.readwrite().as_slice_mut()?.copy_from_slice(&out);
    Ok(arr)
}

/// The integer-only weights file (format v2) of the v1 file `weights`, calibrated on the raw
/// observations `calibration` `(N, n_inputs)` float64: the runner's quantiser
/// (`policy_runner::quantize`), parsed back by its v2 reader.
#[pyfunction]
pub fn quantize_weights<'py>(
    py: Python<'py>,
    weights: &[u8],
    calibration: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyBytes>> {
    let policy = loaded(weights, "quantize_weights")?;
    let (n, width) = (calibration.shape()[0], calibration.shape()[1]);
    if width != policy.n_inputs() {
        return Err(value_error(format!("calibration: {width} columns, the policy has {} inputs", policy.n_inputs())));
    }
    let flat: Vec<f64> = calibration.as_array().iter().copied().collect();
    let rows: Vec<Vec<f64>> = flat.chunks_exact(width.max(1)).take(n).map(<[f64]>::to_vec).collect();
    let bytes = py.detach(|| {
        policy_runner::quantize::quantize_policy(&policy, &rows)
            .map(|s| policy_runner::quantize::encode_int_weights(&s))
    });
    let bytes = bytes.map_err(|e| value_error(format!("quantize_weights: {e}")))?;
    IntPolicy::parse(&bytes)
        .map_err(|e| value_error(format!("quantize_weights: the v2 file would be refused: {e}")))?;
    Ok(PyBytes::new(py, &bytes))
}

/// The levels `(N,)` int64 the integer path of the v2 file `weights` commands for the raw
/// observations `obs_raw` `(N, n_inputs)` float64 (the fallback level for an invalid row).
#[pyfunction]
pub fn int_policy_levels<'py>(
    py: Python<'py>,
    weights: &[u8],
    obs_raw: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let policy =
        IntPolicy::parse(weights).map_err(|e| value_error(format!("int_policy_levels: weights file refused: {e}")))?;
    let width = obs_raw.shape()[1];
    if width != policy.n_inputs() {
        return Err(value_error(format!("obs_raw: {width} columns, the policy has {} inputs", policy.n_inputs())));
    }
    let flat: Vec<f64> = obs_raw.as_array().iter().copied().collect();
    let levels: Vec<i64> = py.detach(|| {
        let mut c = IntController::new(&policy);
        flat.chunks_exact(width.max(1)).map(|row| c.decide(row).level as i64).collect()
    });
    Ok(PyArray1::from_vec(py, levels))
}

/// `(mrd_policy.h, mrd_policy.c)`: the C99 of the v2 file `weights` (`source_name` goes in the
/// comments).
#[pyfunction]
pub fn emit_c(weights: &[u8], source_name: &str) -> PyResult<(String, String)> {
    let policy = IntPolicy::parse(weights).map_err(|e| value_error(format!("emit_c: weights file refused: {e}")))?;
    Ok(policy_runner::emit_c::emit_c(&policy, source_name))
}
