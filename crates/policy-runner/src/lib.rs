//! Deterministic, allocation-free controller loop for exported MR-damper policies.
//!
//! The library is `#![no_std]` and never touches the heap. It reads the weights file of
//! `docs/weights-format.md` (format v1) from a byte slice into fixed-capacity storage, runs the
//! fail-safe decision once per control period, parses closed-loop log lines, and drives the
//! mrd-core closed loop shared with the Python evaluation. The `std` feature (default) adds the
//! `policy-runner` binary and test support ([`encode`], [`fuzz`]).
//!
//! | module | what it holds |
//! | --- | --- |
//! | [`crc32`] | the CRC-32 (IEEE) of the file trailer |
//! | [`weights`] | the format constants and limits, [`Policy`] (parse + validation), [`WeightsError`] |
//! | [`inference`] | the f32 forward pass (f32, int8 and int16 layers), [`Scratch`] |
//! | [`int_policy`] | the integer-only v2 file, [`IntPolicy`] (parse, validation, decision) |
//! | [`int_kernels`] | one v2 layer in integers: the portable kernel and the AVX2 / AVX-VNNI ones |
//! | [`controller`] | the fail-safe decision, [`PolicyController`], [`Decision`] |
//! | [`log`] | the closed-loop log CSV: header → columns, data line → observation |
//! | [`simulate`] | the policy in mrd-core's closed loop (`ClosedLoopRun`) |
//! | `cli` | behind `std`: the `policy-runner` command line (the binary and `mrd._core` run it) |
//! | `encode`, `fuzz` | behind `std`: the weights encoder and the mutation fuzzer |
//!
//! # Memory
//!
//! [`Policy`] (= `Policy<MAX_WEIGHT_SLOTS>`) holds the largest model the limits allow (16
//! inputs, 8 layers, width 128, 16 levels): about 427 KB, whatever file is loaded. Do not put
//! it on a small stack: box it on a host, or place it in a `static` on an embedded target
//! (`Policy::new` is `const`), then [`Policy::load`] it in place. A build for one network can
//! size it with const generics: `Policy::<{ weights::weight_slots(&[4, 64, 64, 64, 7]) }>::sized()`
//! is 50 KB. A [`PolicyController`] borrows the policy and owns 1 KB of scratch memory. The
//! integer-only [`IntPolicy`] (format v2) reads its file in place: about 1 KB of tables, and
//! its [`IntController`] 1 KB of scratch.
//!
//! # Determinism
//!
//! The forward pass sums every output in increasing input order from 0.0 with one f32 multiply
//! and one f32 add per term (never fused), scales the finished sum (quantised layers), adds the
//! bias, applies the activation, and the decision is the first largest logit. The result is the
//! same bits on every build and target; the weight layout lets the compiler vectorise across
//! outputs without changing any output's sum.
//!
//! ```
//! use policy_runner::{Policy, PolicyController};
//! # let bytes = policy_runner::encode::encode_weights(&policy_runner::encode::constant_policy(&[4, 8, 7], 3));
//! let mut policy = Box::new(Policy::new());
//! policy.load(&bytes)?;
//! let mut controller = PolicyController::new(&policy);
//! let d = controller.decide(&[0.1, 0.02, -0.3, 0.004]);
//! assert_eq!((d.level, d.current_a, d.fallback), (3, 1.5, None));
//! let d = controller.decide(&[f64::NAN, 0.0, 0.0, 0.0]);
//! assert_eq!(d.level, policy.fallback_level());
//! assert!(d.is_fallback());
//! # Ok::<(), policy_runner::WeightsError>(())
//! ```
#![no_std]
// `unsafe` is denied everywhere but in `int_kernels`' x86 module (the AVX2 call and its
// 32-byte load and store), where each block states why it is sound.
#![deny(unsafe_code)]
#![deny(clippy::undocumented_unsafe_blocks)]
#![deny(missing_docs)]

#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod controller;
pub mod crc32;
pub mod inference;
pub mod int_kernels;
pub mod int_policy;
pub mod log;
pub mod simulate;
pub mod status;
pub mod weights;

#[cfg(feature = "std")]
pub mod cli;
#[cfg(feature = "std")]
pub mod emit_c;
#[cfg(feature = "std")]
pub mod encode;
#[cfg(feature = "std")]
pub mod fuzz;
#[cfg(feature = "std")]
pub mod quantize;

pub use controller::{Decide, Decision, FallbackReason, PolicyController};
pub use inference::Scratch;
pub use int_policy::{IntController, IntPolicy};
pub use weights::{Policy, WeightsError, WeightsErrorKind};

/// Version of the weights format this runner reads.
pub const WEIGHTS_FORMAT_VERSION: u16 = weights::FORMAT_VERSION;
