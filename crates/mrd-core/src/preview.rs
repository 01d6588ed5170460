//! `preview-optimal`: a non-causal bound. A receding-horizon optimisation over the env's
//! current levels that knows the future road, run through the same car, MR damper and
//! integrator as every baseline. It says how far any controller could go on a road; it is a
//! bound, not a competitor (no sensor sees the road ahead).
//!
//! **Cost** of a period: `w_a (z̈_s/ā)² + w_x ((z_s − z_u)/x̄)² + w_t (F_t/F̄)²` at the end of
//! the period, with the passive reference scales of [`OBJECTIVE_SCALES`] (so the weights
//! compare the objectives as multiples of the passive car's RMS on the same road class).
//!
//! **Search** (deterministic, no allocation): every `replan_periods` control periods the
//! planner optimises the levels over the next `horizon_periods` periods. The horizon is cut
//! into move-blocked segments of 1, 1, 2, 2, 4, 4, 8, … periods (the segments inside the
//! replanning interval end on its boundary), one level per segment. The plan is warm-started
//! from the previous one shifted in time, then improved by `sweeps` passes of coordinate
//! descent: for each segment in turn, each alternative level (the neighbours ±1 and the two
//! extremes) is tried by rolling out a clone of the simulation from the cached state at the
//! segment's start; a change is kept when it lowers the horizon cost. A rollout stops in the
//! first period its cost passes the best one (the cost only grows), and the states at segment
//! boundaries are cached so that a trial only simulates from its own segment on. The first
//! `replan_periods` periods of the plan are then applied to the real simulation.
//!
//! The road is a caller-provided slice of samples at the control period (the same samples
//! an [`crate::road::IsoRoad`] of the same seed yields, so the bound and the baselines drive
//! on the same road); beyond its end it holds the last sample.
//!
//! **The causal variant** ([`PreviewRun::with_predicted_road`], `mpc-causal`): the same search,
//! but the rollouts do not see the road ahead. They drive on its conditional mean given the
//! present height, `E[z_r(t + kT) | z_r(t)] = φᵏ z_r(t)` with `φ = exp(−2π n₀₀ v T)` for the
//! Ornstein–Uhlenbeck road of [`crate::road::IsoRoad`], while the real simulation drives on
//! the real road. It is a causal controller with the whole plant state and an exact damper
//! model, and a weak one: planning 0.3 s on the mean road with nothing charged beyond the
//! horizon is myopic (docs/results.md, fifth round). It says nothing about what causal
//! control could reach, and it is not a bound.

use crate::control::{ConstantCurrent, Measurement};
use crate::damper::MrDamper;
use crate::env::{CurrentLevels, MAX_CURRENT_LEVELS};
use crate::error::{in_range, ParamError, ParamErrorKind};
use crate::integrate::IntegratorParams;
use crate::lqr::OBJECTIVE_SCALES;
use crate::quarter_car::{Outputs, PeriodOutputs, QuarterCarParams};
use crate::road::{RoadProfile, SampledRoad};
use crate::simulation::{Simulation, StepRecord};

/// Most move-blocked segments of a horizon.
pub const MAX_PREVIEW_BLOCKS: usize = 24;

/// Dimensionless weights of the preview cost, on each output divided by its
/// [`OBJECTIVE_SCALES`] entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreviewWeights {
    /// w_a, on (z̈_s / ā)².
    pub body_acc: f64,
    /// w_x, on ((z_s − z_u) / x̄)².
    pub deflection: f64,
    /// w_t, on (F_t / F̄)².
    pub tire_load: f64,
}

impl PreviewWeights {
    /// Every weight finite, within `0 ..= 1e6`, and at least one positive.
    pub fn validate(self) -> Result<Self, ParamError> {
        in_range("body_acc_weight", self.body_acc, 0.0, 1e6)?;
        in_range("deflection_weight", self.deflection, 0.0, 1e6)?;
        in_range("tire_load_weight", self.tire_load, 0.0, 1e6)?;
        if self.body_acc + self.deflection + self.tire_load <= 0.0 {
            return Err(ParamError::new("body_acc_weight", ParamErrorKind::Inconsistent, self.body_acc));
        }
        Ok(self)
    }
}

