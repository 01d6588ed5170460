//! `lqr-rollout`: a causal law, the clipped-optimal LQR improved by one step of stochastic
//! rollout (the rollout algorithm of approximate dynamic programming, with the clipped LQR
//! as its base policy).
//!
//! **Decision.** At every control instant each candidate current (the base law's own current
//! first, then the env's current levels) is applied for one period to a copy of the real
//! simulation: the car, the MR damper with its hysteresis state and coil lag, and the
//! integrator. The copy then follows the base law for the rest of the horizon. The candidate
//! with the lowest mean cost over `samples` road futures is applied. With the base law's
//! own current among the candidates, the law can only improve on the base law's expected
//! cost over the horizon, up to the sampling error.
//!
//! **Road futures.** No rollout sees the road ahead. Each one drives on a fresh draw of the
//! road's future given its present height, from the same Ornstein–Uhlenbeck model as
//! [`IsoRoad`] ([`IsoRoad::continuing_from`]). All candidates of one decision drive on the same
//! draws (common random numbers), so their differences are not drowned in the roads'
//! spread. The draws come from generator streams that depend only on `seed`, the decision
//! index and the sample index: the law is deterministic, and never reads the real road's
//! generator.
//!
//! **Second look** (`confirm_samples` > 0). Picking the least of (levels + 1) noisy sums
//! favours the candidate whose futures happened to be kind to it, the winner's curse: at the
//! handling weights, where the candidates' true differences are small, the screen's pick made
//! the closed loop 4 % costlier than the base law at 8 futures (docs/results.md, seventeenth
//! round). When the screen picks a current other than the base law's, both are driven again
//! on `confirm_samples` fresh futures (generator streams the screen never uses), and the pick
//! replaces the base law's current only if it is also cheaper there. The second sums are
//! independent of the pick, so their comparison is unbiased.
//!
//! **Cost** of a period: the mean over its substeps of
//! `w_a (z̈_s/ā)² + w_x ((z_s − z_u)/x̄)² + w_t (F_t/F̄)² + w_u (F_d/ū)²`, with the base law's
//! own [`LqrWeights`] and [`OBJECTIVE_SCALES`].
//!
//! **Beyond the horizon**, with `terminal_weight` > 0, each rollout is also charged
//! `terminal_weight · xᵀPx / T` at its end state `x` (the LQR state), with `P` the Riccati
//! solution of the same weights and `T` the control period: the unconstrained LQR's cost-to-go
//! from `x` without further road input, in the stage cost's units (a mean cost rate per period,
//! so an integral over time is divided by `T`). The road's future input adds the same expected
//! cost to every candidate and is left out; the clipped law does worse than the active one, so
//! this under-estimates its cost-to-go. With `terminal_weight` 0 nothing is charged beyond
//! the horizon: every candidate follows the same law after its first period, so their
//! trajectories merge and the truncation charges them alike, except for what each left in the
//! car's slow modes. Measured at 5 ms without the second look (docs/results.md, seventeenth
//! round), a weight of 1 moved the law along its front rather than past it; with the look it
//! gives less of all three metrics than the clipped LQR on B, C and D (eighteenth round), so
//! 1 is the default.
//!
//! **Cost of computing it**: ((levels + 1) × samples + 2 × confirm_samples) × horizon periods
//! per decision at most, before pruning (a candidate stops once its sum passes the best
//! one's). It is a reference for what a causal law with the whole plant state and an exact
//! model reaches, not a law for a controller board.

use crate::control::{ClippedLqr, Controller, Measurement};
use crate::damper::{Damper, MrDamper, MrDamperParams};
use crate::env::CurrentLevels;
use crate::error::{in_range, ParamError, ParamErrorKind};
use crate::integrate::IntegratorParams;
use crate::lqr::{LqrProblem, LqrWeights, LQR_STATES, OBJECTIVE_SCALES};
use crate::quarter_car::{Outputs, QuarterCarParams};
use crate::rng::Xoshiro256PlusPlus;
use crate::road::{IsoRoad, IsoRoadParams, RoadProfile};
use crate::simulation::{Simulation, StepRecord};

