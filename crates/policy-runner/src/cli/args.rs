//! Hand-written argument parsing (no dependencies): `--flag value` or `--flag=value`.

use super::CliError;
use crate::int_kernels::Kernel;
use mrd_core::road::{RoadClass, DEFAULT_ROAD_CLASS, DEFAULT_SPEED_MPS};
use std::borrow::ToOwned;
use std::format;
use std::path::PathBuf;
use std::string::String;
use std::vec::Vec;

/// Default recorded duration of `--simulate`, s (as `mrd simulate`).
pub const DEFAULT_DURATION_S: f64 = 120.0;
/// Default road seed of `--simulate`.
pub const DEFAULT_SEED: u64 = 1;
pub use crate::simulate::MAX_CURRENT_LAG_S;
/// Default decisions timed by `bench`.
pub const DEFAULT_ITERATIONS: u64 = 1_000_000;

/// What to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// `--help`.
    Help,
    /// `--version`.
    Version,
    /// `--log`: replay a closed-loop log.
    Replay { weights: PathBuf, log: PathBuf, out: Option<PathBuf>, json: bool },
    /// `--simulate`: close the loop on mrd-core.
    Simulate {
        weights: PathBuf,
        road: RoadClass,
        speed_mps: f64,
        duration_s: f64,
        seed: u64,
        /// The coil's first-order lag, s (`[damper] current_lag_s`; 0: none).
        current_lag_s: f64,
        log_out: Option<PathBuf>,
        json: bool,
    },
    /// `bench`: time decisions (and a baseline file's in the same run).
    Bench { weights: PathBuf, baseline: Option<PathBuf>, iterations: u64, kernel: KernelChoice, json: bool },
    /// `quantize`: a v1 file → the integer-only v2 file, calibrated on a log.
    Quantize { weights: PathBuf, log: PathBuf, out: PathBuf },
    /// `emit-c`: a v2 file → `mrd_policy.h`, `mrd_policy.c` in a directory.
    EmitC { weights: PathBuf, out: PathBuf },
}

/// The integer kernel `bench` uses for v2 files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelChoice {
    /// The fastest this CPU runs ([`Kernel::detect`]).
    Auto,
    /// This one (a SIMD kernel only where the CPU has it; portable otherwise).
    Fixed(Kernel),
}

fn usage(msg: impl Into<String>) -> CliError {
    CliError::Usage(msg.into())
}

fn number<T: std::str::FromStr>(flag: &str, text: &str, what: &str) -> Result<T, CliError> {
    text.parse::<T>().map_err(|_| usage(format!("{flag}: expected {what}, got {text:?}")))
}

/// Flags that take a value.
const VALUE_FLAGS: [&str; 12] = [
    "--weights",
    "--log",
    "--out",
    "--road",
    "--speed",
    "--duration",
    "--seed",
    "--current-lag",
    "--log-out",
    "--iterations",
    "--baseline",
    "--kernel",
];
/// Flags without a value.
const SWITCHES: [&str; 4] = ["--json", "--simulate", "--help", "--version"];

