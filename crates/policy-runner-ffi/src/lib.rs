//! C ABI of the policy runner's integer path: `libmrd_runner.a` and `include/mrd_runner.h`.
//!
//! For ECUs whose firmware links Rust. The runner is [`policy_runner::IntPolicy`] (weights
//! format v2, read in place) with its scratch, held in caller storage ([`MrdRunner`], a
//! `MRD_RUNNER_STORAGE_BYTES` union in C): no heap, no copy of the weights. The decisions are
//! those of `policy-runner` and of the generated `mrd_policy.c`, bit for bit
//! (`tests/c_abi.rs` checks all three on closed-loop states and fuzzed inputs).
//!
//! # Safety
//!
//! This crate is the project's only FFI surface, so it is the only one that allows `unsafe`.
//! Every `unsafe` block turns a C pointer into a Rust reference or slice; each states the
//! contract of `mrd_runner.h` it relies on (non-null checked here; valid, aligned, initialised
//! and not aliased by the caller). `clippy::undocumented_unsafe_blocks` is denied, so an
//! `unsafe` block without its `// SAFETY:` argument does not build.
#![allow(unsafe_code)]
#![deny(clippy::undocumented_unsafe_blocks)]
#![deny(missing_docs)]

use core::ffi::c_char;
use core::fmt::Write as _;
use core::mem::MaybeUninit;
use policy_runner::int_policy::{IntScratch, INT_FORMAT_VERSION};
use policy_runner::weights::MAX_INPUTS;
use policy_runner::{FallbackReason, IntPolicy};

/// `MRD_RUNNER_STORAGE_BYTES` of the header.
pub const STORAGE_BYTES: usize = 2560;
/// `MRD_RUNNER_MAX_INPUTS` of the header.
pub const MAX_INPUTS_C: usize = MAX_INPUTS;
/// Bytes kept of a refusal's message (NUL included).
const ERROR_BYTES: usize = 256;
/// Marks storage that holds a runner written by a successful [`mrd_runner_init`].
const READY: u64 = 0x4D52_445F_5255_4E31; // "MRD_RUN1"

/// Status codes of `mrd_runner.h`: the five of `mrd_policy.h` and the ABI's own.
pub mod status {
    pub use policy_runner::status::{INVALID_INPUT, NON_FINITE, NULL_POINTER, OK, OUT_OF_RANGE};
    /// `mrd_runner_init` refused the file.
    pub const BAD_WEIGHTS: i32 = -2;
    /// The storage holds no runner.
    pub const NOT_READY: i32 = -3;
    /// The observation length is not the file's.
    pub const INPUT_COUNT: i32 = -4;
}

/// The runner's state, written into the caller's storage. `repr(C)` puts `ready` first.
#[repr(C)]
struct Runner {
    ready: u64,
    policy: IntPolicy<'static>,
    scratch: IntScratch,
    decisions: u64,
    fallbacks: u64,
}

const RUNNER_BYTES: usize = core::mem::size_of::<Runner>();
const PAD_BYTES: usize = STORAGE_BYTES - RUNNER_BYTES - ERROR_BYTES;

/// Caller storage of one runner: the C union `mrd_runner` (`MRD_RUNNER_STORAGE_BYTES`, 8-byte
/// aligned). `state` holds a `Runner` once `ready` reads [`READY`]; `error` the last refusal.
#[repr(C, align(8))]
pub struct MrdRunner {
    state: MaybeUninit<Runner>,
    error: [u8; ERROR_BYTES],
    pad: [u8; PAD_BYTES],
}

const _: () = assert!(RUNNER_BYTES + ERROR_BYTES <= STORAGE_BYTES, "raise STORAGE_BYTES and the header's value");
const _: () = assert!(core::mem::size_of::<MrdRunner>() == STORAGE_BYTES);
const _: () = assert!(core::mem::align_of::<MrdRunner>() == 8);

impl MrdRunner {
    /// Zeroed storage (what a C static gives).
    pub const fn new() -> Self {
        Self { state: MaybeUninit::zeroed(), error: [0; ERROR_BYTES], pad: [0; PAD_BYTES] }
    }

    fn is_ready(&self) -> bool {
        let p = self.state.as_ptr();
        // SAFETY: `ready` is the first field of the `repr(C)` `Runner`, so it lies in the
        // storage's first 8 bytes, aligned. Those bytes are initialised: the header requires
        // zeroed (or static) storage before init, and `init` writes either a whole `Runner` or
        // a zero `ready`. `addr_of!` reads the field without making a reference to the rest.
        let ready = unsafe { core::ptr::addr_of!((*p).ready).read() };
        ready == READY
    }

