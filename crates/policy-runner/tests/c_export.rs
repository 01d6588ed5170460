//! The integer path end to end: a v1 policy quantised to v2 on closed-loop states, its
//! generated C compiled on the host (`cc -std=c99 -Wall -Wextra -Werror`) and run through
//! `tests/c/harness.c` on ≥ 100 000 closed-loop states plus fuzzed inputs (NaN, ±inf, huge,
//! the limits and their neighbours, the int16 invalid marker, null pointers): every level and
//! status must equal the Rust integer path's. Also: integer vs f32 argmax agreement on the same
//! states, the closed-loop body acceleration of both, and, when `arm-none-eabi-gcc` is
//! installed, the Cortex-M4 footprint (`.text`, `.rodata`/`.data`, `.bss` by
//! `arm-none-eabi-size`, and the stack of the decision by `-fstack-usage`).

use mrd_core::road::RoadClass;
use policy_runner::controller::raw_observation;
use policy_runner::emit_c::{c_const_bytes, emit_c, status_code, HEADER_FILE, SOURCE_FILE};
use policy_runner::encode::{encode_weights, random_policy, SplitMix64};
use policy_runner::int_policy::{IntController, IntPolicy, INVALID_INPUT_Q};
use policy_runner::quantize::{encode_int_weights, quantize_policy};
use policy_runner::simulate::{closed_loop_run, run_policy};
use policy_runner::weights::WeightType;
use policy_runner::{Policy, PolicyController};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn load(bytes: &[u8]) -> Box<Policy> {
    let mut p = Box::new(Policy::new());
    p.load(bytes).unwrap();
    p
}

/// Raw observations of `policy` in closed loop on roads B, C, D (`steps` recorded periods each).
fn closed_loop_states(policy: &Policy, steps: u64) -> Vec<Vec<f64>> {
    let n = policy.n_inputs();
    let mut states = Vec::new();
    for (class, seed) in [(RoadClass::B, 11), (RoadClass::C, 12), (RoadClass::D, 13)] {
        let mut run = closed_loop_run(class, 20.0, seed, policy.control_period_s(), 0.0).unwrap();
        let mut c = PolicyController::new(policy);
        run_policy(&mut c, &mut run, steps, |s| {
            states.push(raw_observation(&s.measurement, s.previous_current_a)[..n].to_vec());
            Ok::<(), ()>(())
        })
        .unwrap();
    }
    states
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("policy-runner-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn have(tool: &str) -> bool {
    Command::new(tool).arg("--version").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

fn write_c(policy: &IntPolicy<'_>, dir: &Path) {
    let (h, c) = emit_c(policy, "test.bin");
    std::fs::write(dir.join(HEADER_FILE), h).unwrap();
    std::fs::write(dir.join(SOURCE_FILE), c).unwrap();
}

/// The generated C must not use the heap, stdio, or any library beyond <stdint.h>.
fn check_source(dir: &Path) {
    let c = std::fs::read_to_string(dir.join(SOURCE_FILE)).unwrap();
    let h = std::fs::read_to_string(dir.join(HEADER_FILE)).unwrap();
    for text in [&c, &h] {
        for banned in ["malloc(", "calloc(", "free(", "printf(", "<stdio.h>", "<math.h>", "<stdlib.h>"] {
            assert!(!text.contains(banned), "generated C uses {banned}");
        }
        let includes: Vec<&str> = text.lines().filter(|l| l.starts_with("#include")).collect();
        assert!(includes.iter().all(|l| l.contains("stdint.h") || l.contains(HEADER_FILE)), "{includes:?}");
    }
    assert!(h.contains("MRD_POLICY_CONTROL_PERIOD_US") && h.contains("Levels (A)") && h.contains("Fallback"));
}

/// The part of `mrd_policy.c` that the integer API reaches must be float-free: every `float`
/// or `double` sits in `OBS_LIMIT`, `OBS_QUANT_MULT` or `mrd_policy_decide` (the float API).
fn check_int_path_float_free(dir: &Path) {
    let c = std::fs::read_to_string(dir.join(SOURCE_FILE)).unwrap();
    let float_api = c.find("int mrd_policy_decide(const float").unwrap();
    for (k, line) in c[..float_api].lines().enumerate() {
        if line.contains("OBS_LIMIT") || line.contains("OBS_QUANT_MULT") {
            continue;
        }
        assert!(!line.contains("float") && !line.contains("double"), "line {k}: {line}");
    }
}

fn compile_harness(dir: &Path) -> PathBuf {
    let exe = dir.join("harness");
    let harness = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/c/harness.c");
    let out = Command::new("cc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-ffp-contract=off", "-I"])
        .arg(dir)
        .arg(dir.join(SOURCE_FILE))
        .arg(&harness)
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap();
    assert!(out.status.success(), "cc failed:\n{}", String::from_utf8_lossy(&out.stderr));
    exe
}

enum Input {
    Float(Vec<f32>),
    Int(Vec<i16>),
    NullObs,
    NullLevel,
}

/// Runs the harness on `inputs`: (level, status) of each.
fn run_harness(exe: &Path, inputs: &[Input]) -> Vec<(u8, i8)> {
    let mut bytes = Vec::new();
    for input in inputs {
        match input {
            Input::Float(v) => {
                bytes.push(0);
                v.iter().for_each(|x| bytes.extend_from_slice(&x.to_le_bytes()));
            }
            Input::Int(v) => {
                bytes.push(1);
                v.iter().for_each(|x| bytes.extend_from_slice(&x.to_le_bytes()));
            }
            Input::NullObs => bytes.push(2),
            Input::NullLevel => bytes.push(3),
        }
    }
    let mut child = Command::new(exe).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || stdin.write_all(&bytes));
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert!(out.status.success(), "harness exit {:?}", out.status);
    out.stdout.chunks_exact(2).map(|c| (c[0], c[1] as i8)).collect()
}

