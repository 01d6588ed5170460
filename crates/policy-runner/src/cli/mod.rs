//! The `policy-runner` command line (feature `std`): argument parsing, the three modes and
//! their outputs. The binary and the Python module (`mrd._core.policy_runner`) both call
//! [`run`], so the runner has one implementation and two entry points.

/// Appends a line to the report's stdout text.
macro_rules! say {
    ($report:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($report.stdout, $($arg)*);
    }};
}

/// Appends a line to the report's stderr text (a warning).
macro_rules! warn {
    ($report:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($report.stderr, $($arg)*);
    }};
}

mod args;
mod commands;
mod model;
mod output;

use args::Command;
use std::format;
use std::string::String;
use std::vec::Vec;

pub use output::{check_output, same_file, AtomicFile};

/// A failure, by exit code.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CliError {
    /// Exit 2: bad arguments, or a bad input log / CSV.
    Usage(String),
    /// Exit 2: a malformed log (file, line and column in the message).
    BadInput(String),
    /// Exit 3: the weights file is refused (or does not fit the mode).
    BadWeights(String),
    /// Exit 4: a file could not be read or written.
    Io(String),
    /// Exit 5: the closed-loop simulation diverged.
    Diverged(String),
}

impl CliError {
    /// The process exit code.
    pub fn code(&self) -> u8 {
        match self {
            CliError::Usage(_) | CliError::BadInput(_) => 2,
            CliError::BadWeights(_) => 3,
            CliError::Io(_) => 4,
            CliError::Diverged(_) => 5,
        }
    }

    /// The message (without the `policy-runner: error:` prefix).
    pub fn message(&self) -> &str {
        match self {
            CliError::Usage(m)
            | CliError::BadInput(m)
            | CliError::BadWeights(m)
            | CliError::Io(m)
            | CliError::Diverged(m) => m,
        }
    }
}

/// The `--help` text.
pub const HELP: &str = "\
policy-runner: the deterministic, allocation-free controller loop of an exported MR-damper
policy (weights file format v1, or v2 integer-only; docs/weights-format.md).

USAGE
  policy-runner --weights W.bin --log run.csv [--out actions.csv] [--json]
  policy-runner --weights W.bin --simulate [--road C] [--speed 20] [--duration 120]
                [--seed 1] [--current-lag 0] [--log-out FILE.csv] [--json]
  policy-runner bench --weights W.bin [--baseline B.bin] [--iterations 1000000]
                [--kernel auto|avx2|portable] [--json]
  policy-runner quantize --weights W.bin --log calibration.csv --out W-int8q.bin
  policy-runner emit-c --weights W-int8q.bin --out DIR
  policy-runner --help | --version

