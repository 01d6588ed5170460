//! Test support (feature `std`): a deterministic mutation fuzzer of the weights parser, the
//! controller and the log-line parser, usable without nightly (`cargo-fuzz` needs it).
//!
//! Valid weights files of several shapes and types and valid log lines are mutated (bit flips,
//! random or boundary bytes, boundary counts and floats written over fields, truncation,
//! insertion, deletion, duplication) and fed to the parsers; accepted policies then decide on
//! random observations (NaN, infinities, huge and in-range values, wrong lengths). Half of the
//! mutated files get their checksum repaired, so mutations also reach the value checks behind
//! it. Any panic is a finding; so is a broken invariant (checked with `assert!`):
//! an accepted file has a matching CRC and a control period in `(0, 1]`, every decision names
//! an existing level, every fallback decision names the fallback level.
//!
//! `cargo run --release -p policy-runner --example fuzz -- --iterations 1000000` runs it long;
//! `tests/fuzz.rs` runs a short one in `cargo test`.

use crate::controller::PolicyController;
use crate::crc32::crc32;
use crate::encode::{encode_weights, fix_crc, random_policy, SplitMix64};
use crate::log::{line_kind, LineKind, LogColumns};
use crate::weights::{Field, Policy, WeightType};
use std::boxed::Box;
use std::fmt::Write as _;
use std::string::String;
use std::vec::Vec;

/// What a fuzz run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FuzzReport {
    /// Inputs tried (weights files plus log lines).
    pub iterations: u64,
    /// Mutated weights files the parser accepted.
    pub weights_accepted: u64,
    /// Mutated weights files it refused.
    pub weights_rejected: u64,
    /// Refusals by the field named (indexed like [`Field::ALL`]).
    pub refused_by_field: [u64; Field::ALL.len()],
    /// Decisions taken by accepted policies.
    pub decisions: u64,
    /// Of which took the fallback level.
    pub fallbacks: u64,
    /// Mutated log lines parsed (header and row).
    pub log_lines_accepted: u64,
    /// Mutated log lines refused.
    pub log_lines_rejected: u64,
}

const LOG_HEADER: &str =
    "time_s,run,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m,action,current_a,force_n";
const LOG_ROWS: [&str; 4] = [
    "0.0010000000000000000,\"C,1\",1.2345678901234567e-1,-2.5e-2,0.5,1.0000000000000000e-3,3,1.5,12.5",
    "0.002,C1,nan,inf,-inf,0,,,",
    "3.1,x,-5.0e6,1e308,-0.0,2.5e-2,0,0,0",
    "0.004,\"a \"\"q\"\" b\",1,2,3,4,15,3.0,-1e3",
];

const BOUNDARY_U16: [u16; 10] = [0, 1, 2, 7, 16, 17, 127, 128, 129, 0xFFFF];

fn boundary_float(rng: &mut SplitMix64) -> f64 {
    match rng.below(9) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => -0.0,
        4 => -1.0,
        5 => f64::MAX,
        6 => f64::MIN_POSITIVE / 4.0,
        7 => 1e39,
        _ => rng.uniform(-10.0, 10.0),
    }
}

/// One random mutation of `data` in place.
fn mutate(data: &mut Vec<u8>, rng: &mut SplitMix64) {
    let len = data.len();
    match rng.below(11) {
        0 => {
            if len > 0 {
                let i = rng.below(len);
                data[i] ^= 1 << rng.below(8);
            }
        }
        1 => {
            if len > 0 {
                let i = rng.below(len);
                data[i] = rng.next_u64() as u8;
            }
        }
        2 => {
            if len > 0 {
                let i = rng.below(len);
                data[i] = [0x00, 0xFF, 0x7F, 0x80, 0x01, 0xFE][rng.below(6)];
            }
        }
        3 => data.truncate(rng.below(len + 1)),
        4 => {
            let at = rng.below(len + 1);
            let n = 1 + rng.below(16);
            let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            data.splice(at..at, bytes);
        }
        5 => {
            if len > 0 {
                let at = rng.below(len);
                let n = 1 + rng.below((len - at).min(64));
                data.drain(at..at + n);
            }
        }
        6 => {
            if len > 0 {
                let at = rng.below(len);
                let n = 1 + rng.below((len - at).min(32));
                let chunk: Vec<u8> = data[at..at + n].to_vec();
                let to = rng.below(len + 1);
                data.splice(to..to, chunk);
            }
        }
        7 => {
            // A boundary count over a header or layer-header u16 (the header's u16s are at
            // 8..20; `control_period_s` follows at 20).
            if len >= 2 {
                let at = if rng.below(2) == 0 { 8 + 2 * rng.below(6) } else { rng.below(len - 1) };
                let v = BOUNDARY_U16[rng.below(BOUNDARY_U16.len())].to_le_bytes();
                if at + 2 <= len {
                    data[at..at + 2].copy_from_slice(&v);
                }
            }
        }
        8 => {
            // A boundary f64 over any 8 bytes, one time in four over `control_period_s`.
            if len >= 8 {
                let at = if len >= 28 && rng.below(4) == 0 { 20 } else { rng.below(len - 7) };
                data[at..at + 8].copy_from_slice(&boundary_float(rng).to_le_bytes());
            }
        }
        9 => {
            // A boundary f32 over any 4 bytes.
            if len >= 4 {
                let at = rng.below(len - 3);
                data[at..at + 4].copy_from_slice(&(boundary_float(rng) as f32).to_le_bytes());
            }
        }
        _ => {
            let n = rng.below(48);
            data.clear();
            data.extend((0..n).map(|_| rng.next_u64() as u8));
        }
    }
}