/// Fuzzed float observations: special values, the limits and their f32 neighbours, huge and
/// tiny magnitudes, uniform draws over ±2 limits, mixed into valid states.
fn fuzz_inputs(policy: &IntPolicy<'_>, valid: &[Vec<f64>], count: usize, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = SplitMix64::new(seed);
    let n = policy.n_inputs();
    let limits = policy.obs_limit();
    let special = |rng: &mut SplitMix64, lim: f64| -> f32 {
        let l = lim as f32;
        let picks = [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            1e30,
            -1e30,
            f32::MIN_POSITIVE,
            1e-45,
            -0.0,
            l,
            -l,
            f32::from_bits(l.to_bits() + 1),
            f32::from_bits(l.to_bits() - 1),
            -f32::from_bits(l.to_bits() + 1),
            rng.uniform(-2.0 * lim, 2.0 * lim) as f32,
            f32::from_bits(rng.next_u64() as u32),
        ];
        picks[rng.below(picks.len())]
    };
    (0..count)
        .map(|k| {
            let base = &valid[k % valid.len()];
            (0..n).map(|i| if rng.below(3) == 0 { special(&mut rng, limits[i]) } else { base[i] as f32 }).collect()
        })
        .collect()
}

struct Figures {
    states: usize,
    agreement_int_vs_f32: f64,
}