MODES
  --log FILE      Replay a closed-loop log: one decision per data row. The log is CSV with a
                  header naming the columns body_acc_mps2, body_vel_mps, wheel_vel_mps,
                  suspension_deflection_m (required; raw, unscaled) and optionally time_s,
                  action, current_a, force_n, run (any order; unknown columns ignored; lines
                  starting with # are comments). The log is streamed one line at a time in
                  constant memory, whatever its size; a line longer than 65 536 bytes is
                  refused (exit 2). --out writes row,time_s,action,current_a,fallback
                  (row counts data rows from 0; written to a temporary file in the same
                  directory, fsynced, then renamed into place). The summary gives the rows, the
                  fallback count and, when the log has an action column, how many decisions
                  agree with it.
  --simulate      Close the loop on mrd-core with the policy choosing the current every control
                  period: the same run as the Python evaluation (mrd.evaluate.run_policy with
                  the default config at the same control period), so the RMS metrics are
                  identical to the bit. The control period is the weights file's
                  control_period_s: the plant runs at it (split integrator, substeps of the
                  default 0.5 ms step: max(1, round(period / 0.0005))), the road is sampled at
                  it, and the 1 s warm-up (during which the policy already decides but nothing
                  is recorded) is counted in its periods. Everything else is mrd-core's default
                  (car, MR damper), except the coil's lag: --current-lag S is its first-order
                  time constant in s (default 0, none; at most 1), as [damper] current_lag_s in
                  the Python config, which a policy trained with a lag should be run with.
                  --road is the ISO 8608 class A-H (default C), --speed m/s (default 20),
                  --duration the recorded seconds after the warm-up (default 120), --seed the
                  road seed (default 1, the same road as `mrd simulate --seed`). Prints the
                  metrics under the Python key names (rms_body_acc_mps2,
                  rms_suspension_deflection_m, rms_dynamic_tire_load_n, peak_*, rms_damper_force_n,
                  mean_current_a, samples), control_period_s, the decisions and the fallback
                  count. --log-out writes the closed-loop log of every decision (warm-up
                  included), floats with 17 significant digits, so it replays bit-identically
                  with --log.
  bench           Time decisions (validity check, scaling, forward pass, argmax), one
                  observation per call, over --iterations decisions measured with a monotonic
                  clock; reports ns per decision (mean, median and best 10 000-decision batch),
                  the file size and the RAM the runner holds beyond the file (ram_bytes_beyond_file:
                  a v1 file is copied into fixed-capacity storage of about 427 KB; a v2 file is
                  read in place, about 2 KB with the scratch) and the flash of the weights
                  (flash_bytes_weights_in_place: the file; for a v2 file also
                  flash_bytes_c_const_32bit, the const data of its generated C on a 32-bit
                  MCU, code not included). --baseline times a second file
                  on the same observations in the same run, the two alternating batch by batch,
                  and reports the latency ratio (median batch) to it, e.g. a v2 file against
                  its f32 source. The kernel field says what computed the layers: the f32 pass's
                  instruction set (AVX2 where the CPU has it, else the build's baseline), or the
                  v2 integer kernel: --kernel auto (default: the fastest this CPU runs;
                  avx2+avxvnni, avx2 or portable), avx2, or portable (plain Rust, as on targets
                  without AVX2). Every kernel gives the same integers.
  quantize        Write the integer-only (v2) file of a v1 file: int8 weights, int32 biases and
                  per-channel requantisation multiplier and shift, the input quantisation
                  calibrated on the observations of --log (max |raw / obs_scale| per input, and
                  each layer's largest output on those states). Same log columns as --log.
  emit-c          Write DIR/mrd_policy.h and DIR/mrd_policy.c (C99, const tables, no malloc, no
                  stdio, no float on the int8 path) of a v2 file: int mrd_policy_decide(const
                  float obs[N], uint8_t *level) and mrd_policy_decide_q(const int8_t obs_q[N],
                  uint8_t *level), both bit-identical to this runner's integer path.

FAIL-SAFE
  A raw observation component that is NaN or infinite, or beyond the file's obs_limit, makes
  the decision the file's fallback_level; such decisions are counted and flagged (fallback=1).
  So is a non-finite logit (f32 overflow inside the network).

OUTPUTS
  --out and --log-out are refused (exit 2, before any work) when they name one of the
  command's inputs (--weights, --log: the same resolved path, or the same device and inode,
  so hard links and symlinks count), an existing directory, a name ending in /, or an existing
  path that is not a regular file (a symlink, device, FIFO or socket). An output is written to
  a temporary file in its directory, fsynced, then renamed into place; an error leaves the old
  file as it was.

OPTIONS
  --weights FILE  The weights file (required in every mode). At most 413 712 bytes are read
                  (the largest file the format's limits allow); a longer file is refused
                  (exit 3).
  --json          Print the summary as a JSON object instead of text.
  --help, -h      This text.   --version  The version.

EXIT CODES
  0  success
  2  usage error (bad or missing arguments) or bad input file (malformed log CSV: the message
     names the file, line and column)
  3  bad weights file (refused by the parser: the message names the field, layer and byte
     offset), or a policy whose input count does not fit the mode
  4  I/O error (a file cannot be read or written)
  5  the closed-loop simulation diverged
";

impl core::fmt::Display for CliError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.message())
    }
}

/// What a run printed and how it ended.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Report {
    /// The text for stdout (the summary).
    pub stdout: String,
    /// The text for stderr (warnings, and the error line of a failed run).
    pub stderr: String,
}

/// Runs the command line `argv` (without the program name): the exit code (0 on success, else
/// [`CliError::code`]) and what to print. Nothing is printed here.
pub fn run(argv: &[String]) -> (u8, Report) {
    let mut report = Report::default();
    match dispatch(argv, &mut report) {
        Ok(()) => (0, report),
        Err(e) => {
            warn!(report, "policy-runner: error: {}", e.message());
            if matches!(e, CliError::Usage(_)) {
                warn!(report, "(policy-runner --help explains every option)");
            }
            (e.code(), report)
        }
    }
}

fn dispatch(argv: &[String], report: &mut Report) -> Result<(), CliError> {
    match args::parse(argv)? {
        Command::Help => report.stdout.push_str(HELP),
        Command::Version => {
            report.stdout = format!(
                "policy-runner {} (weights format v{} and v{})\n",
                env!("CARGO_PKG_VERSION"),
                crate::WEIGHTS_FORMAT_VERSION,
                crate::int_policy::INT_FORMAT_VERSION
            )
        }
        Command::Replay { weights, log, out, json } => commands::replay(&weights, &log, out.as_deref(), json, report)?,
        Command::Simulate { weights, road, speed_mps, duration_s, seed, current_lag_s, log_out, json } => {
            commands::simulate(
                &commands::SimulateArgs {
                    weights: &weights,
                    road,
                    speed_mps,
                    duration_s,
                    seed,
                    current_lag_s,
                    log_out: log_out.as_deref(),
                    json,
                },
                report,
            )?
        }
        Command::Bench { weights, baseline, iterations, kernel, json } => {
            commands::bench(&weights, baseline.as_deref(), iterations, kernel, json, report)?
        }
        Command::Quantize { weights, log, out } => commands::quantize(&weights, &log, &out, report)?,
        Command::EmitC { weights, out } => commands::emit_c(&weights, &out, report)?,
    }
    Ok(())
}

/// `argv` as UTF-8 strings (a non-UTF-8 argument is a usage error, exit 2).
pub fn utf8_args(argv: impl IntoIterator<Item = std::ffi::OsString>) -> Result<Vec<String>, CliError> {
    argv.into_iter()
        .map(|a| a.into_string().map_err(|a| CliError::Usage(format!("argument {a:?} is not valid UTF-8"))))
        .collect()
}
