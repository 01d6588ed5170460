//! The `policy-runner` binary: modes, messages and exit codes.

use mrd_core::closed_loop::ClosedLoopRun;
use mrd_core::metrics::{SAMPLES_NAME, SUMMARY_NAMES};
use mrd_core::road::RoadClass;
use policy_runner::encode::{constant_policy, encode_weights, random_policy};
use policy_runner::quantize::{encode_int_weights, quantize_policy};
use policy_runner::simulate::{closed_loop_run, run_policy};
use policy_runner::weights::WeightType;
use policy_runner::{Policy, PolicyController};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_policy-runner");

/// A fresh directory under the target dir for one test.
fn workdir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("the binary runs")
}

fn code(o: &Output) -> i32 {
    o.status.code().expect("exited with a code (no signal, no panic)")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p.to_str().unwrap().to_owned()
}

/// The value of `"key": value` in a JSON text (a flat scan, enough for these outputs).
fn json_value(text: &str, key: &str) -> String {
    let pat = format!("\"{key}\": ");
    let start = text.find(&pat).unwrap_or_else(|| panic!("{key} missing in {text}")) + pat.len();
    let rest = &text[start..];
    let end = rest.find([',', '\n']).unwrap_or(rest.len());
    rest[..end].trim().to_owned()
}

#[test]
fn help_explains_modes_and_exit_codes() {
    let o = run(&["--help"]);
    assert_eq!(code(&o), 0);
    let h = stdout(&o);
    for needle in ["--log", "--simulate", "bench", "--log-out", "EXIT CODES", "2  usage", "3  bad weights", "4  I/O"] {
        assert!(h.contains(needle), "--help lacks {needle:?}");
    }
    assert_eq!(code(&run(&["-h"])), 0);
    assert!(stdout(&run(&["--version"])).contains("weights format v1"));
}

