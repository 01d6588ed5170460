//! The C ABI end to end: `libmrd_runner.a` is built, `tests/c/abi_harness.c` is compiled against
//! `include/mrd_runner.h` with `cc -std=c99 -Wall -Wextra -Werror -pedantic` and linked to it,
//! and its levels and statuses on closed-loop states and fuzzed inputs must equal the Rust
//! integer path's ([`IntController`]), which `policy-runner`'s `c_export` test holds equal to
//! the generated `mrd_policy.c`. The header's constants are checked against the library.

use mrd_core::road::RoadClass;
use mrd_runner::status;
use policy_runner::controller::raw_observation;
use policy_runner::emit_c::status_code;
use policy_runner::encode::{encode_weights, random_policy, SplitMix64};
use policy_runner::int_policy::{IntController, IntPolicy};
use policy_runner::quantize::{encode_int_weights, quantize_policy};
use policy_runner::simulate::{closed_loop_run, run_policy};
use policy_runner::weights::WeightType;
use policy_runner::{Policy, PolicyController};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

fn have_cc() -> bool {
    Command::new("cc").arg("--version").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// Builds the static library with the profile of this test binary and returns its path.
fn static_library() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(Path::parent).unwrap().to_path_buf(); // target/<profile>
    let target_dir = profile_dir.parent().unwrap();
    let mut cmd = Command::new(env!("CARGO"));
    cmd.args(["build", "--locked", "-p", "policy-runner-ffi", "--lib"]).env("CARGO_TARGET_DIR", target_dir);
    if profile_dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    let status = cmd.status().unwrap();
    assert!(status.success(), "cargo build -p policy-runner-ffi failed");
    let lib = profile_dir.join("libmrd_runner.a");
    assert!(lib.exists(), "{} was not built", lib.display());
    lib
}

