//! Writes a weights file with seeded random weights, for benchmarks and manual tests:
//! `cargo run -p policy-runner --example random_weights -- OUT.bin [--layers 4,64,64,64,7]
//! [--type f32|int8|int16] [--seed 1] [--constant LEVEL] [--period 0.001]`.

use policy_runner::encode::{constant_policy, encode_weights, random_policy};
use policy_runner::weights::WeightType;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut out = None;
    let mut layers = vec![4usize, 64, 64, 64, 7];
    let mut weight_type = WeightType::F32;
    let mut seed = 1u64;
    let mut constant = None;
    let mut period = policy_runner::encode::DEFAULT_CONTROL_PERIOD_S;
    let mut k = 0;
    while k < args.len() {
        let value = args.get(k + 1).cloned().unwrap_or_default();
        match args[k].as_str() {
            "--layers" => layers = value.split(',').filter_map(|s| s.trim().parse().ok()).collect(),
            "--type" => {
                weight_type = match value.as_str() {
                    "f32" => WeightType::F32,
                    "int8" => WeightType::Int8,
                    "int16" => WeightType::Int16,
                    other => {
                        eprintln!("unknown --type {other:?} (f32, int8, int16)");
                        return ExitCode::from(2);
                    }
                }
            }
            "--seed" => seed = value.parse().unwrap_or(1),
            "--constant" => constant = value.parse().ok(),
            "--period" => match value.parse() {
                Ok(p) => period = p,
                Err(_) => {
                    eprintln!("--period: expected a control period in s, got {value:?}");
                    return ExitCode::from(2);
                }
            },
            path => {
                out = Some(path.to_owned());
                k += 1;
                continue;
            }
        }
        k += 2;
    }
    let Some(out) = out else {
        eprintln!("usage: random_weights OUT.bin [--layers 4,64,64,64,7] [--type f32|int8|int16] [--seed 1] [--constant LEVEL] [--period 0.001]");
        return ExitCode::from(2);
    };
    if layers.len() < 2 {
        eprintln!("--layers needs at least two widths");
        return ExitCode::from(2);
    }
    let mut spec = match constant {
        Some(level) => constant_policy(&layers, level),
        None => random_policy(&layers, weight_type, seed),
    };
    spec.header.control_period_s = period;
    let bytes = encode_weights(&spec);
    if let Err(e) = std::fs::write(&out, &bytes) {
        eprintln!("{out}: {e}");
        return ExitCode::from(4);
    }
    println!("wrote {out} ({} bytes)", bytes.len());
    ExitCode::SUCCESS
}
