//! Damper-alone functions: the force under a prescribed motion and the derived quantities.

use crate::config::parse;
use crate::errors::{param_error, value_error};
use mrd_core::damper::{Damper, MrDamper};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Force (N) of the `[damper]` of `config` at constant current `current_a`, driven by the
/// relative velocity samples `velocity_mps` taken every `sample_period_s`, starting from rest.
/// Each interval is integrated in `substeps` implicit steps at the interval's mean velocity.
#[pyfunction]
#[pyo3(signature = (config, current_a, velocity_mps, sample_period_s, substeps = 4))]
pub fn damper_force<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    current_a: f64,
    velocity_mps: PyReadonlyArray1<'py, f64>,
    sample_period_s: f64,
    substeps: u32,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let cfg = parse(config)?;
    let mut damper = MrDamper::new(cfg.damper).map_err(|e| param_error("damper", e))?;
    mrd_core::error::in_range("current_a", current_a, 0.0, cfg.damper.max_current_a)
        .map_err(|e| param_error("damper", e))?;
    mrd_core::error::positive("sample_period_s", sample_period_s).map_err(|e| param_error("damper", e))?;
    if substeps == 0 {
        return Err(value_error("substeps: must be >= 1"));
    }
    let v = velocity_mps.as_slice().map_err(|_| value_error("velocity_mps: must be a contiguous float64 array"))?;
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!("velocity_mps[{i}]: not finite")));
    }
    let v = v.to_vec();
    let forces = py.detach(move || {
        damper.set_current_a(current_a);
        let h = sample_period_s / substeps as f64;
        let mut out = Vec::with_capacity(v.len());
        let mut prev = v.first().copied().unwrap_or(0.0);
        for &vk in &v {
            let mid = 0.5 * (prev + vk);
            for _ in 0..substeps {
                damper.advance(mid, h);
            }
            out.push(damper.force_n(vk));
            prev = vk;
        }
        out
    });
    if let Some(k) = forces.iter().position(|f| !f.is_finite()) {
        return Err(crate::errors::diverged(
            &format!("damper_force: force at sample {k} (velocity too large?)"),
            k as f64 * sample_period_s,
        ));
    }
    Ok(PyArray1::from_vec(py, forces))
}

/// Derived quantities of the `[damper]` of `config`: `z_u`, `c_eq` and `F_y` at 0 A and at the
/// maximum current.
#[pyfunction]
pub fn damper_summary<'py>(py: Python<'py>, config: &Bound<'py, PyDict>) -> PyResult<Bound<'py, PyDict>> {
    let p = parse(config)?.damper;
    let d = PyDict::new(py);
    d.set_item("yield_hysteresis_m", p.yield_hysteresis_m())?;
    d.set_item("equivalent_damping_min_nspm", p.equivalent_damping_nspm(0.0))?;
    d.set_item("equivalent_damping_max_nspm", p.equivalent_damping_nspm(p.max_current_a))?;
    d.set_item("yield_force_min_n", p.yield_force_n(0.0))?;
    d.set_item("yield_force_max_n", p.yield_force_n(p.max_current_a))?;
    d.set_item("max_current_a", p.max_current_a)?;
    Ok(d)
}