/// Most road futures per decision.
pub const MAX_ROLLOUT_SAMPLES: u32 = 256;

/// Settings of the rollout law (`[control] rollout_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutParams {
    /// How far each rollout looks ahead, s.
    pub horizon_s: f64,
    /// Road futures per decision (≥ 1).
    pub samples: u32,
    /// Seed of the road futures' generator streams.
    pub seed: u64,
    /// Weight of the LQR cost-to-go charged at each rollout's end (0: none; 1: the
    /// unconstrained LQR's `xᵀPx`, module docs).
    pub terminal_weight: f64,
    /// Fresh road futures on which the screen's winner is compared again with the base law's
    /// own current before it replaces it (0: no second look, the screen decides; module docs).
    pub confirm_samples: u32,
}

impl Default for RolloutParams {
    /// 0.25 s and 8 futures: at 5 ms on C, the most comfortable of the horizons measured
    /// (0.125, 0.25, 0.5 s) whose deflection stays below the base law's; 16 futures gain 0.4
    /// points of body acc for twice the work (docs/results.md, ninth round). A second look on
    /// 16 fresh futures: at the comfort weights it lowers the law's own closed-loop cost from
    /// 1.1–1.7 % to 1.6–3.0 % below the base law's, and at the all-better weights it brings it
    /// from 3.1–4.4 % above to within 0.2 % (32 gain nothing more), for about 8 % more work
    /// (docs/results.md, eighteenth round). With the look, the terminal charge at weight 1
    /// makes the law better than the clipped LQR on all three metrics on B, C and D, at no
    /// extra work (docs/results.md, eighteenth and nineteenth rounds).
    fn default() -> Self {
        Self { horizon_s: 0.25, samples: 8, seed: 0, terminal_weight: 1.0, confirm_samples: 16 }
    }
}

impl RolloutParams {
    /// Checks the horizon (0 < h ≤ 5 s), the numbers of futures (screen 1 ..= 256, second
    /// look 0 ..= 256) and the terminal weight (0 ..= 100).
    pub fn validate(self) -> Result<Self, ParamError> {
        in_range("rollout_horizon_s", self.horizon_s, 0.0, 5.0)?;
        in_range("rollout_terminal_weight", self.terminal_weight, 0.0, 100.0)?;
        if self.horizon_s <= 0.0 {
            return Err(ParamError {
                field: "rollout_horizon_s",
                kind: ParamErrorKind::OutOfRange,
                value: self.horizon_s,
                bounds: (0.0, 5.0),
            });
        }
        if self.samples == 0 || self.samples > MAX_ROLLOUT_SAMPLES {
            return Err(ParamError {
                field: "rollout_samples",
                kind: ParamErrorKind::OutOfRange,
                value: self.samples as f64,
                bounds: (1.0, MAX_ROLLOUT_SAMPLES as f64),
            });
        }
        if self.confirm_samples > MAX_ROLLOUT_SAMPLES {
            return Err(ParamError {
                field: "rollout_confirm_samples",
                kind: ParamErrorKind::OutOfRange,
                value: self.confirm_samples as f64,
                bounds: (0.0, MAX_ROLLOUT_SAMPLES as f64),
            });
        }
        Ok(self)
    }
}

/// The base law: the clipped-optimal LQR through the MR damper's force inversion.
pub type BaseLaw = ClippedLqr<MrDamperParams>;

/// The law's fixed data: its base law, cost, candidates and search settings.
#[derive(Debug, Clone, Copy)]
pub struct RolloutLaw {
    base: BaseLaw,
    levels: CurrentLevels,
    /// Weights divided by the squared scales: body acc, deflection, tire load, damper force.
    w: [f64; 4],
    /// `terminal_weight · P / T`: the charge on a rollout's end state (zero without one).
    terminal: [[f64; LQR_STATES]; LQR_STATES],
    horizon_periods: u32,
    params: RolloutParams,
}