    /// The runner, when a successful init wrote one.
    fn runner(&self) -> Option<&Runner> {
        if !self.is_ready() {
            return None;
        }
        // SAFETY: READY is only ever stored by `init`, in the same write as a whole valid
        // `Runner`, and `init` clears it before anything else. The only reference inside a
        // `Runner` points at the caller's weights, which outlive it (the header's contract), so
        // even a byte copy of the storage holds a valid `Runner`.
        Some(unsafe { self.state.assume_init_ref() })
    }

    fn runner_mut(&mut self) -> Option<&mut Runner> {
        if !self.is_ready() {
            return None;
        }
        // SAFETY: as in `runner`; `&mut self` makes the access exclusive.
        Some(unsafe { self.state.assume_init_mut() })
    }

    fn set_error(&mut self, message: &str) {
        let buf = &mut self.error;
        let n = message.len().min(ERROR_BYTES - 1);
        // Cut at a character boundary so the C string stays valid UTF-8.
        let n = (0..=n).rev().find(|&k| message.is_char_boundary(k)).unwrap_or(0);
        buf[..n].copy_from_slice(&message.as_bytes()[..n]);
        buf[n] = 0;
    }

    /// Parses `weights` into the storage (the safe core of [`mrd_runner_init`]).
    pub fn init(&mut self, weights: &'static [u8]) -> i32 {
        self.clear();
        match IntPolicy::parse(weights) {
            Ok(policy) => {
                let runner = Runner { ready: READY, policy, scratch: IntScratch::new(), decisions: 0, fallbacks: 0 };
                self.set_error("");
                self.state.write(runner);
                status::OK
            }
            Err(e) => {
                let mut text = Message::default();
                let _ = write!(text, "weights file refused: {e}");
                let len = text.len;
                let bytes = text.buf;
                self.set_error(core::str::from_utf8(&bytes[..len]).unwrap_or("weights file refused"));
                status::BAD_WEIGHTS
            }
        }
    }

    /// Marks the storage as holding no runner.
    fn clear(&mut self) {
        let p = self.state.as_mut_ptr();
        // SAFETY: `ready` is the first, aligned u64 of the storage (see `is_ready`); writing
        // through `addr_of_mut!` needs no valid `Runner` there.
        unsafe { core::ptr::addr_of_mut!((*p).ready).write(0) };
    }

    /// The decision for a float observation (the safe core of [`mrd_runner_decide`]):
    /// `(status, level)`, `level` `None` when the runner is not ready.
    pub fn decide(&mut self, obs: Option<&[f32]>) -> (i32, Option<u8>) {
        let Some(r) = self.runner_mut() else { return (status::NOT_READY, None) };
        let n = r.policy.n_inputs();
        let result = match obs {
            None => Err(status::NULL_POINTER),
            Some(obs) if obs.len() != n => Err(status::INPUT_COUNT),
            Some(obs) => {
                let mut raw = [0f64; MAX_INPUTS];
                for (d, &v) in raw.iter_mut().zip(obs) {
                    *d = f64::from(v);
                }
                r.policy.decide_raw(&raw[..n], &mut r.scratch).map_err(status_of)
            }
        };
        r.finish(result)
    }

    /// The decision for an int16 observation (the safe core of [`mrd_runner_decide_q`]).
    pub fn decide_q(&mut self, obs_q: Option<&[i16]>) -> (i32, Option<u8>) {
        let Some(r) = self.runner_mut() else { return (status::NOT_READY, None) };
        let n = r.policy.n_inputs();
        let result = match obs_q {
            None => Err(status::NULL_POINTER),
            Some(x) if x.len() != n => Err(status::INPUT_COUNT),
            Some(x) => r.policy.decide_quantized(x, &mut r.scratch).map_err(status_of),
        };
        r.finish(result)
    }
}

impl Default for MrdRunner {
    fn default() -> Self {
        Self::new()
    }
}

impl Runner {
    fn finish(&mut self, result: Result<usize, i32>) -> (i32, Option<u8>) {
        self.decisions = self.decisions.saturating_add(1);
        match result {
            // A level is below the file's n_levels ≤ 16.
            Ok(level) => (status::OK, Some(level as u8)),
            Err(code) => {
                self.fallbacks = self.fallbacks.saturating_add(1);
                (code, Some(self.policy.fallback_level() as u8))
            }
        }
    }
}