#[test]
fn usage_errors_exit_2() {
    for args in [
        &[][..],
        &["--frobnicate"],
        &["--weights"],
        &["--weights", "w.bin"],
        &["--weights", "w.bin", "--simulate", "--road", "Z"],
        &["--weights", "w.bin", "--log", "r.csv", "--seed", "3"],
        &["bench", "--weights", "w.bin", "--iterations", "many"],
    ] {
        let o = run(args);
        assert_eq!(code(&o), 2, "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("policy-runner: error:"), "{args:?}");
    }
}

#[test]
fn bad_weights_exit_3_and_missing_files_exit_4() {
    let dir = workdir("weights");
    let o = run(&["--weights", dir.join("nope.bin").to_str().unwrap(), "--simulate"]);
    assert_eq!(code(&o), 4, "{}", stderr(&o));
    assert!(stderr(&o).contains("nope.bin: cannot read"));

    let bad = write(&dir, "bad.bin", b"NOTAPOLICYFILE");
    let o = run(&["--weights", &bad, "--simulate"]);
    assert_eq!(code(&o), 3);
    assert!(stderr(&o).contains("bad.bin: weights file refused: magic at byte 0"), "{}", stderr(&o));

    let good = encode_weights(&constant_policy(&[4, 8, 7], 1));
    let cut = write(&dir, "cut.bin", &good[..good.len() - 10]);
    let o = run(&["bench", "--weights", &cut]);
    assert_eq!(code(&o), 3);
    assert!(stderr(&o).contains("truncated"), "{}", stderr(&o));

    let mut flipped = good.clone();
    flipped[40] ^= 1;
    let f = write(&dir, "flipped.bin", &flipped);
    let o = run(&["--weights", &f, "--simulate"]);
    assert_eq!(code(&o), 3);
    assert!(stderr(&o).contains("crc32 at byte"), "{}", stderr(&o));

    let three = write(&dir, "three.bin", &encode_weights(&constant_policy(&[3, 8, 7], 1)));
    let o = run(&["--weights", &three, "--simulate"]);
    assert_eq!(code(&o), 3);
    assert!(stderr(&o).contains("has 3 inputs"), "{}", stderr(&o));
}

const HEADER: &str = "time_s,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m,action";

#[test]
fn replay_reports_agreement_and_flags_fallbacks() {
    let dir = workdir("replay");
    let w = write(&dir, "w.bin", &encode_weights(&constant_policy(&[4, 8, 7], 3)));
    let log = format!("# recorded\n{HEADER}\n0.001,0.1,0.01,0.2,0.001,3\n0.002,nan,0,0,0,0\n\n0.003,1,0,0,0,5\n");
    let l = write(&dir, "run.csv", log.as_bytes());
    let out = dir.join("actions.csv");
    let o = run(&["--weights", &w, "--log", &l, "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let s = stdout(&o);
    assert_eq!(json_value(&s, "rows"), "3");
    assert_eq!(json_value(&s, "fallbacks"), "1");
    assert_eq!(json_value(&s, "compared"), "3");
    // Row 1 falls back to level 0, which is what the log recorded; row 2 disagrees.
    assert_eq!(json_value(&s, "agreements"), "2");
    assert_eq!(json_value(&s, "first_disagreement_row"), "2");
    let written = std::fs::read_to_string(&out).unwrap();
    assert_eq!(written, "row,time_s,action,current_a,fallback\n0,0.001,3,1.5,0\n1,0.002,0,0.0,1\n2,0.003,3,1.5,0\n");
    // No temporary file is left behind.
    let names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert!(names.iter().all(|n| !n.contains(".tmp.")), "{names:?}");

    let o = run(&["--weights", &w, "--log", &l]);
    assert_eq!(code(&o), 0);
    assert!(stdout(&o).contains("agreement with the log's action column: 2 / 3"), "{}", stdout(&o));
}

#[test]
fn malformed_logs_exit_2_naming_file_line_and_column() {
    let dir = workdir("badlog");
    let w = write(&dir, "w.bin", &encode_weights(&constant_policy(&[4, 8, 7], 3)));
    let out = dir.join("actions.csv");
    let cases = [
        (
            format!("{HEADER}\n0.001,0.1,0.01,0.2,0.001,3\n0.002,0.1,oops,0.2,0.001,3\n"),
            "run.csv:3: column 3 (body_vel_mps): \"oops\" is not a number",
        ),
        (
            format!("{HEADER}\n0.001,0.1,0.01\n"),
            "run.csv:2: column 4 (wheel_vel_mps): the row has 3 fields, the header 6",
        ),
        ("time_s,body_acc_mps2\n1,2\n".to_owned(), "run.csv:1: column body_vel_mps: required column missing"),
        (format!("{HEADER}\n0.001,0.1,0.01,0.2,0.001,-1\n"), "run.csv:2: column 6 (action):"),
        ("# only a comment\n".to_owned(), "run.csv: no header line"),
    ];
    for (text, want) in cases {
        let l = write(&dir, "run.csv", text.as_bytes());
        let o = run(&["--weights", &w, "--log", &l, "--out", out.to_str().unwrap()]);
        assert_eq!(code(&o), 2, "{text:?}");
        assert!(stderr(&o).contains(want), "{text:?}: {}", stderr(&o));
        assert!(!out.exists(), "a failed replay must not leave an output file");
    }
    // The log is streamed: the line that is not UTF-8 is refused when it is reached.
    let l = write(&dir, "bin.csv", &[b'#', 0x0a, 0xff, 0xfe]);
    let o = run(&["--weights", &w, "--log", &l]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("bin.csv:2: not UTF-8"), "{}", stderr(&o));
    let o = run(&["--weights", &w, "--log", dir.join("missing.csv").to_str().unwrap()]);
    assert_eq!(code(&o), 4);
}

#[test]
fn unwritable_output_exits_4() {
    let dir = workdir("unwritable");
    let w = write(&dir, "w.bin", &encode_weights(&constant_policy(&[4, 8, 7], 3)));
    let l = write(&dir, "run.csv", format!("{HEADER}\n0,0,0,0,0,0\n").as_bytes());
    let out = dir.join("no/such/dir/actions.csv");
    let o = run(&["--weights", &w, "--log", &l, "--out", out.to_str().unwrap()]);
    assert_eq!(code(&o), 4, "{}", stderr(&o));
}

#[test]
fn simulate_matches_the_library_loop_and_its_log_replays() {
    let dir = workdir("simulate");
    let bytes = encode_weights(&random_policy(&[4, 64, 64, 64, 7], WeightType::Int8, 21));
    let w = write(&dir, "w.bin", &bytes);
    let log_out = dir.join("sim.csv");
    let o = run(&[
        "--weights",
        &w,
        "--simulate",
        "--road",
        "D",
        "--speed",
        "20",
        "--duration",
        "2",
        "--seed",
        "5",
        "--json",
        "--log-out",
        log_out.to_str().unwrap(),
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let s = stdout(&o);

    let mut policy = Box::new(Policy::new());
    policy.load(&bytes).unwrap();
    let mut run_ = ClosedLoopRun::with_defaults(RoadClass::D, 20.0, 5).unwrap();
    let mut c = PolicyController::new(&policy);
    let want = run_policy(&mut c, &mut run_, 2_000, |_| Ok::<(), ()>(())).unwrap();
    for (k, v) in SUMMARY_NAMES.iter().zip(want.metrics.summary()) {
        let got: f64 = json_value(&s, k).parse().unwrap();
        assert_eq!(got.to_bits(), v.to_bits(), "{k}");
    }
    assert_eq!(json_value(&s, SAMPLES_NAME), "2000");
    assert_eq!(json_value(&s, "decisions"), "3000");
    assert_eq!(json_value(&s, "fallbacks"), "0");
    assert_eq!(json_value(&s, "warmup_steps"), "1000");
    assert_eq!(json_value(&s, "control_period_s"), "0.001");
    assert_eq!(json_value(&s, "substeps"), "2");

    // The written log replays to exactly the simulated decisions.
    let o = run(&["--weights", &w, "--log", log_out.to_str().unwrap(), "--json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let r = stdout(&o);
    assert_eq!(json_value(&r, "rows"), "3000");
    assert_eq!(json_value(&r, "agreements"), "3000");
    assert_eq!(json_value(&r, "agreement_fraction"), "1.0");

    let o = run(&["--weights", &w, "--simulate", "--duration", "0.5"]);
    assert_eq!(code(&o), 0);
    assert!(stdout(&o).contains("rms_body_acc_mps2: "), "{}", stdout(&o));
    assert!(stdout(&o).contains("control_period_s: 0.001 (2 substeps)"), "{}", stdout(&o));
    assert_eq!(code(&run(&["--weights", &w, "--simulate", "--speed", "90"])), 2);
    assert_eq!(code(&run(&["--weights", &w, "--simulate", "--duration", "0.0001"])), 2);
}

#[test]
fn simulate_runs_at_the_files_control_period() {
    let dir = workdir("simulate-period");
    let mut spec = random_policy(&[4, 16, 7], WeightType::Int8, 8);
    spec.header.control_period_s = 0.004;
    let bytes = encode_weights(&spec);
    let w = write(&dir, "w.bin", &bytes);
    let log_out = dir.join("sim.csv");
    let o = run(&[
        "--weights",
        &w,
        "--simulate",
        "--road",
        "C",
        "--duration",
        "2",
        "--seed",
        "3",
        "--json",
        "--log-out",
        log_out.to_str().unwrap(),
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let s = stdout(&o);
    assert_eq!(json_value(&s, "control_period_s"), "0.004");
    assert_eq!(json_value(&s, "substeps"), "8");
    // 1 s of warm-up and 2 s recorded, in 4 ms periods.
    assert_eq!(json_value(&s, "warmup_steps"), "250");
    assert_eq!(json_value(&s, SAMPLES_NAME), "500");
    assert_eq!(json_value(&s, "decisions"), "750");

    let mut policy = Box::new(Policy::new());
    policy.load(&bytes).unwrap();
    let mut run_ = closed_loop_run(RoadClass::C, 20.0, 3, 0.004, 0.0).unwrap();
    let mut c = PolicyController::new(&policy);
    let want = run_policy(&mut c, &mut run_, 500, |_| Ok::<(), ()>(())).unwrap();
    for (k, v) in SUMMARY_NAMES.iter().zip(want.metrics.summary()) {
        let got: f64 = json_value(&s, k).parse().unwrap();
        assert_eq!(got.to_bits(), v.to_bits(), "{k}");
    }
    // The log's times step by the period.
    let text = std::fs::read_to_string(&log_out).unwrap();
    let times: Vec<f64> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .take(3)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times.len(), 3);
    assert!((times[2] - times[1] - 0.004).abs() < 1e-12, "{times:?}");
    let o = run(&["--weights", &w, "--log", log_out.to_str().unwrap(), "--json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(json_value(&stdout(&o), "agreements"), "750");

    // Less than half a period (rounds to no period).
    assert_eq!(code(&run(&["--weights", &w, "--simulate", "--duration", "0.001"])), 2);
    // A valid file whose period the integrator refuses (below 1 µs): a weights problem.
    spec.header.control_period_s = 1e-7;
    let w = write(&dir, "tiny.bin", &encode_weights(&spec));
    let o = run(&["--weights", &w, "--simulate", "--duration", "1"]);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    assert!(stderr(&o).contains("control_period_s"), "{}", stderr(&o));
    // A refused period names the field and its byte.
    let mut b = bytes.clone();
    b[20..28].copy_from_slice(&2.0f64.to_le_bytes());
    policy_runner::encode::fix_crc(&mut b);
    let w = write(&dir, "slow.bin", &b);
    let o = run(&["--weights", &w, "--simulate"]);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    assert!(stderr(&o).contains("control_period_s at byte 20: must be <= 1, got 2"), "{}", stderr(&o));
}

#[test]
fn bench_reports_latency_and_size() {
    let dir = workdir("bench");
    let bytes = encode_weights(&random_policy(&[4, 16, 7], WeightType::Int8, 2));
    let w = write(&dir, "w.bin", &bytes);
    let o = run(&["bench", "--weights", &w, "--iterations", "20000", "--json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let s = stdout(&o);
    assert_eq!(json_value(&s, "file_bytes"), bytes.len().to_string());
    assert_eq!(json_value(&s, "layers"), "\"4-16-7\"");
    assert_eq!(json_value(&s, "weight_type"), "\"int8\"");
    assert!(json_value(&s, "ns_per_decision").parse::<f64>().unwrap() > 0.0);
    assert!(json_value(&s, "kernel").starts_with("\"f32"), "{s}");
    // --kernel picks the integer kernel (a v1 file has one f32 path); a bad name is refused.
    let o = run(&["bench", "--weights", &w, "--iterations", "100", "--kernel", "portable", "--json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let o = run(&["bench", "--weights", &w, "--kernel", "neon"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("--kernel: \"neon\" is not one of auto, avx2, portable"), "{}", stderr(&o));
    // Flash: a v1 file has no C export, so only the file read in place.
    assert_eq!(json_value(&s, "flash_bytes_weights_in_place"), bytes.len().to_string());
    assert!(!s.contains("flash_bytes_c_const_32bit"), "{s}");
}

/// The flash figures of a v2 file: the file itself, and the generated C's const data on a
/// 32-bit target, here worked out by hand for 4 -> 16 -> 7 (each array at its natural
/// alignment, in declaration order): OBS_LIMIT and OBS_QUANT_MULT 16 + 16; W0 64, B0 and M0
/// 64 each, S0 16 (240); W1 112, B1 and M1 28 each, S1 7 (415); the layer table from 416,
/// 2 x 24 bytes: 464.
#[test]
fn bench_reports_the_flash_of_an_integer_file() {
    let dir = workdir("bench-flash");
    let f32_bytes = encode_weights(&random_policy(&[4, 16, 7], WeightType::F32, 3));
    let mut policy = Policy::new();
    policy.load(&f32_bytes).unwrap();
    let states: Vec<Vec<f64>> =
        (0..64).map(|k| (0..4).map(|i| 0.01 * f64::from((k * 7 + i * 3) % 41) - 0.2).collect()).collect();
    let bytes = encode_int_weights(&quantize_policy(&policy, &states).unwrap());
    let w = write(&dir, "w-int8q.bin", &bytes);
    let o = run(&["bench", "--weights", &w, "--iterations", "1000", "--json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let s = stdout(&o);
    assert_eq!(json_value(&s, "flash_bytes_weights_in_place"), bytes.len().to_string());
    assert_eq!(json_value(&s, "flash_bytes_c_const_32bit"), "464");
    let o = run(&["bench", "--weights", &w, "--iterations", "1000"]);
    assert!(stdout(&o).contains("generated C's const data on a 32-bit MCU 464 bytes"), "{}", stdout(&o));
}

/// Issue 12, defect 1: an output that is one of the inputs is refused (exit 2) before any
/// work, and the input is left as it was: `--out` = `--log` (also through a hard link or a
/// symlinked directory), `--out` = `--weights`, `--log-out` = `--weights`.
#[test]
fn outputs_never_overwrite_inputs() {
    let dir = workdir("same-file");
    let weights = encode_weights(&constant_policy(&[4, 8, 7], 3));
    let w = write(&dir, "w.bin", &weights);
    let log = format!("{HEADER}\n0,0,0,0,0,0\n");
    let l = write(&dir, "run.csv", log.as_bytes());
    std::fs::hard_link(&l, dir.join("hard.csv")).unwrap();
    std::os::unix::fs::symlink(&dir, dir.join("alias")).unwrap();
    let via_alias = dir.join("alias").join("run.csv");
    let hard = dir.join("hard.csv");
    let cases: Vec<Vec<&str>> = vec![
        vec!["--weights", &w, "--log", &l, "--out", &l],
        vec!["--weights", &w, "--log", &l, "--out", hard.to_str().unwrap()],
        vec!["--weights", &w, "--log", &l, "--out", via_alias.to_str().unwrap()],
        vec!["--weights", &w, "--log", &l, "--out", &w],
        vec!["--weights", &w, "--simulate", "--duration", "1", "--log-out", &w],
    ];
    for args in cases {
        let o = run(&args);
        assert_eq!(code(&o), 2, "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("same file as"), "{args:?}: {}", stderr(&o));
        assert_eq!(std::fs::read(&w).unwrap(), weights, "{args:?} changed the weights");
        assert_eq!(std::fs::read_to_string(&l).unwrap(), log, "{args:?} changed the log");
    }
}

/// Issue 12, defect 3: an existing output that is not a regular file (a symlink, a device, a
/// directory) or a name ending in `/` is refused, and nothing is replaced.
#[test]
fn outputs_that_are_not_regular_files_are_refused() {
    let dir = workdir("special-out");
    let w = write(&dir, "w.bin", &encode_weights(&constant_policy(&[4, 8, 7], 3)));
    let l = write(&dir, "run.csv", format!("{HEADER}\n0,0,0,0,0,0\n").as_bytes());
    let target = write(&dir, "target.csv", b"keep me\n");
    let link = dir.join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let newdir = format!("{}/newdir/", dir.display());
    for out in [link.to_str().unwrap(), "/dev/null", dir.to_str().unwrap(), newdir.as_str()] {
        for args in [
            vec!["--weights", &w, "--log", &l, "--out", out],
            vec!["--weights", &w, "--simulate", "--duration", "1", "--log-out", out],
        ] {
            let o = run(&args);
            assert_eq!(code(&o), 2, "{args:?}: {}", stderr(&o));
            assert!(!stderr(&o).contains("panicked"));
        }
    }
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep me\n");
    assert!(!dir.join("newdir").exists());
}

/// Issue 12, defect 6: the weights reader stops after the format's largest valid file.
#[test]
fn weights_reading_is_bounded() {
    let dir = workdir("weights-bound");
    let l = write(&dir, "run.csv", format!("{HEADER}\n0,0,0,0,0,0\n").as_bytes());
    let start = std::time::Instant::now();
    let o = run(&["--weights", "/dev/zero", "--log", &l]);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    assert!(stderr(&o).contains("413712 bytes"), "{}", stderr(&o));
    assert!(start.elapsed().as_secs() < 10);
    // A sparse file of 1 GB is refused the same way, without reading it.
    let big = dir.join("big.bin");
    std::fs::File::create(&big).unwrap().set_len(1 << 30).unwrap();
    let o = run(&["bench", "--weights", big.to_str().unwrap()]);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
}

/// Issue 12, defect 7: the log is streamed; a line longer than the bound (such as
/// `/dev/zero`, one endless line) is refused instead of filling memory, and a log from a
/// pipe works.
#[test]
fn log_is_streamed_with_a_line_bound() {
    use policy_runner::log::MAX_LINE_BYTES;
    let dir = workdir("log-stream");
    let w = write(&dir, "w.bin", &encode_weights(&constant_policy(&[4, 8, 7], 3)));
    let o = run(&["--weights", &w, "--log", "/dev/zero"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("/dev/zero:1: line longer than"), "{}", stderr(&o));
    let long = format!("{HEADER}\n0,0,0,0,0,{}\n", "0".repeat(MAX_LINE_BYTES));
    let l = write(&dir, "long.csv", long.as_bytes());
    let o = run(&["--weights", &w, "--log", &l]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("long.csv:2: line longer than 65536 bytes"), "{}", stderr(&o));
    // A last line without a newline, and CRLF line ends, still count.
    let l = write(&dir, "crlf.csv", format!("{HEADER}\r\n0,0,0,0,0,3\r\n0,0,0,0,0,3").as_bytes());
    let o = run(&["--weights", &w, "--log", &l, "--json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(json_value(&stdout(&o), "rows"), "2");
    let mut child = Command::new(BIN)
        .args(["--weights", &w, "--log", "/dev/stdin", "--json"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write as _;
        let mut stdin = child.stdin.take().unwrap();
        writeln!(stdin, "{HEADER}").unwrap();
        for _ in 0..10_000 {
            writeln!(stdin, "0.001,0.1,0.01,0.2,0.001,3").unwrap();
        }
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(code(&o), 0);
    assert_eq!(json_value(&stdout(&o), "rows"), "10000");
}