/// What one decision found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutDecision {
    /// The current to apply, A.
    pub current_a: f64,
    /// The base law's own current, A (clipped to the damper's range).
    pub base_current_a: f64,
    /// Control periods simulated in rollouts.
    pub rollout_periods: u64,
    /// True when the screen's winner was not the base law's current but lost the second look
    /// on fresh futures, so the base law's current is applied.
    pub overturned: bool,
}

/// First generator stream of the second look's road futures: the upper half of the stream
/// space, which the screen's streams (`1 + decision · samples + i`) reach only after 2⁶³ /
/// samples decisions (over a million years of decisions at 1 ms, even at 256 futures).
const CONFIRM_STREAM_BASE: u64 = 1 << 63;

impl RolloutLaw {
    /// The law improving `base` on `car`, whose cost `weights` it charges, among `levels`,
    /// with `params` at the control period `control_period_s`. `car` gives the Riccati
    /// solution of the terminal charge (not solved when `params.terminal_weight` is 0).
    pub fn new(
        car: &QuarterCarParams,
        base: BaseLaw,
        weights: LqrWeights,
        levels: CurrentLevels,
        params: RolloutParams,
        control_period_s: f64,
    ) -> Result<Self, ParamError> {
        let weights = weights.validate()?;
        let params = params.validate()?;
        let periods = libm::round(params.horizon_s / control_period_s);
        if periods < 1.0 {
            return Err(ParamError {
                field: "rollout_horizon_s",
                kind: ParamErrorKind::OutOfRange,
                value: params.horizon_s,
                bounds: (control_period_s, 5.0),
            });
        }
        let mut terminal = [[0.0; LQR_STATES]; LQR_STATES];
        if params.terminal_weight > 0.0 {
            let p = LqrProblem::new(car, &weights).solve()?.p;
            let f = params.terminal_weight / control_period_s;
            terminal = core::array::from_fn(|i| core::array::from_fn(|j| f * p[i][j]));
        }
        let s = OBJECTIVE_SCALES;
        Ok(Self {
            base,
            levels,
            terminal,
            w: [
                weights.body_acc / (s.body_acc_mps2 * s.body_acc_mps2),
                weights.deflection / (s.deflection_m * s.deflection_m),
                weights.tire_load / (s.tire_load_n * s.tire_load_n),
                weights.force / (s.damper_force_n * s.damper_force_n),
            ],
            horizon_periods: periods as u32,
            params,
        })
    }

    /// Control periods of each rollout.
    pub fn horizon_periods(&self) -> u32 {
        self.horizon_periods
    }

    /// The settings.
    pub fn params(&self) -> &RolloutParams {
        &self.params
    }

    /// The charge beyond the horizon on the LQR state `x` at a rollout's end (module docs).
    #[inline]
    pub fn terminal_cost(&self, x: &[f64; LQR_STATES]) -> f64 {
        let mut total = 0.0;
        for (row, xi) in self.terminal.iter().zip(x) {
            total += xi * row.iter().zip(x).map(|(p, xj)| p * xj).sum::<f64>();
        }
        total
    }

    /// Cost of one period: the weighted mean squares over its substeps.
    #[inline]
    pub fn stage_cost(&self, r: &StepRecord) -> f64 {
        let p = &r.period;
        self.w[0] * p.body_acc_mps2.mean_square
            + self.w[1] * p.suspension_deflection_m.mean_square
            + self.w[2] * p.dynamic_tire_load_n.mean_square
            + self.w[3] * p.damper_force_n.mean_square
    }