/// The named weightings that trace the bound's Pareto front, from comfort only to road
/// holding: `(name, weights)`.
pub const PREVIEW_WEIGHTINGS: [(&str, PreviewWeights); 5] = [
    ("comfort", PreviewWeights { body_acc: 1.0, deflection: 0.0, tire_load: 0.0 }),
    ("comfort-weighted", PreviewWeights { body_acc: 1.0, deflection: 0.1, tire_load: 0.1 }),
    ("balanced", PreviewWeights { body_acc: 1.0, deflection: 1.0, tire_load: 1.0 }),
    ("handling", PreviewWeights { body_acc: 0.3, deflection: 1.0, tire_load: 1.0 }),
    ("road-holding", PreviewWeights { body_acc: 0.1, deflection: 0.1, tire_load: 1.0 }),
];

/// The weights named `name` in [`PREVIEW_WEIGHTINGS`].
pub fn preview_weighting(name: &str) -> Option<PreviewWeights> {
    PREVIEW_WEIGHTINGS.iter().find(|(n, _)| *n == name).map(|(_, w)| *w)
}

/// Settings of the receding-horizon search (`[control] preview_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreviewParams {
    /// Look-ahead, s (`preview_horizon_s`).
    pub horizon_s: f64,
    /// Time between re-optimisations, s (`preview_replan_s`).
    pub replan_s: f64,
    /// Coordinate-descent passes per re-optimisation (`preview_sweeps`).
    pub sweeps: u32,
}

impl Default for PreviewParams {
    /// 0.3 s horizon, replanning every 20 ms, one pass (measured in docs/benchmarks.md).
    fn default() -> Self {
        Self { horizon_s: 0.3, replan_s: 0.02, sweeps: 1 }
    }
}

impl PreviewParams {
    /// Horizon within `0 ..= 5` s, replanning interval within `0 ..= horizon`, 1 to 16 sweeps.
    pub fn validate(self) -> Result<Self, ParamError> {
        in_range("preview_horizon_s", self.horizon_s, 0.0, 5.0)?;
        in_range("preview_replan_s", self.replan_s, 0.0, self.horizon_s)?;
        in_range("preview_sweeps", self.sweeps as f64, 1.0, 16.0)?;
        Ok(self)
    }
}

/// The move-blocking of a horizon in control periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PreviewBlocks {
    lengths: [u32; MAX_PREVIEW_BLOCKS],
    count: usize,
    horizon_periods: u32,
    replan_periods: u32,
}

impl PreviewBlocks {
    /// Segments of 1, 1, 2, 2, 4, 4, … periods covering `horizon_s` (at least one period),
    /// with a boundary at `replan_s` (at least one period, at most the horizon); each rounded
    /// to whole control periods of `period_s`. The last segment absorbs what exceeds
    /// [`MAX_PREVIEW_BLOCKS`].
    pub fn new(params: &PreviewParams, period_s: f64) -> Self {
        let horizon = libm::round(params.horizon_s / period_s).clamp(1.0, 1e6) as u32;
        let replan = (libm::round(params.replan_s / period_s).clamp(1.0, 1e6) as u32).min(horizon);
        let mut lengths = [0u32; MAX_PREVIEW_BLOCKS];
        let (mut count, mut covered, mut k) = (0, 0u32, 0u32);
        while covered < horizon {
            let pattern = 1u32 << (k / 2).min(20);
            let limit = if covered < replan { replan - covered } else { horizon - covered };
            let len = if count + 1 == MAX_PREVIEW_BLOCKS { horizon - covered } else { pattern.min(limit) };
            lengths[count] = len;
            covered += len;
            count += 1;
            k += 1;
        }
        Self { lengths, count, horizon_periods: horizon, replan_periods: replan }
    }

    /// Segment lengths, periods.
    pub fn lengths(&self) -> &[u32] {
        &self.lengths[..self.count]
    }

    /// Horizon, periods.
    pub fn horizon_periods(&self) -> u32 {
        self.horizon_periods
    }

    /// Periods applied between re-optimisations.
    pub fn replan_periods(&self) -> u32 {
        self.replan_periods
    }

