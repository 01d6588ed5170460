//! ISO 2631-1 helpers for the Python side: the Annex C comfort reaction of an a_w value, the
//! W_k weighting's magnitude, and the limits behind the comfort and road-holding metrics.

use crate::errors::{param_error, value_error};
use mrd_core::comfort::{
    comfort_reaction as reaction, WkFilter, COMFORT_REACTIONS, MAX_SAMPLE_PERIOD_S, MIN_COMFORT_DURATION_S,
    RUNNING_RMS_TAU_S,
};
use mrd_core::road_holding::{DEFAULT_WORKING_SPACE_M, GRAVITY_MPS2, TIRE_LOAD_PERCENTILE, WORKING_SPACE_SHARE};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The comfort reaction(s) of ISO 2631-1:1997 Annex C whose range holds `a_w_mps2`, joined by
/// " to " where two ranges overlap (e.g. "a little uncomfortable to fairly uncomfortable").
#[pyfunction]
pub fn comfort_reaction(a_w_mps2: f64) -> PyResult<String> {
    let (i, j) = reaction(a_w_mps2)
        .ok_or_else(|| value_error(format!("a_w_mps2: expected a finite value >= 0 m/s^2, got {a_w_mps2}")))?;
    Ok(match j {
        Some(j) => format!("{} to {}", COMFORT_REACTIONS[i].2, COMFORT_REACTIONS[j].2),
        None => COMFORT_REACTIONS[i].2.to_owned(),
    })
}

/// |W_k| of the discrete weighting filter at `sample_period_s` for each of `frequencies_hz`.
#[pyfunction]
pub fn wk_gain(sample_period_s: f64, frequencies_hz: Vec<f64>) -> PyResult<Vec<f64>> {
    let wk = WkFilter::new(sample_period_s).map_err(|e| param_error("sim", e))?;
    let nyquist = 0.5 / sample_period_s;
    frequencies_hz
        .iter()
        .map(|&f| {
            if f > 0.0 && f < nyquist {
                Ok(wk.gain_at(f))
            } else {
                Err(value_error(format!("frequencies_hz: {f} Hz is not in (0, {nyquist}) Hz")))
            }
        })
        .collect()
}

/// The constants behind the comfort and road-holding metrics.
#[pyfunction]
pub fn ride_quality_limits(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("min_comfort_duration_s", MIN_COMFORT_DURATION_S)?;
    d.set_item("max_control_period_s", MAX_SAMPLE_PERIOD_S)?;
    d.set_item("running_rms_tau_s", RUNNING_RMS_TAU_S)?;
    d.set_item("working_space_m", DEFAULT_WORKING_SPACE_M)?;
    d.set_item("working_space_share", WORKING_SPACE_SHARE)?;
    d.set_item("gravity_mps2", GRAVITY_MPS2)?;
    d.set_item("tire_load_percentile", TIRE_LOAD_PERCENTILE)?;
    Ok(d)
}
