//! One closed-loop evaluation run whose current is chosen from outside at every control
//! period: the loop behind `mrd._core.ClosedLoop` (Python evaluation of a learned policy) and
//! `policy-runner --simulate` (the exported policy), so both see the same road, physics,
//! warm-up and metrics to the bit.
//!
//! A run is `Simulation<MrDamper, ConstantCurrent, IsoRoad>` on `IsoRoad::seeded(params, seed)`
//! (the road the baselines of `simulate` see for the same seed). The first `warmup_steps`
//! periods are stepped but not recorded in [`ClosedLoopRun::metrics`].

use crate::control::{ConstantCurrent, Measurement};
use crate::damper::{Damper, MrDamper, MrDamperParams};
use crate::env::{observables, observe, CurrentLevels, MAX_OBSERVATION_SIZE};
use crate::error::ParamError;
use crate::integrate::IntegratorParams;
use crate::metrics::RideMetrics;
use crate::quarter_car::QuarterCarParams;
use crate::ride_quality::RideQuality;
use crate::road::{IsoRoad, IsoRoadParams, RoadClass};
use crate::simulation::{Simulation, StepRecord};

/// Default unrecorded start of every run (`[sim] warmup_s`), s: the only definition.
pub const DEFAULT_WARMUP_S: f64 = 1.0;

/// The simulation inside a run.
pub type ClosedLoopSim = Simulation<MrDamper, ConstantCurrent, IsoRoad>;

/// Whole control periods in `seconds` (rounded half away from zero), as `simulate` and
/// [`ClosedLoopRun`] count the warm-up. Negative or NaN counts as 0.
pub fn periods_in(seconds_s: f64, period_s: f64) -> u64 {
    let n = libm::round(seconds_s / period_s);
    if n.is_nan() || n <= 0.0 {
        0
    } else {
        // Saturating float-to-int conversion; callers bound `seconds_s` beforehand.
        n as u64
    }
}

/// Why a closed-loop step failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClosedLoopError {
    /// The action is not an index into the level table.
    ActionOutOfRange {
        /// The action given.
        action: usize,
        /// Number of levels.
        levels: usize,
    },
    /// The state left the finite range (see [`Simulation::is_finite`]) in the step ending at
    /// `time_s`; that step was not recorded.
    Diverged {
        /// Simulated time at the end of the diverged step, s.
        time_s: f64,
    },
}

