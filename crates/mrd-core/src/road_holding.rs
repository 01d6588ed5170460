//! Road-holding and working-space margins of a run, streamed without allocation.
//!
//! - **Lift-off probability**: the fraction of samples in which the dynamic tire load exceeds
//!   the static wheel load in the unloading direction. The dynamic tire load of this project is
//!   `F_t = k_t (z_u − z_r)` (MODEL.md §1): positive when the tire is less compressed than at
//!   rest, so the contact force `F_static − F_t` would be negative (the wheel would leave the
//!   road) when `F_t > F_static`. The tire model stays linear, so this counts the time a real
//!   tire would be off the ground; it does not change the dynamics.
//! - **99th percentile of |F_t| / F_static**, from a log-linear histogram (64 bins per octave
//!   from 2⁻¹⁰ to 2⁶ of the static load, plus one bin below and one above): the reported value
//!   is the centre of the bin that holds the percentile, within 1/128 = 0.78 % of the exact
//!   sample percentile. Below 2⁻¹⁰ it reports 2⁻¹¹; above 2⁶ (a tire load 64 times the static
//!   load) it reports the largest ratio seen, an upper bound.
//! - **Working space**: the fraction of samples with |x_d| ≤ 80 % of the working space.

use crate::error::{positive, ParamError};
use crate::quarter_car::Outputs;

/// Gravity used for the static wheel load, m/s² (the objectives' F̄ = 3 531.6 N of the
/// 360 kg corner, docs/model.md).
pub const GRAVITY_MPS2: f64 = 9.81;
/// The suspension's working space, m: the objectives' deflection limit x̄ = 80 mm of
/// docs/model.md (the car has no end stops in the model).
pub const DEFAULT_WORKING_SPACE_M: f64 = 0.080;
/// Share of the working space inside which the deflection counts as "within", 0.8.
pub const WORKING_SPACE_SHARE: f64 = 0.8;
/// Which percentile of |F_t| / F_static is reported.
pub const TIRE_LOAD_PERCENTILE: f64 = 0.99;

const MANTISSA_BITS: u32 = 6;
const BINS_PER_OCTAVE: usize = 1 << MANTISSA_BITS;
const MIN_EXPONENT: i64 = -10;
const MAX_EXPONENT: i64 = 6;
const OCTAVES: usize = (MAX_EXPONENT - MIN_EXPONENT) as usize;
/// Below-range bin, the log-linear bins, the above-range bin.
const BINS: usize = OCTAVES * BINS_PER_OCTAVE + 2;

/// Counts of non-negative values in log-linear bins (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogHistogram {
    counts: [u64; BINS],
    total: u64,
    max: f64,
}

impl Default for LogHistogram {
    fn default() -> Self {
        Self { counts: [0; BINS], total: 0, max: 0.0 }
    }
}

impl LogHistogram {
    #[inline]
    fn bin(x: f64) -> usize {
        // Finite, ≥ 0 by the caller. The exponent and top mantissa bits of an f64 are its
        // octave and the position within it.
        let bits = x.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as i64 - 1023;
        if exponent < MIN_EXPONENT {
            0
        } else if exponent >= MAX_EXPONENT {
            BINS - 1
        } else {
            let within = ((bits >> (52 - MANTISSA_BITS)) as usize) & (BINS_PER_OCTAVE - 1);
            1 + (exponent - MIN_EXPONENT) as usize * BINS_PER_OCTAVE + within
        }
    }

    /// Adds `x` (|x| is counted; NaN counts as above range).
    #[inline]
    pub fn push(&mut self, x: f64) {
        let a = libm::fabs(x);
        let i = if a.is_finite() { Self::bin(a) } else { BINS - 1 };
        self.counts[i] += 1;
        self.total += 1;
        if a > self.max {
            self.max = a;
        }
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// The `q` quantile (0 < q ≤ 1): the centre of the bin holding the ⌈q n⌉-th smallest
    /// value (0 when empty).
    pub fn quantile(&self, q: f64) -> f64 {
        if self.total == 0 {
            return 0.0;
        }
        let rank = libm::ceil(q * self.total as f64).clamp(1.0, self.total as f64) as u64;
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Self::centre(i, self.max);
            }
        }
        self.max
    }

    fn centre(i: usize, max: f64) -> f64 {
        if i == 0 {
            libm::ldexp(1.0, MIN_EXPONENT as i32 - 1)
        } else if i == BINS - 1 {
            max
        } else {
            let octave = ((i - 1) / BINS_PER_OCTAVE) as i64 + MIN_EXPONENT;
            let within = ((i - 1) % BINS_PER_OCTAVE) as f64;
            libm::ldexp(1.0 + (within + 0.5) / BINS_PER_OCTAVE as f64, octave as i32)
        }
    }
}

/// What the margins compare against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarginLimits {
    /// Static wheel load (m_s + m_u) g, N.
    pub static_load_n: f64,
    /// Working space of the suspension, m.
    pub working_space_m: f64,
}

