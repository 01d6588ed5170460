//! Running RMS and peak statistics of the ride outputs, over the whole of every control period
//! (the trapezoid rule over its integrator substeps).

use crate::quarter_car::{PeriodOutputs, PeriodSignal};

/// RMS and peak of one signal, accumulated sample by sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RunningStat {
    count: u64,
    sum_sq: f64,
    sum: f64,
    peak_abs: f64,
}

impl RunningStat {
    /// Adds one sample.
    #[inline]
    pub fn push(&mut self, x: f64) {
        self.count += 1;
        self.sum += x;
        self.sum_sq += x * x;
        let a = libm::fabs(x);
        if a > self.peak_abs {
            self.peak_abs = a;
        }
    }
    /// Adds one control period of a signal: its mean, mean square and peak over the period
    /// (periods are equally long, so the RMS is over the whole run).
    #[inline]
    pub fn push_period(&mut self, s: &PeriodSignal) {
        self.count += 1;
        self.sum += s.mean;
        self.sum_sq += s.mean_square;
        if s.peak_abs > self.peak_abs {
            self.peak_abs = s.peak_abs;
        }
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }
    /// Root mean square (0 when empty).
    pub fn rms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            libm::sqrt(self.sum_sq / self.count as f64)
        }
    }
    /// Mean (0 when empty).
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum / self.count as f64
        }
    }
    /// Largest absolute value seen.
    pub fn peak_abs(&self) -> f64 {
        self.peak_abs
    }
}

/// Statistics of the three ride outputs, the damper force and the current.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RideMetrics {
    /// Body acceleration, m/s².
    pub body_acc_mps2: RunningStat,
    /// Suspension deflection, m.
    pub suspension_deflection_m: RunningStat,
    /// Dynamic tire load, N.
    pub dynamic_tire_load_n: RunningStat,
    /// Damper force, N.
    pub damper_force_n: RunningStat,
    /// Effective damper current, A.
    pub current_a: RunningStat,
}

/// Names of the values of [`RideMetrics::summary`], in its order: the keys of every metrics
/// report (Python `simulate`/`ClosedLoop`, `policy-runner --simulate`).
pub const SUMMARY_NAMES: [&str; 8] = [
    "rms_body_acc_mps2",
    "rms_suspension_deflection_m",
    "rms_dynamic_tire_load_n",
    "peak_body_acc_mps2",
    "peak_suspension_deflection_m",
    "peak_dynamic_tire_load_n",
    "rms_damper_force_n",
    "mean_current_a",
];

/// Key of the sample count that follows the [`SUMMARY_NAMES`] values in a metrics report.
pub const SAMPLES_NAME: &str = "samples";

impl RideMetrics {
    /// The reported values, named by [`SUMMARY_NAMES`].
    pub fn summary(&self) -> [f64; SUMMARY_NAMES.len()] {
        [
            self.body_acc_mps2.rms(),
            self.suspension_deflection_m.rms(),
            self.dynamic_tire_load_n.rms(),
            self.body_acc_mps2.peak_abs(),
            self.suspension_deflection_m.peak_abs(),
            self.dynamic_tire_load_n.peak_abs(),
            self.damper_force_n.rms(),
            self.current_a.mean(),
        ]
    }

    /// Number of recorded samples (reported as [`SAMPLES_NAME`]).
    pub fn samples(&self) -> u64 {
        self.body_acc_mps2.count()
    }

    /// Adds one control period of every signal (`period`, over its substeps) and the
    /// effective current at its end.
    #[inline]
    pub fn push(&mut self, period: &PeriodOutputs, current_a: f64) {
        self.body_acc_mps2.push_period(&period.body_acc_mps2);
        self.suspension_deflection_m.push_period(&period.suspension_deflection_m);
        self.dynamic_tire_load_n.push_period(&period.dynamic_tire_load_n);
        self.damper_force_n.push_period(&period.damper_force_n);
        self.current_a.push(current_a);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_and_peak() {
        let mut s = RunningStat::default();
        assert_eq!(s.rms(), 0.0);
        for x in [3.0, -4.0] {
            s.push(x);
        }
        assert!((s.rms() - 12.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.peak_abs(), 4.0);
        assert_eq!(s.mean(), -0.5);
        assert_eq!(s.count(), 2);
    }
}
