//! The policy in the closed loop of mrd-core: [`run_policy`] drives a
//! [`ClosedLoopRun`] (the same run, road, warm-up and metrics as the Python evaluation's
//! `mrd._core.ClosedLoop`) with one decision per control period. No dynamics live here.
//!
//! As in `mrd.evaluate.run_policy`, the policy decides in every period, warm-up included; the
//! metrics count only the periods after the warm-up.

use crate::controller::{raw_observation, Decision, PolicyController};
use mrd_core::closed_loop::{ClosedLoopError, ClosedLoopRun};
use mrd_core::control::Measurement;
use mrd_core::metrics::RideMetrics;
use mrd_core::simulation::StepRecord;

/// One control period of the loop, for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyStep {
    /// 0-based decision number (warm-up included).
    pub index: u64,
    /// Time of the decision (start of the period), s.
    pub time_s: f64,
    /// What the policy saw (raw).
    pub measurement: Measurement,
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
pub fn run_policy<E>(
    controller: &mut PolicyController<'_>,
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
        let decision = controller.decide(&raw_observation(&measurement));
        let recorded = index >= run.warmup_steps();
        let record = run.step_with_current(decision.current_a).map_err(PolicyRunError::ClosedLoop)?;
        on_step(&PolicyStep { index, time_s, measurement, decision, record, recorded })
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
