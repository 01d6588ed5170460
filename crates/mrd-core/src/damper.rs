//! Dampers behind one trait: the modified phenomenological MR damper (Spencer's model without
//! its stiffness elements, MODEL.md §2), a linear passive damper and an ideal variable linear
//! damper.
//!
//! The trait is shaped for the split integrator of [`crate::integrate`]: the force is an
//! explicit function of the relative velocity and the damper's internal state, and the internal
//! state is advanced separately by an unconditionally stable implicit step, so the stiff
//! hysteresis equation never limits the step size.

use crate::error::{non_negative, positive, ParamError, ParamErrorKind};

/// A damper between body and wheel. Sign convention: relative velocity `ẋ = ż_s − ż_u`; the
/// returned force acts downward on the body and upward on the wheel (it resists `ẋ`).
pub trait Damper {
    /// Commands a coil current, A. Callers clip it to `0 ..= max_current_a()`.
    fn set_current_a(&mut self, current_a: f64);
    /// Current the damper is responding to now (after any actuator lag), A.
    fn effective_current_a(&self) -> f64;
    /// Largest current the damper accepts, A.
    fn max_current_a(&self) -> f64;
    /// Force at relative velocity `rel_velocity_mps` with the present internal state, N.
    fn force_n(&self, rel_velocity_mps: f64) -> f64;
    /// Advances the internal state (hysteresis, current lag) over `dt_s` at constant relative
    /// velocity. Stable for any `dt_s`.
    fn advance(&mut self, rel_velocity_mps: f64, dt_s: f64);
    /// Returns the internal state to rest (no hysteresis, zero current).
    fn reset(&mut self);

    /// Internal (hysteresis) state, for explicit reference integrators.
    fn internal_state(&self) -> f64 {
        0.0
    }
    /// Sets the internal state, for explicit reference integrators.
    fn set_internal_state(&mut self, _state: f64) {}
    /// Time derivative of the internal state at `rel_velocity_mps`, for explicit integrators.
    fn internal_rate(&self, _state: f64, _rel_velocity_mps: f64) -> f64 {
        0.0
    }
    /// Advances only the current lag over `dt_s` (explicit reference integrators).
    fn advance_current(&mut self, _dt_s: f64) {}
}

impl<T: Damper + ?Sized> Damper for &mut T {
    fn set_current_a(&mut self, current_a: f64) {
        (**self).set_current_a(current_a)
    }
    fn effective_current_a(&self) -> f64 {
        (**self).effective_current_a()
    }
    fn max_current_a(&self) -> f64 {
        (**self).max_current_a()
    }
    fn force_n(&self, v: f64) -> f64 {
        (**self).force_n(v)
    }
    fn advance(&mut self, v: f64, dt_s: f64) {
        (**self).advance(v, dt_s)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn internal_state(&self) -> f64 {
        (**self).internal_state()
    }
    fn set_internal_state(&mut self, s: f64) {
        (**self).set_internal_state(s)
    }
    fn internal_rate(&self, s: f64, v: f64) -> f64 {
        (**self).internal_rate(s, v)
    }
    fn advance_current(&mut self, dt_s: f64) {
        (**self).advance_current(dt_s)
    }
}

/// Linear passive damper `F = c ẋ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearDamper {
    damping_nspm: f64,
}

impl LinearDamper {
    /// A damper of coefficient `damping_nspm` (N·s/m, ≥ 0).
    pub fn new(damping_nspm: f64) -> Result<Self, ParamError> {
        Ok(Self { damping_nspm: non_negative("passive_damping_nspm", damping_nspm)? })
    }
    /// Damping coefficient, N·s/m.
    pub fn damping_nspm(&self) -> f64 {
        self.damping_nspm
    }
}

impl Damper for LinearDamper {
    fn set_current_a(&mut self, _current_a: f64) {}
    fn effective_current_a(&self) -> f64 {
        0.0
    }
    fn max_current_a(&self) -> f64 {
        0.0
    }
    fn force_n(&self, v: f64) -> f64 {
        self.damping_nspm * v
    }
    fn advance(&mut self, _v: f64, _dt_s: f64) {}
    fn reset(&mut self) {}
}

