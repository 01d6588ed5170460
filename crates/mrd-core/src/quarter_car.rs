//! Two-degree-of-freedom quarter car (MODEL.md §1):
//!
//! ```text
//! m_s z̈_s = −k_s (z_s − z_u) − F_d
//! m_u z̈_u =  k_s (z_s − z_u) + F_d − k_t (z_u − z_r)
//! ```
//!
//! Positions are measured from static equilibrium, positive upward; `F_d` is the damper force
//! (see [`crate::damper::Damper`] for its sign).

use crate::error::{positive, ParamError};

/// Validated quarter-car parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct QuarterCarParams {
    /// Sprung (body) mass of the corner, kg.
    pub sprung_mass_kg: f64,
    /// Unsprung (wheel) mass, kg.
    pub unsprung_mass_kg: f64,
    /// Suspension spring stiffness, N/m.
    pub suspension_stiffness_npm: f64,
    /// Tire vertical stiffness, N/m.
    pub tire_stiffness_npm: f64,
}

impl Default for QuarterCarParams {
    /// The nominal car of MODEL.md §1 (chosen; the paper's Table 3 is lost).
    fn default() -> Self {
        Self {
            sprung_mass_kg: 320.0,
            unsprung_mass_kg: 40.0,
            suspension_stiffness_npm: 22_000.0,
            tire_stiffness_npm: 190_000.0,
        }
    }
}

impl QuarterCarParams {
    /// Checks that every mass and stiffness is finite and positive.
    pub fn new(
        sprung_mass_kg: f64,
        unsprung_mass_kg: f64,
        suspension_stiffness_npm: f64,
        tire_stiffness_npm: f64,
    ) -> Result<Self, ParamError> {
        Ok(Self {
            sprung_mass_kg: positive("sprung_mass_kg", sprung_mass_kg)?,
            unsprung_mass_kg: positive("unsprung_mass_kg", unsprung_mass_kg)?,
            suspension_stiffness_npm: positive("suspension_stiffness_npm", suspension_stiffness_npm)?,
            tire_stiffness_npm: positive("tire_stiffness_npm", tire_stiffness_npm)?,
        })
    }

    /// Re-checks a struct built field by field.
    pub fn validate(self) -> Result<Self, ParamError> {
        Self::new(self.sprung_mass_kg, self.unsprung_mass_kg, self.suspension_stiffness_npm, self.tire_stiffness_npm)
    }

    /// This car with `[m_s, m_u, k_s, k_t]` multiplied by `factors` (a perturbed plant of a
    /// robustness study), checked like [`Self::new`].
    pub fn scaled(&self, factors: [f64; 4]) -> Result<Self, ParamError> {
        Self::new(
            self.sprung_mass_kg * factors[0],
            self.unsprung_mass_kg * factors[1],
            self.suspension_stiffness_npm * factors[2],
            self.tire_stiffness_npm * factors[3],
        )
    }

    /// Time derivative of `state` under damper force `damper_force_n` and road `road_m`.
    #[inline]
    pub fn derivative(&self, state: &CarState, damper_force_n: f64, road_m: f64) -> CarState {
        let spring_n = self.suspension_stiffness_npm * (state.body_pos_m - state.wheel_pos_m);
        let tire_n = self.tire_stiffness_npm * (state.wheel_pos_m - road_m);
        CarState {
            body_pos_m: state.body_vel_mps,
            body_vel_mps: (-spring_n - damper_force_n) / self.sprung_mass_kg,
            wheel_pos_m: state.wheel_vel_mps,
            wheel_vel_mps: (spring_n + damper_force_n - tire_n) / self.unsprung_mass_kg,
        }
    }

    /// The three performance outputs at `state`.
    #[inline]
    pub fn outputs(&self, state: &CarState, damper_force_n: f64, road_m: f64) -> Outputs {
        let deflection = state.body_pos_m - state.wheel_pos_m;
        Outputs {
            body_acc_mps2: (-self.suspension_stiffness_npm * deflection - damper_force_n) / self.sprung_mass_kg,
            suspension_deflection_m: deflection,
            dynamic_tire_load_n: self.tire_stiffness_npm * (state.wheel_pos_m - road_m),
        }
    }
}

