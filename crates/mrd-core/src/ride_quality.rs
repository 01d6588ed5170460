//! What suspension engineers read besides the RMS values of [`crate::metrics::RideMetrics`]:
//! the ISO 2631-1 comfort metrics of the body acceleration ([`crate::comfort`]) and the
//! road-holding and working-space margins ([`crate::road_holding`]), accumulated in the same
//! pass as the RMS values. A run samples them at its integration substeps
//! ([`RideQuality::for_integrator`], [`RideQuality::observe_substep`]), at most
//! [`MAX_STRIDE_PERIOD_S`] apart: the end of each control period alone (200 Hz at the agents'
//! 5 ms) aliases a current switched every period into the weighted band.

use crate::comfort::{ComfortSummary, TooShort, WeightedComfort};
use crate::error::ParamError;
use crate::integrate::IntegratorParams;
use crate::quarter_car::{Outputs, QuarterCarParams};
use crate::road_holding::{MarginLimits, MarginSummary, RoadHoldingMargins, GRAVITY_MPS2};

/// Keys of [`RideQuality::comfort_summary`], in its order.
pub const COMFORT_NAMES: [&str; 4] =
    ["rms_weighted_body_acc_mps2", "vdv_body_mps175", "crest_factor_body", "mtvv_body_mps2"];

/// Keys of [`RideQuality::margin_summary`], in its order.
pub const MARGIN_NAMES: [&str; 3] =
    ["lift_off_probability", "tire_load_p99_over_static", "deflection_within_80pct_fraction"];

/// Longest period at which a run samples comfort and margins, s (1 kHz): it takes every
/// integration substep's end, or every k-th with k the most that divides the period's substeps
/// and keeps to this (see [`sample_stride`]).
pub const MAX_STRIDE_PERIOD_S: f64 = 1e-3;

/// Substeps between two ride-quality samples of a run with `integrator`: the largest divisor k
/// of its substeps with k × step ≤ [`MAX_STRIDE_PERIOD_S`] (1 when one substep is longer), so
/// every period's end is a sample. 1 ms / 2 substeps (the default) and 5 ms / 10 (the agents)
/// both sample every 1 ms.
pub fn sample_stride(integrator: &IntegratorParams) -> u32 {
    let step_s = integrator.step_s();
    (1..=integrator.substeps)
        .rev()
        .find(|&k| integrator.substeps.is_multiple_of(k) && f64::from(k) * step_s <= MAX_STRIDE_PERIOD_S * (1.0 + 1e-9))
        .unwrap_or(1)
}

/// Comfort and margins of one run at one sample period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RideQuality {
    comfort: WeightedComfort,
    margins: RoadHoldingMargins,
    /// Substeps per sample ([`sample_stride`]; 1 when built by [`Self::new`]).
    stride: u32,
    /// Substeps since the last sample.
    since_sample: u32,
}

impl RideQuality {
    /// For `car` sampled every `sample_period_s` (see [`crate::comfort::WkFilter::new`]), with
    /// the static wheel load (m_s + m_u) g and the suspension working space `working_space_m`.
    pub fn new(car: &QuarterCarParams, sample_period_s: f64, working_space_m: f64) -> Result<Self, ParamError> {
        let static_load_n = (car.sprung_mass_kg + car.unsprung_mass_kg) * GRAVITY_MPS2;
        Ok(Self {
            comfort: WeightedComfort::new(sample_period_s)?,
            margins: RoadHoldingMargins::new(MarginLimits::new(static_load_n, working_space_m)?),
            stride: 1,
            since_sample: 0,
        })
    }

    /// For a run of `car` with `integrator`, fed every substep's outputs by
    /// [`Self::observe_substep`] and sampling every [`sample_stride`]-th; fails when one
    /// substep is too long for the W_k weighting ([`crate::comfort::MAX_SAMPLE_PERIOD_S`]).
    pub fn for_integrator(
        car: &QuarterCarParams,
        integrator: &IntegratorParams,
        working_space_m: f64,
    ) -> Result<Self, ParamError> {
        let stride = sample_stride(integrator);
        let mut q = Self::new(car, f64::from(stride) * integrator.step_s(), working_space_m)?;
        q.stride = stride;
        Ok(q)
    }