/// Ideal variable linear damper: `F = c(I) ẋ` with `c` linear in the command from `c_min` at
/// 0 A to `c_max` at `max_current_a`. The paper-style Skyhook baseline runs on it, with
/// `c_min`/`c_max` taken from the MR damper's `c_eq(I)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VariableLinearDamper {
    min_damping_nspm: f64,
    max_damping_nspm: f64,
    max_current_a: f64,
    current_a: f64,
}

impl VariableLinearDamper {
    /// `0 ≤ c_min ≤ c_max`, `max_current_a > 0`.
    pub fn new(min_damping_nspm: f64, max_damping_nspm: f64, max_current_a: f64) -> Result<Self, ParamError> {
        non_negative("min_damping_nspm", min_damping_nspm)?;
        non_negative("max_damping_nspm", max_damping_nspm)?;
        positive("max_current_a", max_current_a)?;
        if max_damping_nspm < min_damping_nspm {
            return Err(ParamError::new("max_damping_nspm", ParamErrorKind::Inconsistent, max_damping_nspm));
        }
        Ok(Self { min_damping_nspm, max_damping_nspm, max_current_a, current_a: 0.0 })
    }
    /// Damping at command `current_a`, N·s/m.
    pub fn damping_nspm(&self, current_a: f64) -> f64 {
        self.min_damping_nspm + (self.max_damping_nspm - self.min_damping_nspm) * current_a / self.max_current_a
    }
    /// Command that gives damping `c_nspm` (clipped to the range), A.
    pub fn current_for_damping_a(&self, c_nspm: f64) -> f64 {
        let span = self.max_damping_nspm - self.min_damping_nspm;
        if span <= 0.0 {
            return 0.0;
        }
        ((c_nspm - self.min_damping_nspm) / span * self.max_current_a).clamp(0.0, self.max_current_a)
    }
}

impl Damper for VariableLinearDamper {
    fn set_current_a(&mut self, current_a: f64) {
        self.current_a = current_a;
    }
    fn effective_current_a(&self) -> f64 {
        self.current_a
    }
    fn max_current_a(&self) -> f64 {
        self.max_current_a
    }
    fn force_n(&self, v: f64) -> f64 {
        self.damping_nspm(self.current_a) * v
    }
    fn advance(&mut self, _v: f64, _dt_s: f64) {}
    fn reset(&mut self) {
        self.current_a = 0.0;
    }
}

/// Parameters of the modified phenomenological MR damper, MODEL.md §2:
///
/// ```text
/// ẏ = (α z + c0 ẋ) / (c0 + c1)
/// ż = −γ |ẋ − ẏ| z |z| − β (ẋ − ẏ) z² + A (ẋ − ẏ)        (n = 2)
/// F = c1 ẏ
/// α = α_a + α_b I,  c0 = c0_a + c0_b I,  c1 = c1_a + c1_b I
/// ```
///
/// The defaults are the identification of the shipped synthetic rig data:
/// `mrd identify --data python/mrd/data/mr_damper_rig.csv --algorithm mrfo --budget 4000 --population 30
/// --seed 1` (RMS force error 30.5 N, 1.95 % of the largest measured force; `tests/test_identify.py`
/// re-runs it and checks these values to the bit). They size the damper to the default car
/// as MODEL.md §2 asks: `F_y(0 A)` ≈ 80 N, `c_eq(0 A)` ≈ 300 N·s/m, `F_y(3 A)` ≈ 830 N,
/// `c_eq(3 A)` ≈ 1 840 N·s/m ≈ 1.23 c_s.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MrDamperParams {
    /// α at 0 A, N/m.
    pub alpha_a_npm: f64,
    /// Slope of α with current, N/(m·A).
    pub alpha_b_npm_per_a: f64,
    /// c0 at 0 A (high-velocity viscous damping), N·s/m.
    pub c0_a_nspm: f64,
    /// Slope of c0 with current, N·s/(m·A).
    pub c0_b_nspm_per_a: f64,
    /// c1 at 0 A (low-velocity roll-off damping), N·s/m.
    pub c1_a_nspm: f64,
    /// Slope of c1 with current, N·s/(m·A).
    pub c1_b_nspm_per_a: f64,
    /// Bouc–Wen β, 1/m².
    pub beta_per_m2: f64,
    /// Bouc–Wen γ, 1/m².
    pub gamma_per_m2: f64,
    /// Bouc–Wen A, dimensionless.
    pub a_hysteresis: f64,
    /// Largest coil current, A.
    pub max_current_a: f64,
    /// First-order lag of the coil current, s (0 = none).
    pub current_lag_s: f64,
}

