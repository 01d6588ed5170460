//! The closed loop: car, damper, road and controller stepped at the control period.

use crate::control::{Controller, Measurement, PlantState};
use crate::damper::Damper;
use crate::integrate::{advance_period_observed, IntegratorParams};
use crate::metrics::RideMetrics;
use crate::quarter_car::{CarState, Outputs, PeriodOutputs, QuarterCarParams};
use crate::road::RoadProfile;

/// Magnitude of a position (m) or velocity (m/s) beyond which a run counts as diverged.
pub const DIVERGENCE_LIMIT: f64 = 1e3;

/// What happened in one control period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepRecord {
    /// Time at the end of the period, s.
    pub time_s: f64,
    /// What the controller saw at the start of the period.
    pub measurement: Measurement,
    /// Current the controller commanded (after clipping), A.
    pub commanded_current_a: f64,
    /// Current the damper responds to at the end of the period, A.
    pub effective_current_a: f64,
    /// Damper force at the end of the period, N.
    pub damper_force_n: f64,
    /// Ride outputs at the end of the period (the sample a controller sees next).
    pub outputs: Outputs,
    /// Ride outputs and damper force over the whole period (every substep's end): what the
    /// metrics, rewards and planner costs use.
    pub period: PeriodOutputs,
    /// Road height at the end of the period, m.
    pub road_m: f64,
}

/// A quarter car with damper `D`, controller `C` and road `R`.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Simulation<D, C, R> {
    car: QuarterCarParams,
    integrator: IntegratorParams,
    damper: D,
    controller: C,
    road: R,
    state: CarState,
    road_now_m: f64,
    time_s: f64,
}

impl<D: Damper, C: Controller, R: RoadProfile> Simulation<D, C, R> {
    /// Starts at rest on the road's first sample (the parameters are already validated).
    pub fn new(car: QuarterCarParams, integrator: IntegratorParams, damper: D, controller: C, mut road: R) -> Self {
        let road_now_m = road.next_m();
        Self {
            car,
            integrator,
            damper,
            controller,
            road,
            state: CarState::at_rest_on(road_now_m),
            road_now_m,
            time_s: 0.0,
        }
    }

    /// The measurement a controller would see now.
    pub fn measurement(&self) -> Measurement {
        let force = self.damper.force_n(self.state.deflection_rate_mps());
        let out = self.car.outputs(&self.state, force, self.road_now_m);
        let rate = self.car.derivative(&self.state, force, self.road_now_m);
        Measurement {
            body_acc_mps2: out.body_acc_mps2,
            body_vel_mps: self.state.body_vel_mps,
            wheel_vel_mps: self.state.wheel_vel_mps,
            deflection_m: out.suspension_deflection_m,
            wheel_acc_mps2: rate.wheel_vel_mps,
            coil_current_a: self.damper.effective_current_a(),
        }
    }

    /// The whole plant state now (what a full-state-feedback law sees).
    pub fn plant_state(&self) -> PlantState {
        PlantState { car: self.state, road_m: self.road_now_m }
    }

    /// One control period with the controller's current.
    pub fn step(&mut self) -> StepRecord {
        self.step_observed(|_| {})
    }

    /// [`Self::step`], handing `on_substep` the outputs at every integration substep's end
    /// ([`advance_period_observed`]).
    pub fn step_observed(&mut self, on_substep: impl FnMut(&Outputs)) -> StepRecord {
        let measurement = self.measurement();
        let plant = self.plant_state();
        let current = self.controller.current_full_state_a(&measurement, &plant);
        self.step_with_current_observed(measurement, current, on_substep)
    }

    /// One control period at an externally chosen current (an RL action), A. NaN → 0 A;
    /// anything else is clipped to the damper's range.
    pub fn step_with_current(&mut self, measurement: Measurement, current_a: f64) -> StepRecord {
        self.step_with_current_observed(measurement, current_a, |_| {})
    }

    /// [`Self::step_with_current`], handing `on_substep` the outputs at every integration
    /// substep's end ([`advance_period_observed`]).
    pub fn step_with_current_observed(
        &mut self,
        measurement: Measurement,
        current_a: f64,
        on_substep: impl FnMut(&Outputs),
    ) -> StepRecord {
        let current = if current_a.is_nan() { 0.0 } else { current_a.clamp(0.0, self.damper.max_current_a()) };
        self.damper.set_current_a(current);
        let road_next_m = self.road.next_m();
        let period = advance_period_observed(
            &self.integrator,
            &self.car,
            &mut self.state,
            &mut self.damper,
            self.road_now_m,
            road_next_m,
            on_substep,
        );
        self.road_now_m = road_next_m;
        self.time_s += self.integrator.control_period_s;
        let damper_force_n = self.damper.force_n(self.state.deflection_rate_mps());
        StepRecord {
            time_s: self.time_s,
            measurement,
            commanded_current_a: current,
            effective_current_a: self.damper.effective_current_a(),
            damper_force_n,
            outputs: self.car.outputs(&self.state, damper_force_n, road_next_m),
            period,
            road_m: road_next_m,
        }
    }

