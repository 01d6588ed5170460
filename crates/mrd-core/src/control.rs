//! Semi-active controllers. Every controller maps a [`Measurement`] to a coil current; the
//! learned policy of later stages implements the same [`Controller`] trait.
//!
//! The "hook" laws compute a desired damping coefficient and turn it into a current through a
//! [`DampingMap`]: the MR damper's `c_eq(I)` (continuous Skyhook on the real damper) or the
//! linear map of an ideal variable damper (paper-style Skyhook).

use crate::damper::{MrDamperParams, VariableLinearDamper};
use crate::error::{in_range, non_negative, ParamError};

/// What a controller sees at one control instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Measurement {
    /// Body acceleration z̈_s, m/s².
    pub body_acc_mps2: f64,
    /// Body velocity ż_s, m/s.
    pub body_vel_mps: f64,
    /// Wheel velocity ż_u, m/s.
    pub wheel_vel_mps: f64,
    /// Suspension deflection z_s − z_u, m.
    pub deflection_m: f64,
}

impl Measurement {
    /// Suspension velocity ż_s − ż_u, m/s.
    #[inline]
    pub fn deflection_rate_mps(&self) -> f64 {
        self.body_vel_mps - self.wheel_vel_mps
    }
}

/// A control law: one current per control instant.
pub trait Controller {
    /// The commanded current, A; the simulation clips it to the damper's range.
    fn current_a(&mut self, measurement: &Measurement) -> f64;
    /// Forgets any internal state (start of an episode).
    fn reset(&mut self) {}
}

impl<T: Controller + ?Sized> Controller for &mut T {
    fn current_a(&mut self, m: &Measurement) -> f64 {
        (**self).current_a(m)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
}

/// Converts a desired damping coefficient into a current.
pub trait DampingMap {
    /// Current giving damping `c_nspm`, clipped to the actuator's range, A.
    fn current_for_damping_a(&self, c_nspm: f64) -> f64;
    /// Largest current, A.
    fn max_current_a(&self) -> f64;
}

impl DampingMap for MrDamperParams {
    fn current_for_damping_a(&self, c_nspm: f64) -> f64 {
        MrDamperParams::current_for_damping_a(self, c_nspm)
    }
    fn max_current_a(&self) -> f64 {
        self.max_current_a
    }
}

impl DampingMap for VariableLinearDamper {
    fn current_for_damping_a(&self, c_nspm: f64) -> f64 {
        VariableLinearDamper::current_for_damping_a(self, c_nspm)
    }
    fn max_current_a(&self) -> f64 {
        crate::damper::Damper::max_current_a(self)
    }
}

/// A fixed current (also the passive baseline, with any current, on a linear damper).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ConstantCurrent {
    /// Current, A.
    pub current_a: f64,
}

impl Controller for ConstantCurrent {
    fn current_a(&mut self, _m: &Measurement) -> f64 {
        self.current_a
    }
}

/// Karnopp's on-off Skyhook: full current when `ż_s (ż_s − ż_u) > 0`, none otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkyhookOnOff {
    /// The "on" current, A.
    pub max_current_a: f64,
}

impl Controller for SkyhookOnOff {
    fn current_a(&mut self, m: &Measurement) -> f64 {
        if m.body_vel_mps * m.deflection_rate_mps() > 0.0 {
            self.max_current_a
        } else {
            0.0
        }
    }
}

/// Damping that realises force `force_n` at suspension velocity `rel_mps`, or 0 when the force
/// and the velocity have opposite signs (a semi-active damper can only dissipate).
#[inline]
fn damping_for_force(force_n: f64, rel_mps: f64) -> f64 {
    if force_n * rel_mps > 0.0 {
        force_n / rel_mps
    } else {
        0.0
    }
}

/// Validated gains of the hook controllers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HookGains {
    /// Skyhook gain c_sky, N·s/m.
    pub skyhook_nspm: f64,
    /// Groundhook gain c_gnd, N·s/m.
    pub groundhook_nspm: f64,
    /// Weight of the Skyhook term in the hybrid law, 0..=1.
    pub hybrid_sky_weight: f64,
}

impl Default for HookGains {
    fn default() -> Self {
        Self { skyhook_nspm: 4_000.0, groundhook_nspm: 1_500.0, hybrid_sky_weight: 0.7 }
    }
}