impl Default for MrDamperParams {
    fn default() -> Self {
        Self {
            alpha_a_npm: 18_601.268_042_558_517,
            alpha_b_npm_per_a: 62_351.748_666_910_11,
            c0_a_nspm: 310.532_441_915_706_3,
            c0_b_nspm_per_a: 552.489_044_753_931_5,
            c1_a_nspm: 7_250.790_627_100_446,
            c1_b_nspm_per_a: 8_871.551_938_598_004,
            beta_per_m2: 2_716_338.341_627_827_4,
            gamma_per_m2: 9_513_713.828_058_373,
            a_hysteresis: 235.238_240_657_492_55,
            max_current_a: 3.0,
            current_lag_s: 0.0,
        }
    }
}

/// Coefficients of the model at one current.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MrCoefficients {
    /// α, N/m.
    pub alpha_npm: f64,
    /// c0, N·s/m.
    pub c0_nspm: f64,
    /// c1, N·s/m.
    pub c1_nspm: f64,
}

impl MrDamperParams {
    /// Validates every field; the coefficients must stay physical over `0 ..= max_current_a`.
    pub fn validate(self) -> Result<Self, ParamError> {
        non_negative("alpha_a_npm", self.alpha_a_npm)?;
        non_negative("alpha_b_npm_per_a", self.alpha_b_npm_per_a)?;
        positive("c0_a_nspm", self.c0_a_nspm)?;
        non_negative("c0_b_nspm_per_a", self.c0_b_nspm_per_a)?;
        positive("c1_a_nspm", self.c1_a_nspm)?;
        non_negative("c1_b_nspm_per_a", self.c1_b_nspm_per_a)?;
        non_negative("beta_per_m2", self.beta_per_m2)?;
        non_negative("gamma_per_m2", self.gamma_per_m2)?;
        positive("a_hysteresis", self.a_hysteresis)?;
        positive("max_current_a", self.max_current_a)?;
        non_negative("current_lag_s", self.current_lag_s)?;
        if self.beta_per_m2 + self.gamma_per_m2 <= 0.0 {
            return Err(ParamError::new("gamma_per_m2", ParamErrorKind::Inconsistent, self.gamma_per_m2));
        }
        // γ < β lets |z| grow without bound once it passes sqrt(A/(β−γ)) against the motion.
        if self.gamma_per_m2 < self.beta_per_m2 {
            return Err(ParamError::new("gamma_per_m2", ParamErrorKind::Inconsistent, self.gamma_per_m2));
        }
        Ok(self)
    }

    /// Coefficients at `current_a`.
    pub fn coefficients(&self, current_a: f64) -> MrCoefficients {
        MrCoefficients {
            alpha_npm: self.alpha_a_npm + self.alpha_b_npm_per_a * current_a,
            c0_nspm: self.c0_a_nspm + self.c0_b_nspm_per_a * current_a,
            c1_nspm: self.c1_a_nspm + self.c1_b_nspm_per_a * current_a,
        }
    }

    /// Post-yield value of the hysteresis variable, `(A / (β + γ))^(1/2)`, m.
    pub fn yield_hysteresis_m(&self) -> f64 {
        libm::sqrt(self.a_hysteresis / (self.beta_per_m2 + self.gamma_per_m2))
    }

    /// Equivalent post-yield viscous damping `c0 c1 / (c0 + c1)` at `current_a`, N·s/m.
    pub fn equivalent_damping_nspm(&self, current_a: f64) -> f64 {
        let k = self.coefficients(current_a);
        k.c0_nspm * k.c1_nspm / (k.c0_nspm + k.c1_nspm)
    }

