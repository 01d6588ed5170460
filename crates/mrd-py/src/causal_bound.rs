//! `causal_bound`: the least body acceleration any causal controller can give the linear car
//! at a deflection and tire load (`mrd_core::causal_bound`).

use crate::config::parse;
use crate::errors::param_error;
use mrd_core::causal_bound::CausalBound;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The floor on RMS body acc (ratio to the linear passive car, `[car] passive_damping_nspm`)
/// of every causal controller of `config`'s car on its `[road]` whose deflection and tire-load
/// RMS ratios are at most `deflection_ratio` and `tire_load_ratio`. Returns
/// `"body_acc_ratio"`, the dual `"weights"` `(w_deflection, w_tire_load)` that give it, the
/// `"active_ratios"` (body acc, deflection, tire load) of the full-state active LQR that
/// reaches it, and the passive car's stationary `"passive_rms"`.
#[pyfunction]
pub fn causal_bound<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    deflection_ratio: f64,
    tire_load_ratio: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = parse(config)?;
    let (floor, passive) = py.detach(|| -> PyResult<_> {
        let bound =
            CausalBound::new(&cfg.car, &cfg.road, cfg.passive_damping_nspm).map_err(|e| param_error("car", e))?;
        let floor = bound
            .body_acc_floor(deflection_ratio, tire_load_ratio)
            .map_err(|e| crate::errors::value_error(format!("causal_bound: {e}")))?;
        Ok((floor, bound.passive()))
    })?;
    let out = PyDict::new(py);
    out.set_item("body_acc_ratio", floor.body_acc_ratio)?;
    out.set_item("weights", floor.weights)?;
    out.set_item("active_ratios", floor.active_ratios.to_vec())?;
    let rms = PyDict::new(py);
    rms.set_item("rms_body_acc_mps2", passive.body_acc_m2ps4.sqrt())?;
    rms.set_item("rms_suspension_deflection_m", passive.deflection_m2.sqrt())?;
    rms.set_item("rms_dynamic_tire_load_n", passive.tire_load_n2.sqrt())?;
    out.set_item("passive_rms", rms)?;
    Ok(out)
}