/// Positions (m, from static equilibrium) and velocities (m/s) of body and wheel. Also used for
/// time derivatives, where each field holds the rate of the named quantity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CarState {
    /// Body displacement z_s, m.
    pub body_pos_m: f64,
    /// Body velocity ż_s, m/s.
    pub body_vel_mps: f64,
    /// Wheel displacement z_u, m.
    pub wheel_pos_m: f64,
    /// Wheel velocity ż_u, m/s.
    pub wheel_vel_mps: f64,
}

impl CarState {
    /// At rest on a road at height `road_m` (static equilibrium shifted by the road).
    pub fn at_rest_on(road_m: f64) -> Self {
        Self { body_pos_m: road_m, body_vel_mps: 0.0, wheel_pos_m: road_m, wheel_vel_mps: 0.0 }
    }

    /// Relative (suspension) velocity ż_s − ż_u, m/s.
    #[inline]
    pub fn deflection_rate_mps(&self) -> f64 {
        self.body_vel_mps - self.wheel_vel_mps
    }

    /// `self + h · rate`, field by field.
    #[inline]
    pub fn add_scaled(&self, rate: &CarState, h: f64) -> CarState {
        CarState {
            body_pos_m: self.body_pos_m + h * rate.body_pos_m,
            body_vel_mps: self.body_vel_mps + h * rate.body_vel_mps,
            wheel_pos_m: self.wheel_pos_m + h * rate.wheel_pos_m,
            wheel_vel_mps: self.wheel_vel_mps + h * rate.wheel_vel_mps,
        }
    }

    /// True when every field is finite and below `limit` in magnitude (m or m/s): a state
    /// beyond any physical range is treated as diverged.
    pub fn is_bounded(&self, limit: f64) -> bool {
        let ok = |x: f64| x.is_finite() && libm::fabs(x) < limit;
        ok(self.body_pos_m) && ok(self.body_vel_mps) && ok(self.wheel_pos_m) && ok(self.wheel_vel_mps)
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        self.body_pos_m.is_finite()
            && self.body_vel_mps.is_finite()
            && self.wheel_pos_m.is_finite()
            && self.wheel_vel_mps.is_finite()
    }
}

/// Ride and handling outputs at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outputs {
    /// Body acceleration z̈_s, m/s².
    pub body_acc_mps2: f64,
    /// Suspension deflection z_s − z_u, m.
    pub suspension_deflection_m: f64,
    /// Dynamic tire load k_t (z_u − z_r), N.
    pub dynamic_tire_load_n: f64,
}

/// One signal over a control period, by the trapezoid rule over its value at the period's start
/// (after the new current is applied) and at the end of each integrator substep.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeriodSignal {
    /// Mean, in the signal's unit.
    pub mean: f64,
    /// Mean square, in the signal's unit squared.
    pub mean_square: f64,
    /// Mean absolute value, in the signal's unit.
    pub mean_abs: f64,
    /// Largest absolute value, in the signal's unit.
    pub peak_abs: f64,
}

impl PeriodSignal {
    /// Adds one value with its quadrature weight (sums; [`Self::finish`] divides).
    #[inline]
    pub fn add(&mut self, x: f64, weight: f64) {
        let a = libm::fabs(x);
        self.mean += weight * x;
        self.mean_square += weight * x * x;
        self.mean_abs += weight * a;
        if a > self.peak_abs {
            self.peak_abs = a;
        }
    }

    /// The weighted sums over `n` substeps turned into means.
    #[inline]
    pub fn finish(self, n: u32) -> Self {
        let k = 1.0 / f64::from(n.max(1));
        Self { mean: self.mean * k, mean_square: self.mean_square * k, mean_abs: self.mean_abs * k, ..self }
    }
}

