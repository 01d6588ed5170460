//! Semi-active controllers. Every controller maps a [`Measurement`] to a coil current; the
//! learned policy of later stages implements the same [`Controller`] trait.
//!
//! The "hook" laws compute a desired damping coefficient and turn it into a current through a
//! [`DampingMap`]: the MR damper's `c_eq(I)` (continuous Skyhook on the real damper) or the
//! linear map of an ideal variable damper (paper-style Skyhook). The force-tracking laws of
//! issue 11 ([`SkyhookPassive`], [`ClippedLqr`]) compute a desired force and go through a
//! [`ForceMap`] (on the MR damper: the inversion of its post-yield force `c_eq(I)|v| + F_y(I)`);
//! [`MixedSkyhookAdd`] switches between the extreme currents. [`ClippedLqr`] is full-state
//! feedback: it reads the [`PlantState`] the simulation passes to
//! [`Controller::current_full_state_a`].

use crate::damper::{MrDamperParams, VariableLinearDamper};
use crate::error::{in_range, non_negative, ParamError};
use crate::lqr::{LqrProblem, LqrWeights, LQR_STATES};
use crate::quarter_car::{CarState, QuarterCarParams};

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
    /// Wheel (unsprung-mass) acceleration z̈_u, m/s²: a hub accelerometer. With the body
    /// accelerometer it gives the dynamic tire load, `−(m_s z̈_s + m_u z̈_u)`.
    pub wheel_acc_mps2: f64,
    /// Current in the damper's coil, A: what it responds to now, the commanded current after
    /// the coil's lag (`[damper] current_lag_s`; the commanded one when there is none). An MR
    /// driver measures it.
    pub coil_current_a: f64,
}

impl Measurement {
    /// Suspension velocity ż_s − ż_u, m/s.
    #[inline]
    pub fn deflection_rate_mps(&self) -> f64 {
        self.body_vel_mps - self.wheel_vel_mps
    }
}

/// The whole plant state at a control instant: what a full-state-feedback law (the
/// clipped-optimal LQR baseline) sees in simulation. Not part of the RL observation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Car positions and velocities.
    pub car: CarState,
    /// Road height under the tire, m.
    pub road_m: f64,
}

impl PlantState {
    /// The LQR state `[z_s − z_u (m), ż_s (m/s), z_u − z_r (m), ż_u (m/s)]`.
    pub fn lqr_state(&self) -> [f64; LQR_STATES] {
        let c = &self.car;
        [c.body_pos_m - c.wheel_pos_m, c.body_vel_mps, c.wheel_pos_m - self.road_m, c.wheel_vel_mps]
    }
}

/// A control law: one current per control instant.
pub trait Controller {
    /// The commanded current, A; the simulation clips it to the damper's range.
    fn current_a(&mut self, measurement: &Measurement) -> f64;
    /// The commanded current when the whole plant state is known too, A. [`Simulation::step`]
    /// calls this one; every output-feedback law keeps the default, which ignores `plant`.
    ///
    /// [`Simulation::step`]: crate::simulation::Simulation::step
    fn current_full_state_a(&mut self, measurement: &Measurement, plant: &PlantState) -> f64 {
        let _ = plant;
        self.current_a(measurement)
    }
    /// Forgets any internal state (start of an episode).
    fn reset(&mut self) {}
}

