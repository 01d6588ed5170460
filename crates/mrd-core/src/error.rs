//! The one error type of parameter validation.
//!
//! Every model validates its parameters once, in its `new` constructor; after that, stepping
//! cannot fail or panic. A [`ParamError`] names the offending field and says what was wrong.

use core::fmt;

/// What was wrong with a parameter value.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamErrorKind {
    /// NaN or infinite.
    NotFinite,
    /// Must be strictly greater than zero.
    NotPositive,
    /// Must be zero or greater.
    Negative,
    /// Outside an allowed interval (see the message's bounds).
    OutOfRange,
    /// Inconsistent with another parameter (for example a minimum above a maximum).
    Inconsistent,
    /// An entry of a list that must increase is not above the one before it.
    NotIncreasing,
}

/// A rejected parameter: which field, what was wrong, and the value given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamError {
    /// Field name as it appears in the config file (with its unit suffix).
    pub field: &'static str,
    /// What was wrong.
    pub kind: ParamErrorKind,
    /// The rejected value.
    pub value: f64,
    /// Inclusive bounds, for [`ParamErrorKind::OutOfRange`].
    pub bounds: (f64, f64),
}

impl ParamError {
    /// An error of `kind` for `field` with the rejected `value`.
    pub const fn new(field: &'static str, kind: ParamErrorKind, value: f64) -> Self {
        Self { field, kind, value, bounds: (f64::NAN, f64::NAN) }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.kind {
            ParamErrorKind::NotFinite => "must be a finite number",
            ParamErrorKind::NotPositive => "must be > 0",
            ParamErrorKind::Negative => "must be >= 0",
            ParamErrorKind::OutOfRange => "is out of range",
            ParamErrorKind::Inconsistent => "is inconsistent with another parameter",
            ParamErrorKind::NotIncreasing => "must be strictly increasing (each entry above the one before)",
        };
        // `{:?}`: the shortest form that reads back, in exponent notation for tiny or huge
        // values (1e-300, not 300 digits).
        write!(f, "{}: {}, got {:?}", self.field, what, self.value)?;
        if self.kind == ParamErrorKind::OutOfRange && self.bounds.0.is_finite() && self.bounds.1.is_finite() {
            write!(f, " (allowed {:?} ..= {:?})", self.bounds.0, self.bounds.1)?;
        }
        Ok(())
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParamError {}

/// The one wording of a divergence, wherever it is reported (env, closed loop, simulation,
/// runner): `{what} diverged at t = {time_s} s (the state became non-finite or left the
/// bounded range)`, with the time to the microsecond.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diverged<W> {
    /// What diverged (`env 3`, `closed-loop run 0`, `simulate(skyhook)`, ...).
    pub what: W,
    /// Simulated time, s.
    pub time_s: f64,
}

impl<W: fmt::Display> fmt::Display for Diverged<W> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} diverged at t = {:.6} s (the state became non-finite or left the bounded range)",
            self.what, self.time_s
        )
    }
}

/// `value` if finite and > 0.
pub fn positive(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if !value.is_finite() {
        Err(ParamError::new(field, ParamErrorKind::NotFinite, value))
    } else if value <= 0.0 {
        Err(ParamError::new(field, ParamErrorKind::NotPositive, value))
    } else {
        Ok(value)
    }
}

/// `value` if finite and >= 0.
pub fn non_negative(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if !value.is_finite() {
        Err(ParamError::new(field, ParamErrorKind::NotFinite, value))
    } else if value < 0.0 {
        Err(ParamError::new(field, ParamErrorKind::Negative, value))
    } else {
        Ok(value)
    }
}

/// `value` if finite and within `lo ..= hi`.
pub fn in_range(field: &'static str, value: f64, lo: f64, hi: f64) -> Result<f64, ParamError> {
    if !value.is_finite() {
        Err(ParamError::new(field, ParamErrorKind::NotFinite, value))
    } else if value < lo || value > hi {
        Err(ParamError { field, kind: ParamErrorKind::OutOfRange, value, bounds: (lo, hi) })
    } else {
        Ok(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_field() {
        assert_eq!(positive("m_kg", -1.0).unwrap_err().kind, ParamErrorKind::NotPositive);
        assert_eq!(positive("m_kg", f64::NAN).unwrap_err().kind, ParamErrorKind::NotFinite);
        assert_eq!(non_negative("c", -0.1).unwrap_err().field, "c");
        assert!(non_negative("c", 0.0).is_ok());
        let e = in_range("v", 50.0, 0.0, 40.0).unwrap_err();
        assert_eq!(e.bounds, (0.0, 40.0));
        let e = in_range("control_period_s", 1e-300, 1e-6, 1.0).unwrap_err();
        let mut text = Buf([0; 128], 0);
        fmt::write(&mut text, format_args!("{e}")).unwrap();
        assert_eq!(text.as_str(), "control_period_s: is out of range, got 1e-300 (allowed 1e-6 ..= 1.0)");
    }

    /// A fixed buffer to format into without allocating (the crate may be `no_std`).
    struct Buf([u8; 128], usize);

    impl Buf {
        fn as_str(&self) -> &str {
            core::str::from_utf8(&self.0[..self.1]).unwrap()
        }
    }

    impl fmt::Write for Buf {
        fn write_str(&mut self, s: &str) -> fmt::Result {
            let end = self.1 + s.len();
            self.0.get_mut(self.1..end).ok_or(fmt::Error)?.copy_from_slice(s.as_bytes());
            self.1 = end;
            Ok(())
        }
    }
}
