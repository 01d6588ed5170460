//! The policy in the closed loop of mrd-core: [`run_policy`] drives a
//! [`ClosedLoopRun`] (the same run, road, warm-up and metrics as the Python evaluation's
//! `mrd._core.ClosedLoop`) with one decision per control period. No dynamics live here.
//!
//! As in `mrd.evaluate.run_policy`, the policy decides in every period, warm-up included; the
//! metrics count only the periods after the warm-up.
//!
//! [`closed_loop_run`] builds the run at the control period a weights file declares
//! (`Policy::control_period_s`) and the coil lag it is given: every other parameter is
//! mrd-core's default, the integrator keeps its default substep ([`substeps_for_period`]), the
//! road is sampled at the period and the warm-up is [`DEFAULT_WARMUP_S`] counted in periods.
//! At the default 1 ms without a lag it is exactly `ClosedLoopRun::with_defaults`.

use crate::controller::{raw_observation, Decide, Decision};
use mrd_core::closed_loop::{periods_in, ClosedLoopError, ClosedLoopRun, DEFAULT_WARMUP_S};
use mrd_core::control::Measurement;
use mrd_core::damper::{MrDamper, MrDamperParams};
use mrd_core::integrate::{substeps_for_period, IntegratorParams};
use mrd_core::metrics::RideMetrics;
use mrd_core::quarter_car::QuarterCarParams;
use mrd_core::road::{IsoRoadParams, RoadClass};
use mrd_core::simulation::StepRecord;
use mrd_core::ParamError;

/// Largest coil lag of `--simulate` (`--current-lag`), s: MR coils settle in milliseconds to
/// tens of them, so a larger value is taken for a unit slip (ms given as s).
pub const MAX_CURRENT_LAG_S: f64 = 1.0;

/// The integrator of a closed loop at `control_period_s`: the default scheme, the period, and
/// [`substeps_for_period`] substeps (2 per 1 ms, the default step), validated.
pub fn integrator_for_period(control_period_s: f64) -> Result<IntegratorParams, ParamError> {
    IntegratorParams {
        control_period_s,
        substeps: substeps_for_period(control_period_s),
        ..IntegratorParams::default()
    }
    .validate()
}

/// A closed-loop run with every default of the core except the control period: the
/// integrator of [`integrator_for_period`], a class `class` road at `speed_mps` sampled at the
/// period, [`DEFAULT_WARMUP_S`] of warm-up counted in periods ([`periods_in`]), for `seed`;
/// the default MR damper but for its coil lag, `current_lag_s` (0: none).
pub fn closed_loop_run(
    class: RoadClass,
    speed_mps: f64,
    seed: u64,
    control_period_s: f64,
    current_lag_s: f64,
) -> Result<ClosedLoopRun, ParamError> {
    let integrator = integrator_for_period(control_period_s)?;
    let car = QuarterCarParams::default().validate()?;
    let damper = MrDamper::new(MrDamperParams { current_lag_s, ..MrDamperParams::default() })?;
    let road = IsoRoadParams::new(class, speed_mps, integrator.control_period_s)?;
    let warmup_steps = periods_in(DEFAULT_WARMUP_S, integrator.control_period_s);
    Ok(ClosedLoopRun::new(car, integrator, damper, road, seed, warmup_steps))
}

/// One control period of the loop, for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyStep {
    /// 0-based decision number (warm-up included).
    pub index: u64,
    /// Time of the decision (start of the period), s.
    pub time_s: f64,
    /// What the policy saw (raw).
    pub measurement: Measurement,
    /// The current commanded in the period before, A (the `previous_current_a` observable).
    pub previous_current_a: f64,
    /// What it decided.
    pub decision: Decision,
    /// What the period produced.
    pub record: StepRecord,
    /// True once the warm-up is over (the period counts in the metrics).
    pub recorded: bool,
}

/// Result of a closed-loop run of a policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyRunSummary {
    /// Metrics of the recorded periods.
    pub metrics: RideMetrics,
    /// Decisions taken (warm-up included).
    pub decisions: u64,
    /// Decisions that took the fallback level.
    pub fallbacks: u64,
    /// Unrecorded warm-up periods.
    pub warmup_steps: u64,
    /// Recorded periods.
    pub recorded_steps: u64,
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PolicyRunError<E> {
    /// The simulation diverged (or refused an action).
    ClosedLoop(ClosedLoopError),
    /// The per-step callback failed.
    Callback(E),
}

impl<E: core::fmt::Display> core::fmt::Display for PolicyRunError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PolicyRunError::ClosedLoop(e) => e.fmt(f),
            PolicyRunError::Callback(e) => e.fmt(f),
        }
    }
}

/// Runs `run`'s warm-up plus `steps` recorded periods with `controller` choosing the current of
/// each, calling `on_step` after every period. The controller's counters keep counting from
/// where they were; the summary reports the decisions of this call.
pub fn run_policy<C: Decide + ?Sized, E>(
    controller: &mut C,
    run: &mut ClosedLoopRun,
    steps: u64,
    mut on_step: impl FnMut(&PolicyStep) -> Result<(), E>,
) -> Result<PolicyRunSummary, PolicyRunError<E>> {
    let (decisions0, fallbacks0) = (controller.decisions(), controller.fallbacks());
    let total = run.warmup_steps().saturating_add(steps).saturating_sub(run.steps_taken());
    for _ in 0..total {
        let index = run.steps_taken();
        let measurement = run.measurement();
        let time_s = run.time_s();
        let previous_current_a = run.previous_current_a();
        let raw = raw_observation(&measurement, previous_current_a);
        let n = controller.n_inputs().min(raw.len());
        let decision = controller.decide(raw.get(..n).unwrap_or(&raw));
        let recorded = index >= run.warmup_steps();
        let record = run.step_with_current(decision.current_a).map_err(PolicyRunError::ClosedLoop)?;
        on_step(&PolicyStep { index, time_s, measurement, previous_current_a, decision, record, recorded })
            .map_err(PolicyRunError::Callback)?;
    }
    Ok(PolicyRunSummary {
        metrics: *run.metrics(),
        decisions: controller.decisions().saturating_sub(decisions0),
        fallbacks: controller.fallbacks().saturating_sub(fallbacks0),
        warmup_steps: run.warmup_steps(),
        recorded_steps: run.recorded_steps(),
    })
}