impl HookGains {
    /// Checks the gains.
    pub fn validate(self) -> Result<Self, ParamError> {
        non_negative("skyhook_nspm", self.skyhook_nspm)?;
        non_negative("groundhook_nspm", self.groundhook_nspm)?;
        in_range("hybrid_sky_weight", self.hybrid_sky_weight, 0.0, 1.0)?;
        Ok(self)
    }
}

/// Which ideal force a hook law tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HookLaw {
    /// `F = c_sky ż_s` (body to an inertial "sky").
    Skyhook,
    /// `F = −c_gnd ż_u` on the wheel (wheel to the ground).
    Groundhook,
    /// Weighted sum of both.
    Hybrid,
}

/// Continuous hook controller: desired damping from the law, clipped by the damping map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HookController<M> {
    /// The law.
    pub law: HookLaw,
    /// Its gains.
    pub gains: HookGains,
    /// Damping → current.
    pub map: M,
}

impl<M: DampingMap> Controller for HookController<M> {
    fn current_a(&mut self, m: &Measurement) -> f64 {
        let rel = m.deflection_rate_mps();
        let g = &self.gains;
        // Force the damper should put on the body (downward positive, as F_d).
        let sky = g.skyhook_nspm * m.body_vel_mps;
        // Force on the wheel is +F_d, so tracking −c_gnd ż_u on the wheel means F_d = −c_gnd ż_u.
        let gnd = -g.groundhook_nspm * m.wheel_vel_mps;
        let c = match self.law {
            HookLaw::Skyhook => damping_for_force(sky, rel),
            HookLaw::Groundhook => damping_for_force(gnd, rel),
            HookLaw::Hybrid => {
                g.hybrid_sky_weight * damping_for_force(sky, rel)
                    + (1.0 - g.hybrid_sky_weight) * damping_for_force(gnd, rel)
            }
        };
        self.map.current_for_damping_a(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meas(vs: f64, vu: f64) -> Measurement {
        Measurement { body_vel_mps: vs, wheel_vel_mps: vu, ..Default::default() }
    }

    #[test]
    fn on_off_switches_on_sign() {
        let mut c = SkyhookOnOff { max_current_a: 3.0 };
        assert_eq!(c.current_a(&meas(1.0, 0.5)), 3.0);
        assert_eq!(c.current_a(&meas(1.0, 1.5)), 0.0);
        assert_eq!(c.current_a(&meas(-1.0, -0.5)), 3.0);
    }

    #[test]
    fn continuous_skyhook_clips_to_range() {
        let map = MrDamperParams::default();
        let mut c = HookController { law: HookLaw::Skyhook, gains: HookGains::default(), map };
        // Dissipative request: current within range.
        let i = c.current_a(&meas(0.3, -0.2));
        assert!(i > 0.0 && i <= 3.0);
        // Non-dissipative request: minimum current.
        assert_eq!(c.current_a(&meas(0.3, 0.5)), 0.0);
        // Tiny relative velocity with a body velocity: saturates at max.
        assert_eq!(c.current_a(&meas(0.3, 0.299_999)), 3.0);
        // Zero relative velocity never divides by zero.
        assert_eq!(c.current_a(&meas(0.3, 0.3)), 0.0);
    }

    #[test]
    fn groundhook_and_hybrid() {
        let map = VariableLinearDamper::new(300.0, 2000.0, 3.0).unwrap();
        let mut g = HookController { law: HookLaw::Groundhook, gains: HookGains::default(), map };
        // Wheel moving down, body still: rel > 0 and −ż_u > 0 → dissipative.
        assert!(g.current_a(&meas(0.0, -0.4)) > 0.0);
        // Wheel moving up faster than the body: the wanted downward wheel force would need
        // rel < 0, but rel > 0 here → not realisable → minimum current.
        assert_eq!(g.current_a(&meas(0.5, 0.4)), 0.0);
        let mut h = HookController { law: HookLaw::Hybrid, ..g };
        assert!(h.current_a(&meas(0.2, -0.4)) > 0.0);
        assert!(HookGains { hybrid_sky_weight: 1.5, ..Default::default() }.validate().is_err());
    }
}