    /// The segment holding period `t` of the horizon (the last one beyond it).
    fn block_of(&self, t: u32) -> usize {
        let mut start = 0;
        for (b, &len) in self.lengths().iter().enumerate() {
            if t < start + len {
                return b;
            }
            start += len;
        }
        self.count - 1
    }
}

/// The road of the real simulation and of the planner's rollouts.
#[derive(Debug, Clone)]
pub enum PlannerRoad<'a> {
    /// The road's own samples (the real simulation, and the rollouts of the bound).
    Known(SampledRoad<'a>),
    /// The conditional mean of the road given its present height `z_m`: each sample is
    /// `decay` times the one before (the rollouts of the causal variant).
    Predicted {
        /// The last sample given, m.
        z_m: f64,
        /// φ, the factor per control period.
        decay: f64,
    },
}

impl RoadProfile for PlannerRoad<'_> {
    fn next_m(&mut self) -> f64 {
        match self {
            Self::Known(road) => road.next_m(),
            Self::Predicted { z_m, decay } => {
                *z_m *= *decay;
                *z_m
            }
        }
    }
}

type PreviewSim<'a> = Simulation<MrDamper, ConstantCurrent, PlannerRoad<'a>>;

/// The planner's fixed data.
#[derive(Debug, Clone, Copy)]
struct Planner {
    blocks: PreviewBlocks,
    levels: CurrentLevels,
    /// Weights divided by the squared scales.
    w: [f64; 3],
    sweeps: u32,
}

impl Planner {
    #[inline]
    fn stage_cost(&self, p: &PeriodOutputs) -> f64 {
        self.w[0] * p.body_acc_mps2.mean_square
            + self.w[1] * p.suspension_deflection_m.mean_square
            + self.w[2] * p.dynamic_tire_load_n.mean_square
    }

    /// Cost of the plan from segment `from` on, starting from `sim` with `cost` already
    /// spent; writes the state and cost at the start of every segment `≥ from` into `states`
    /// and `costs`, and adds the periods simulated to `work`. Gives up (returning +∞) once
    /// the cost reaches `bound`.
    #[allow(clippy::too_many_arguments)]
    fn rollout<'a>(
        &self,
        work: &mut u64,
        from: usize,
        plan: &[u8; MAX_PREVIEW_BLOCKS],
        mut sim: PreviewSim<'a>,
        mut cost: f64,
        states: &mut [PreviewSim<'a>],
        costs: &mut [f64],
        bound: f64,
    ) -> f64 {
        let levels = self.levels.levels();
        for b in from..self.blocks.count {
            states[b] = sim.clone();
            costs[b] = cost;
            let current = levels[plan[b] as usize];
            for _ in 0..self.blocks.lengths[b] {
                let r = sim.step_with_current(Measurement::default(), current);
                cost += self.stage_cost(&r.period);
                *work += 1;
                // NaN (a diverged trial) and anything past the best so far are rejected as
                // soon as they appear: stage costs are never negative, so a trial past the
                // bound stays past it, and checking every period rather than every segment
                // rejects the same trials (the result is the same to the bit, with less work).
                if cost.is_nan() || cost >= bound {
                    return f64::INFINITY;
                }
            }
        }
        cost
    }
}

