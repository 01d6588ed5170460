//! Fixed-step time integration of the quarter car with a damper.
//!
//! The default scheme ([`Scheme::Split`]) is a Strang splitting of each substep `h`:
//! a half step of the car with the damper's internal state frozen (explicit midpoint rule; the
//! car alone is not stiff), a full step of the damper's internal state at frozen suspension
//! velocity (the MR damper uses an L-stable SDIRK2 solve of its stiff hysteresis equation),
//! then another half step of the car. It is second order and stable for any substep, so the
//! step is chosen for accuracy, not stability.
//!
//! [`Scheme::Rk4`] is classical explicit RK4 on all states at once. It is only stable for tiny
//! steps with the MR damper (≲ 2·10⁻⁵ s) and serves as the independent reference in tests.
//!
//! The road enters as samples at the control period, linearly interpolated between them; both
//! schemes see exactly the same road input.
//!
//! [`advance_period`] returns the outputs over the period by the trapezoid rule, from the
//! period's start (after its current is applied) and the end of every substep
//! ([`PeriodOutputs`]): the metrics, rewards and planner costs are over those, not over the
//! end-of-period sample alone.

use crate::damper::Damper;
use crate::error::{ParamError, ParamErrorKind};
use crate::quarter_car::{CarState, Outputs, PeriodOutputs, QuarterCarParams};

/// Integration scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Scheme {
    /// Strang splitting with an implicit damper step (default; stable for any step).
    Split,
    /// Explicit RK4 on all states (reference; needs tiny steps with the MR damper).
    Rk4,
}

impl Scheme {
    /// Name in config files (`[sim] integrator`).
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Split => "split",
            Scheme::Rk4 => "rk4",
        }
    }
}

/// Integration step of the default settings, s: 2 substeps per 1 ms control period.
pub const DEFAULT_SUBSTEP_S: f64 = 5e-4;

/// Substeps that keep the default integration step ([`DEFAULT_SUBSTEP_S`]) at another control
/// period: `max(1, round(control_period_s / DEFAULT_SUBSTEP_S))` (half away from zero; a
/// non-finite or non-positive period gives 1). Training runs at other periods and
/// `policy-runner --simulate` use this one rule.
pub fn substeps_for_period(control_period_s: f64) -> u32 {
    let n = libm::round(control_period_s / DEFAULT_SUBSTEP_S);
    if n.is_nan() || n < 1.0 {
        1
    } else if n > 1e6 {
        1_000_000
    } else {
        n as u32
    }
}

/// Validated integrator settings: one control period is divided into `substeps` equal steps.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IntegratorParams {
    /// Scheme.
    pub scheme: Scheme,
    /// Control (and road sample) period, s.
    pub control_period_s: f64,
    /// Integration substeps per control period (≥ 1).
    pub substeps: u32,
}

impl Default for IntegratorParams {
    /// 1 kHz control, 2 substeps of 500 µs (within 0.1 % of the RK4 reference, see
    /// `tests/test_integrate.py`).
    fn default() -> Self {
        Self { scheme: Scheme::Split, control_period_s: 1e-3, substeps: substeps_for_period(1e-3) }
    }
}

impl IntegratorParams {
    /// Checks the period and substep count.
    pub fn validate(self) -> Result<Self, ParamError> {
        crate::error::in_range("control_period_s", self.control_period_s, 1e-6, 1.0)?;
        if self.substeps == 0 || self.substeps > 1_000_000 {
            return Err(ParamError {
                field: "substeps",
                kind: ParamErrorKind::OutOfRange,
                value: self.substeps as f64,
                bounds: (1.0, 1e6),
            });
        }
        Ok(self)
    }

    /// Integration step, s.
    pub fn step_s(&self) -> f64 {
        self.control_period_s / self.substeps as f64
    }
}

/// Advances `state` and `damper` over one control period during which the road moves linearly
/// from `road_start_m` to `road_end_m`; returns the outputs over the period by the trapezoid
/// rule (the start, with the damper's present current, weighs ½, each substep's end 1, the
/// period's end ½).
#[inline]
pub fn advance_period<D: Damper>(
    params: &IntegratorParams,
    car: &QuarterCarParams,
    state: &mut CarState,
    damper: &mut D,
    road_start_m: f64,
    road_end_m: f64,
) -> PeriodOutputs {
    advance_period_observed(params, car, state, damper, road_start_m, road_end_m, |_| {})
}

/// [`advance_period`], also handing `on_substep` the outputs at the end of each substep in
/// order, the last one at the period's end: the signals sampled every integration step
/// ([`IntegratorParams::step_s`]), for what needs more than the period's means, such as the
/// ISO 2631-1 weighting filter ([`crate::ride_quality`]). Sampled only at the period's ends, a
/// current switched every period aliases into the weighted band.
#[inline]
pub fn advance_period_observed<D: Damper>(
    params: &IntegratorParams,
    car: &QuarterCarParams,
    state: &mut CarState,
    damper: &mut D,
    road_start_m: f64,
    road_end_m: f64,
    mut on_substep: impl FnMut(&Outputs),
) -> PeriodOutputs {
    let h = params.step_s();
    let n = params.substeps;
    let road_slope = (road_end_m - road_start_m) / params.control_period_s;
    let road_at = |t: f64| road_start_m + road_slope * t;
    let mut period = PeriodOutputs::default();
    let start_force = damper.force_n(state.deflection_rate_mps());
    period.add(&car.outputs(state, start_force, road_start_m), start_force, 0.5);
    for k in 0..n {
        let t0 = k as f64 * h;
        match params.scheme {
            Scheme::Split => {
                car_midpoint(car, state, damper, h * 0.5, t0, &road_at);
                damper.advance(state.deflection_rate_mps(), h);
                car_midpoint(car, state, damper, h * 0.5, t0 + 0.5 * h, &road_at);
            }
            Scheme::Rk4 => rk4_step(car, state, damper, h, t0, &road_at),
        }
        // The last substep ends exactly on the period's end and its road sample.
        let road_m = if k + 1 == n { road_end_m } else { road_at(t0 + h) };
        let force = damper.force_n(state.deflection_rate_mps());
        let weight = if k + 1 == n { 0.5 } else { 1.0 };
        let outputs = car.outputs(state, force, road_m);
        on_substep(&outputs);
        period.add(&outputs, force, weight);
    }
    period.finish(n)
}