    /// The sum of `current`'s costs (one period at `current`, then the base law for the rest
    /// of the horizon, plus the terminal charge) over `count` road futures from the generator
    /// streams `first + i`, or infinity once it passes `bound` (or diverges); `work` counts
    /// the periods simulated.
    fn futures_cost<C, R>(
        &self,
        start: &RolloutStart<'_, C, R>,
        current: f64,
        bound: f64,
        first: u64,
        count: u32,
        work: &mut u64,
    ) -> f64
    where
        C: Controller,
        R: RoadProfile,
    {
        let RolloutStart { sim, road, measurement, road_m } = *start;
        let mut total = 0.0;
        for sample in 0..count {
            let rng = Xoshiro256PlusPlus::new(self.params.seed, first.wrapping_add(u64::from(sample)));
            let mut copy = sim.fork(self.base, IsoRoad::continuing_from(road, road_m, rng));
            total += self.stage_cost(&copy.step_with_current(measurement, current));
            *work += 1;
            for _ in 1..self.horizon_periods {
                total += self.stage_cost(&copy.step());
                *work += 1;
                // Stage costs are never negative, so a candidate past the best sum stays
                // past it; NaN (a diverged rollout) is rejected too.
                if total.is_nan() || total >= bound {
                    return f64::INFINITY;
                }
            }
            if self.params.terminal_weight > 0.0 {
                total += self.terminal_cost(&copy.plant_state().lqr_state());
                if total.is_nan() || total >= bound {
                    return f64::INFINITY;
                }
            }
        }
        total
    }

    /// Each level's mean cost per period for the plant of `sim` now: one period at the level,
    /// then the base law for the rest of the horizon (plus the terminal charge), over the
    /// road futures of both the screen (`samples`) and the second look (`confirm_samples`)
    /// of decision `decision`, the same futures for every level, none pruned. `out[k]` gets
    /// level `k`'s (infinity for a rollout that diverged); `out` must have one slot per
    /// level. These are the rollout's estimates of each action's cost-to-go, the labels of
    /// cost-weighted imitation (`[train] warm_start_labels = "costs"`). Returns the periods
    /// simulated: levels × (samples + confirm_samples) × horizon periods.
    pub fn level_costs<C, R>(
        &self,
        sim: &Simulation<MrDamper, C, R>,
        road: IsoRoadParams,
        decision: u64,
        out: &mut [f64],
    ) -> u64
    where
        C: Controller,
        R: RoadProfile,
    {
        debug_assert_eq!(out.len(), self.levels.len(), "one cost per level");
        let (samples, confirm) = (self.params.samples, self.params.confirm_samples);
        let screen = 1 + decision.wrapping_mul(u64::from(samples));
        let look = CONFIRM_STREAM_BASE | decision.wrapping_mul(u64::from(confirm));
        let per = f64::from(samples + confirm) * f64::from(self.horizon_periods);
        let start = RolloutStart::new(sim, road);
        let mut work = 0;
        for (slot, &level) in out.iter_mut().zip(self.levels.levels()) {
            let total = self.futures_cost(&start, level, f64::INFINITY, screen, samples, &mut work)
                + self.futures_cost(&start, level, f64::INFINITY, look, confirm, &mut work);
            *slot = if total.is_finite() { total / per } else { f64::INFINITY };
        }
        work
    }

    /// The current for the plant of `sim` now, on a road with the statistics of `road`.
    /// `decision` names the decision (a run counts them): the road futures are drawn from the
    /// generator streams `1 + decision · samples + i` of the law's seed, so equal arguments
    /// give the same current, bit for bit.
    pub fn decide<C, R>(&self, sim: &Simulation<MrDamper, C, R>, road: IsoRoadParams, decision: u64) -> RolloutDecision
    where
        C: Controller,
        R: RoadProfile,
    {
        let plant = sim.plant_state();
        let start = RolloutStart { sim, road, measurement: sim.measurement(), road_m: plant.road_m };
        let mut base = self.base;
        let own = base.current_full_state_a(&start.measurement, &plant);
        // As the simulation would apply it: NaN as 0 A, the rest clipped to the damper's range.
        let own = if own.is_nan() { 0.0 } else { own.clamp(0.0, sim.damper().max_current_a()) };
        let mut work = 0;
        let mut cost_of = |current: f64, bound: f64, first: u64, count: u32| -> f64 {
            self.futures_cost(&start, current, bound, first, count, &mut work)
        };
        let samples = self.params.samples;
        let screen = 1 + decision.wrapping_mul(u64::from(samples));
        let mut best = (cost_of(own, f64::INFINITY, screen, samples), own);
        for &level in self.levels.levels() {
            if level != own {
                let c = cost_of(level, best.0, screen, samples);
                if c < best.0 {
                    best = (c, level);
                }
            }
        }
        // The second look: the least of 17 noisy sums favours the candidate whose futures
        // happened to be kind to it (the winner's curse). Fresh futures, which the screen's
        // pick did not see, compare it with the base law's current without that bias.
        let confirm = self.params.confirm_samples;
        let mut overturned = false;
        if confirm > 0 && best.1 != own {
            let first = CONFIRM_STREAM_BASE | decision.wrapping_mul(u64::from(confirm));
            let own_cost = cost_of(own, f64::INFINITY, first, confirm);
            if cost_of(best.1, own_cost, first, confirm) >= own_cost {
                best.1 = own;
                overturned = true;
            }
        }
        RolloutDecision { current_a: best.1, base_current_a: own, rollout_periods: work, overturned }
    }
}