/// A run of the bound: the real simulation plus the planner's state. Step it like a
/// [`Simulation`]; every [`Self::step`] applies one period of the current plan and
/// re-optimises when the replanning interval has passed.
#[derive(Debug, Clone)]
pub struct PreviewRun<'a> {
    planner: Planner,
    sim: PreviewSim<'a>,
    plan: [u8; MAX_PREVIEW_BLOCKS],
    cache: [PreviewSim<'a>; MAX_PREVIEW_BLOCKS],
    cache_cost: [f64; MAX_PREVIEW_BLOCKS],
    scratch: [PreviewSim<'a>; MAX_PREVIEW_BLOCKS],
    scratch_cost: [f64; MAX_PREVIEW_BLOCKS],
    /// Periods applied since the last re-optimisation.
    since_plan: u32,
    planned: bool,
    rollout_periods: u64,
    /// φ of the causal variant; `None` for the bound.
    predicted_decay: Option<f64>,
}

impl<'a> PreviewRun<'a> {
    /// A run of `car` with `damper` on the road `road_m` (one sample per control period,
    /// starting at rest on the first), choosing among `levels` with `weights` and `params`
    /// (car, integrator and damper already validated).
    pub fn new(
        car: QuarterCarParams,
        integrator: IntegratorParams,
        damper: MrDamper,
        levels: CurrentLevels,
        weights: PreviewWeights,
        params: PreviewParams,
        road_m: &'a [f64],
    ) -> Result<Self, ParamError> {
        let weights = weights.validate()?;
        let params = params.validate()?;
        let road = PlannerRoad::Known(SampledRoad::new(road_m)?);
        let sim = Simulation::new(car, integrator, damper, ConstantCurrent { current_a: 0.0 }, road);
        let s = OBJECTIVE_SCALES;
        let planner = Planner {
            blocks: PreviewBlocks::new(&params, integrator.control_period_s),
            levels,
            w: [
                weights.body_acc / (s.body_acc_mps2 * s.body_acc_mps2),
                weights.deflection / (s.deflection_m * s.deflection_m),
                weights.tire_load / (s.tire_load_n * s.tire_load_n),
            ],
            sweeps: params.sweeps,
        };
        Ok(Self {
            planner,
            cache: core::array::from_fn(|_| sim.clone()),
            scratch: core::array::from_fn(|_| sim.clone()),
            sim,
            plan: [0; MAX_PREVIEW_BLOCKS],
            cache_cost: [0.0; MAX_PREVIEW_BLOCKS],
            scratch_cost: [0.0; MAX_PREVIEW_BLOCKS],
            since_plan: 0,
            planned: false,
            rollout_periods: 0,
            predicted_decay: None,
        })
    }

    /// The causal variant: the rollouts drive on the road's conditional mean, the present
    /// height times `decay` (φ, within `0 ..= 1`) per control period, and never on its future
    /// samples. (A terminal cost from the unclipped LQR's Riccati solution was tried and
    /// made it worse: docs/results.md, fifth round.)
    pub fn with_predicted_road(mut self, decay: f64) -> Result<Self, ParamError> {
        in_range("road_decay_per_period", decay, 0.0, 1.0)?;
        self.predicted_decay = Some(decay);
        Ok(self)
    }

    /// True for the causal variant.
    pub fn is_causal(&self) -> bool {
        self.predicted_decay.is_some()
    }

    /// The move-blocking in use.
    pub fn blocks(&self) -> &PreviewBlocks {
        &self.planner.blocks
    }

    /// The real simulation.
    pub fn simulation(&self) -> &PreviewSim<'a> {
        &self.sim
    }

    /// Control periods simulated in rollouts so far (the search's work).
    pub fn rollout_periods(&self) -> u64 {
        self.rollout_periods
    }

    /// True while the real simulation is finite (see [`Simulation::is_finite`]).
    pub fn is_finite(&self) -> bool {
        self.sim.is_finite()
    }

    /// One control period of the plan (re-optimised first when due).
    pub fn step(&mut self) -> StepRecord {
        self.step_observed(|_| {})
    }

    /// [`Self::step`], handing `on_substep` the real simulation's outputs at every
    /// integration substep's end ([`crate::integrate::advance_period_observed`]).
    pub fn step_observed(&mut self, on_substep: impl FnMut(&Outputs)) -> StepRecord {
        if !self.planned || self.since_plan >= self.planner.blocks.replan_periods {
            if self.planned {
                self.shift_plan();
            }
            self.optimise();
            self.planned = true;
            self.since_plan = 0;
        }
        let block = self.planner.blocks.block_of(self.since_plan);
        let current = self.planner.levels.levels()[self.plan[block] as usize];
        self.since_plan += 1;
        let m = self.sim.measurement();
        self.sim.step_with_current_observed(m, current, on_substep)
    }

    /// Moves the plan `replan_periods` ahead: each segment takes the level the old plan had
    /// at its new start time (the last segment's beyond the old horizon).
    fn shift_plan(&mut self) {
        let bl = &self.planner.blocks;
        let old = self.plan;
        let mut start = 0;
        for b in 0..bl.count {
            self.plan[b] = old[bl.block_of(start + bl.replan_periods)];
            start += bl.lengths[b];
        }
    }

    /// Coordinate descent over the segments' levels.
    fn optimise(&mut self) {
        let p = self.planner;
        let n_levels = p.levels.len().min(MAX_CURRENT_LEVELS) as u8;
        let work = &mut self.rollout_periods;
        let mut start = self.sim.clone();
        if let Some(decay) = self.predicted_decay {
            *start.road_mut() = PlannerRoad::Predicted { z_m: start.plant_state().road_m, decay };
        }
        let mut best = p.rollout(work, 0, &self.plan, start, 0.0, &mut self.cache, &mut self.cache_cost, f64::INFINITY);
        if !best.is_finite() {
            // A diverging horizon cannot be ranked; keep the plan (the real step reports it).
            return;
        }
        for _ in 0..p.sweeps {
            let mut improved = false;
            for b in 0..p.blocks.count {
                let now = self.plan[b];
                let top = n_levels - 1;
                let candidates = [now.wrapping_sub(1), now + 1, 0, top];
                for (k, &alt) in candidates.iter().enumerate() {
                    // Skip out-of-range levels, the current one and repeats.
                    if alt > top || alt == self.plan[b] || candidates[..k].contains(&alt) {
                        continue;
                    }
                    let mut trial = self.plan;
                    trial[b] = alt;
                    let c = p.rollout(
                        work,
                        b,
                        &trial,
                        self.cache[b].clone(),
                        self.cache_cost[b],
                        &mut self.scratch,
                        &mut self.scratch_cost,
                        best,
                    );
                    if c < best {
                        best = c;
                        self.plan = trial;
                        improved = true;
                        for j in b + 1..p.blocks.count {
                            self.cache[j] = self.scratch[j].clone();
                            self.cache_cost[j] = self.scratch_cost[j];
                        }
                    }
                }
            }
            if !improved {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::damper::MrDamperParams;
    use crate::integrate::substeps_for_period;
    use crate::metrics::RideMetrics;
    use crate::road::{IsoRoad, IsoRoadParams, RoadClass, RoadProfile};

    #[test]
    fn blocks_cover_the_horizon_with_a_boundary_at_the_replan_interval() {
        let b = PreviewBlocks::new(&PreviewParams::default(), 5e-3);
        assert_eq!(b.lengths(), &[1, 1, 2, 2, 4, 4, 8, 8, 16, 14]);
        assert_eq!((b.horizon_periods(), b.replan_periods()), (60, 4));
        let b = PreviewBlocks::new(&PreviewParams { horizon_s: 0.3, replan_s: 0.015, sweeps: 1 }, 5e-3);
        assert_eq!(b.lengths().iter().take(3).sum::<u32>(), 3);
        assert_eq!(b.lengths().iter().sum::<u32>(), 60);
        let b = PreviewBlocks::new(&PreviewParams { horizon_s: 5.0, replan_s: 0.001, sweeps: 1 }, 1e-3);
        assert!(b.lengths().len() <= MAX_PREVIEW_BLOCKS);
        assert_eq!(b.lengths().iter().sum::<u32>(), 5000);
        assert_eq!(b.block_of(0), 0);
        assert_eq!(b.block_of(10_000), b.lengths().len() - 1);
        assert!(PreviewParams { replan_s: 0.5, ..Default::default() }.validate().is_err());
        assert!(PreviewParams { sweeps: 0, ..Default::default() }.validate().is_err());
        assert!(PreviewWeights { body_acc: 0.0, deflection: 0.0, tire_load: 0.0 }.validate().is_err());
        assert!(preview_weighting("comfort").is_some() && preview_weighting("nope").is_none());
    }

    fn run(weights: PreviewWeights, seed: u64, seconds: f64) -> (RideMetrics, u64) {
        let period = 5e-3;
        let integ =
            IntegratorParams { control_period_s: period, substeps: substeps_for_period(period), ..Default::default() };
        let steps = (seconds / period) as usize;
        let mut road = IsoRoad::seeded(IsoRoadParams::new(RoadClass::C, 20.0, period).unwrap(), seed);
        let samples: [f64; 1200] = core::array::from_fn(|_| road.next_m());
        let levels = CurrentLevels::evenly_spaced(3.0, 6).unwrap();
        let damper = MrDamper::new(MrDamperParams::default()).unwrap();
        let mut r = PreviewRun::new(
            QuarterCarParams::default(),
            integ,
            damper,
            levels,
            weights,
            PreviewParams::default(),
            &samples,
        )
        .unwrap();
        let mut m = RideMetrics::default();
        for _ in 0..steps {
            let rec = r.step();
            m.push(&rec.period, rec.effective_current_a);
        }
        assert!(r.is_finite());
        (m, r.rollout_periods())
    }

    #[test]
    fn bound_is_deterministic_and_follows_its_weights() {
        let comfort = preview_weighting("comfort").unwrap();
        let (a, work) = run(comfort, 3, 4.0);
        let (b, _) = run(comfort, 3, 4.0);
        assert_eq!(a, b);
        assert!(work > 0);
        let (t, _) = run(PreviewWeights { body_acc: 0.0, deflection: 0.0, tire_load: 1.0 }, 3, 4.0);
        assert!(a.body_acc_mps2.rms() < t.body_acc_mps2.rms());
        assert!(t.dynamic_tire_load_n.rms() < a.dynamic_tire_load_n.rms());
    }

    #[test]
    fn predicted_road_is_the_conditional_mean() {
        let mut road = PlannerRoad::Predicted { z_m: 0.02, decay: 0.5 };
        let ahead: [f64; 3] = core::array::from_fn(|_| road.next_m());
        assert_eq!(ahead, [0.01, 0.005, 0.0025]);
        let samples = [1.0, 2.0];
        let mut known = PlannerRoad::Known(SampledRoad::new(&samples).unwrap());
        assert_eq!([known.next_m(), known.next_m(), known.next_m()], [1.0, 2.0, 2.0]);
        let p = IsoRoadParams::new(RoadClass::C, 20.0, 5e-3).unwrap();
        assert_eq!(p.decay_per_sample(), libm::exp(-p.corner_rad_per_s() * 5e-3));
    }

    #[test]
    fn causal_variant_never_reads_the_road_ahead() {
        fn build(road_m: &[f64]) -> PreviewRun<'_> {
            let period = 5e-3;
            let integ = IntegratorParams {
                control_period_s: period,
                substeps: substeps_for_period(period),
                ..Default::default()
            };
            PreviewRun::new(
                QuarterCarParams::default(),
                integ,
                MrDamper::new(MrDamperParams::default()).unwrap(),
                CurrentLevels::evenly_spaced(3.0, 7).unwrap(),
                preview_weighting("comfort-weighted").unwrap(),
                PreviewParams::default(),
                road_m,
            )
            .unwrap()
        }
        fn run(road_m: &[f64], causal: bool) -> ([StepRecord; 400], bool) {
            let mut r = if causal { build(road_m).with_predicted_road(0.99).unwrap() } else { build(road_m) };
            (core::array::from_fn(|_| r.step()), r.is_causal())
        }
        let mut road = IsoRoad::seeded(IsoRoadParams::new(RoadClass::D, 20.0, 5e-3).unwrap(), 4);
        let samples: [f64; 800] = core::array::from_fn(|_| road.next_m());
        // The same road up to step 200, then another one: the causal run is bit-identical up
        // to the step whose end sample differs (200), the bound reacts earlier.
        let mut other = samples;
        for (k, z) in other.iter_mut().enumerate().skip(201) {
            *z = -*z + 0.01 * (k as f64 * 0.1).sin();
        }
        let (a, causal) = run(&samples, true);
        let (b, _) = run(&other, true);
        assert!(causal);
        assert_eq!(a[..200], b[..200]);
        assert_ne!(a[200..], b[200..]);
        let (pa, not_causal) = run(&samples, false);
        let (pb, _) = run(&other, false);
        assert!(!not_causal);
        assert_ne!(pa[..200], pb[..200], "the bound looks ahead");
        assert!(build(&samples).with_predicted_road(1.5).is_err());
        assert!(build(&samples).with_predicted_road(f64::NAN).is_err());
    }
}
