//! The one place where core errors become Python exceptions.

use mrd_core::ParamError;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::PyErr;

/// A rejected parameter in config section `section`, as a `ValueError` whose message starts
/// with `[section] field:` so the Python side can add the file name.
pub fn param_error(section: &str, err: ParamError) -> PyErr {
    PyValueError::new_err(format!("[{section}] {err}"))
}

/// A bad value that is not a core parameter (unknown name, wrong type...).
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// The simulation left the finite range: reported, never returned as NaN.
pub fn diverged(what: &str, time_s: f64) -> PyErr {
    PyRuntimeError::new_err(format!(
        "{what}: the state diverged (non-finite, or beyond 1e3 m or m/s) at t = {time_s:.6} s"
    ))
}