    /// Post-yield force offset `c1 α z_u / (c0 + c1)` at `current_a`, N.
    pub fn yield_force_n(&self, current_a: f64) -> f64 {
        let k = self.coefficients(current_a);
        k.c1_nspm * k.alpha_npm * self.yield_hysteresis_m() / (k.c0_nspm + k.c1_nspm)
    }

    /// Smallest current whose `c_eq` reaches `c_nspm`, clipped to `0 ..= max_current_a`, A.
    /// `c_eq(I)` is non-decreasing because every slope is ≥ 0, so the inverse is a root of
    /// `c0(I) c1(I) − c (c0(I) + c1(I)) = 0`.
    pub fn current_for_damping_a(&self, c_nspm: f64) -> f64 {
        if c_nspm.is_nan() || c_nspm <= self.equivalent_damping_nspm(0.0) {
            return 0.0;
        }
        if c_nspm >= self.equivalent_damping_nspm(self.max_current_a) {
            return self.max_current_a;
        }
        let (c0a, c0b, c1a, c1b) = (self.c0_a_nspm, self.c0_b_nspm_per_a, self.c1_a_nspm, self.c1_b_nspm_per_a);
        let qa = c0b * c1b;
        let qb = c0a * c1b + c0b * c1a - c_nspm * (c0b + c1b);
        let qc = c0a * c1a - c_nspm * (c0a + c1a); // < 0 here
        let root = if qa > 0.0 {
            // Stable form of the positive root (qc < 0 < qa gives one positive root).
            let disc = libm::sqrt(qb * qb - 4.0 * qa * qc);
            if qb >= 0.0 {
                -2.0 * qc / (qb + disc)
            } else {
                (disc - qb) / (2.0 * qa)
            }
        } else {
            -qc / qb
        };
        root.clamp(0.0, self.max_current_a)
    }
}

impl MrDamperParams {
    /// Post-yield force magnitude `c_eq(I) |v| + F_y(I)` at `current_a` and suspension velocity
    /// `rel_mps` (MODEL.md §2: above yield `F ≈ c_eq(I) ẋ + F_y(I) sgn(ẋ)`), N.
    pub fn post_yield_force_n(&self, current_a: f64, rel_mps: f64) -> f64 {
        self.equivalent_damping_nspm(current_a) * libm::fabs(rel_mps) + self.yield_force_n(current_a)
    }

    /// Smallest current whose post-yield force at `rel_mps` reaches `force_n`, clipped to
    /// `0 ..= max_current_a`, A; 0 A when the force is not dissipative (`force_n · rel_mps ≤ 0`)
    /// or NaN. `(c0 + c1) (c_eq |v| + F_y − |F|) = c0 c1 |v| + c1 α z_u − |F| (c0 + c1)` is a
    /// quadratic in `I` (every coefficient is affine in `I`), solved in closed form.
    pub fn current_for_force_a(&self, force_n: f64, rel_mps: f64) -> f64 {
        let product = force_n * rel_mps;
        if product.is_nan() || product <= 0.0 {
            return 0.0;
        }
        let (t, s, zu) = (libm::fabs(force_n), libm::fabs(rel_mps), self.yield_hysteresis_m());
        if t <= self.post_yield_force_n(0.0, rel_mps) {
            return 0.0;
        }
        if t >= self.post_yield_force_n(self.max_current_a, rel_mps) {
            return self.max_current_a;
        }
        let (a0, b0, a1, b1) = (self.c0_a_nspm, self.c0_b_nspm_per_a, self.c1_a_nspm, self.c1_b_nspm_per_a);
        let (aa, ba) = (self.alpha_a_npm, self.alpha_b_npm_per_a);
        let qa = s * b0 * b1 + zu * b1 * ba;
        let qb = s * (a0 * b1 + b0 * a1) + zu * (a1 * ba + b1 * aa) - t * (b0 + b1);
        let qc = s * a0 * a1 + zu * a1 * aa - t * (a0 + a1); // < 0 here
        let root = if qa > 0.0 {
            let disc = libm::sqrt((qb * qb - 4.0 * qa * qc).max(0.0));
            if qb >= 0.0 {
                -2.0 * qc / (qb + disc)
            } else {
                (disc - qb) / (2.0 * qa)
            }
        } else if qb > 0.0 {
            -qc / qb
        } else {
            self.max_current_a
        };
        if root.is_nan() {
            return self.max_current_a;
        }
        root.clamp(0.0, self.max_current_a)
    }
}

