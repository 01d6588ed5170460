//! The identification objective: the model's RMS force error over rig tests (paper eq. 3),
//! `J(θ) = √(1/N Σ (F_meas − F_model(θ))²)` pooled over every sample of every test.

use crate::damper::{Damper, MrDamper, MrDamperParams};

/// Declares the identified vector θ once: each entry is a field of [`MrDamperParams`] (its
/// `[damper]` key) with its search box. The macro gives the names, the box, and the
/// conversions both ways, all in this one order.
macro_rules! identified_parameters {
    ($($field:ident: $lower:expr, $upper:expr;)+) => {
        /// Number of identified parameters.
        pub const PARAMETER_COUNT: usize = [$(stringify!($field)),+].len();

        /// Names of the identified vector θ, in order (the `[damper]` keys they fill).
        pub const PARAMETER_NAMES: [&str; PARAMETER_COUNT] = [$(stringify!($field)),+];

        /// The default search box `(lower, upper)` of each parameter, in θ's order (chosen wide
        /// around the values MODEL.md §2 suggests).
        pub const PARAMETER_BOUNDS: [(f64, f64); PARAMETER_COUNT] = [$(($lower, $upper)),+];

        /// θ of `p`.
        pub fn to_vector(p: &MrDamperParams) -> [f64; PARAMETER_COUNT] {
            [$(p.$field),+]
        }

        /// The damper with θ = `theta` and the other fields (current range, lag) of `template`.
        pub fn from_vector(theta: &[f64; PARAMETER_COUNT], template: &MrDamperParams) -> MrDamperParams {
            let [$($field),+] = *theta;
            MrDamperParams { $($field,)+ ..*template }
        }
    };
}

identified_parameters! {
    alpha_a_npm: 0.0, 60_000.0;
    alpha_b_npm_per_a: 0.0, 120_000.0;
    c0_a_nspm: 10.0, 3_000.0;
    c0_b_nspm_per_a: 0.0, 3_000.0;
    c1_a_nspm: 100.0, 50_000.0;
    c1_b_nspm_per_a: 0.0, 50_000.0;
    beta_per_m2: 1e4, 1e7;
    gamma_per_m2: 1e4, 1e7;
    a_hysteresis: 10.0, 2_000.0;
}

/// Implicit damper steps per sample interval when replaying a test.
pub const SUBSTEPS_PER_SAMPLE: u32 = 2;

/// One rig test: a motion at one constant current with the measured force.
#[derive(Debug, Clone, Copy)]
pub struct RigTest<'a> {
    /// Coil current, A.
    pub current_a: f64,
    /// Sample times, s (strictly increasing).
    pub time_s: &'a [f64],
    /// Relative velocity at each sample, m/s.
    pub velocity_mps: &'a [f64],
    /// Measured force at each sample, N.
    pub force_n: &'a [f64],
}

/// Replays `test` on `damper` from rest, calling `emit(k, model_force_n)` for every sample.
/// Each interval is integrated in [`SUBSTEPS_PER_SAMPLE`] implicit steps at the interval's
/// mean velocity.
pub fn replay(damper: &mut MrDamper, test: &RigTest<'_>, mut emit: impl FnMut(usize, f64)) {
    damper.reset();
    damper.set_current_a(test.current_a);
    let n = test.time_s.len().min(test.velocity_mps.len());
    for k in 0..n {
        let v = test.velocity_mps[k];
        if k > 0 {
            let dt = (test.time_s[k] - test.time_s[k - 1]) / SUBSTEPS_PER_SAMPLE as f64;
            let mean = 0.5 * (test.velocity_mps[k - 1] + v);
            for _ in 0..SUBSTEPS_PER_SAMPLE {
                damper.advance(mean, dt);
            }
        }
        emit(k, damper.force_n(v));
    }
}

/// Pooled RMS force error of `params` over `tests`, N; +∞ for parameters that do not
/// validate (so optimisers reject them) or tests without samples.
pub fn rms_force_error(params: &MrDamperParams, tests: &[RigTest<'_>]) -> f64 {
    let Ok(mut damper) = MrDamper::new(*params) else {
        return f64::INFINITY;
    };
    let (mut sum_sq, mut count) = (0.0, 0usize);
    for test in tests {
        if test.current_a > params.max_current_a || test.current_a < 0.0 {
            return f64::INFINITY;
        }
        replay(&mut damper, test, |k, f| {
            let e = test.force_n[k] - f;
            sum_sq += e * e;
            count += 1;
        });
    }
    if count == 0 {
        return f64::INFINITY;
    }
    let rms = libm::sqrt(sum_sq / count as f64);
    if rms.is_finite() {
        rms
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_round_trip() {
        let p = MrDamperParams::default();
        assert_eq!(from_vector(&to_vector(&p), &p), p);
    }

    #[test]
    fn own_output_has_zero_error_and_perturbation_does_not() {
        let p = MrDamperParams::default();
        let t: [f64; 400] = core::array::from_fn(|k| k as f64 * 1e-3);
        let v: [f64; 400] = core::array::from_fn(|k| 0.2 * libm::cos(core::f64::consts::TAU * 2.0 * t[k]));
        let zeros = [0.0; 400];
        let mut d = MrDamper::new(p).unwrap();
        let probe = RigTest { current_a: 1.5, time_s: &t, velocity_mps: &v, force_n: &zeros };
        let mut out = [0.0; 400];
        replay(&mut d, &probe, |k, x| out[k] = x);
        let test = RigTest { force_n: &out, ..probe };
        assert_eq!(rms_force_error(&p, &[test]), 0.0);
        let worse = MrDamperParams { c0_a_nspm: p.c0_a_nspm * 1.2, ..p };
        assert!(rms_force_error(&worse, &[test]) > 1.0);
        let invalid = MrDamperParams { gamma_per_m2: 1.0, ..p };
        assert_eq!(rms_force_error(&invalid, &[test]), f64::INFINITY);
    }
}