impl<T: Controller + ?Sized> Controller for &mut T {
    fn current_a(&mut self, m: &Measurement) -> f64 {
        (**self).current_a(m)
    }
    fn current_full_state_a(&mut self, m: &Measurement, plant: &PlantState) -> f64 {
        (**self).current_full_state_a(m, plant)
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

/// Converts a desired damper force at the present suspension velocity into a current: the
/// force-tracking laws (`skyhook-passive`, `lqr-clipped`) go through it.
pub trait ForceMap {
    /// Current that gives force `force_n` at suspension velocity `rel_mps` as closely as the
    /// actuator can (0 A when the force is not dissipative), A.
    fn current_for_force_a(&self, force_n: f64, rel_mps: f64) -> f64;
}

impl ForceMap for MrDamperParams {
    /// The post-yield inversion `c_eq(I) |v| + F_y(I) = |F|`
    /// ([`MrDamperParams::current_for_force_a`]): the damper's force range at `v` includes
    /// its yield force, which a `c_eq`-only inversion ignores.
    fn current_for_force_a(&self, force_n: f64, rel_mps: f64) -> f64 {
        MrDamperParams::current_for_force_a(self, force_n, rel_mps)
    }
}

impl ForceMap for VariableLinearDamper {
    /// `c = F / v`, clipped to `c_min ..= c_max`.
    fn current_for_force_a(&self, force_n: f64, rel_mps: f64) -> f64 {
        VariableLinearDamper::current_for_damping_a(self, damping_for_force(force_n, rel_mps))
    }
}

/// The c_eq-only inversion of a [`DampingMap`] as a [`ForceMap`]: `c = F / v` (0 if not
/// dissipative), then the map's damping → current. For the MR damper this is what
/// continuous Skyhook does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViaDamping<M>(pub M);

impl<M: DampingMap> ForceMap for ViaDamping<M> {
    fn current_for_force_a(&self, force_n: f64, rel_mps: f64) -> f64 {
        self.0.current_for_damping_a(damping_for_force(force_n, rel_mps))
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

/// Skyhook with a passive part: the desired force `c_sky ż_s + c_p (ż_s − ż_u)`, i.e. the
/// damping `c = c_p + c_sky ż_s / (ż_s − ż_u)` when the Skyhook part is dissipative and
/// `c = c_p` otherwise; the force `c (ż_s − ż_u)` is turned into a current by the force map
/// (ideal damper: `c` clipped to `c_min ..= c_max`; MR damper: the post-yield inversion of
/// [`MrDamperParams::current_for_force_a`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkyhookPassive<M> {
    /// Skyhook gain c_sky, N·s/m (`[control] skyhook_nspm`).
    pub skyhook_nspm: f64,
    /// Passive part c_p, N·s/m (`[control] passive_part_nspm`).
    pub passive_part_nspm: f64,
    /// Force → current.
    pub map: M,
}

impl<M: ForceMap> Controller for SkyhookPassive<M> {
    fn current_a(&mut self, m: &Measurement) -> f64 {
        let rel = m.deflection_rate_mps();
        let c = self.passive_part_nspm + damping_for_force(self.skyhook_nspm * m.body_vel_mps, rel);
        self.map.current_for_force_a(c * rel, rel)
    }
}

/// Mixed Skyhook–ADD (Savaresi & Spelta 2007), a two-state law between c_min (0 A) and c_max
/// (maximum current): with `v = ż_s − ż_u`, when `z̈_s² − α² ż_s² ≤ 0` (the body motion is
/// below the crossover frequency α) the Skyhook rule picks c_max if `ż_s v > 0`, otherwise
/// the acceleration-driven-damper rule picks c_max if `z̈_s v > 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixedSkyhookAdd {
    /// Crossover frequency α, rad/s (`[control] add_crossover_radps`).
    pub crossover_radps: f64,
    /// The "c_max" current, A.
    pub max_current_a: f64,
}

impl Controller for MixedSkyhookAdd {
    fn current_a(&mut self, m: &Measurement) -> f64 {
        let rel = m.deflection_rate_mps();
        let (acc, vel) = (m.body_acc_mps2, m.body_vel_mps);
        let alpha = self.crossover_radps;
        let on = if acc * acc - alpha * alpha * vel * vel <= 0.0 { vel * rel > 0.0 } else { acc * rel > 0.0 };
        if on {
            self.max_current_a
        } else {
            0.0
        }
    }
}

/// Validated gains of the Skyhook-with-passive-part and Mixed Skyhook–ADD laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineGains {
    /// Passive part c_p of `skyhook-passive`, N·s/m.
    pub passive_part_nspm: f64,
    /// Crossover frequency α of `sh-add`, rad/s.
    pub add_crossover_radps: f64,
    /// Cost weights of `lqr-clipped`.
    pub lqr: LqrWeights,
    /// Gain of `linear-clipped`.
    pub linear: StateFeedbackGain,
}

impl Default for BaselineGains {
    /// c_p = 300 N·s/m (the comfort-tuned value at 5 ms, `mrd.tuning.tune_baselines`,
    /// 2026-12-15; the probe used 600), α = 2π · 2 Hz (between the body mode, 1.3 Hz,
    /// and wheel hop, 11.6 Hz; the sweep's best on the MR damper was 13 rad/s).
    fn default() -> Self {
        Self {
            passive_part_nspm: 300.0,
            add_crossover_radps: 12.566,
            lqr: LqrWeights::default(),
            linear: StateFeedbackGain::default(),
        }
    }
}

impl BaselineGains {
    /// Checks every gain (the LQR weights through [`LqrWeights::validate`]).
    pub fn validate(self) -> Result<Self, ParamError> {
        in_range("passive_part_nspm", self.passive_part_nspm, 0.0, 1e6)?;
        in_range("add_crossover_radps", self.add_crossover_radps, 0.0, 1e5)?;
        self.lqr.validate()?;
        self.linear.validate()?;
        Ok(self)
    }
}

/// Largest magnitude of a [`StateFeedbackGain`] entry (N/m or N·s/m): about 160 times the
/// car's tire stiffness, far beyond any gain that still changes what the damper does.
pub const MAX_STATE_FEEDBACK_GAIN: f64 = 3.0e7;

/// The gain `K` of a clipped linear full-state feedback `u = −K x`, `x = [z_s − z_u, ż_s,
/// z_u − z_r, ż_u]`, entry by entry with its unit. `linear-clipped` takes it as given (tuned by
/// a direct search on the closed loop, `mrd.tuning`), where `lqr-clipped` solves it from LQR
/// weights. Any finite gain is safe: the damper only dissipates, whatever force is asked.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StateFeedbackGain {
    /// On the suspension deflection z_s − z_u, N/m.
    pub deflection_npm: f64,
    /// On the body velocity ż_s, N·s/m.
    pub body_vel_nspm: f64,
    /// On the tire deflection z_u − z_r, N/m.
    pub tire_deflection_npm: f64,
    /// On the wheel velocity ż_u, N·s/m.
    pub wheel_vel_nspm: f64,
}

