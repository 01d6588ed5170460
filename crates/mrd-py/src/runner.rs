//! The `policy-runner` command line, run in process: the same code as the binary
//! (`policy_runner::cli::run`), for an installation without the binary on PATH.

use pyo3::prelude::*;

/// Runs `policy-runner ARGV` in this process with the GIL released: `(exit_code, stdout,
/// stderr)`, exactly what the binary would exit with and print.
#[pyfunction]
pub fn policy_runner(py: Python<'_>, argv: Vec<String>) -> (u8, String, String) {
    let (code, report) = py.detach(move || ::policy_runner::cli::run(&argv));
    (code, report.stdout, report.stderr)
}