/// Quantises a random `sizes` policy on its closed-loop states, runs the C and the Rust integer
/// path on the states and fuzzed inputs, and requires identical levels and statuses.
fn c_matches_rust(sizes: &[usize], seed: u64, steps: u64, fuzz: usize) -> Figures {
    let f32_policy = load(&encode_weights(&random_policy(sizes, WeightType::F32, seed)));
    let states = closed_loop_states(&f32_policy, steps);
    // Calibrated on every 7th state (the quantiser's cost; the checks use them all).
    let calibration: Vec<Vec<f64>> = states.iter().step_by(7).cloned().collect();
    let bytes = encode_int_weights(&quantize_policy(&f32_policy, &calibration).unwrap());
    let policy = IntPolicy::parse(&bytes).unwrap();
    let dir = temp_dir(&format!("c-{seed}"));
    write_c(&policy, &dir);
    check_source(&dir);
    check_int_path_float_free(&dir);
    let exe = compile_harness(&dir);

    // The C float API takes float: both sides get the f32 values of the states.
    let mut floats: Vec<Vec<f32>> = states.iter().map(|s| s.iter().map(|&v| v as f32).collect()).collect();
    floats.extend(fuzz_inputs(&policy, &states, fuzz, seed ^ 0xF00D));
    let mut rng = SplitMix64::new(seed ^ 0xBEEF);
    let ints: Vec<Vec<i16>> = (0..fuzz)
        .map(|_| {
            (0..policy.n_inputs())
                .map(|_| match rng.below(8) {
                    0 => INVALID_INPUT_Q,
                    1 => i16::MAX,
                    2 => -i16::MAX,
                    _ => rng.next_u64() as i16,
                })
                .collect()
        })
        .collect();
    let mut inputs: Vec<Input> = floats.iter().cloned().map(Input::Float).collect();
    inputs.extend(ints.iter().cloned().map(Input::Int));
    inputs.push(Input::NullObs);
    inputs.push(Input::NullLevel);
    let c = run_harness(&exe, &inputs);
    assert_eq!(c.len(), inputs.len());

    let mut rust = IntController::new(&policy);
    let mut fallbacks = 0usize;
    let mut int_levels = Vec::with_capacity(states.len());
    for (k, (input, &(level, status))) in inputs.iter().zip(&c).enumerate() {
        let want = match input {
            Input::Float(v) => {
                let raw: Vec<f64> = v.iter().map(|&x| f64::from(x)).collect();
                let d = rust.decide(&raw);
                if int_levels.len() < states.len() {
                    int_levels.push(d.level);
                }
                (d.level as u8, status_code(d.fallback) as i8)
            }
            Input::Int(v) => {
                let d = rust.decide_quantized(v);
                (d.level as u8, status_code(d.fallback) as i8)
            }
            Input::NullObs => (policy.fallback_level() as u8, -1),
            Input::NullLevel => (255, -1),
        };
        fallbacks += usize::from(want.1 != 0);
        assert_eq!((level, status), want, "input {k}");
    }
    assert!(fallbacks > fuzz / 2, "the fuzz reached the fail-safe only {fallbacks} times");

    // Integer vs f32 argmax on the closed-loop states (the f32 values both paths were given).
    let mut f32c = PolicyController::new(&f32_policy);
    let agree = floats
        .iter()
        .zip(&int_levels)
        .filter(|(v, &level)| f32c.decide(&v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>()).level == level)
        .count();
    let _ = std::fs::remove_dir_all(&dir);
    Figures { states: states.len(), agreement_int_vs_f32: agree as f64 / states.len() as f64 }
}

#[test]
fn generated_c_is_bit_identical_to_the_rust_integer_path() {
    if !have("cc") {
        eprintln!("SKIPPED: no host C compiler `cc` on PATH; the generated C is not compiled");
        return;
    }
    // 3 × 34 000 periods = 102 000 closed-loop states, plus 20 000 fuzzed float and int inputs.
    let f = c_matches_rust(&[6, 32, 32, 7], 5, 34_000, 20_000);
    assert!(f.states >= 100_000);
    println!("6-32-32-7: {} states, int vs f32 argmax {:.4}", f.states, f.agreement_int_vs_f32);
    assert!(f.agreement_int_vs_f32 >= 0.99, "int vs f32 argmax agreement {}", f.agreement_int_vs_f32);
    // The paper's shape, untrained: a random deep net has many near-ties between levels, so its
    // argmax agreement is lower than a trained policy's (99.6-99.7 % for the trained agent_b on
    // held-out logs, docs/benchmarks.md); the bound here is what this seeded net reaches.
    let f = c_matches_rust(&[4, 64, 64, 64, 7], 6, 4_000, 5_000);
    println!("4-64-64-64-7: {} states, int vs f32 argmax {:.4}", f.states, f.agreement_int_vs_f32);
    assert!(f.agreement_int_vs_f32 >= 0.97, "int vs f32 argmax agreement {}", f.agreement_int_vs_f32);
}