/// Parses the arguments after the program name.
pub fn parse(args: &[String]) -> Result<Command, CliError> {
    let mut rest = args;
    let sub = rest.first().map(String::as_str).filter(|s| ["bench", "quantize", "emit-c"].contains(s));
    let bench = sub == Some("bench");
    if sub.is_some() {
        rest = &rest[1..];
    }
    if rest.is_empty() && sub.is_none() {
        return Err(usage("no arguments; see --help"));
    }
    let mut values: Vec<(&'static str, String)> = Vec::new();
    let mut switches: Vec<&'static str> = Vec::new();
    let mut k = 0;
    while k < rest.len() {
        let arg = rest[k].as_str();
        k += 1;
        if arg == "-h" || arg == "help" {
            return Ok(Command::Help);
        }
        let (name, inline) = match arg.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n, Some(v.to_owned())),
            _ => (arg, None),
        };
        if let Some(&flag) = VALUE_FLAGS.iter().find(|f| **f == name) {
            let value = match inline {
                Some(v) => v,
                None => {
                    let v = rest.get(k).ok_or_else(|| usage(format!("{flag} needs a value")))?;
                    k += 1;
                    v.clone()
                }
            };
            if values.iter().any(|(f, _)| *f == flag) {
                return Err(usage(format!("{flag} given twice")));
            }
            values.push((flag, value));
        } else if let Some(&flag) = SWITCHES.iter().find(|f| **f == name) {
            if inline.is_some() {
                return Err(usage(format!("{flag} takes no value")));
            }
            switches.push(flag);
        } else if arg.starts_with('-') {
            return Err(usage(format!("unknown option {arg:?}; see --help")));
        } else {
            return Err(usage(format!("unexpected argument {arg:?}; see --help")));
        }
    }
    if switches.contains(&"--help") {
        return Ok(Command::Help);
    }
    if switches.contains(&"--version") {
        return Ok(Command::Version);
    }
    let value = |flag: &str| values.iter().find(|(f, _)| *f == flag).map(|(_, v)| v.clone());
    let json = switches.contains(&"--json");
    let simulate = switches.contains(&"--simulate");
    let only = |allowed: &[&str], mode: &str| -> Result<(), CliError> {
        for (flag, _) in &values {
            if !allowed.contains(flag) {
                return Err(usage(format!("{flag} does not apply to {mode}")));
            }
        }
        if simulate && mode != "--simulate" {
            return Err(usage(format!("--simulate does not apply to {mode}")));
        }
        Ok(())
    };
    let weights =
        value("--weights").map(PathBuf::from).ok_or_else(|| usage("--weights FILE is required; see --help"))?;
    if sub == Some("quantize") {
        only(&["--weights", "--log", "--out"], "quantize")?;
        let log =
            value("--log").map(PathBuf::from).ok_or_else(|| usage("quantize: --log CALIBRATION.csv is required"))?;
        let out = value("--out").map(PathBuf::from).ok_or_else(|| usage("quantize: --out FILE is required"))?;
        return Ok(Command::Quantize { weights, log, out });
    }
    if sub == Some("emit-c") {
        only(&["--weights", "--out"], "emit-c")?;
        let out = value("--out").map(PathBuf::from).ok_or_else(|| usage("emit-c: --out DIR is required"))?;
        return Ok(Command::EmitC { weights, out });
    }
    if bench {
        only(&["--weights", "--iterations", "--baseline", "--kernel"], "bench")?;
        let iterations = match value("--iterations") {
            Some(t) => number::<u64>("--iterations", &t, "a positive integer")?,
            None => DEFAULT_ITERATIONS,
        };
        if iterations == 0 {
            return Err(usage("--iterations: must be at least 1"));
        }
        let baseline = value("--baseline").map(PathBuf::from);
        let kernel = match value("--kernel").as_deref() {
            None | Some("auto") => KernelChoice::Auto,
            Some("avx2") => KernelChoice::Fixed(Kernel::Avx2),
            Some("portable") => KernelChoice::Fixed(Kernel::Portable),
            Some(other) => {
                return Err(usage(format!("--kernel: {other:?} is not one of auto, avx2, portable")));
            }
        };
        return Ok(Command::Bench { weights, baseline, iterations, kernel, json });
    }
    if simulate {
        only(&["--weights", "--road", "--speed", "--duration", "--seed", "--current-lag", "--log-out"], "--simulate")?;
        let road = match value("--road") {
            None => DEFAULT_ROAD_CLASS,
            Some(t) => {
                let mut chars = t.chars();
                match (chars.next(), chars.next()) {
                    (Some(c), None) => RoadClass::from_letter(c),
                    _ => None,
                }
                .ok_or_else(|| usage(format!("--road: unknown ISO 8608 road class {t:?} (use A-H)")))?
            }
        };
        let speed_mps = match value("--speed") {
            Some(t) => number::<f64>("--speed", &t, "a speed in m/s")?,
            None => DEFAULT_SPEED_MPS,
        };
        let duration_s = match value("--duration") {
            Some(t) => number::<f64>("--duration", &t, "a duration in s")?,
            None => DEFAULT_DURATION_S,
        };
        if !(duration_s > 0.0 && duration_s <= 1e7) {
            return Err(usage(format!("--duration: must be a number of seconds in (0, 1e7], got {duration_s}")));
        }
        let seed = match value("--seed") {
            Some(t) => number::<u64>("--seed", &t, "a non-negative integer")?,
            None => DEFAULT_SEED,
        };
        let current_lag_s = match value("--current-lag") {
            Some(t) => number::<f64>("--current-lag", &t, "a time constant in s")?,
            None => 0.0,
        };
        if !(current_lag_s.is_finite() && (0.0..=MAX_CURRENT_LAG_S).contains(&current_lag_s)) {
            return Err(usage(format!(
                "--current-lag: must be a time constant in s within [0, {MAX_CURRENT_LAG_S}], got {current_lag_s}"
            )));
        }
        let log_out = value("--log-out").map(PathBuf::from);
        return Ok(Command::Simulate { weights, road, speed_mps, duration_s, seed, current_lag_s, log_out, json });
    }
    if let Some(log) = value("--log") {
        only(&["--weights", "--log", "--out"], "--log replay")?;
        return Ok(Command::Replay { weights, log: PathBuf::from(log), out: value("--out").map(PathBuf::from), json });
    }
    Err(usage("choose a mode: --log FILE (replay), --simulate, or bench; see --help"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_owned).collect()
    }

    #[test]
    fn modes() {
        assert_eq!(
            parse(&args("--weights w.bin --log=r.csv --out a.csv --json")).unwrap(),
            Command::Replay { weights: "w.bin".into(), log: "r.csv".into(), out: Some("a.csv".into()), json: true }
        );
        assert!(matches!(
            parse(&args("--weights w --simulate --road d --seed 4")).unwrap(),
            Command::Simulate { road: RoadClass::D, seed: 4, current_lag_s: 0.0, .. }
        ));
        assert!(matches!(
            parse(&args("--weights w --simulate --current-lag 0.012")).unwrap(),
            Command::Simulate { current_lag_s: 0.012, .. }
        ));
        assert!(matches!(
            parse(&args("bench --weights w --iterations 10")).unwrap(),
            Command::Bench { iterations: 10, .. }
        ));
        assert_eq!(parse(&args("--help")).unwrap(), Command::Help);
    }

    #[test]
    fn refusals() {
        for bad in [
            "",
            "--weights",
            "--weights w",
            "--weights w --log r --road C",
            "--weights w --simulate --log r",
            "--weights w --simulate --road X",
            "--weights w --simulate --duration 0",
            "--weights w --simulate --speed fast",
            "--weights w --simulate --current-lag -0.01",
            "--weights w --simulate --current-lag nan",
            "--weights w --simulate --current-lag 10",
            "--weights w --simulate --current-lag 10ms",
            "--weights w --log r --current-lag 0.01",
            "--weights w --log r --frobnicate",
            "bench --weights w --iterations 0",
            "--weights a --weights b --log r",
        ] {
            assert!(matches!(parse(&args(bad)), Err(CliError::Usage(_))), "{bad:?}");
        }
    }
}
