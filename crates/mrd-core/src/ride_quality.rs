//! What suspension engineers read besides the RMS values of [`crate::metrics::RideMetrics`]:
//! the ISO 2631-1 comfort metrics of the body acceleration ([`crate::comfort`]) and the
//! road-holding and working-space margins ([`crate::road_holding`]), accumulated in the same
//! pass as the RMS values (the callers push both per recorded control period).

use crate::comfort::{ComfortSummary, TooShort, WeightedComfort};
use crate::error::ParamError;
use crate::quarter_car::{Outputs, QuarterCarParams};
use crate::road_holding::{MarginLimits, MarginSummary, RoadHoldingMargins, GRAVITY_MPS2};

/// Keys of [`RideQuality::comfort_summary`], in its order.
pub const COMFORT_NAMES: [&str; 4] =
    ["rms_weighted_body_acc_mps2", "vdv_body_mps175", "crest_factor_body", "mtvv_body_mps2"];

/// Keys of [`RideQuality::margin_summary`], in its order.
pub const MARGIN_NAMES: [&str; 3] =
    ["lift_off_probability", "tire_load_p99_over_static", "deflection_within_80pct_fraction"];

/// Comfort and margins of one run at one sample period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RideQuality {
    comfort: WeightedComfort,
    margins: RoadHoldingMargins,
}

impl RideQuality {
    /// For `car` sampled every `sample_period_s` (see [`crate::comfort::WkFilter::new`]), with
    /// the static wheel load (m_s + m_u) g and the suspension working space `working_space_m`.
    pub fn new(car: &QuarterCarParams, sample_period_s: f64, working_space_m: f64) -> Result<Self, ParamError> {
        let static_load_n = (car.sprung_mass_kg + car.unsprung_mass_kg) * GRAVITY_MPS2;
        Ok(Self {
            comfort: WeightedComfort::new(sample_period_s)?,
            margins: RoadHoldingMargins::new(MarginLimits::new(static_load_n, working_space_m)?),
        })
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
}
