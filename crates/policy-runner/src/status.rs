//! Status codes of the C entry points (the generated `mrd_policy.h` and the runner's C ABI
//! `mrd_runner.h`): what a decision's fallback reason is called in C.

/// The network decided.
pub const OK: i32 = 0;
/// A float input was NaN or infinite: fallback level.
pub const NON_FINITE: i32 = 1;
/// A float input was beyond its limit: fallback level.
pub const OUT_OF_RANGE: i32 = 2;
/// An int16 input was the invalid marker -32768: fallback level.
pub const INVALID_INPUT: i32 = 3;
/// A null pointer was passed (`level` is not written when it is the null one).
pub const NULL_POINTER: i32 = -1;

/// The C status of a Rust decision's fallback reason.
pub fn status_code(fallback: Option<crate::FallbackReason>) -> i32 {
    use crate::FallbackReason as F;
    match fallback {
        None => OK,
        Some(F::NonFinite { .. }) => NON_FINITE,
        Some(F::OutOfRange { .. }) => OUT_OF_RANGE,
        Some(F::InvalidQuantized { .. }) => INVALID_INPUT,
        Some(_) => NULL_POINTER,
    }
}