/// The MR damper model with its state: hysteresis variable `z` and effective current.
/// Two dampers are equal when their parameters and state are (the lag cache is not compared).
#[derive(Debug, Clone, Copy)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MrDamper {
    params: MrDamperParams,
    coeff: MrCoefficients,
    /// `1 / (c0 + c1)` at the effective current, 1/(N·s/m).
    inv_c_sum: f64,
    /// `z_u`, cached, m.
    zu_m: f64,
    hysteresis_m: f64,
    commanded_current_a: f64,
    effective_current_a: f64,
    /// The step `lag_decay` was computed for, s; 0 until the first lagged step (and in a
    /// deserialised damper: a cache, not state, so it is not saved).
    #[cfg_attr(feature = "serde", serde(skip))]
    lag_step_s: f64,
    /// `exp(−lag_step_s / current_lag_s)` when `lag_step_s > 0`: every step of a run has the
    /// same length, so the lag's exponential is computed once per step length, not once per
    /// substep (the same value to the bit).
    #[cfg_attr(feature = "serde", serde(skip))]
    lag_decay: f64,
}

impl PartialEq for MrDamper {
    fn eq(&self, other: &Self) -> bool {
        // coeff, inv_c_sum and zu_m follow from params and the effective current.
        self.params == other.params
            && self.hysteresis_m == other.hysteresis_m
            && self.commanded_current_a == other.commanded_current_a
            && self.effective_current_a == other.effective_current_a
    }
}

/// Convergence threshold of the implicit hysteresis solve, relative to `z_u`.
const SOLVE_TOL: f64 = 1e-12;
/// Iterations of plain Newton before the bracketed fallback.
const FAST_NEWTON_ITER: usize = 8;
/// Iteration cap of the bracketed fallback.
const SOLVE_MAX_ITER: usize = 60;
/// L-stable SDIRK2 (Alexander 1977) coefficient `1 − 1/√2`.
const SDIRK_GAMMA: f64 = 1.0 - core::f64::consts::FRAC_1_SQRT_2;

impl MrDamper {
    /// A damper at rest with validated parameters.
    pub fn new(params: MrDamperParams) -> Result<Self, ParamError> {
        let params = params.validate()?;
        let mut d = Self {
            params,
            coeff: params.coefficients(0.0),
            inv_c_sum: 0.0,
            zu_m: params.yield_hysteresis_m(),
            hysteresis_m: 0.0,
            commanded_current_a: 0.0,
            effective_current_a: 0.0,
            lag_step_s: 0.0,
            lag_decay: 0.0,
        };
        d.set_coefficients(0.0);
        Ok(d)
    }

    /// The parameters.
    pub fn params(&self) -> &MrDamperParams {
        &self.params
    }

    /// Hysteresis variable `z`, m.
    pub fn hysteresis_m(&self) -> f64 {
        self.hysteresis_m
    }

    /// `ż` at state `z` and relative velocity `xdot` with the present coefficients.
    #[inline]
    fn rate(&self, z: f64, xdot: f64) -> f64 {
        let v = (self.coeff.c1_nspm * xdot - self.coeff.alpha_npm * z) * self.inv_c_sum;
        let p = &self.params;
        p.a_hysteresis * v - p.gamma_per_m2 * libm::fabs(v) * z * libm::fabs(z) - p.beta_per_m2 * v * z * z
    }