    /// A sample before recording starts (the warm-up): only the weighting filter runs.
    #[inline]
    pub fn observe_unrecorded(&mut self, outputs: &Outputs) {
        self.comfort.observe_unrecorded(outputs.body_acc_mps2);
    }

    /// Records one sample.
    #[inline]
    pub fn push(&mut self, outputs: &Outputs) {
        self.comfort.push(outputs.body_acc_mps2);
        self.margins.push(outputs);
    }

    /// The outputs at the end of one integration substep (in order, from the run's start):
    /// every [`sample_stride`]-th is a sample, recorded ([`Self::push`]) or of the warm-up
    /// ([`Self::observe_unrecorded`]). A sample with a non-finite output (a diverging run's)
    /// is left out, so the accumulators never hold NaN.
    #[inline]
    pub fn observe_substep(&mut self, outputs: &Outputs, recorded: bool) {
        self.since_sample += 1;
        if self.since_sample < self.stride {
            return;
        }
        self.since_sample = 0;
        if !(outputs.body_acc_mps2.is_finite()
            && outputs.suspension_deflection_m.is_finite()
            && outputs.dynamic_tire_load_n.is_finite())
        {
            return;
        }
        if recorded {
            self.push(outputs);
        } else {
            self.observe_unrecorded(outputs);
        }
    }

    /// The comfort values named by [`COMFORT_NAMES`], or why the run was too short.
    pub fn comfort_summary(&self) -> Result<[f64; COMFORT_NAMES.len()], TooShort> {
        let ComfortSummary { rms_weighted_mps2, vdv_mps175, crest_factor, mtvv_mps2 } = self.comfort.summary()?;
        Ok([rms_weighted_mps2, vdv_mps175, crest_factor, mtvv_mps2])
    }

    /// The margins named by [`MARGIN_NAMES`].
    pub fn margin_summary(&self) -> [f64; MARGIN_NAMES.len()] {
        let MarginSummary { lift_off_probability, tire_load_p99_over_static, deflection_within_80pct_fraction } =
            self.margins.summary();
        [lift_off_probability, tire_load_p99_over_static, deflection_within_80pct_fraction]
    }

    /// Static wheel load the margins compare against, N.
    pub fn static_load_n(&self) -> f64 {
        self.margins.limits().static_load_n
    }