/// The compiled harness (built once per test binary).
fn harness() -> &'static Path {
    static EXE: OnceLock<PathBuf> = OnceLock::new();
    EXE.get_or_init(|| {
        let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = std::env::temp_dir().join(format!("mrd-runner-abi-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let exe = dir.join("abi_harness");
        let out = Command::new("cc")
            .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-I"])
            .arg(crate_dir.join("include"))
            .arg(crate_dir.join("tests/c/abi_harness.c"))
            .arg(static_library())
            .args(["-lgcc_s", "-lutil", "-lrt", "-lpthread", "-lm", "-ldl", "-o"])
            .arg(&exe)
            .output()
            .unwrap();
        assert!(out.status.success(), "cc failed:\n{}", String::from_utf8_lossy(&out.stderr));
        exe
    })
}

#[derive(Clone)]
enum Input {
    Float(Vec<f32>),
    Int(Vec<i16>),
    NullObs,
    NullLevel,
    WrongCount,
}

fn run(weights: &Path, inputs: &[Input]) -> (Output, String, Vec<(u8, i8)>) {
    let mut child = Command::new(harness())
        .arg(weights)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut buf = Vec::new();
    for input in inputs {
        match input {
            Input::Float(v) => {
                buf.push(0u8);
                v.iter().for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
            }
            Input::Int(v) => {
                buf.push(1u8);
                v.iter().for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
            }
            Input::NullObs => buf.push(2),
            Input::NullLevel => buf.push(3),
            Input::WrongCount => buf.push(4),
        }
    }
    let writer = std::thread::spawn(move || {
        let _ = stdin.write_all(&buf);
    });
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let (head, records) = match text.find('\n') {
        Some(k) if out.status.success() => (text[..k].to_string(), out.stdout[k + 1..].to_vec()),
        _ => (text.clone(), Vec::new()),
    };
    let pairs = records.chunks_exact(2).map(|p| (p[0], p[1] as i8)).collect();
    (out, head, pairs)
}

fn int_weights(sizes: &[usize], seed: u64) -> (Box<Policy>, Vec<u8>, Vec<Vec<f64>>) {
    let mut f32_policy = Box::new(Policy::new());
    f32_policy.load(&encode_weights(&random_policy(sizes, WeightType::F32, seed))).unwrap();
    let n = f32_policy.n_inputs();
    let mut states = Vec::new();
    for (class, road_seed) in [(RoadClass::B, 21), (RoadClass::C, 22), (RoadClass::D, 23)] {
        let mut run = closed_loop_run(class, 20.0, road_seed, f32_policy.control_period_s(), 0.0).unwrap();
        let mut c = PolicyController::new(&f32_policy);
        run_policy(&mut c, &mut run, 10_000, |s| {
            states.push(raw_observation(&s.measurement, s.previous_current_a)[..n].to_vec());
            Ok::<(), ()>(())
        })
        .unwrap();
    }
    let calibration: Vec<Vec<f64>> = states.iter().step_by(7).cloned().collect();
    let bytes = encode_int_weights(&quantize_policy(&f32_policy, &calibration).unwrap());
    (f32_policy, bytes, states)
}

#[test]
fn header_constants_match_the_library() {
    if !have_cc() {
        eprintln!("SKIPPED: no host C compiler `cc` on PATH; the C ABI is not compiled");
        return;
    }
    let out = Command::new(harness()).arg("--constants").output().unwrap();
    assert!(out.status.success());
    let v: Vec<i64> = String::from_utf8_lossy(&out.stdout).split_whitespace().map(|t| t.parse().unwrap()).collect();
    let s = status::OK;
    let want = [
        mrd_runner::STORAGE_BYTES as i64,
        mrd_runner::mrd_runner_storage_bytes() as i64,
        mrd_runner::STORAGE_BYTES as i64,
        i64::from(s),
        i64::from(status::NON_FINITE),
        i64::from(status::OUT_OF_RANGE),
        i64::from(status::INVALID_INPUT),
        i64::from(status::NULL_POINTER),
        i64::from(status::BAD_WEIGHTS),
        i64::from(status::NOT_READY),
        i64::from(status::INPUT_COUNT),
        mrd_runner::MAX_INPUTS_C as i64,
        i64::from(mrd_runner::mrd_runner_format_version()),
        i64::from(status::NULL_POINTER),
    ];
    assert_eq!(v, want);
    // The first five codes are those of the generated mrd_policy.h.
    use policy_runner::emit_c::status as c;
    assert_eq!(
        [status::OK, status::NON_FINITE, status::OUT_OF_RANGE, status::INVALID_INPUT, status::NULL_POINTER],
        [c::OK, c::NON_FINITE, c::OUT_OF_RANGE, c::INVALID_INPUT, c::NULL_POINTER]
    );
    // The runner's RAM beyond the weights file (the file stays in place).
    assert!(v[1] <= 4096, "runner storage {} B", v[1]);
    eprintln!("runner storage: {} B used of MRD_RUNNER_STORAGE_BYTES = {} B", v[1], v[0]);
}

#[test]
fn c_abi_levels_equal_the_rust_integer_path() {
    if !have_cc() {
        eprintln!("SKIPPED: no host C compiler `cc` on PATH; the C ABI is not compiled");
        return;
    }
    for (sizes, seed) in [(&[4usize, 64, 64, 64, 7][..], 5u64), (&[6, 32, 32, 7][..], 6)] {
        let (_f32, bytes, states) = int_weights(sizes, seed);
        let policy = IntPolicy::parse(&bytes).unwrap();
        let dir = std::env::temp_dir().join(format!("mrd-runner-abi-{}-{seed}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("w.bin");
        std::fs::write(&file, &bytes).unwrap();

        let n = policy.n_inputs();
        let mut inputs: Vec<Input> =
            states.iter().map(|s| Input::Float(s.iter().map(|&v| v as f32).collect())).collect();
        let mut rng = SplitMix64::new(seed);
        let specials = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30, -1e30, f32::MAX, 0.0];
        for _ in 0..5_000 {
            let mut v: Vec<f32> = states[rng.below(states.len())].iter().map(|&x| x as f32).collect();
            let k = rng.below(n);
            v[k] = specials[rng.below(specials.len())];
            inputs.push(Input::Float(v));
            inputs.push(Input::Int((0..n).map(|_| rng.next_u64() as i16).collect()));
        }
        inputs.extend([Input::NullObs, Input::NullLevel, Input::WrongCount]);
        let (out, head, got) = run(&file, &inputs);
        assert!(out.status.success(), "harness: {}", String::from_utf8_lossy(&out.stderr));
        assert!(head.starts_with(&format!("n_inputs={n} n_levels=7 fallback={}", policy.fallback_level())), "{head}");
        assert_eq!(got.len(), inputs.len());

        let mut rust = IntController::new(&policy);
        let fallback = policy.fallback_level() as u8;
        let mut fallbacks = 0;
        for (k, (input, &g)) in inputs.iter().zip(&got).enumerate() {
            let want = match input {
                Input::Float(v) => {
                    let d = rust.decide(&v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>());
                    (d.level as u8, status_code(d.fallback) as i8)
                }
                Input::Int(v) => {
                    let d = rust.decide_quantized(v);
                    (d.level as u8, status_code(d.fallback) as i8)
                }
                Input::NullObs => (fallback, status::NULL_POINTER as i8),
                Input::NullLevel => (255, status::NULL_POINTER as i8),
                Input::WrongCount => (fallback, status::INPUT_COUNT as i8),
            };
            fallbacks += usize::from(want.1 != 0);
            assert_eq!(g, want, "input {k}");
        }
        // Six of the seven specials are invalid: about 5 000 · 6/7 ≈ 4 300 fail-safe decisions.
        assert!(fallbacks >= 3_800, "the fuzz reached the fail-safe only {fallbacks} times");
        let stderr = String::from_utf8_lossy(&out.stderr);
        // Every call that reached a runner counts; the null-level call decided without a fallback.
        let counters = format!("decisions={} fallbacks={}", inputs.len(), fallbacks - 1);
        assert!(stderr.contains(&counters), "{stderr} (want {counters})");
        eprintln!("{sizes:?}: {} inputs identical to the Rust integer path ({fallbacks} fail-safe)", inputs.len());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_corrupt_file_is_refused_with_the_field_and_offset() {
    if !have_cc() {
        eprintln!("SKIPPED: no host C compiler `cc` on PATH; the C ABI is not compiled");
        return;
    }
    let (_f32, mut bytes, _) = int_weights(&[4, 8, 7], 9);
    let dir = std::env::temp_dir().join(format!("mrd-runner-abi-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.bin");
    let k = bytes.len() / 2;
    bytes[k] ^= 0x40;
    std::fs::write(&file, &bytes).unwrap();
    let (out, _, _) = run(&file, &[]);
    assert_eq!(out.status.code(), Some(4));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.starts_with("weights file refused: "), "{stderr}");
    assert!(stderr.contains("crc32") || stderr.contains("byte"), "{stderr}");
    // A v1 file is refused by the integer runner, naming the version.
    let v1 = encode_weights(&random_policy(&[4, 8, 7], WeightType::F32, 1));
    std::fs::write(&file, &v1).unwrap();
    let (out, _, _) = run(&file, &[]);
    assert_eq!(out.status.code(), Some(4));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("version"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