#[test]
fn closed_loop_body_acc_of_the_integer_path_is_within_2_percent_of_f32() {
    let f32_policy = load(&encode_weights(&random_policy(&[4, 64, 64, 64, 7], WeightType::F32, 6)));
    let states = closed_loop_states(&f32_policy, 4_000);
    let bytes = encode_int_weights(&quantize_policy(&f32_policy, &states).unwrap());
    let policy = IntPolicy::parse(&bytes).unwrap();
    let period = f32_policy.control_period_s();
    let mut run = closed_loop_run(RoadClass::C, 20.0, 21, period, 0.0).unwrap();
    let f = run_policy(&mut PolicyController::new(&f32_policy), &mut run, 10_000, |_| Ok::<(), ()>(())).unwrap();
    let mut run = closed_loop_run(RoadClass::C, 20.0, 21, period, 0.0).unwrap();
    let q = run_policy(&mut IntController::new(&policy), &mut run, 10_000, |_| Ok::<(), ()>(())).unwrap();
    let (a, b) = (f.metrics.summary()[0], q.metrics.summary()[0]);
    println!("rms body acc: f32 {a} m/s², int {b} m/s² ({:+.3} %)", 100.0 * (b / a - 1.0));
    assert!(((b - a) / a).abs() <= 0.02, "f32 {a} vs int {b}");
    assert_eq!(q.fallbacks, 0);
}

#[test]
fn cortex_m4_footprint_of_the_4_64_64_64_7_network() {
    if !have("arm-none-eabi-gcc") || !have("arm-none-eabi-size") {
        eprintln!(
            "SKIPPED: arm-none-eabi-gcc / arm-none-eabi-size not found (Debian package gcc-arm-none-eabi); \
             the Cortex-M4 footprint is not measured"
        );
        return;
    }
    let f32_policy = load(&encode_weights(&random_policy(&[4, 64, 64, 64, 7], WeightType::F32, 6)));
    let states = closed_loop_states(&f32_policy, 1_000);
    let bytes = encode_int_weights(&quantize_policy(&f32_policy, &states).unwrap());
    let policy = IntPolicy::parse(&bytes).unwrap();
    let dir = temp_dir("arm");
    write_c(&policy, &dir);
    let obj = dir.join("mrd_policy.o");
    let out = Command::new("arm-none-eabi-gcc")
        .args(["-mcpu=cortex-m4", "-mthumb", "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"])
        .args(["-ffreestanding", "-fstack-usage", "-c"])
        .arg(dir.join(SOURCE_FILE))
        .arg("-o")
        .arg(&obj)
        .output()
        .unwrap();
    assert!(out.status.success(), "arm-none-eabi-gcc failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let size = Command::new("arm-none-eabi-size").arg("-A").arg(&obj).output().unwrap();
    let text = String::from_utf8_lossy(&size.stdout).into_owned();
    let section = |name: &str| -> u64 {
        text.lines()
            .filter(|l| l.split_whitespace().next().is_some_and(|s| s == name || s.starts_with(&format!("{name}."))))
            .filter_map(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
            .sum()
    };
    let (code, rodata, data, bss) = (section(".text"), section(".rodata"), section(".data"), section(".bss"));
    let stack = std::fs::read_to_string(dir.join("mrd_policy.su")).unwrap_or_default();
    println!("arm-none-eabi-size -A (Cortex-M4, -Os):\n{text}\nstack usage (-fstack-usage):\n{stack}");
    println!("flash = .text {code} + .rodata {rodata} + .data {data} = {} bytes", code + rodata + data);
    println!("static RAM = .data {data} + .bss {bss} = {} bytes", data + bss);
    assert_eq!(rodata as usize, c_const_bytes(&policy), "policy-runner bench's flash_bytes_c_const_32bit");
    assert!(code + rodata + data <= 16 * 1024, "flash {} bytes > 16 kB", code + rodata + data);
    assert!(data + bss <= 2 * 1024, "static RAM {} bytes > 2 kB", data + bss);
    let _ = std::fs::remove_dir_all(&dir);
}