/// The ride outputs and the damper force over one control period, by the trapezoid rule over
/// the period's start and the end of each integrator substep: what a continuous-time RMS sees.
/// The end-of-period sample alone misses what happens between samples, and a current switched
/// every period can make that large: learned policies drove their sampled body acceleration far
/// below its true RMS (docs/results.md, fifteenth round). The start is taken after the period's
/// current is applied, so a force step at the period's start is inside the period; the
/// rectangle rule over the substep ends alone was first-order in the substep there. Every
/// metric, reward and planner cost uses this.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeriodOutputs {
    /// Body acceleration z̈_s, m/s².
    pub body_acc_mps2: PeriodSignal,
    /// Suspension deflection z_s − z_u, m.
    pub suspension_deflection_m: PeriodSignal,
    /// Dynamic tire load k_t (z_u − z_r), N.
    pub dynamic_tire_load_n: PeriodSignal,
    /// Damper force, N.
    pub damper_force_n: PeriodSignal,
}

impl PeriodOutputs {
    /// Adds the outputs and force at one instant of the period, with its quadrature weight.
    #[inline]
    pub fn add(&mut self, o: &Outputs, damper_force_n: f64, weight: f64) {
        self.body_acc_mps2.add(o.body_acc_mps2, weight);
        self.suspension_deflection_m.add(o.suspension_deflection_m, weight);
        self.dynamic_tire_load_n.add(o.dynamic_tire_load_n, weight);
        self.damper_force_n.add(damper_force_n, weight);
    }

    /// The weighted sums over `n` substeps turned into means.
    #[inline]
    pub fn finish(self, n: u32) -> Self {
        Self {
            body_acc_mps2: self.body_acc_mps2.finish(n),
            suspension_deflection_m: self.suspension_deflection_m.finish(n),
            dynamic_tire_load_n: self.dynamic_tire_load_n.finish(n),
            damper_force_n: self.damper_force_n.finish(n),
        }
    }
}

/// Passive damping c_s of MODEL.md §1 (the linear passive baseline), N·s/m.
pub const DEFAULT_PASSIVE_DAMPING_NSPM: f64 = 1_500.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ParamErrorKind;

    #[test]
    fn scaled_multiplies_each_parameter_and_checks_the_result() {
        let car = QuarterCarParams::default();
        let s = car.scaled([1.1, 0.9, 1.2, 0.8]).unwrap();
        assert_eq!(s.sprung_mass_kg, 320.0 * 1.1);
        assert_eq!(s.unsprung_mass_kg, 40.0 * 0.9);
        assert_eq!(s.suspension_stiffness_npm, 22_000.0 * 1.2);
        assert_eq!(s.tire_stiffness_npm, 190_000.0 * 0.8);
        assert_eq!(car.scaled([1.0; 4]).unwrap(), car);
        let e = car.scaled([1.0, 1.0, f64::NAN, 1.0]).unwrap_err();
        assert_eq!((e.field, e.kind), ("suspension_stiffness_npm", ParamErrorKind::NotFinite));
        assert!(car.scaled([1.0, 0.0, 1.0, 1.0]).is_err());
    }

    #[test]
    fn rejects_non_physical_parameters() {
        let e = QuarterCarParams::new(0.0, 40.0, 1.0, 1.0).unwrap_err();
        assert_eq!((e.field, e.kind), ("sprung_mass_kg", ParamErrorKind::NotPositive));
        let e = QuarterCarParams::new(320.0, f64::NAN, 1.0, 1.0).unwrap_err();
        assert_eq!((e.field, e.kind), ("unsprung_mass_kg", ParamErrorKind::NotFinite));
        assert!(QuarterCarParams::new(320.0, 40.0, -5.0, 1.0).is_err());
        assert!(QuarterCarParams::new(320.0, 40.0, 5.0, f64::INFINITY).is_err());
    }

    #[test]
    fn equilibrium_has_zero_rates() {
        let p = QuarterCarParams::default();
        let s = CarState::at_rest_on(0.05);
        let d = p.derivative(&s, 0.0, 0.05);
        assert_eq!(d, CarState::default());
        let o = p.outputs(&s, 0.0, 0.05);
        assert_eq!(o, Outputs::default());
    }
}