impl MarginLimits {
    /// Checks both are finite and positive.
    pub fn new(static_load_n: f64, working_space_m: f64) -> Result<Self, ParamError> {
        Ok(Self {
            static_load_n: positive("static_load_n", static_load_n)?,
            working_space_m: positive("working_space_m", working_space_m)?,
        })
    }
}

/// Lift-off count, |F_t| / F_static histogram and working-space count of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadHoldingMargins {
    limits: MarginLimits,
    inv_static_load: f64,
    deflection_limit_m: f64,
    count: u64,
    lift_off: u64,
    within_working_space: u64,
    tire_load_ratio: LogHistogram,
}

/// The margins of a run (see [`RoadHoldingMargins::summary`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarginSummary {
    /// Fraction of samples with F_t > F_static.
    pub lift_off_probability: f64,
    /// 99th percentile of |F_t| / F_static.
    pub tire_load_p99_over_static: f64,
    /// Fraction of samples with |x_d| ≤ 0.8 × working space.
    pub deflection_within_80pct_fraction: f64,
}

impl RoadHoldingMargins {
    /// Empty margins against validated `limits`.
    pub fn new(limits: MarginLimits) -> Self {
        Self {
            limits,
            inv_static_load: 1.0 / limits.static_load_n,
            deflection_limit_m: WORKING_SPACE_SHARE * limits.working_space_m,
            count: 0,
            lift_off: 0,
            within_working_space: 0,
            tire_load_ratio: LogHistogram::default(),
        }
    }

    /// The limits.
    pub fn limits(&self) -> MarginLimits {
        self.limits
    }

    /// Records one sample.
    #[inline]
    pub fn push(&mut self, o: &Outputs) {
        self.count += 1;
        self.lift_off += u64::from(o.dynamic_tire_load_n > self.limits.static_load_n);
        self.within_working_space += u64::from(libm::fabs(o.suspension_deflection_m) <= self.deflection_limit_m);
        self.tire_load_ratio.push(o.dynamic_tire_load_n * self.inv_static_load);
    }

    /// Recorded samples.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The margins (zeros when nothing was recorded).
    pub fn summary(&self) -> MarginSummary {
        let n = self.count.max(1) as f64;
        MarginSummary {
            lift_off_probability: self.lift_off as f64 / n,
            tire_load_p99_over_static: self.tire_load_ratio.quantile(TIRE_LOAD_PERCENTILE),
            deflection_within_80pct_fraction: self.within_working_space as f64 / n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Xoshiro256PlusPlus;

    #[test]
    fn histogram_quantile_is_within_its_resolution() {
        let mut rng = Xoshiro256PlusPlus::new(3, 0);
        let mut values = [0.0f64; 20_000];
        let mut h = LogHistogram::default();
        for v in values.iter_mut() {
            // Spread over several octaves, both signs.
            *v = rng.standard_normal() * 0.8;
            h.push(*v);
        }
        let mut sorted = values.map(libm::fabs);
        sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
        for q in [0.5, 0.9, 0.99, 0.999] {
            let exact = sorted[(libm::ceil(q * sorted.len() as f64) as usize) - 1];
            let got = h.quantile(q);
            assert!((got / exact - 1.0).abs() <= 1.0 / 128.0 + 1e-12, "q {q}: {got} vs {exact}");
        }
        assert_eq!(h.count(), 20_000);
    }

    #[test]
    fn histogram_edges() {
        let mut h = LogHistogram::default();
        assert_eq!(h.quantile(0.99), 0.0);
        h.push(0.0);
        assert_eq!(h.quantile(0.99), libm::ldexp(1.0, -11));
        h.push(1e6);
        assert_eq!(h.quantile(1.0), 1e6);
        h.push(f64::NAN);
        assert_eq!(h.count(), 3);
        // Exact powers of two sit at the bottom of their bin.
        let mut g = LogHistogram::default();
        g.push(1.0);
        assert!((g.quantile(0.5) - (1.0 + 0.5 / 64.0)).abs() < 1e-15);
    }

    #[test]
    fn margins_count_by_the_sign_convention() {
        let limits = MarginLimits::new(1000.0, 0.1).unwrap();
        let mut m = RoadHoldingMargins::new(limits);
        let out = |f: f64, x: f64| Outputs { body_acc_mps2: 0.0, suspension_deflection_m: x, dynamic_tire_load_n: f };
        m.push(&out(1500.0, 0.0)); // unloading beyond the static load: lift-off
        m.push(&out(-1500.0, 0.079)); // compressed: no lift-off; deflection within 80 mm
        m.push(&out(999.0, -0.081)); // below the static load; outside 80 % of 100 mm
        m.push(&out(0.0, 0.08)); // on the limit counts as within
        let s = m.summary();
        assert_eq!(s.lift_off_probability, 0.25);
        assert_eq!(s.deflection_within_80pct_fraction, 0.75);
        assert!((s.tire_load_p99_over_static / 1.5 - 1.0).abs() < 1.0 / 128.0);
        assert!(MarginLimits::new(0.0, 0.1).is_err() && MarginLimits::new(1.0, f64::NAN).is_err());
    }
}