fn status_of(reason: FallbackReason) -> i32 {
    match reason {
        FallbackReason::NonFinite { .. } => status::NON_FINITE,
        FallbackReason::OutOfRange { .. } => status::OUT_OF_RANGE,
        FallbackReason::InvalidQuantized { .. } => status::INVALID_INPUT,
        FallbackReason::InputCount { .. } => status::INPUT_COUNT,
        // The integer path has neither float logits nor an empty policy slot.
        FallbackReason::NonFiniteLogit { .. } | FallbackReason::NoPolicy => status::NOT_READY,
    }
}

/// A fixed buffer for formatting a refusal without the heap.
struct Message {
    buf: [u8; ERROR_BYTES],
    len: usize,
}

impl Default for Message {
    fn default() -> Self {
        Self { buf: [0; ERROR_BYTES], len: 0 }
    }
}

impl core::fmt::Write for Message {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let room = ERROR_BYTES - 1 - self.len;
        let n = s.len().min(room);
        let n = (0..=n).rev().find(|&k| s.is_char_boundary(k)).unwrap_or(0);
        self.buf[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.len += n;
        Ok(())
    }
}

/// # Safety
/// `runner`, when non-null, points at an initialised (zeroed or used) `mrd_runner` that no
/// other thread uses during the call.
unsafe fn storage<'r>(runner: *mut MrdRunner) -> Option<&'r mut MrdRunner> {
    // SAFETY: the caller's contract above; `as_mut` checks null.
    unsafe { runner.as_mut() }
}

/// `mrd_runner_init` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid `mrd_runner` storage (see [`storage`]); `weights` is null or
/// points at `weights_len` readable bytes that stay valid and unchanged while the runner is
/// used (the header's contract: the file sits in flash or a static).
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_init(runner: *mut MrdRunner, weights: *const u8, weights_len: usize) -> i32 {
    // SAFETY: the function's contract.
    let Some(s) = (unsafe { storage(runner) }) else { return status::NULL_POINTER };
    if weights.is_null() {
        s.clear();
        s.set_error("weights pointer is null");
        return status::NULL_POINTER;
    }
    // SAFETY: non-null, and the caller guarantees `weights_len` readable bytes that outlive
    // the runner unchanged, which is what `'static` stands for here.
    let bytes: &'static [u8] = unsafe { core::slice::from_raw_parts(weights, weights_len) };
    s.init(bytes)
}

/// `mrd_runner_decide` of `mrd_runner.h`.
///
/// # Safety
/// `runner` as in [`mrd_runner_init`]; `obs` null or `n_inputs` readable floats; `level` null
/// or writable.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_decide(
    runner: *mut MrdRunner,
    obs: *const f32,
    n_inputs: usize,
    level: *mut u8,
) -> i32 {
    // SAFETY: the function's contract.
    let Some(s) = (unsafe { storage(runner) }) else { return status::NULL_POINTER };
    let obs = if obs.is_null() {
        None
    } else {
        // SAFETY: non-null with `n_inputs` readable floats by the contract; a length other
        // than the file's is refused (INPUT_COUNT) before any value is read.
        Some(unsafe { core::slice::from_raw_parts(obs, n_inputs) })
    };
    let (code, value) = s.decide(obs);
    // SAFETY: `level` is null or writable by the contract; `as_mut` checks null.
    write_level(unsafe { level.as_mut() }, code, value)
}

/// `mrd_runner_decide_q` of `mrd_runner.h`.
///
/// # Safety
/// As [`mrd_runner_decide`], with `obs_q` null or `n_inputs` readable int16 values.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_decide_q(
    runner: *mut MrdRunner,
    obs_q: *const i16,
    n_inputs: usize,
    level: *mut u8,
) -> i32 {
    // SAFETY: the function's contract.
    let Some(s) = (unsafe { storage(runner) }) else { return status::NULL_POINTER };
    let obs_q = if obs_q.is_null() {
        None
    } else {
        // SAFETY: non-null with `n_inputs` readable int16 values by the contract; a length
        // other than the file's is refused (INPUT_COUNT) before any value is read.
        Some(unsafe { core::slice::from_raw_parts(obs_q, n_inputs) })
    };
    let (code, value) = s.decide_q(obs_q);
    // SAFETY: `level` is null or writable by the contract; `as_mut` checks null.
    write_level(unsafe { level.as_mut() }, code, value)
}