impl core::fmt::Display for ClosedLoopError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ClosedLoopError::ActionOutOfRange { action, levels } => {
                write!(f, "action {action} is out of range 0..{levels}")
            }
            ClosedLoopError::Diverged { time_s } => {
                crate::error::Diverged { what: "the closed-loop run", time_s: *time_s }.fmt(f)
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ClosedLoopError {}

/// One run: the simulation, its metrics after the warm-up, and the step counters.
#[derive(Debug, Clone)]
pub struct ClosedLoopRun {
    sim: ClosedLoopSim,
    metrics: RideMetrics,
    /// Comfort and margins, when asked for ([`ClosedLoopRun::enable_ride_quality`]).
    quality: Option<RideQuality>,
    warmup_steps: u64,
    steps_taken: u64,
    /// The measurement of the current state (what the next step starts from).
    measurement: Measurement,
    /// Current commanded over the last period, A (0 before the first step).
    previous_current_a: f64,
}

impl ClosedLoopRun {
    /// A run of `car` with `damper` on the ISO road `road` (whose `sample_period_s` should be
    /// `integrator.control_period_s`) for `seed`, recording after `warmup_steps` periods.
    /// The parameters are already validated.
    pub fn new(
        car: QuarterCarParams,
        integrator: IntegratorParams,
        damper: MrDamper,
        road: IsoRoadParams,
        seed: u64,
        warmup_steps: u64,
    ) -> Self {
        let sim =
            Simulation::new(car, integrator, damper, ConstantCurrent { current_a: 0.0 }, IsoRoad::seeded(road, seed));
        let measurement = sim.measurement();
        Self {
            sim,
            metrics: RideMetrics::default(),
            quality: None,
            warmup_steps,
            steps_taken: 0,
            measurement,
            previous_current_a: 0.0,
        }
    }

    /// Also accumulate the ISO 2631-1 comfort metrics and the road-holding margins
    /// ([`RideQuality`], working space `working_space_m`) from now on, sampled at the
    /// integration substeps ([`RideQuality::for_integrator`]); the filter runs through the
    /// rest of the warm-up. Fails (and changes nothing) when the integration step is too long
    /// for the W_k weighting. Call it before the first step.
    pub fn enable_ride_quality(&mut self, working_space_m: f64) -> Result<(), ParamError> {
        self.quality = Some(RideQuality::for_integrator(self.sim.car(), self.sim.integrator(), working_space_m)?);
        Ok(())
    }

    /// A run with every default of the core (`QuarterCarParams::default()`,
    /// `MrDamperParams::default()`, `IntegratorParams::default()`, [`DEFAULT_WARMUP_S`]) on a
    /// class `class` road at `speed_mps` for `seed`: the default config of the Python side.
    pub fn with_defaults(class: RoadClass, speed_mps: f64, seed: u64) -> Result<Self, ParamError> {
        let integrator = IntegratorParams::default().validate()?;
        let car = QuarterCarParams::default().validate()?;
        let damper = MrDamper::new(MrDamperParams::default())?;
        let road = IsoRoadParams::new(class, speed_mps, integrator.control_period_s)?;
        Ok(Self::new(car, integrator, damper, road, seed, periods_in(DEFAULT_WARMUP_S, integrator.control_period_s)))
    }

    /// What a controller sees now (raw, unscaled).
    pub fn measurement(&self) -> Measurement {
        self.measurement
    }

    /// The current commanded over the last period (after clipping), A; 0 before the first step.
    pub fn previous_current_a(&self) -> f64 {
        self.previous_current_a
    }

    /// Every raw observable now ([`observables`] of [`Self::measurement`] and
    /// [`Self::previous_current_a`]); an observation kind uses a prefix.
    pub fn observables(&self) -> [f64; MAX_OBSERVATION_SIZE] {
        observables(&self.measurement, self.previous_current_a)
    }

    /// Every scaled observable now ([`observe`]); an observation kind uses a prefix.
    pub fn observation(&self) -> [f32; MAX_OBSERVATION_SIZE] {
        observe(&self.measurement, self.previous_current_a)
    }

    /// One control period at `current_a` (NaN → 0 A, otherwise clipped to the damper's range).
    /// Recorded into the metrics once the warm-up is over. A diverged step is neither
    /// recorded nor counted.
    pub fn step_with_current(&mut self, current_a: f64) -> Result<StepRecord, ClosedLoopError> {
        let recorded = self.steps_taken >= self.warmup_steps;
        // The comfort filter and the margins see every substep (a diverging period's finite
        // substeps too: the run ends with an error there).
        let r = match &mut self.quality {
            Some(q) => {
                self.sim.step_with_current_observed(self.measurement, current_a, |o| q.observe_substep(o, recorded))
            }
            None => self.sim.step_with_current(self.measurement, current_a),
        };
        if !self.sim.is_finite() {
            return Err(ClosedLoopError::Diverged { time_s: self.sim.time_s() });
        }
        if recorded {
            self.metrics.push(&r.period, r.effective_current_a);
        }
        self.steps_taken += 1;
        self.measurement = self.sim.measurement();
        self.previous_current_a = r.commanded_current_a;
        Ok(r)
    }

    /// One control period at level `action` of `levels`.
    pub fn step_with_level(&mut self, levels: &CurrentLevels, action: usize) -> Result<StepRecord, ClosedLoopError> {
        match levels.levels().get(action) {
            Some(&current_a) => self.step_with_current(current_a),
            None => Err(ClosedLoopError::ActionOutOfRange { action, levels: levels.len() }),
        }
    }

    /// Metrics of the recorded steps so far.
    pub fn metrics(&self) -> &RideMetrics {
        &self.metrics
    }

    /// Comfort and margins of the recorded steps so far, when asked for.
    pub fn ride_quality(&self) -> Option<&RideQuality> {
        self.quality.as_ref()
    }

    /// Unrecorded warm-up steps at the start.
    pub fn warmup_steps(&self) -> u64 {
        self.warmup_steps
    }

    /// Steps taken so far (warm-up included).
    pub fn steps_taken(&self) -> u64 {
        self.steps_taken
    }

    /// Recorded steps so far.
    pub fn recorded_steps(&self) -> u64 {
        self.steps_taken.saturating_sub(self.warmup_steps)
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// Current the damper responds to now, A.
    pub fn effective_current_a(&self) -> f64 {
        self.sim.damper().effective_current_a()
    }

    /// The simulation (state, damper, time).
    pub fn simulation(&self) -> &ClosedLoopSim {
        &self.sim
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::DEFAULT_SPEED_MPS;

    #[test]
    fn constant_level_equals_constant_current_baseline() {
        let levels = CurrentLevels::evenly_spaced(3.0, 6).unwrap();
        for (class, seed, action) in [(RoadClass::C, 3, 0), (RoadClass::D, 4, 2), (RoadClass::B, 1, 6)] {
            let mut run = ClosedLoopRun::with_defaults(class, DEFAULT_SPEED_MPS, seed).unwrap();
            let steps = 2_000;
            for _ in 0..run.warmup_steps() + steps {
                run.step_with_level(&levels, action).unwrap();
            }
            let road = IsoRoadParams::new(class, DEFAULT_SPEED_MPS, 1e-3).unwrap();
            let mut sim = Simulation::new(
                QuarterCarParams::default(),
                IntegratorParams::default(),
                MrDamper::new(MrDamperParams::default()).unwrap(),
                ConstantCurrent { current_a: levels.levels()[action] },
                IsoRoad::seeded(road, seed),
            );
            let mut want = RideMetrics::default();
            assert!(sim.run(periods_in(DEFAULT_WARMUP_S, 1e-3), steps, &mut want));
            assert_eq!(run.metrics(), &want);
            assert_eq!(run.recorded_steps(), steps);
            assert_eq!(run.warmup_steps(), 1_000);
        }
    }

    #[test]
    fn rejects_bad_action_and_counts_periods() {
        let levels = CurrentLevels::evenly_spaced(3.0, 6).unwrap();
        let mut run = ClosedLoopRun::with_defaults(RoadClass::C, 20.0, 1).unwrap();
        assert_eq!(run.step_with_level(&levels, 7), Err(ClosedLoopError::ActionOutOfRange { action: 7, levels: 7 }));
        assert_eq!(run.steps_taken(), 0);
        assert_eq!(periods_in(1.0, 1e-3), 1000);
        assert_eq!(periods_in(-1.0, 1e-3), 0);
        assert_eq!(periods_in(f64::NAN, 1e-3), 0);
        assert!(ClosedLoopRun::with_defaults(RoadClass::C, 0.0, 1).is_err());
    }
}
