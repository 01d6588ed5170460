//! The fail-safe decision: raw sensor values → validity check → scaling → forward pass →
//! argmax → current level.
//!
//! * A raw component that is NaN or infinite, or outside `|raw_i| <= obs_limit_i`, makes the
//!   controller command the file's fallback level (and count it).
//! * Scaling is `(raw_i / obs_scale_i) as f32`, the division in f64 then one rounding to f32,
//!   exactly as `mrd_core::env::observe` scales the observation the policy was trained on.
//! * The decision is the first index of the largest logit (ties go to the lower level). A
//!   non-finite logit (possible only through f32 overflow inside the network) also takes the
//!   fallback level.

use crate::inference::Scratch;
use crate::weights::{Policy, MAX_INPUTS, MAX_WEIGHT_SLOTS};
use mrd_core::control::Measurement;
use mrd_core::env::{observables, MAX_OBSERVATION_SIZE};

/// Why a decision took the fallback level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallbackReason {
    /// Raw component `input` is NaN or infinite.
    NonFinite {
        /// Index of the component.
        input: usize,
    },
    /// Raw component `input` is beyond `obs_limit`.
    OutOfRange {
        /// Index of the component.
        input: usize,
    },
    /// The observation has `given` components instead of the policy's `n_inputs`.
    InputCount {
        /// Components given.
        given: usize,
    },
    /// Logit `level` is not finite (overflow inside the network).
    NonFiniteLogit {
        /// Level whose logit is not finite.
        level: usize,
    },
    /// No policy is loaded in the storage.
    NoPolicy,
    /// Int16 observation component `input` holds the invalid marker `-32768` (integer path).
    InvalidQuantized {
        /// Index of the component.
        input: usize,
    },
}

impl core::fmt::Display for FallbackReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FallbackReason::NonFinite { input } => write!(f, "input {input} is not finite"),
            FallbackReason::OutOfRange { input } => write!(f, "input {input} is beyond obs_limit"),
            FallbackReason::InputCount { given } => write!(f, "{given} inputs given, the policy needs another count"),
            FallbackReason::NonFiniteLogit { level } => write!(f, "logit {level} is not finite"),
            FallbackReason::NoPolicy => write!(f, "no policy loaded"),
            FallbackReason::InvalidQuantized { input } => write!(f, "int16 input {input} is the invalid marker -32768"),
        }
    }
}

/// One decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The level commanded (an index into `levels_a`).
    pub level: usize,
    /// Its current, A (0 when no policy is loaded).
    pub current_a: f64,
    /// `Some` when the fallback level was taken, with the reason.
    pub fallback: Option<FallbackReason>,
}

impl Decision {
    /// True when the fallback level was taken.
    pub fn is_fallback(&self) -> bool {
        self.fallback.is_some()
    }
}

/// Checks `raw` against `limit` and writes `(raw_i / scale_i) as f32` into `x` (all three of
/// `x`'s length; the caller passes equal lengths).
pub fn check_and_scale(raw: &[f64], scale: &[f64], limit: &[f64], x: &mut [f32]) -> Result<(), FallbackReason> {
    for (input, ((xi, &r), (&s, &lim))) in x.iter_mut().zip(raw).zip(scale.iter().zip(limit)).enumerate() {
        if !r.is_finite() {
            return Err(FallbackReason::NonFinite { input });
        }
        if !(-lim <= r && r <= lim) {
            return Err(FallbackReason::OutOfRange { input });
        }
        let scaled = (r / s) as f32;
        // A limit far beyond the scale could overflow f32; such an input is out of range too.
        if !scaled.is_finite() {
            return Err(FallbackReason::OutOfRange { input });
        }
        *xi = scaled;
    }
    Ok(())
}

/// The first index of the largest of `logits` (ties to the lower index); an error if any is
/// not finite. `Ok(0)` for an empty slice.
pub fn argmax(logits: &[f32]) -> Result<usize, FallbackReason> {
    let mut best = 0usize;
    let mut best_value = f32::NEG_INFINITY;
    for (level, &v) in logits.iter().enumerate() {
        if !v.is_finite() {
            return Err(FallbackReason::NonFiniteLogit { level });
        }
        if level == 0 || v > best_value {
            best = level;
            best_value = v;
        }
    }
    Ok(best)
}

/// A policy with its working memory and counters: one [`PolicyController::decide`] per control
/// period, no allocation, no panic on any input.
#[derive(Debug, Clone)]
pub struct PolicyController<'p, const SLOTS: usize = MAX_WEIGHT_SLOTS> {
    policy: &'p Policy<SLOTS>,
    scratch: Scratch,
    x: [f32; MAX_INPUTS],
    decisions: u64,
    fallbacks: u64,
    /// Current of the last decision, A (0 before the first): the `previous_current_a`
    /// observable when the controller drives a plant through [`Controller::current_a`].
    ///
    /// [`Controller::current_a`]: mrd_core::control::Controller::current_a
    last_current_a: f64,
}

