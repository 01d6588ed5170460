//! The one place where core errors become Python exceptions: the two exception types of the
//! package, created here and re-exported as `mrd.InputError` and `mrd.DivergedError`.

use mrd_core::{Diverged, ParamError};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::PyErr;

pyo3::create_exception!(
    mrd,
    InputError,
    PyValueError,
    "Bad input (a config value, a file, an option, an argument); the message names the thing and \
     where it is (`FILE: [section] key: ...`)."
);
pyo3::create_exception!(
    mrd,
    DivergedError,
    PyRuntimeError,
    "A simulation left the finite range; the message is mrd-core's one divergence wording."
);

/// Adds the exception types to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add("DivergedError", m.py().get_type::<DivergedError>())?;
    Ok(())
}

/// A rejected parameter in config section `section`, as an [`InputError`] whose message starts
/// with `[section] field:` so the Python side can add the file name.
pub fn param_error(section: &str, err: ParamError) -> PyErr {
    InputError::new_err(format!("[{section}] {err}"))
}

/// A bad value that is not a core parameter (unknown name, wrong type...).
pub fn value_error(msg: impl Into<String>) -> PyErr {
    InputError::new_err(msg.into())
}

/// The simulation `what` left the finite range at `time_s`: reported, never returned as NaN.
pub fn diverged(what: &str, time_s: f64) -> PyErr {
    DivergedError::new_err(Diverged { what, time_s }.to_string())
}

/// A divergence already worded by mrd-core (its `Display` uses [`Diverged`]).
pub fn diverged_error(err: impl std::fmt::Display) -> PyErr {
    DivergedError::new_err(err.to_string())
}