    /// `(ż, ∂ż/∂z)` at `z`.
    #[inline]
    fn rate_and_slope(&self, z: f64, xdot: f64) -> (f64, f64) {
        let v = (self.coeff.c1_nspm * xdot - self.coeff.alpha_npm * z) * self.inv_c_sum;
        let dv = -self.coeff.alpha_npm * self.inv_c_sum;
        let p = &self.params;
        let (av, az) = (libm::fabs(v), libm::fabs(z));
        let sv = if v >= 0.0 { 1.0 } else { -1.0 };
        let g = p.a_hysteresis - p.gamma_per_m2 * sv * z * az - p.beta_per_m2 * z * z;
        let df = dv * g - 2.0 * p.gamma_per_m2 * av * az - 2.0 * p.beta_per_m2 * v * z;
        (v * g, df)
    }

    /// Solves `z = base + h ż(z)` (one backward-Euler stage). Plain Newton from `guess`
    /// converges in 2–3 iterations in practice; if it does not, a bracketed Newton–bisection
    /// takes over, which converges for any `h`.
    #[inline]
    fn solve_stage(&self, base: f64, h: f64, xdot: f64, guess: f64) -> f64 {
        let tol = SOLVE_TOL * self.zu_m;
        let mut z = guess;
        for _ in 0..FAST_NEWTON_ITER {
            let (f, df) = self.rate_and_slope(z, xdot);
            let dr = 1.0 - h * df;
            let step = (z - base - h * f) / dr;
            z -= step;
            if libm::fabs(step) <= tol {
                return z;
            }
            if dr.is_nan() || dr <= 0.0 || !z.is_finite() {
                break;
            }
        }
        self.solve_stage_bracketed(base, h, xdot, guess)
    }

    /// The safe path of [`Self::solve_stage`]: brackets the root, then Newton steps that stay in
    /// the bracket, bisection otherwise.
    #[cold]
    fn solve_stage_bracketed(&self, base: f64, h: f64, xdot: f64, guess: f64) -> f64 {
        let tol = SOLVE_TOL * self.zu_m;
        let residual = |z: f64| z - base - h * self.rate(z, xdot);
        // R is negative below the root and positive above it.
        let r_base = residual(base);
        if r_base == 0.0 {
            return base;
        }
        let dir = if r_base < 0.0 { 1.0 } else { -1.0 };
        let mut step = libm::fabs(h * self.rate(base, xdot)).max(tol);
        let mut far = base + dir * step;
        let mut found = false;
        for _ in 0..64 {
            if residual(far) * dir > 0.0 {
                found = true;
                break;
            }
            step *= 2.0;
            far = base + dir * step;
        }
        if !found {
            return far;
        }
        let (mut lo, mut hi) = if dir > 0.0 { (base, far) } else { (far, base) };
        let mut z = guess.clamp(lo, hi);
        for _ in 0..SOLVE_MAX_ITER {
            let (f, df) = self.rate_and_slope(z, xdot);
            let r = z - base - h * f;
            if r < 0.0 {
                lo = z;
            } else {
                hi = z;
            }
            let dr = 1.0 - h * df;
            let mut next = if dr > 0.0 { z - r / dr } else { f64::NAN };
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if libm::fabs(next - z) <= tol || hi - lo <= tol {
                return next;
            }
            z = next;
        }
        z
    }

    fn update_current(&mut self, dt_s: f64) {
        let tau = self.params.current_lag_s;
        self.effective_current_a = if tau > 0.0 {
            if dt_s != self.lag_step_s {
                self.lag_step_s = dt_s;
                self.lag_decay = libm::exp(-dt_s / tau);
            }
            let decay = self.lag_decay;
            self.commanded_current_a + (self.effective_current_a - self.commanded_current_a) * decay
        } else {
            self.commanded_current_a
        };
        self.set_coefficients(self.effective_current_a);
    }

    fn set_coefficients(&mut self, current_a: f64) {
        self.coeff = self.params.coefficients(current_a);
        self.inv_c_sum = 1.0 / (self.coeff.c0_nspm + self.coeff.c1_nspm);
    }
}

