//! The "true" damper behind the shipped synthetic rig data: Spencer's full phenomenological
//! model, which the identified model simplifies.
//!
//! ```text
//! ẏ = (α z + c0 ẋ + k0 (x − y)) / (c0 + c1)
//! ż = −γ |ẋ − ẏ| z |z| − β (ẋ − ẏ) z² + A (ẋ − ẏ)
//! F = c1 ẏ + k1 (x − x0)
//! ```
//!
//! It adds the stiffness `k0`, the accumulator stiffness `k1` and preload (through `x0`) that
//! the identified model omits. Integrated with explicit RK4 at a tiny step: data generation is
//! offline, so the reference is chosen for accuracy, not speed.

use crate::damper::MrDamperParams;
use crate::error::{non_negative, positive, ParamError};

/// Parameters of the full Spencer model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpencerParams {
    /// The current-dependent α, c0, c1 and the Bouc–Wen β, γ, A (n = 2).
    pub core: MrDamperParams,
    /// Stiffness in series with c0 at high velocity, N/m.
    pub k0_npm: f64,
    /// Accumulator stiffness, N/m.
    pub k1_npm: f64,
    /// Accumulator initial displacement (preload `−k1 x0`), m.
    pub x0_m: f64,
}

impl SpencerParams {
    /// Validates the core parameters and the stiffnesses.
    pub fn validate(self) -> Result<Self, ParamError> {
        self.core.validate()?;
        non_negative("k0_npm", self.k0_npm)?;
        non_negative("k1_npm", self.k1_npm)?;
        crate::error::in_range("x0_m", self.x0_m, -1.0, 1.0)?;
        Ok(self)
    }
}

/// One rig test: a constant current under the motion `x(t) = amplitude sin(2π f t)`, and how it
/// is integrated and sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinusoidTest {
    /// The constant current, A.
    pub current_a: f64,
    /// Amplitude of the displacement, m.
    pub amplitude_m: f64,
    /// Frequency of the displacement, Hz.
    pub frequency_hz: f64,
    /// Recorded duration, s (after the pre-roll).
    pub duration_s: f64,
    /// Period between reported samples, s.
    pub sample_period_s: f64,
    /// Unrecorded motion before the recording starts, s.
    pub preroll_s: f64,
    /// Integration step, s.
    pub step_s: f64,
}

/// Force (N) of the Spencer model under `test`: integrated at `step_s`, reported every
/// `sample_period_s` after `preroll_s` of unrecorded motion, through `emit(t_s, x_m, v_mps,
/// force_n)` with `t` counted from the end of the pre-roll.
pub fn sinusoid_test(
    params: &SpencerParams,
    test: &SinusoidTest,
    mut emit: impl FnMut(f64, f64, f64, f64),
) -> Result<(), ParamError> {
    let p = params.validate()?;
    let SinusoidTest { current_a, amplitude_m, frequency_hz, duration_s, sample_period_s, preroll_s, step_s } = *test;
    crate::error::in_range("current_a", current_a, 0.0, p.core.max_current_a)?;
    positive("amplitude_m", amplitude_m)?;
    positive("frequency_hz", frequency_hz)?;
    non_negative("duration_s", duration_s)?;
    positive("sample_period_s", sample_period_s)?;
    non_negative("preroll_s", preroll_s)?;
    positive("step_s", step_s)?;
    let k = p.core.coefficients(current_a);
    let (alpha, c0, c1) = (k.alpha_npm, k.c0_nspm, k.c1_nspm);
    let (beta, gamma, a) = (p.core.beta_per_m2, p.core.gamma_per_m2, p.core.a_hysteresis);
    let w = core::f64::consts::TAU * frequency_hz;
    let x_at = |t: f64| amplitude_m * libm::sin(w * t);
    let v_at = |t: f64| amplitude_m * w * libm::cos(w * t);
    let y_rate = |t: f64, y: f64, z: f64| (alpha * z + c0 * v_at(t) + p.k0_npm * (x_at(t) - y)) / (c0 + c1);
    let rates = |t: f64, y: f64, z: f64| {
        let yd = y_rate(t, y, z);
        let u = v_at(t) - yd;
        (yd, -gamma * libm::fabs(u) * z * libm::fabs(z) - beta * u * z * z + a * u)
    };
    let force = |t: f64, y: f64, z: f64| c1 * y_rate(t, y, z) + p.k1_npm * (x_at(t) - p.x0_m);
    let t_start = -preroll_s;
    let total_steps = libm::ceil((duration_s + preroll_s) / step_s) as u64;
    let samples_every = libm::round(sample_period_s / step_s).max(1.0) as u64;
    let (mut y, mut z) = (x_at(t_start), 0.0);
    for s in 0..=total_steps {
        let t = t_start + s as f64 * step_s;
        let since_start = t - 0.0;
        let recorded = since_start >= -0.5 * step_s;
        if recorded {
            let k_rec = libm::round(since_start / step_s) as u64;
            if k_rec.is_multiple_of(samples_every) {
                emit(t, x_at(t), v_at(t), force(t, y, z));
            }
        }
        let h = step_s;
        let (a1, b1) = rates(t, y, z);
        let (a2, b2) = rates(t + 0.5 * h, y + 0.5 * h * a1, z + 0.5 * h * b1);
        let (a3, b3) = rates(t + 0.5 * h, y + 0.5 * h * a2, z + 0.5 * h * b2);
        let (a4, b4) = rates(t + h, y + h * a3, z + h * b3);
        y += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        z += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_stiffness_it_matches_the_simplified_model() {
        use crate::damper::{Damper, MrDamper};
        let core = MrDamperParams::default();
        let p = SpencerParams { core, k0_npm: 0.0, k1_npm: 0.0, x0_m: 0.0 };
        let (mut last_t, mut last_f) = (0.0, 0.0);
        let test = SinusoidTest {
            current_a: 2.0,
            amplitude_m: 0.01,
            frequency_hz: 2.0,
            duration_s: 0.5,
            sample_period_s: 1e-3,
            preroll_s: 0.5,
            step_s: 1e-6,
        };
        sinusoid_test(&p, &test, |t, _, _, f| {
            last_t = t;
            last_f = f;
        })
        .unwrap();
        // The simplified model over the same motion (pre-roll included) ends at the same force.
        let mut d = MrDamper::new(core).unwrap();
        d.set_current_a(2.0);
        let w = core::f64::consts::TAU * 2.0;
        let h = 1e-5;
        let mut t = -0.5;
        while t < last_t - 1e-12 {
            d.advance(0.01 * w * libm::cos(w * (t + 0.5 * h)), h);
            t += h;
        }
        let f = d.force_n(0.01 * w * libm::cos(w * last_t));
        assert!((f - last_f).abs() < 2.0, "{f} vs {last_f}");
    }
}