/// Where every rollout of one decision starts: the plant of `sim` now, what its controller
/// measures there and the road height the futures continue from (computed once per decision,
/// not once per candidate).
struct RolloutStart<'a, C, R> {
    sim: &'a Simulation<MrDamper, C, R>,
    road: IsoRoadParams,
    measurement: Measurement,
    road_m: f64,
}

// (by hand: the derive would ask `C: Clone, R: Clone` for what is only a reference)
impl<C, R> Clone for RolloutStart<'_, C, R> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<C, R> Copy for RolloutStart<'_, C, R> {}

impl<'a, C: Controller, R: RoadProfile> RolloutStart<'a, C, R> {
    fn new(sim: &'a Simulation<MrDamper, C, R>, road: IsoRoadParams) -> Self {
        Self { sim, road, measurement: sim.measurement(), road_m: sim.plant_state().road_m }
    }
}

/// A run of the rollout law on the road `R`: step it like a [`Simulation`].
#[derive(Debug, Clone)]
pub struct RolloutRun<R> {
    sim: Simulation<MrDamper, BaseLaw, R>,
    law: RolloutLaw,
    road: IsoRoadParams,
    decisions: u64,
    rollout_periods: u64,
    changed_decisions: u64,
    overturned_decisions: u64,
}

impl<R: RoadProfile> RolloutRun<R> {
    /// A run of `car` with `damper` on `real_road` (starting at rest on its first sample) with
    /// `law`. `road` gives the statistics of the road futures; it should describe `real_road`
    /// (car, integrator and damper already validated).
    pub fn new(
        car: QuarterCarParams,
        integrator: IntegratorParams,
        damper: MrDamper,
        law: RolloutLaw,
        road: IsoRoadParams,
        real_road: R,
    ) -> Self {
        Self {
            sim: Simulation::new(car, integrator, damper, law.base, real_road),
            law,
            road,
            decisions: 0,
            rollout_periods: 0,
            changed_decisions: 0,
            overturned_decisions: 0,
        }
    }

    /// The real simulation.
    pub fn simulation(&self) -> &Simulation<MrDamper, BaseLaw, R> {
        &self.sim
    }

    /// The law.
    pub fn law(&self) -> &RolloutLaw {
        &self.law
    }

    /// Control periods simulated in rollouts so far (the search's work).
    pub fn rollout_periods(&self) -> u64 {
        self.rollout_periods
    }

    /// Decisions so far.
    pub fn decisions(&self) -> u64 {
        self.decisions
    }

    /// Decisions at which a current other than the base law's was applied.
    pub fn changed_decisions(&self) -> u64 {
        self.changed_decisions
    }

    /// Decisions at which the screen's pick lost the second look, so the base law's current
    /// was applied (always 0 without `confirm_samples`).
    pub fn overturned_decisions(&self) -> u64 {
        self.overturned_decisions
    }

    /// True while the real simulation is finite (see [`Simulation::is_finite`]).
    pub fn is_finite(&self) -> bool {
        self.sim.is_finite()
    }

