//! `policy-runner`: replays closed-loop logs through an exported policy, closes the loop on
//! mrd-core, and times decisions. See `policy-runner --help` (the text is
//! [`policy_runner::cli::HELP`]); the command line itself lives in [`policy_runner::cli`], which
//! the Python module `mrd._core` runs too.

use std::io::Write as _;
use std::process::ExitCode;

fn main() -> ExitCode {
    let (code, report) = match policy_runner::cli::utf8_args(std::env::args_os().skip(1)) {
        Ok(argv) => policy_runner::cli::run(&argv),
        Err(e) => (
            e.code(),
            policy_runner::cli::Report { stdout: String::new(), stderr: format!("policy-runner: error: {e}\n") },
        ),
    };
    // A closed stderr is ignored; a failed stdout (a closed pipe) is an I/O error, not a panic.
    let _ = std::io::stderr().write_all(report.stderr.as_bytes());
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(report.stdout.as_bytes()).and_then(|()| out.flush()) {
        let _ = writeln!(std::io::stderr(), "policy-runner: error: stdout: {e}");
        return ExitCode::from(4);
    }
    ExitCode::from(code)
}