    /// Runs `warmup_steps` unrecorded periods, then `steps` periods into `metrics`. Returns
    /// false (and stops) if the state stops being finite.
    pub fn run(&mut self, warmup_steps: u64, steps: u64, metrics: &mut RideMetrics) -> bool {
        for _ in 0..warmup_steps {
            self.step();
        }
        for _ in 0..steps {
            let r = self.step();
            metrics.push(&r.period, r.effective_current_a);
            if !self.is_finite() {
                return false;
            }
        }
        self.is_finite()
    }

    /// A copy of the plant now (car, state, damper with its internal state, time) driven by
    /// `controller` on `road`, whose first sample is the one after the present height: a
    /// planner's copy ([`crate::rollout`]).
    pub fn fork<C2, R2>(&self, controller: C2, road: R2) -> Simulation<D, C2, R2>
    where
        D: Clone,
    {
        Simulation {
            car: self.car,
            integrator: self.integrator,
            damper: self.damper.clone(),
            controller,
            road,
            state: self.state,
            road_now_m: self.road_now_m,
            time_s: self.time_s,
        }
    }

    /// True while every state is finite and within [`DIVERGENCE_LIMIT`] (m, m/s).
    pub fn is_finite(&self) -> bool {
        self.state.is_bounded(DIVERGENCE_LIMIT) && self.damper.internal_state().is_finite()
    }

    /// The car's parameters.
    pub fn car(&self) -> &QuarterCarParams {
        &self.car
    }
    /// The integrator's settings (control period, substeps).
    pub fn integrator(&self) -> &IntegratorParams {
        &self.integrator
    }
    /// Car state.
    pub fn state(&self) -> &CarState {
        &self.state
    }
    /// The road the simulation draws its next samples from (its present height stays).
    pub fn road_mut(&mut self) -> &mut R {
        &mut self.road
    }
    /// The damper.
    pub fn damper(&self) -> &D {
        &self.damper
    }
    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{ConstantCurrent, SkyhookOnOff};
    use crate::damper::{MrDamper, MrDamperParams};
    use crate::road::{IsoRoad, IsoRoadParams, RoadClass};

    #[test]
    fn same_seed_same_bits() {
        let run = |seed| {
            let road = IsoRoad::seeded(IsoRoadParams::new(RoadClass::D, 20.0, 1e-3).unwrap(), seed);
            let damper = MrDamper::new(MrDamperParams::default()).unwrap();
            let mut sim = Simulation::new(
                QuarterCarParams::default(),
                IntegratorParams::default(),
                damper,
                SkyhookOnOff { max_current_a: 3.0 },
                road,
            );
            let mut m = RideMetrics::default();
            assert!(sim.run(100, 5000, &mut m));
            m.body_acc_mps2.rms().to_bits()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn any_current_sequence_on_every_class_at_top_speed_stays_finite() {
        for class in RoadClass::ALL {
            let road = IsoRoad::seeded(IsoRoadParams::new(class, 40.0, 1e-3).unwrap(), 3);
            let damper = MrDamper::new(MrDamperParams::default()).unwrap();
            let mut sim = Simulation::new(
                QuarterCarParams::default(),
                IntegratorParams::default(),
                damper,
                ConstantCurrent { current_a: 0.0 },
                road,
            );
            let mut pick = crate::rng::Xoshiro256PlusPlus::new(9, class as u64);
            for k in 0..10_000 {
                // Random currents, including long holds and full-range jumps every period.
                let current = if k % 500 < 250 { pick.uniform(0.0, 3.0) } else { 3.0 * (k % 2) as f64 };
                let m = sim.measurement();
                let r = sim.step_with_current(m, current);
                assert!(r.outputs.body_acc_mps2.is_finite(), "class {class:?} step {k}");
            }
            assert!(sim.is_finite());
            let z = sim.damper().internal_state().abs();
            assert!(z <= MrDamperParams::default().yield_hysteresis_m() * (1.0 + 1e-12));
        }
    }

    #[test]
    fn extreme_road_stays_finite() {
        let road = IsoRoad::seeded(IsoRoadParams::new(RoadClass::H, 40.0, 1e-3).unwrap(), 1);
        let damper = MrDamper::new(MrDamperParams::default()).unwrap();
        let mut sim = Simulation::new(
            QuarterCarParams::default(),
            IntegratorParams::default(),
            damper,
            ConstantCurrent { current_a: 3.0 },
            road,
        );
        let mut m = RideMetrics::default();
        assert!(sim.run(0, 20_000, &mut m));
        assert!(m.body_acc_mps2.rms() > 0.0);
    }
}
