//! Deterministic mutation fuzzer of the weights parser, the controller and the log parser
//! (no nightly needed): `cargo run --release -p policy-runner --example fuzz --
//! [--iterations 1000000] [--seed 1]`. Prints what was tried and the rate; any panic is a bug.

use policy_runner::fuzz::fuzz;
use policy_runner::weights::Field;
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut iterations = 1_000_000u64;
    let mut seed = 1u64;
    let mut k = 0;
    while k < args.len() {
        let value = args.get(k + 1).and_then(|v| v.parse::<u64>().ok());
        match (args[k].as_str(), value) {
            ("--iterations", Some(v)) => iterations = v,
            ("--seed", Some(v)) => seed = v,
            (other, _) => {
                eprintln!("usage: fuzz [--iterations N] [--seed S] (bad argument {other:?})");
                return ExitCode::from(2);
            }
        }
        k += 2;
    }
    let start = Instant::now();
    let r = fuzz(iterations, seed);
    let s = start.elapsed().as_secs_f64();
    println!("seed {seed}: {} inputs in {s:.2} s ({:.0} inputs/s)", r.iterations, r.iterations as f64 / s);
    println!("weights files: {} accepted, {} refused", r.weights_accepted, r.weights_rejected);
    let by_field: Vec<String> =
        Field::ALL.iter().zip(r.refused_by_field).filter(|(_, n)| *n > 0).map(|(f, n)| format!("{f} {n}")).collect();
    println!("refusals by field: {}", by_field.join(", "));
    println!("decisions by accepted policies: {} ({} fallbacks)", r.decisions, r.fallbacks);
    println!("log lines: {} parsed, {} refused", r.log_lines_accepted, r.log_lines_rejected);
    println!("no panic, no violated invariant");
    ExitCode::SUCCESS
}