impl Damper for MrDamper {
    fn set_current_a(&mut self, current_a: f64) {
        self.commanded_current_a = current_a;
        if self.params.current_lag_s <= 0.0 {
            self.update_current(0.0);
        }
    }
    fn effective_current_a(&self) -> f64 {
        self.effective_current_a
    }
    fn max_current_a(&self) -> f64 {
        self.params.max_current_a
    }
    #[inline]
    fn force_n(&self, xdot: f64) -> f64 {
        let MrCoefficients { alpha_npm, c0_nspm, c1_nspm } = self.coeff;
        c1_nspm * (alpha_npm * self.hysteresis_m + c0_nspm * xdot) * self.inv_c_sum
    }
    /// One L-stable SDIRK2 step of the hysteresis equation (second order, stiffly accurate),
    /// then the exact update of the current lag.
    fn advance(&mut self, xdot: f64, dt_s: f64) {
        let z0 = self.hysteresis_m;
        let hg = SDIRK_GAMMA * dt_s;
        let y1 = self.solve_stage(z0, hg, xdot, z0);
        let k1 = (y1 - z0) / hg;
        let base2 = z0 + (1.0 - SDIRK_GAMMA) * dt_s * k1;
        let z1 = self.solve_stage(base2, hg, xdot, y1 + (y1 - z0));
        // |z| ≤ z_u is invariant for the exact flow (γ ≥ β); very long steps can overshoot it
        // by a fraction of a percent, so project back onto it.
        let zu = self.zu_m;
        self.hysteresis_m = if libm::fabs(z0) <= zu { z1.clamp(-zu, zu) } else { z1 };
        if self.params.current_lag_s > 0.0 {
            self.update_current(dt_s);
        }
    }
    fn reset(&mut self) {
        self.hysteresis_m = 0.0;
        self.commanded_current_a = 0.0;
        self.effective_current_a = 0.0;
        self.set_coefficients(0.0);
    }
    fn internal_state(&self) -> f64 {
        self.hysteresis_m
    }
    fn set_internal_state(&mut self, state: f64) {
        self.hysteresis_m = state;
    }
    fn internal_rate(&self, state: f64, xdot: f64) -> f64 {
        self.rate(state, xdot)
    }
    fn advance_current(&mut self, dt_s: f64) {
        if self.params.current_lag_s > 0.0 {
            self.update_current(dt_s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lag_follows_its_exact_update_whatever_the_step_lengths() {
        // The cached exp(−dt/τ) gives the closed-form update to the bit, also when the step
        // length changes, and a copy (which carries the cache) or an equal damper built anew
        // (which has none) continues identically.
        let params = MrDamperParams { current_lag_s: 0.012, ..Default::default() };
        let mut d = MrDamper::new(params).unwrap();
        d.set_current_a(2.5);
        let mut expected = 0.0_f64;
        for (k, dt) in [5e-4, 5e-4, 5e-4, 1e-3, 1e-3, 5e-4, 2.5e-4].into_iter().enumerate() {
            d.advance(0.1, dt);
            expected = 2.5 + (expected - 2.5) * libm::exp(-dt / 0.012);
            assert_eq!(d.effective_current_a().to_bits(), expected.to_bits(), "step {k}");
            let mut copy = d;
            let mut fresh = MrDamper::new(params).unwrap();
            fresh.set_current_a(2.5);
            fresh.effective_current_a = d.effective_current_a;
            fresh.set_coefficients(d.effective_current_a);
            fresh.hysteresis_m = d.hysteresis_m;
            assert_eq!(fresh, d);
            copy.advance(-0.2, 7.5e-4);
            fresh.advance(-0.2, 7.5e-4);
            assert_eq!(copy, fresh);
        }
    }

    #[test]
    fn default_is_sized_for_the_default_car() {
        let p = MrDamperParams::default().validate().unwrap();
        assert!(p.yield_force_n(0.0) < 100.0);
        let c0 = p.equivalent_damping_nspm(0.0);
        assert!((200.0..=500.0).contains(&c0), "{c0}");
        let fy3 = p.yield_force_n(3.0);
        assert!((500.0..=1000.0).contains(&fy3), "{fy3}");
        let c3 = p.equivalent_damping_nspm(3.0) / 1500.0;
        assert!((1.1..=1.5).contains(&c3), "{c3}");
    }

    #[test]
    fn rejects_bad_params() {
        let bad = MrDamperParams { c0_a_nspm: -1.0, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().field, "c0_a_nspm");
        let bad = MrDamperParams { beta_per_m2: f64::NAN, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().kind, ParamErrorKind::NotFinite);
        let bad = MrDamperParams { gamma_per_m2: 1.0, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().field, "gamma_per_m2");
        assert!(VariableLinearDamper::new(10.0, 5.0, 3.0).is_err());
        assert!(LinearDamper::new(-1.0).is_err());
    }

    #[test]
    fn inverse_of_equivalent_damping() {
        let p = MrDamperParams::default();
        for i in 0..=30 {
            let current = i as f64 * 0.1;
            let c = p.equivalent_damping_nspm(current);
            let back = p.current_for_damping_a(c);
            assert!((back - current).abs() < 1e-9, "{current} -> {c} -> {back}");
        }
        assert_eq!(p.current_for_damping_a(0.0), 0.0);
        assert_eq!(p.current_for_damping_a(f64::NAN), 0.0);
        assert_eq!(p.current_for_damping_a(1e9), 3.0);
    }

    #[test]
    fn hysteresis_saturates_at_yield_value() {
        let mut d = MrDamper::new(MrDamperParams::default()).unwrap();
        d.set_current_a(2.0);
        for _ in 0..1000 {
            d.advance(0.2, 1e-3);
        }
        let zu = d.params().yield_hysteresis_m();
        assert!((d.hysteresis_m() / zu - 1.0).abs() < 1e-3, "{} vs {zu}", d.hysteresis_m());
        // Post-yield force ≈ c_eq ẋ + F_y.
        let want = d.params().equivalent_damping_nspm(2.0) * 0.2 + d.params().yield_force_n(2.0);
        assert!((d.force_n(0.2) / want - 1.0).abs() < 2e-2, "{} vs {want}", d.force_n(0.2));
    }

    #[test]
    fn implicit_step_is_stable_for_huge_steps() {
        let mut d = MrDamper::new(MrDamperParams::default()).unwrap();
        d.set_current_a(3.0);
        let zu = d.params().yield_hysteresis_m();
        for k in 0..2000 {
            let v = if k % 2 == 0 { 5.0 } else { -5.0 };
            d.advance(v, 0.01);
            assert!(d.hysteresis_m().is_finite());
            assert!(d.hysteresis_m().abs() <= zu * 1.000_001, "{} vs {zu}", d.hysteresis_m());
        }
    }

    #[test]
    fn implicit_step_matches_fine_explicit_integration() {
        let p = MrDamperParams { current_lag_s: 0.0, ..Default::default() };
        let mut coarse = MrDamper::new(p).unwrap();
        let mut fine = MrDamper::new(p).unwrap();
        coarse.set_current_a(1.5);
        fine.set_current_a(1.5);
        let xdot = |t: f64| 0.1 * libm::cos(core::f64::consts::TAU * 2.0 * t);
        let h = 1e-4;
        let sub = 1000;
        for k in 0..2000 {
            let t = k as f64 * h;
            coarse.advance(xdot(t + 0.5 * h), h);
            for j in 0..sub {
                let tt = t + (j as f64 + 0.5) * h / sub as f64;
                let z = fine.internal_state();
                let rate = fine.internal_rate(z, xdot(tt));
                fine.set_internal_state(z + h / sub as f64 * rate);
            }
        }
        let zu = p.yield_hysteresis_m();
        assert!((coarse.hysteresis_m() - fine.hysteresis_m()).abs() < 1e-3 * zu);
    }

    #[test]
    fn current_lag_is_first_order() {
        let p = MrDamperParams { current_lag_s: 0.01, ..Default::default() };
        let mut d = MrDamper::new(p).unwrap();
        d.set_current_a(3.0);
        d.advance(0.0, 0.01);
        let want = 3.0 * (1.0 - libm::exp(-1.0));
        assert!((d.effective_current_a() - want).abs() < 1e-12);
    }
}