impl<'p, const SLOTS: usize> PolicyController<'p, SLOTS> {
    /// A controller of `policy` with zeroed counters.
    pub fn new(policy: &'p Policy<SLOTS>) -> Self {
        Self { policy, scratch: Scratch::new(), x: [0.0; MAX_INPUTS], decisions: 0, fallbacks: 0, last_current_a: 0.0 }
    }

    /// The policy.
    pub fn policy(&self) -> &'p Policy<SLOTS> {
        self.policy
    }

    /// The decision for the raw (unscaled) observation `raw`.
    pub fn decide(&mut self, raw: &[f64]) -> Decision {
        self.decisions = self.decisions.saturating_add(1);
        let p = self.policy;
        let result = self.level_for(raw);
        let (level, fallback) = match result {
            Ok(level) => (level, None),
            Err(reason) => {
                self.fallbacks = self.fallbacks.saturating_add(1);
                let level = if reason == FallbackReason::NoPolicy { 0 } else { p.fallback_level() };
                (level, Some(reason))
            }
        };
        let current_a = p.levels_a().get(level).copied().unwrap_or(0.0);
        self.last_current_a = current_a;
        Decision { level, current_a, fallback }
    }

    /// Current of the last decision, A (0 before the first).
    pub fn last_current_a(&self) -> f64 {
        self.last_current_a
    }

    fn level_for(&mut self, raw: &[f64]) -> Result<usize, FallbackReason> {
        let p = self.policy;
        if !p.is_loaded() {
            return Err(FallbackReason::NoPolicy);
        }
        let n = p.n_inputs();
        let x = self.x.get_mut(..n).ok_or(FallbackReason::InputCount { given: raw.len() })?;
        if raw.len() != n {
            return Err(FallbackReason::InputCount { given: raw.len() });
        }
        check_and_scale(raw, p.obs_scale(), p.obs_limit(), x)?;
        let logits = p.forward(x, &mut self.scratch).ok_or(FallbackReason::InputCount { given: raw.len() })?;
        argmax(logits)
    }

    /// The scaled input of the last decision whose observation passed the checks.
    pub fn scaled_input(&self) -> &[f32] {
        self.x.get(..self.policy.n_inputs()).unwrap_or(&[])
    }

    /// Decisions so far.
    pub fn decisions(&self) -> u64 {
        self.decisions
    }

    /// Decisions that took the fallback level so far.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }
}

/// A controller that decides from the raw observation: the f32 [`PolicyController`] (format
/// v1) and the integer [`IntController`](crate::int_policy::IntController) (format v2).
pub trait Decide {
    /// Observation components the policy reads.
    fn n_inputs(&self) -> usize;
    /// The decision for the raw observation.
    fn decide(&mut self, raw: &[f64]) -> Decision;
    /// Decisions so far.
    fn decisions(&self) -> u64;
    /// Fallbacks so far.
    fn fallbacks(&self) -> u64;
}

impl<const SLOTS: usize> Decide for PolicyController<'_, SLOTS> {
    fn n_inputs(&self) -> usize {
        self.policy.n_inputs()
    }
    fn decide(&mut self, raw: &[f64]) -> Decision {
        PolicyController::decide(self, raw)
    }
    fn decisions(&self) -> u64 {
        self.decisions
    }
    fn fallbacks(&self) -> u64 {
        self.fallbacks
    }
}

impl Decide for crate::int_policy::IntController<'_, '_> {
    fn n_inputs(&self) -> usize {
        self.policy().n_inputs()
    }
    fn decide(&mut self, raw: &[f64]) -> Decision {
        crate::int_policy::IntController::decide(self, raw)
    }
    fn decisions(&self) -> u64 {
        crate::int_policy::IntController::decisions(self)
    }
    fn fallbacks(&self) -> u64 {
        crate::int_policy::IntController::fallbacks(self)
    }
}

/// Every raw observable of a measurement and the previous commanded current, in the order of
/// `mrd_core::env::OBSERVATION_NAMES`; a policy of `n` inputs reads the first `n`.
pub fn raw_observation(m: &Measurement, previous_current_a: f64) -> [f64; MAX_OBSERVATION_SIZE] {
    observables(m, previous_current_a)
}

impl<const SLOTS: usize> mrd_core::control::Controller for PolicyController<'_, SLOTS> {
    fn current_a(&mut self, measurement: &Measurement) -> f64 {
        let raw = raw_observation(measurement, self.last_current_a);
        let n = self.policy.n_inputs().min(MAX_OBSERVATION_SIZE);
        self.decide(raw.get(..n).unwrap_or(&raw)).current_a
    }
}