    /// Recorded samples.
    pub fn samples(&self) -> u64 {
        self.comfort.count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road_holding::DEFAULT_WORKING_SPACE_M;

    #[test]
    fn static_load_of_the_default_car_is_the_objectives_limit() {
        let q = RideQuality::new(&QuarterCarParams::default(), 1e-3, DEFAULT_WORKING_SPACE_M).unwrap();
        assert!((q.static_load_n() - 3531.6).abs() < 1e-9);
        assert!(RideQuality::new(&QuarterCarParams::default(), 0.05, DEFAULT_WORKING_SPACE_M).is_err());
    }

    #[test]
    fn the_stride_divides_the_period_and_keeps_to_one_millisecond() {
        let stride = |period_s, substeps| {
            sample_stride(
                &IntegratorParams { control_period_s: period_s, substeps, ..IntegratorParams::default() }
                    .validate()
                    .unwrap(),
            )
        };
        assert_eq!(stride(1e-3, 2), 2); // the default: each period's end
        assert_eq!(stride(5e-3, 10), 2); // the agents: every 1 ms
        assert_eq!(stride(5e-3, 7), 1); // no divisor at <= 1 ms but 1
        assert_eq!(stride(20e-3, 40), 2);
        assert_eq!(stride(2e-3, 1), 1); // one substep longer than 1 ms
        assert_eq!(stride(1e-4, 1), 1);
    }

    /// Comfort and margins of a run whose current switches between 0 and 3 A at 5 ms periods
    /// (10 substeps of 0.5 ms, a sample every 2nd), fed every substep's outputs, are those of
    /// the same run stepped at 1 ms periods of 2 substeps (every current held for 5 periods,
    /// the road's samples the linear interpolation of the coarse ones) sampled at each period's
    /// end. The end-of-period samples of the 5 ms run alone give other values: what was
    /// reported before, aliased.
    #[test]
    fn every_stride_of_substeps_is_what_a_run_at_that_period_sees() {
        use crate::control::ConstantCurrent;
        use crate::damper::{MrDamper, MrDamperParams};
        use crate::road::SampledRoad;
        use crate::simulation::Simulation;

        const SUB: usize = 10;
        const FINE: usize = 5; // 1 ms periods per 5 ms period
        const PERIODS: usize = 1_800; // 9 s at 5 ms
        let mut coarse_road = [0.0; PERIODS + 1];
        for (k, z) in coarse_road.iter_mut().enumerate() {
            let t = k as f64 * 5e-3;
            *z =
                0.03 * libm::sin(core::f64::consts::TAU * 1.3 * t) + 0.01 * libm::sin(core::f64::consts::TAU * 9.0 * t);
        }
        let mut fine_road = [0.0; PERIODS * FINE + 1];
        for (j, z) in fine_road.iter_mut().enumerate() {
            let (k, f) = (j / FINE, (j % FINE) as f64 / FINE as f64);
            let next = coarse_road[(k + 1).min(PERIODS)];
            *z = coarse_road[k] + (next - coarse_road[k]) * f;
        }
        let current = |k: usize| if (k * 7_919) % 5 < 2 { 3.0 } else { 0.0 };
        let car = QuarterCarParams::default();
        let damper = || MrDamper::new(MrDamperParams::default()).unwrap();
        let integrator = |period_s, substeps| {
            IntegratorParams { control_period_s: period_s, substeps, ..IntegratorParams::default() }.validate().unwrap()
        };
        let quality = |period_s| RideQuality::new(&car, period_s, DEFAULT_WORKING_SPACE_M).unwrap();

        let coarse_integrator = integrator(5e-3, SUB as u32);
        let mut coarse = Simulation::new(
            car,
            coarse_integrator,
            damper(),
            ConstantCurrent { current_a: 0.0 },
            SampledRoad::new(&coarse_road).unwrap(),
        );
        let mut strided = RideQuality::for_integrator(&car, &coarse_integrator, DEFAULT_WORKING_SPACE_M).unwrap();
        let mut period_ends = quality(5e-3);
        for k in 0..PERIODS {
            let m = coarse.measurement();
            let r = coarse.step_with_current_observed(m, current(k), |o| strided.observe_substep(o, true));
            period_ends.push(&r.outputs);
        }
        let mut fine = Simulation::new(
            car,
            integrator(1e-3, 2),
            damper(),
            ConstantCurrent { current_a: 0.0 },
            SampledRoad::new(&fine_road).unwrap(),
        );
        let mut reference = quality(1e-3);
        for j in 0..PERIODS * FINE {
            let m = fine.measurement();
            reference.push(&fine.step_with_current(m, current(j / FINE)).outputs);
        }

        let (got, want) = (strided.comfort_summary().unwrap(), reference.comfort_summary().unwrap());
        for (name, (g, w)) in COMFORT_NAMES.iter().zip(got.iter().zip(want)) {
            assert!((g - w).abs() <= 1e-9 * w.abs(), "{name}: {g} against {w}");
        }
        assert_eq!(strided.margin_summary(), reference.margin_summary());
        let aliased = period_ends.comfort_summary().unwrap();
        assert!((aliased[0] - want[0]).abs() > 0.01 * want[0], "a_w {} against {}", aliased[0], want[0]);
    }
}