    /// One control period at the best candidate current.
    pub fn step(&mut self) -> StepRecord {
        self.step_observed(|_| {})
    }

    /// [`Self::step`], handing `on_substep` the real simulation's outputs at every
    /// integration substep's end ([`crate::integrate::advance_period_observed`]).
    pub fn step_observed(&mut self, on_substep: impl FnMut(&Outputs)) -> StepRecord {
        let d = self.law.decide(&self.sim, self.road, self.decisions);
        self.decisions += 1;
        self.rollout_periods += d.rollout_periods;
        if d.current_a != d.base_current_a {
            self.changed_decisions += 1;
        }
        self.overturned_decisions += u64::from(d.overturned);
        let measurement = self.sim.measurement();
        self.sim.step_with_current_observed(measurement, d.current_a, on_substep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvParams, MAX_CURRENT_LEVELS};
    use crate::metrics::RideMetrics;
    use crate::road::{RoadClass, SampledRoad};

    const PERIOD_S: f64 = 0.005;

    fn setup() -> (QuarterCarParams, IntegratorParams, MrDamperParams, IsoRoadParams, CurrentLevels, LqrWeights) {
        let car = QuarterCarParams::default();
        let integ = IntegratorParams { control_period_s: PERIOD_S, substeps: 10, ..Default::default() };
        let dp = MrDamperParams::default();
        let road = IsoRoadParams::new(RoadClass::C, 20.0, PERIOD_S).unwrap();
        let levels = EnvParams::default_for(dp).unwrap().levels;
        (car, integ, dp, road, levels, LqrWeights::default())
    }

    /// A run's first `N` steps (no allocation: the crate's tests run without `std` too).
    fn run_on<R: RoadProfile, const N: usize>(real: R, params: RolloutParams) -> (RolloutRun<R>, [StepRecord; N]) {
        let (car, integ, dp, road, levels, w) = setup();
        let base = ClippedLqr::new(&car, &w, dp).unwrap();
        let law = RolloutLaw::new(&car, base, w, levels, params, PERIOD_S).unwrap();
        let mut run = RolloutRun::new(car, integ, MrDamper::new(dp).unwrap(), law, road, real);
        // `from_fn` calls in index order, so record `k` is step `k`.
        let records = core::array::from_fn(|_| run.step());
        (run, records)
    }

    fn quick() -> RolloutParams {
        RolloutParams { horizon_s: 0.05, samples: 2, seed: 7, terminal_weight: 0.0, confirm_samples: 0 }
    }

    #[test]
    fn never_reads_the_road_ahead() {
        // The same road up to sample 60, then two different continuations: the first 59
        // decisions (which have seen samples up to 59) must agree to the bit.
        let mut a: [f64; 200] = {
            let mut r = IsoRoad::seeded(setup().3, 3);
            core::array::from_fn(|_| r.next_m())
        };
        let (_, ra) = run_on::<_, 120>(SampledRoad::new(&a).unwrap(), quick());
        for z in &mut a[60..] {
            *z += 0.05;
        }
        let (_, rb) = run_on::<_, 120>(SampledRoad::new(&a).unwrap(), quick());
        assert_eq!(ra[..59], rb[..59]);
        assert_ne!(ra[60..], rb[60..]);
    }

    #[test]
    fn deterministic_and_seeded() {
        let road = IsoRoad::seeded(setup().3, 5);
        let (_, a) = run_on::<_, 100>(road.clone(), quick());
        let (_, b) = run_on::<_, 100>(road.clone(), quick());
        assert_eq!(a, b);
        let (_, c) = run_on::<_, 100>(road, RolloutParams { seed: 8, ..quick() });
        assert_ne!(a, c, "another seed draws other road futures");
    }

    #[test]
    fn charges_no_more_than_the_base_law_up_to_sampling_error() {
        // On 4 s of a class C road the law's charged cost (the base law's own weights) is at
        // most the base law's, up to the sampling error of 4 road futures, and it departs from
        // the base law at some decisions. (Charged at the end-of-period sample it was 3 % below:
        // most of that gain was in what the sample did not see, docs/results.md, fifteenth round.)
        let (car, integ, dp, road, _, w) = setup();
        let base = ClippedLqr::new(&car, &w, dp).unwrap();
        let mut lqr = Simulation::new(car, integ, MrDamper::new(dp).unwrap(), base, IsoRoad::seeded(road, 11));
        let params = RolloutParams { horizon_s: 0.25, samples: 4, seed: 1, terminal_weight: 0.0, confirm_samples: 0 };
        let (mut run, _) = run_on::<_, 0>(IsoRoad::seeded(road, 11), params);
        let (mut cost_lqr, mut cost_rollout) = (0.0, 0.0);
        let (mut m_lqr, mut m_rollout) = (RideMetrics::default(), RideMetrics::default());
        for _ in 0..800 {
            let r = lqr.step();
            cost_lqr += run.law().stage_cost(&r);
            m_lqr.push(&r.period, r.effective_current_a);
            let r = run.step();
            cost_rollout += run.law().stage_cost(&r);
            m_rollout.push(&r.period, r.effective_current_a);
        }
        assert!(run.is_finite());
        assert!(run.changed_decisions() > 0 && run.changed_decisions() < run.decisions());
        assert!(cost_rollout < 1.01 * cost_lqr, "rollout {cost_rollout} vs base {cost_lqr}");
        assert_eq!(run.decisions(), 800);
    }

    #[test]
    fn charges_the_lqr_cost_to_go_beyond_the_horizon() {
        let (car, _, dp, _, levels, w) = setup();
        let base = ClippedLqr::new(&car, &w, dp).unwrap();
        let p = LqrProblem::new(&car, &w).solve().unwrap().p;
        let x = [0.01, -0.2, 0.003, 0.5];
        let xpx: f64 = (0..4).map(|i| (0..4).map(|j| x[i] * p[i][j] * x[j]).sum::<f64>()).sum();
        for weight in [0.0, 0.5, 2.0] {
            let params = RolloutParams { terminal_weight: weight, ..quick() };
            let law = RolloutLaw::new(&car, base, w, levels, params, PERIOD_S).unwrap();
            let want = weight * xpx / PERIOD_S;
            assert!((law.terminal_cost(&x) - want).abs() <= 1e-12 * want.max(1.0), "{weight}");
        }
        // The charge changes what the law decides, and stays deterministic.
        let road = IsoRoad::seeded(setup().3, 5);
        let (_, a) = run_on::<_, 100>(road.clone(), quick());
        let with = RolloutParams { terminal_weight: 1.0, ..quick() };
        let (_, b) = run_on::<_, 100>(road.clone(), with);
        let (_, c) = run_on::<_, 100>(road, with);
        assert_ne!(a, b);
        assert_eq!(b, c);
    }

    #[test]
    fn the_second_look_keeps_the_screens_pick_or_the_base_laws_current() {
        // On the states of a run, the decision with a second look is the screen's own pick or,
        // overturned, the base law's current; and some picks are overturned, not all.
        let (car, _, dp, road, levels, w) = setup();
        let base = ClippedLqr::new(&car, &w, dp).unwrap();
        let screen_only = RolloutLaw::new(&car, base, w, levels, quick(), PERIOD_S).unwrap();
        let params = RolloutParams { confirm_samples: 4, ..quick() };
        let confirmed = RolloutLaw::new(&car, base, w, levels, params, PERIOD_S).unwrap();
        let (mut run, _) = run_on::<_, 0>(IsoRoad::seeded(road, 5), quick());
        let (mut picks, mut overturned) = (0, 0);
        for decision in 0..200 {
            let a = screen_only.decide(run.simulation(), road, decision);
            let b = confirmed.decide(run.simulation(), road, decision);
            assert_eq!(b, confirmed.decide(run.simulation(), road, decision), "deterministic");
            assert!(!a.overturned);
            assert_eq!(a.base_current_a, b.base_current_a);
            if b.overturned {
                assert_eq!(b.current_a, b.base_current_a);
                assert_ne!(a.current_a, a.base_current_a);
                overturned += 1;
            } else {
                assert_eq!(a.current_a, b.current_a);
            }
            // The second look costs work only when the screen departs from the base law.
            assert_eq!(a.current_a == a.base_current_a, a.rollout_periods == b.rollout_periods);
            picks += u32::from(a.current_a != a.base_current_a);
            run.step();
        }
        assert!(overturned > 0 && overturned < picks, "{overturned} of {picks} picks overturned");
        // A run with the second look counts what it overturned.
        let (run, _) = run_on::<_, 200>(IsoRoad::seeded(road, 5), params);
        assert!(run.overturned_decisions() > 0);
        assert!(run.overturned_decisions() + run.changed_decisions() <= run.decisions());
    }

    #[test]
    fn level_costs_rank_the_levels_as_the_screen_does() {
        // Without a second look the costs are the screen's sums over the same futures, per
        // period: where the screen departs from the base law it picks the cheapest level.
        // Every level is costed on every future, none pruned, and the look's futures count too.
        let (car, _, dp, road, levels, w) = setup();
        let base = ClippedLqr::new(&car, &w, dp).unwrap();
        let law = RolloutLaw::new(&car, base, w, levels, quick(), PERIOD_S).unwrap();
        let looked = RolloutParams { confirm_samples: 3, ..quick() };
        let with_look = RolloutLaw::new(&car, base, w, levels, looked, PERIOD_S).unwrap();
        let (mut run, _) = run_on::<_, 0>(IsoRoad::seeded(road, 5), quick());
        let mut costs = [0.0; MAX_CURRENT_LEVELS];
        let mut again = [0.0; MAX_CURRENT_LEVELS];
        let costs = &mut costs[..levels.len()];
        let again = &mut again[..levels.len()];
        let mut departed = 0;
        for decision in 0..200 {
            let work = law.level_costs(run.simulation(), road, decision, costs);
            assert_eq!(work, levels.len() as u64 * 2 * u64::from(law.horizon_periods()));
            assert!(costs.iter().all(|c| c.is_finite() && *c > 0.0), "{costs:?}");
            let d = law.decide(run.simulation(), road, decision);
            if d.current_a != d.base_current_a {
                let cheapest = (0..costs.len()).min_by(|&a, &b| costs[a].total_cmp(&costs[b])).unwrap();
                assert_eq!(levels.levels()[cheapest], d.current_a, "decision {decision}");
                departed += 1;
            }
            let work = with_look.level_costs(run.simulation(), road, decision, again);
            assert_eq!(work, levels.len() as u64 * 5 * u64::from(law.horizon_periods()));
            assert_ne!(costs, again, "the look's futures are averaged in");
            assert_eq!(with_look.level_costs(run.simulation(), road, decision, costs), work);
            assert_eq!(costs, again, "deterministic");
            run.step();
        }
        assert!(departed > 0);
    }

    #[test]
    fn refuses_bad_settings() {
        let bad = [
            RolloutParams { samples: 0, ..quick() },
            RolloutParams { samples: MAX_ROLLOUT_SAMPLES + 1, ..quick() },
            RolloutParams { horizon_s: 0.0, ..quick() },
            RolloutParams { horizon_s: f64::NAN, ..quick() },
            RolloutParams { horizon_s: 6.0, ..quick() },
            RolloutParams { terminal_weight: -1.0, ..quick() },
            RolloutParams { terminal_weight: f64::NAN, ..quick() },
            RolloutParams { confirm_samples: MAX_ROLLOUT_SAMPLES + 1, ..quick() },
        ];
        for p in bad {
            assert!(p.validate().is_err(), "{p:?}");
        }
        let (car, _, dp, _, levels, w) = setup();
        let base = ClippedLqr::new(&car, &w, dp).unwrap();
        let short = RolloutParams { horizon_s: 0.001, ..quick() };
        let err = RolloutLaw::new(&car, base, w, levels, short, PERIOD_S).unwrap_err();
        assert_eq!(err.field, "rollout_horizon_s");
    }
}