/// Explicit midpoint step of the car alone, damper internal state frozen.
#[inline(always)]
fn car_midpoint<D: Damper>(
    car: &QuarterCarParams,
    state: &mut CarState,
    damper: &D,
    h: f64,
    t0: f64,
    road_at: &impl Fn(f64) -> f64,
) {
    let k1 = car.derivative(state, damper.force_n(state.deflection_rate_mps()), road_at(t0));
    let mid = state.add_scaled(&k1, 0.5 * h);
    let k2 = car.derivative(&mid, damper.force_n(mid.deflection_rate_mps()), road_at(t0 + 0.5 * h));
    *state = state.add_scaled(&k2, h);
}

/// Classical RK4 on (car, damper internal state).
fn rk4_step<D: Damper>(
    car: &QuarterCarParams,
    state: &mut CarState,
    damper: &mut D,
    h: f64,
    t0: f64,
    road_at: &impl Fn(f64) -> f64,
) {
    let z0 = damper.internal_state();
    let mut eval = |s: &CarState, z: f64, t: f64| {
        damper.set_internal_state(z);
        let rel = s.deflection_rate_mps();
        (car.derivative(s, damper.force_n(rel), road_at(t)), damper.internal_rate(z, rel))
    };
    let (k1, l1) = eval(state, z0, t0);
    let (k2, l2) = eval(&state.add_scaled(&k1, 0.5 * h), z0 + 0.5 * h * l1, t0 + 0.5 * h);
    let (k3, l3) = eval(&state.add_scaled(&k2, 0.5 * h), z0 + 0.5 * h * l2, t0 + 0.5 * h);
    let (k4, l4) = eval(&state.add_scaled(&k3, h), z0 + h * l3, t0 + h);
    let sixth = h / 6.0;
    let mut next = *state;
    for (x, (a, (b, (c, d)))) in [
        (&mut next.body_pos_m, (k1.body_pos_m, (k2.body_pos_m, (k3.body_pos_m, k4.body_pos_m)))),
        (&mut next.body_vel_mps, (k1.body_vel_mps, (k2.body_vel_mps, (k3.body_vel_mps, k4.body_vel_mps)))),
        (&mut next.wheel_pos_m, (k1.wheel_pos_m, (k2.wheel_pos_m, (k3.wheel_pos_m, k4.wheel_pos_m)))),
        (&mut next.wheel_vel_mps, (k1.wheel_vel_mps, (k2.wheel_vel_mps, (k3.wheel_vel_mps, k4.wheel_vel_mps)))),
    ] {
        *x += sixth * (a + 2.0 * b + 2.0 * c + d);
    }
    *state = next;
    damper.set_internal_state(z0 + sixth * (l1 + 2.0 * l2 + 2.0 * l3 + l4));
    damper.advance_current(h);
}

#[cfg(test)]
mod tests {

    #[test]
    fn substeps_keep_the_default_step() {
        assert_eq!(substeps_for_period(1e-3), 2);
        assert_eq!(substeps_for_period(5e-3), 10);
        assert_eq!(substeps_for_period(1e-4), 1);
        assert_eq!(substeps_for_period(f64::NAN), 1);
        assert_eq!(substeps_for_period(-1.0), 1);
        assert_eq!(IntegratorParams::default().substeps, 2);
    }

    use super::*;
    use crate::damper::LinearDamper;

    #[test]
    fn rejects_bad_settings() {
        assert!(IntegratorParams { substeps: 0, ..Default::default() }.validate().is_err());
        assert!(IntegratorParams { control_period_s: 0.0, ..Default::default() }.validate().is_err());
    }

    #[test]
    fn free_decay_matches_between_schemes() {
        let car = QuarterCarParams::default();
        let mut a = CarState { body_pos_m: 0.05, ..Default::default() };
        let mut b = a;
        let mut da = LinearDamper::new(1500.0).unwrap();
        let mut db = da;
        let split = IntegratorParams::default();
        let rk4 = IntegratorParams { scheme: Scheme::Rk4, substeps: 100, ..Default::default() };
        for _ in 0..2000 {
            advance_period(&split, &car, &mut a, &mut da, 0.0, 0.0);
            advance_period(&rk4, &car, &mut b, &mut db, 0.0, 0.0);
        }
        assert!((a.body_pos_m - b.body_pos_m).abs() < 1e-6, "{a:?} {b:?}");
        assert!(a.body_pos_m.abs() < 0.05);
    }
}