fn random_raw(rng: &mut SplitMix64, n: usize, out: &mut [f64; 20]) -> usize {
    let len = if rng.below(16) == 0 { rng.below(20) } else { n.min(20) };
    for v in out.iter_mut().take(len) {
        *v = if rng.below(8) == 0 { boundary_float(rng) * 1e6 } else { rng.uniform(-3.0, 3.0) };
    }
    len
}

/// Valid weights files of several shapes, types and control periods (the limit 1 s included),
/// the seeds of the mutations.
pub fn seed_files() -> Vec<Vec<u8>> {
    let periods = [0.001, 0.0005, 0.002, 1.0, 1e-6, 0.001];
    let shapes: [(&[usize], WeightType); 6] = [
        (&[4, 8, 7], WeightType::F32),
        (&[4, 16, 16, 7], WeightType::Int8),
        (&[3, 5, 2], WeightType::Int16),
        (&[1, 1], WeightType::F32),
        (&[4, 17, 3, 33, 16], WeightType::Int8),
        (&[4, 64, 64, 64, 7], WeightType::F32),
    ];
    shapes
        .iter()
        .zip(periods)
        .enumerate()
        .map(|(k, ((sizes, t), period))| {
            let mut spec = random_policy(sizes, *t, k as u64 + 1);
            spec.header.control_period_s = period;
            encode_weights(&spec)
        })
        .collect()
}

/// Runs `iterations` mutated inputs from `seed` and reports what happened; panics only when
/// the code under test breaks (a panic inside it, or a violated invariant).
pub fn fuzz(iterations: u64, seed: u64) -> FuzzReport {
    let seeds = seed_files();
    let mut rng = SplitMix64::new(seed);
    let mut policy = Box::new(Policy::new());
    let mut report = FuzzReport::default();
    let mut data: Vec<u8> = Vec::new();
    let mut text = String::new();
    let mut raw = [0.0f64; 20];
    for _ in 0..iterations {
        report.iterations += 1;
        if rng.below(10) < 7 {
            // The big seed is slow to checksum; use it one time in 32.
            let pick = if rng.below(32) == 0 { seeds.len() - 1 } else { rng.below(seeds.len() - 1) };
            data.clear();
            data.extend_from_slice(&seeds[pick]);
            for _ in 0..1 + rng.below(4) {
                mutate(&mut data, &mut rng);
            }
            if rng.below(2) == 0 {
                fix_crc(&mut data);
            }
            match policy.load(&data) {
                Ok(()) => {
                    report.weights_accepted += 1;
                    let n = data.len();
                    let stored = u32::from_le_bytes([data[n - 4], data[n - 3], data[n - 2], data[n - 1]]);
                    assert_eq!(stored, crc32(&data[..n - 4]), "accepted a file with a bad checksum");
                    let period = policy.control_period_s();
                    assert!(period > 0.0 && period <= 1.0, "accepted control_period_s {period}");
                    let mut c = PolicyController::new(&policy);
                    for _ in 0..4 {
                        let len = random_raw(&mut rng, policy.n_inputs(), &mut raw);
                        let d = c.decide(&raw[..len]);
                        assert!(d.level < policy.n_levels(), "decision {} of {} levels", d.level, policy.n_levels());
                        if d.is_fallback() {
                            assert_eq!(d.level, policy.fallback_level());
                        }
                        assert_eq!(d.current_a, policy.levels_a()[d.level]);
                    }
                    report.decisions += c.decisions();
                    report.fallbacks += c.fallbacks();
                }
                Err(e) => {
                    report.weights_rejected += 1;
                    assert!(!policy.is_loaded());
                    if let Some(k) = Field::ALL.iter().position(|f| *f == e.field) {
                        report.refused_by_field[k] += 1;
                    }
                    text.clear();
                    let _ = write!(text, "{e}");
                }
            }
        } else {
            let header_only = rng.below(4) == 0;
            let base = if header_only { LOG_HEADER } else { LOG_ROWS[rng.below(LOG_ROWS.len())] };
            data.clear();
            data.extend_from_slice(base.as_bytes());
            for _ in 0..1 + rng.below(3) {
                mutate(&mut data, &mut rng);
            }
            let line = String::from_utf8_lossy(&data);
            let outcome = if header_only {
                LogColumns::parse_header(&line).map(|_| ())
            } else {
                let cols = LogColumns::parse_header(LOG_HEADER).expect("the fuzzer's header is valid");
                let _ = line_kind(&line);
                cols.parse_row(&line).map(|_| ())
            };
            match outcome {
                Ok(()) => report.log_lines_accepted += 1,
                Err(e) => {
                    report.log_lines_rejected += 1;
                    text.clear();
                    let _ = write!(text, "{e}");
                }
            }
            if line_kind(&line) == LineKind::Comment {
                assert!(line.starts_with('#'));
            }
        }
    }
    report
}
