//! ISO 8608 random road profiles and replayed measured profiles.
//!
//! The displacement PSD of ISO 8608 is `G_q(n) = G_q(n0) (n / n0)^-2` with `n0 = 0.1` cycles/m.
//! In time, at constant speed `v`, it is realised as filtered white noise (an Ornstein–Uhlenbeck
//! process) `ż_r = −2π n00 v z_r + 2π n0 √(G_q(n0) v) w(t)` with `n00 = 0.011` cycles/m.
//! With `w` of unit intensity that formula gives *twice* the ISO one-sided PSD; this module uses
//! noise intensity 1/2 so the generated profile has the ISO one-sided PSD itself. The process is
//! discretised exactly: `z[k+1] = φ z[k] + σ √(1 − φ²) ξ[k]`, `φ = exp(−2π n00 v Δt)`, with the
//! stationary standard deviation `σ = √(π n0² G_q(n0) / (2 n00))` (independent of speed), so any
//! sample period gives the right statistics at its sample instants.

use crate::error::{in_range, positive, ParamError};
use crate::rng::Xoshiro256PlusPlus;

/// Reference spatial frequency of ISO 8608, cycles/m.
pub const ISO_REFERENCE_FREQUENCY_CPM: f64 = 0.1;
/// Low-frequency cut-off of the filtered-white-noise road, cycles/m.
pub const LOW_CUTOFF_FREQUENCY_CPM: f64 = 0.011;
/// Highest speed the models are validated for, m/s.
pub const MAX_SPEED_MPS: f64 = 40.0;
/// Default vehicle speed (`[road] speed_mps`, and the training env's), m/s: the only definition.
pub const DEFAULT_SPEED_MPS: f64 = 20.0;
/// Default road class (`[road] class`, and the training env's): the only definition.
pub const DEFAULT_ROAD_CLASS: RoadClass = RoadClass::C;

/// ISO 8608 road class, A (very good) to H (very poor).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum RoadClass {
    /// G_q(n0) = 16e-6 m³.
    A,
    /// 64e-6 m³.
    B,
    /// 256e-6 m³.
    C,
    /// 1 024e-6 m³.
    D,
    /// 4 096e-6 m³.
    E,
    /// 16 384e-6 m³.
    F,
    /// 65 536e-6 m³.
    G,
    /// 262 144e-6 m³.
    H,
}

impl RoadClass {
    /// All classes, A to H.
    pub const ALL: [RoadClass; 8] = [
        RoadClass::A,
        RoadClass::B,
        RoadClass::C,
        RoadClass::D,
        RoadClass::E,
        RoadClass::F,
        RoadClass::G,
        RoadClass::H,
    ];

    /// Geometric-mean displacement PSD at n0 = 0.1 cycles/m, m³ (ISO 8608 table).
    pub fn psd_at_n0_m3(self) -> f64 {
        // Each class is a factor 4 above the previous one, starting at 16e-6 m³.
        16e-6 * libm::pow(4.0, self as u8 as f64)
    }

    /// The class named by one letter `A`–`H` (case-insensitive).
    pub fn from_letter(letter: char) -> Option<Self> {
        let idx = (letter.to_ascii_uppercase() as u32).checked_sub('A' as u32)?;
        Self::ALL.get(idx as usize).copied()
    }

    /// The class letter.
    pub fn letter(self) -> char {
        (b'A' + self as u8) as char
    }

    /// One-sided ISO displacement PSD `G_q(n)` at spatial frequency `n_cpm`, m³.
    pub fn psd_m3(self, n_cpm: f64) -> f64 {
        let ratio = n_cpm / ISO_REFERENCE_FREQUENCY_CPM;
        self.psd_at_n0_m3() / (ratio * ratio)
    }
}

/// A source of road displacement samples at a fixed sample period.
pub trait RoadProfile {
    /// The next road displacement sample, m.
    fn next_m(&mut self) -> f64;
}

impl<T: RoadProfile + ?Sized> RoadProfile for &mut T {
    fn next_m(&mut self) -> f64 {
        (**self).next_m()
    }
}

/// Validated parameters of a random ISO 8608 road.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IsoRoadParams {
    /// Road class.
    pub class: RoadClass,
    /// Vehicle speed, m/s (0 < v ≤ 40).
    pub speed_mps: f64,
    /// Time between samples, s.
    pub sample_period_s: f64,
}

impl IsoRoadParams {
    /// Checks the speed and sample period.
    pub fn new(class: RoadClass, speed_mps: f64, sample_period_s: f64) -> Result<Self, ParamError> {
        positive("speed_mps", speed_mps)?;
        in_range("speed_mps", speed_mps, 0.0, MAX_SPEED_MPS)?;
        positive("sample_period_s", sample_period_s)?;
        Ok(Self { class, speed_mps, sample_period_s })
    }

    /// Stationary standard deviation of the profile, m.
    pub fn stationary_std_m(&self) -> f64 {
        let n0 = ISO_REFERENCE_FREQUENCY_CPM;
        libm::sqrt(core::f64::consts::PI * n0 * n0 * self.class.psd_at_n0_m3() / (2.0 * LOW_CUTOFF_FREQUENCY_CPM))
    }