impl Default for StateFeedbackGain {
    /// The comfort optimum of the direct search on the MR damper at the agents' 5 ms, started
    /// from the default comfort LQR's gain `[8 804, −2 787, −10 904, 189]`
    /// (`mrd.tuning.tune_baselines`, C and D roads, seeds 101-102 x 30 s, 2026-12-25).
    fn default() -> Self {
        Self { deflection_npm: 15_389.0, body_vel_nspm: -2_970.0, tire_deflection_npm: -517.0, wheel_vel_nspm: 212.0 }
    }
}

impl StateFeedbackGain {
    /// Every entry finite, of magnitude at most [`MAX_STATE_FEEDBACK_GAIN`].
    pub fn validate(self) -> Result<Self, ParamError> {
        let m = MAX_STATE_FEEDBACK_GAIN;
        in_range("linear_gain_deflection_npm", self.deflection_npm, -m, m)?;
        in_range("linear_gain_body_vel_nspm", self.body_vel_nspm, -m, m)?;
        in_range("linear_gain_tire_deflection_npm", self.tire_deflection_npm, -m, m)?;
        in_range("linear_gain_wheel_vel_nspm", self.wheel_vel_nspm, -m, m)?;
        Ok(self)
    }

    /// `K` in the state order of [`crate::lqr`].
    pub fn as_array(self) -> [f64; LQR_STATES] {
        [self.deflection_npm, self.body_vel_nspm, self.tire_deflection_npm, self.wheel_vel_nspm]
    }
}

/// Clipped linear full-state feedback, here the clipped-optimal LQR (Tseng & Hedrick 1994,
/// [`ClippedLqr::new`]) or a gain given as such (`linear-clipped`, [`StateFeedbackGain`]).
///
/// Clipped-optimal LQR with **full-state feedback**: the active LQR
/// force `u = −K x` of the linear car (see [`crate::lqr`]) is clipped to what a semi-active
/// damper can give at the present suspension velocity `v`: the damping `c = u / v` when `u v > 0`
/// (0 otherwise), limited to the actuator's range by the force map, which also turns it into
/// a current (ideal damper: `c` clipped to `c_min ..= c_max`; MR damper: the smallest current
/// whose post-yield force `c_eq(I) |v| + F_y(I)` reaches `|u|`, clipped to the force range at
/// `v`, see [`MrDamperParams::current_for_force_a`]).
/// The state `x = [z_s − z_u, ż_s, z_u − z_r, ż_u]` needs the tire deflection, which no
/// sensor of the RL observation gives: the simulation passes the true state
/// ([`Controller::current_full_state_a`]). Called without it ([`Controller::current_a`]) the
/// law takes the tire deflection as 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClippedLqr<M> {
    /// Gain K, so the active force is `u = −K x` (N/m, N·s/m, N/m, N·s/m).
    pub gain: [f64; LQR_STATES],
    /// Force → current.
    pub map: M,
}