fn write_level(level: Option<&mut u8>, code: i32, value: Option<u8>) -> i32 {
    match (level, value) {
        (None, _) => status::NULL_POINTER,
        (Some(slot), Some(v)) => {
            *slot = v;
            code
        }
        (Some(_), None) => code,
    }
}

/// # Safety
/// `runner` is null or valid storage that no other thread writes during the call.
unsafe fn storage_ref<'r>(runner: *const MrdRunner) -> Option<&'r MrdRunner> {
    // SAFETY: the caller's contract; `as_ref` checks null.
    unsafe { runner.as_ref() }
}

/// # Safety
/// As [`storage_ref`].
unsafe fn ready<'r>(runner: *const MrdRunner) -> Option<&'r Runner> {
    // SAFETY: the caller's contract.
    unsafe { storage_ref(runner) }?.runner()
}

/// `mrd_runner_n_inputs` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_n_inputs(runner: *const MrdRunner) -> usize {
    // SAFETY: the function's contract.
    unsafe { ready(runner) }.map_or(0, |r| r.policy.n_inputs())
}

/// `mrd_runner_n_levels` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_n_levels(runner: *const MrdRunner) -> usize {
    // SAFETY: the function's contract.
    unsafe { ready(runner) }.map_or(0, |r| r.policy.n_levels())
}

/// `mrd_runner_level_current_a` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_level_current_a(runner: *const MrdRunner, level: usize) -> f32 {
    // SAFETY: the function's contract.
    unsafe { ready(runner) }.and_then(|r| r.policy.levels_a().get(level).map(|&a| a as f32)).unwrap_or(-1.0)
}

/// `mrd_runner_fallback_level` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_fallback_level(runner: *const MrdRunner) -> u8 {
    // SAFETY: the function's contract.
    unsafe { ready(runner) }.map_or(0, |r| r.policy.fallback_level() as u8)
}

/// `mrd_runner_control_period_us` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_control_period_us(runner: *const MrdRunner) -> u32 {
    // SAFETY: the function's contract.
    // The reader caps the period at MAX_CONTROL_PERIOD_S, far below u32::MAX µs.
    unsafe { ready(runner) }.map_or(0, |r| (r.policy.control_period_s() * 1e6).round() as u32)
}

/// `mrd_runner_decisions` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_decisions(runner: *const MrdRunner) -> u64 {
    // SAFETY: the function's contract.
    unsafe { ready(runner) }.map_or(0, |r| r.decisions)
}

/// `mrd_runner_fallbacks` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_fallbacks(runner: *const MrdRunner) -> u64 {
    // SAFETY: the function's contract.
    unsafe { ready(runner) }.map_or(0, |r| r.fallbacks)
}

/// `mrd_runner_error` of `mrd_runner.h`.
///
/// # Safety
/// `runner` is null or valid storage.
#[no_mangle]
pub unsafe extern "C" fn mrd_runner_error(runner: *const MrdRunner) -> *const c_char {
    // SAFETY: the function's contract.
    match unsafe { storage_ref(runner) } {
        None => c"runner pointer is null".as_ptr(),
        Some(s) if s.runner().is_some() => c"".as_ptr(),
        // Zeroed storage reads as "", and `set_error` always writes a NUL within the buffer.
        Some(s) => s.error.as_ptr().cast::<c_char>(),
    }
}

/// `mrd_runner_storage_bytes` of `mrd_runner.h`: the bytes the state and its message take.
#[no_mangle]
pub extern "C" fn mrd_runner_storage_bytes() -> usize {
    RUNNER_BYTES + ERROR_BYTES
}

/// `mrd_runner_format_version` of `mrd_runner.h`.
#[no_mangle]
pub extern "C" fn mrd_runner_format_version() -> u16 {
    INT_FORMAT_VERSION
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ready_is_first() {
        assert_eq!(core::mem::offset_of!(Runner, ready), 0);
    }

    #[test]
    fn zeroed_storage_is_not_ready_and_says_so() {
        let mut s = MrdRunner::new();
        assert_eq!(s.decide(Some(&[0.0; 4])), (status::NOT_READY, None));
        assert_eq!(s.init(b"not a weights file"), status::BAD_WEIGHTS);
        assert_eq!(s.decide_q(Some(&[0; 4])), (status::NOT_READY, None));
        let msg = &s.error[..];
        let end = msg.iter().position(|&b| b == 0).unwrap();
        let text = core::str::from_utf8(&msg[..end]).unwrap();
        assert!(text.starts_with("weights file refused: magic"), "{text}");
    }
}