    /// Temporal corner frequency `2π n00 v` of the filter, rad/s.
    pub fn corner_rad_per_s(&self) -> f64 {
        core::f64::consts::TAU * LOW_CUTOFF_FREQUENCY_CPM * self.speed_mps
    }

    /// φ = exp(−2π n00 v T), the profile's autocorrelation over one sample: the factor of
    /// the exact Ornstein–Uhlenbeck step, and of the conditional mean one sample ahead.
    pub fn decay_per_sample(&self) -> f64 {
        libm::exp(-self.corner_rad_per_s() * self.sample_period_s)
    }
}

/// Random ISO 8608 road: exact OU discretisation driven by a seeded xoshiro256++ stream.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IsoRoad {
    phi: f64,
    innovation_std_m: f64,
    z_m: f64,
    rng: Xoshiro256PlusPlus,
}

impl IsoRoad {
    /// A road whose first sample is drawn from the stationary distribution.
    pub fn new(params: IsoRoadParams, rng: Xoshiro256PlusPlus) -> Self {
        let phi = params.decay_per_sample();
        let std = params.stationary_std_m();
        let mut road = Self { phi, innovation_std_m: std * libm::sqrt(1.0 - phi * phi), z_m: 0.0, rng };
        road.z_m = std * road.rng.standard_normal();
        road
    }

    /// One draw of the road's future given its present height `z_now_m`: its first sample
    /// is the one after `z_now_m` (a sampling planner's road, `crate::rollout`).
    pub fn continuing_from(params: IsoRoadParams, z_now_m: f64, rng: Xoshiro256PlusPlus) -> Self {
        let phi = params.decay_per_sample();
        let std = params.stationary_std_m();
        let mut road = Self { phi, innovation_std_m: std * libm::sqrt(1.0 - phi * phi), z_m: z_now_m, rng };
        road.next_m();
        road
    }

    /// A road for `seed` on stream 0.
    pub fn seeded(params: IsoRoadParams, seed: u64) -> Self {
        Self::new(params, Xoshiro256PlusPlus::new(seed, 0))
    }
}

impl RoadProfile for IsoRoad {
    fn next_m(&mut self) -> f64 {
        let z = self.z_m;
        self.z_m = self.phi * z + self.innovation_std_m * self.rng.standard_normal();
        z
    }
}

/// A measured (or pre-generated) profile replayed sample by sample; holds its last value
/// after the end.
#[derive(Debug, Clone)]
pub struct SampledRoad<'a> {
    samples_m: &'a [f64],
    next: usize,
}

impl<'a> SampledRoad<'a> {
    /// Replays `samples_m`, which must be non-empty and finite.
    pub fn new(samples_m: &'a [f64]) -> Result<Self, ParamError> {
        if samples_m.is_empty() {
            return Err(ParamError::new("road_samples_m", crate::error::ParamErrorKind::OutOfRange, 0.0));
        }
        if let Some(bad) = samples_m.iter().find(|z| !z.is_finite()) {
            return Err(ParamError::new("road_samples_m", crate::error::ParamErrorKind::NotFinite, *bad));
        }
        Ok(Self { samples_m, next: 0 })
    }
}

impl RoadProfile for SampledRoad<'_> {
    fn next_m(&mut self) -> f64 {
        let z = self.samples_m[self.next.min(self.samples_m.len() - 1)];
        self.next = self.next.saturating_add(1);
        z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_table_matches_iso() {
        let want = [16.0, 64.0, 256.0, 1024.0, 4096.0, 16384.0, 65536.0, 262144.0];
        for (c, w) in RoadClass::ALL.iter().zip(want) {
            assert!((c.psd_at_n0_m3() / 1e-6 - w).abs() < 1e-9);
            assert_eq!(RoadClass::from_letter(c.letter()), Some(*c));
        }
        assert_eq!(RoadClass::from_letter('c'), Some(RoadClass::C));
        assert_eq!(RoadClass::from_letter('I'), None);
        assert_eq!(RoadClass::from_letter('!'), None);
    }

    #[test]
    fn rejects_bad_speed() {
        assert!(IsoRoadParams::new(RoadClass::C, 0.0, 1e-3).is_err());
        assert!(IsoRoadParams::new(RoadClass::C, 41.0, 1e-3).is_err());
        assert!(IsoRoadParams::new(RoadClass::C, 20.0, -1e-3).is_err());
    }

    #[test]
    fn stationary_variance() {
        let p = IsoRoadParams::new(RoadClass::C, 20.0, 1e-2).unwrap();
        let mut road = IsoRoad::seeded(p, 3);
        let n = 400_000;
        let s2: f64 = (0..n).map(|_| road.next_m().powi(2)).sum::<f64>() / n as f64;
        let want = p.stationary_std_m().powi(2);
        assert!((s2 / want - 1.0).abs() < 0.05, "{s2} vs {want}");
    }

    #[test]
    fn sampled_road_replays_and_holds() {
        let data = [1.0, 2.0];
        let mut r = SampledRoad::new(&data).unwrap();
        assert_eq!([r.next_m(), r.next_m(), r.next_m()], [1.0, 2.0, 2.0]);
        assert!(SampledRoad::new(&[]).is_err());
        assert!(SampledRoad::new(&[f64::NAN]).is_err());
    }
}