impl<M> ClippedLqr<M> {
    /// The law for `car` with validated `weights`; an error names the weight that makes the
    /// problem unsolvable.
    pub fn new(car: &QuarterCarParams, weights: &LqrWeights, map: M) -> Result<Self, ParamError> {
        let solution = LqrProblem::new(car, &weights.validate()?).solve()?;
        Ok(Self { gain: solution.k, map })
    }

    /// The active LQR force at `state` (`[z_s − z_u, ż_s, z_u − z_r, ż_u]`), N.
    pub fn active_force_n(&self, state: &[f64; LQR_STATES]) -> f64 {
        -self.gain.iter().zip(state).map(|(k, x)| k * x).sum::<f64>()
    }
}

impl<M: ForceMap> ClippedLqr<M> {
    fn current_for_state(&self, x: &[f64; LQR_STATES]) -> f64 {
        self.map.current_for_force_a(self.active_force_n(x), x[1] - x[3])
    }
}

impl<M: ForceMap> Controller for ClippedLqr<M> {
    fn current_a(&mut self, m: &Measurement) -> f64 {
        self.current_for_state(&[m.deflection_m, m.body_vel_mps, 0.0, m.wheel_vel_mps])
    }
    fn current_full_state_a(&mut self, _m: &Measurement, plant: &PlantState) -> f64 {
        self.current_for_state(&plant.lqr_state())
    }
}

/// The baseline controllers by name, with what each is (`mrd simulate --controller NAME`);
/// the names the bindings dispatch on.
pub const BASELINE_CONTROLLERS: [(&str, &str); 20] = [
    ("passive", "linear passive damper c_s"),
    ("mrd-min", "MR damper at 0 A"),
    ("mrd-max", "MR damper at maximum current"),
    ("constant", "MR damper at [control] constant_current_a"),
    ("skyhook-onoff", "Karnopp on-off Skyhook on the MR damper (0 A / max)"),
    ("skyhook", "continuous Skyhook on the MR damper through c_eq(I)"),
    ("skyhook-ideal", "paper-style Skyhook on an ideal variable damper c in [c_eq(0), c_eq(max)]"),
    ("groundhook", "continuous groundhook on the MR damper"),
    ("hybrid", "hybrid Skyhook-groundhook on the MR damper"),
    ("skyhook-onoff-ideal", "on-off Skyhook between c_min and c_max of the ideal variable damper"),
    ("groundhook-ideal", "continuous groundhook on the ideal variable damper"),
    ("hybrid-ideal", "hybrid Skyhook-groundhook on the ideal variable damper"),
    ("skyhook-passive", "Skyhook plus a passive part c_p on the MR damper (post-yield force inversion)"),
    ("skyhook-passive-ideal", "Skyhook plus a passive part c_p on the ideal variable damper"),
    ("sh-add", "Mixed Skyhook-ADD (Savaresi & Spelta 2007), two-state on the MR damper (0 A / max)"),
    ("sh-add-ideal", "Mixed Skyhook-ADD, two-state c_min / c_max on the ideal variable damper"),
    ("lqr-clipped", "clipped-optimal LQR (Tseng & Hedrick 1994), full-state feedback, MR damper (force inversion)"),
    ("lqr-clipped-ideal", "clipped-optimal LQR, full-state feedback, on the ideal variable damper"),
    (
        "linear-clipped",
        "clipped linear full-state feedback, gain K searched on the closed loop, MR damper (force inversion)",
    ),
    ("linear-clipped-ideal", "clipped linear full-state feedback, gain K searched, on the ideal variable damper"),
];

/// Current of the `constant` controller by default, A.
pub const DEFAULT_CONSTANT_CURRENT_A: f64 = 1.0;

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

    #[test]
    fn skyhook_passive_adds_the_passive_part() {
        let map = VariableLinearDamper::new(300.0, 2000.0, 3.0).unwrap();
        let mut c = SkyhookPassive { skyhook_nspm: 3000.0, passive_part_nspm: 600.0, map };
        // Not dissipative for the Skyhook part: only c_p = 600 → (600−300)/1700·3 A.
        let i = c.current_a(&meas(0.3, 0.5));
        assert!((i - 300.0 / 1700.0 * 3.0).abs() < 1e-12);
        // Dissipative: c = 600 + 3000·0.1/0.2 = 2100 → clipped at c_max.
        assert_eq!(c.current_a(&meas(0.1, -0.1)), 3.0);
        // c = 600 + 3000·0.01/0.2 = 750.
        let i = c.current_a(&meas(0.01, -0.19));
        assert!((i - 450.0 / 1700.0 * 3.0).abs() < 1e-12);
        // Zero relative velocity never divides by zero.
        assert!(c.current_a(&meas(0.3, 0.3)).is_finite());
        // Post-yield force inversion on the MR damper: within range it reproduces the force.
        let mr = MrDamperParams::default();
        for (f, v) in [(300.0, 0.1), (-900.0, -0.2), (150.0, 0.05)] {
            let i = ForceMap::current_for_force_a(&mr, f, v);
            assert!(i > 0.0 && i < 3.0, "{f} {v}: {i}");
            assert!((mr.post_yield_force_n(i, v) - f64::abs(f)).abs() < 1e-9 * f64::abs(f), "{f} {v}");
        }
        assert_eq!(mr.current_for_force_a(300.0, -0.1), 0.0); // not dissipative
        assert_eq!(mr.current_for_force_a(f64::NAN, 0.1), 0.0);
        assert_eq!(mr.current_for_force_a(1e3, 0.0), 0.0);
        assert_eq!(mr.current_for_force_a(10.0, 0.1), 0.0); // below the 0 A force
        assert_eq!(mr.current_for_force_a(1e6, 0.1), 3.0);
        assert_eq!(ViaDamping(mr).current_for_force_a(1e6, 0.1), 3.0);
        // Without a passive part and Skyhook gain it is the minimum current.
        let mut z = SkyhookPassive { skyhook_nspm: 0.0, passive_part_nspm: 0.0, map };
        assert_eq!(z.current_a(&meas(0.3, -0.1)), 0.0);
    }

    #[test]
    fn sh_add_switches_between_its_rules() {
        let mut c = MixedSkyhookAdd { crossover_radps: 10.0, max_current_a: 3.0 };
        let m =
            |acc, vs, vu| Measurement { body_acc_mps2: acc, body_vel_mps: vs, wheel_vel_mps: vu, ..Default::default() };
        // Low frequency (|acc| ≤ α|vel|): Skyhook rule, ż_s v > 0 → on, regardless of acc.
        assert_eq!(c.current_a(&m(-0.5, 0.1, -0.1)), 3.0);
        assert_eq!(c.current_a(&m(0.5, 0.1, 0.2)), 0.0);
        // High frequency: ADD rule, z̈_s v > 0 → on even if ż_s v < 0.
        assert_eq!(c.current_a(&m(5.0, -0.1, -0.3)), 3.0);
        assert_eq!(c.current_a(&m(-5.0, -0.1, -0.3)), 0.0);
        // At rest nothing divides: off.
        assert_eq!(c.current_a(&m(0.0, 0.0, 0.0)), 0.0);
        // α = 0: always ADD (except at zero acceleration).
        let mut add = MixedSkyhookAdd { crossover_radps: 0.0, max_current_a: 3.0 };
        assert_eq!(add.current_a(&m(1.0, -0.1, -0.3)), 3.0);
        assert!(BaselineGains { add_crossover_radps: -1.0, ..Default::default() }.validate().is_err());
        assert_eq!(
            BaselineGains { passive_part_nspm: f64::NAN, ..Default::default() }.validate().unwrap_err().field,
            "passive_part_nspm"
        );
    }

    fn plant(x: [f64; 4]) -> PlantState {
        // x = [z_s − z_u, ż_s, z_u − z_r, ż_u] with z_r = 0.01.
        let road_m = 0.01;
        let wheel = x[2] + road_m;
        PlantState {
            car: CarState { body_pos_m: x[0] + wheel, body_vel_mps: x[1], wheel_pos_m: wheel, wheel_vel_mps: x[3] },
            road_m,
        }
    }

    #[test]
    fn ideal_lqr_with_a_huge_range_gives_the_active_force_when_dissipative() {
        use crate::damper::Damper;
        let car = QuarterCarParams::default();
        let mut d = VariableLinearDamper::new(0.0, 1e9, 3.0).unwrap();
        let mut c = ClippedLqr::new(&car, &LqrWeights::default(), d).unwrap();
        let mut checked = 0;
        for x in
            [[0.01, 0.2, -0.002, -0.1], [-0.02, -0.1, 0.001, 0.3], [0.005, 0.05, 0.003, 0.4], [0.0, 0.1, 0.0, -0.1]]
        {
            let p = plant(x);
            assert_eq!(p.lqr_state().map(|v| (v * 1e9).round()), x.map(|v| (v * 1e9).round()));
            let u = c.active_force_n(&x);
            let i = c.current_full_state_a(&Measurement::default(), &p);
            d.set_current_a(i);
            let f = d.force_n(x[1] - x[3]);
            if u * (x[1] - x[3]) > 0.0 {
                assert!((f - u).abs() <= 1e-9 * u.abs().max(1.0), "{x:?}: {f} vs {u}");
                checked += 1;
            } else {
                assert_eq!(f, 0.0);
            }
        }
        assert!(checked >= 2);
    }

    #[test]
    fn clipped_lqr_clips_to_the_damper() {
        let car = QuarterCarParams::default();
        let mr = MrDamperParams::default();
        let mut c = ClippedLqr::new(&car, &LqrWeights::default(), mr).unwrap();
        for x in [[0.01, 0.2, -0.002, -0.1], [0.0, 0.3, 0.0, 0.3], [-0.02, -0.1, 0.001, 0.3], [0.0; 4]] {
            let i = c.current_full_state_a(&Measurement::default(), &plant(x));
            assert!((0.0..=3.0).contains(&i), "{x:?}: {i}");
            let u = c.active_force_n(&x);
            if u * (x[1] - x[3]) <= 0.0 {
                assert_eq!(i, 0.0);
            }
        }
        // Output-only call: tire deflection taken as 0, same as a full state with x3 = 0.
        let m = Measurement { deflection_m: 0.01, body_vel_mps: 0.2, wheel_vel_mps: -0.1, ..Default::default() };
        let a = c.current_a(&m);
        let b = c.current_full_state_a(&m, &plant([0.01, 0.2, 0.0, -0.1]));
        assert!((a - b).abs() < 1e-9);
        let bad = LqrWeights { body_acc: 1.0, deflection: 0.0, tire_load: 0.0, force: 0.0 };
        assert!(ClippedLqr::new(&car, &bad, mr).is_err());
    }

    #[test]
    fn a_given_gain_is_used_in_state_order_and_checked() {
        let g = StateFeedbackGain {
            deflection_npm: 1.0,
            body_vel_nspm: 2.0,
            tire_deflection_npm: 3.0,
            wheel_vel_nspm: 4.0,
        };
        let c = ClippedLqr { gain: g.validate().unwrap().as_array(), map: MrDamperParams::default() };
        // u = −K x picks each entry's own state.
        assert_eq!(c.active_force_n(&[1.0, 0.0, 0.0, 0.0]), -1.0);
        assert_eq!(c.active_force_n(&[0.0, 1.0, 0.0, 0.0]), -2.0);
        assert_eq!(c.active_force_n(&[0.0, 0.0, 1.0, 0.0]), -3.0);
        assert_eq!(c.active_force_n(&[0.0, 0.0, 0.0, 1.0]), -4.0);
        let e = StateFeedbackGain { tire_deflection_npm: f64::INFINITY, ..g }.validate().unwrap_err();
        assert_eq!(e.field, "linear_gain_tire_deflection_npm");
        let e = StateFeedbackGain { body_vel_nspm: -1e8, ..g }.validate().unwrap_err();
        assert_eq!(e.field, "linear_gain_body_vel_nspm");
        let e = BaselineGains { linear: StateFeedbackGain { wheel_vel_nspm: f64::NAN, ..g }, ..Default::default() };
        assert_eq!(e.validate().unwrap_err().field, "linear_gain_wheel_vel_nspm");
    }
}
