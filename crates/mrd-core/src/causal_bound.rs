//! The causal bound: the least body acceleration that *any* causal controller (semi-active or
//! fully active, linear or not) can give the quarter car at a given deflection and tire load.
//!
//! **Model.** The linear quarter car with the force between body and wheel as its input,
//! driven by the ISO 8608 road of [`IsoRoad`](crate::road::IsoRoad) in its continuous form,
//! the Ornstein–Uhlenbeck process `ż_r = −λ z_r + w` with `λ = 2π n00 v` and `w` white of
//! intensity `W = 2 λ σ²` (`σ` the profile's stationary deviation). State
//! `x = [z_s − z_u, ż_s, z_u − z_r, ż_u, z_r]`, input `u = F_d`, noise `g w` with
//! `g = [0, 0, −1, 0, 1]`:
//!
//! ```text
//! ẋ1 = x2 − x4            ẋ3 = x4 + λ x5 − w
//! ẋ2 = (−k_s x1 − u)/m_s  ẋ4 = (k_s x1 + u − k_t x3)/m_u      ẋ5 = −λ x5 + w
//! ```
//!
//! **Why it bounds every causal controller.** For weights `w_x, w_t ≥ 0` the stationary cost
//! `E[a²/ā² + w_x x²/x̄² + w_t t²/t̄²]` (mean squares of body acc, deflection and tire load,
//! each over its passive value) is least, over *all* inputs that depend only on the past, for
//! the LQR with full state, and that least cost is `J*(w) = W gᵀPg` with `P` the stabilising
//! Riccati solution (the separation-free LQ theorem for full-state feedback). An MR damper
//! driven by any law, with or without a learned policy, only chooses a force that depends on
//! the past, so for it, too, `E[a²] ≥ J*(w) − w_x E[x²] − w_t E[t²]`. At deflection and tire
//! load no worse than `x₀, t₀` that gives the floor
//!
//! ```text
//! E[a²]/ā² ≥ max over w_x, w_t ≥ 0 of  J*(w) − w_x x₀² − w_t t₀²
//! ```
//!
//! (Lagrangian duality; every `w` gives a valid floor, the maximum the tightest). `J*` is
//! concave in `w` with gradient `(E[x²], E[t²])` of the optimum, so the maximum is found by
//! nested bisection on the sign of that gradient. The active LQR at the maximising weights
//! reaches the floor, so it is tight for an actuator free to push and pull; a damper, which
//! can only dissipate, stays above it.
//!
//! **What it does not cover.** The road ahead: the `preview-optimal` bound
//! ([`crate::preview`]) sees it and can go below this floor. The bound is on expected mean
//! squares of the stationary car; a simulated run's sample RMS scatters about it by its own
//! sampling error (a few tenths of a percent over 5 × 100 s). The simulation interpolates the
//! sampled road linearly within each control period, which removes only content above the
//! control rate.

use crate::error::{positive, ParamError, ParamErrorKind};
use crate::lqr;
use crate::quarter_car::QuarterCarParams;
use crate::road::IsoRoadParams;

/// States of the model: the four of the LQR and the road height.
pub const CAUSAL_BOUND_STATES: usize = 5;
const N: usize = CAUSAL_BOUND_STATES;
type Mat = [[f64; N]; N];
type Col = [f64; N];

/// Range of each dual weight the search explores (the weights are on ratios to passive, so
/// O(1) is typical; outside this range the floor changes by less than its own precision).
pub const DUAL_WEIGHT_RANGE: (f64, f64) = (1e-6, 1e6);
/// Bisection steps per weight (in log space: 2⁻⁴⁰ of the 12 decades).
const BISECTION_STEPS: usize = 40;
/// Newton–Kleinman iteration cap and relative tolerance on the gain.
const NEWTON_MAX_ITER: usize = 100;
const NEWTON_TOL: f64 = 1e-11;

/// Stationary mean squares of the three ride outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RideMeanSquares {
    /// E[z̈_s²], (m/s²)².
    pub body_acc_m2ps4: f64,
    /// E[(z_s − z_u)²], m².
    pub deflection_m2: f64,
    /// E[(k_t (z_u − z_r))²], N².
    pub tire_load_n2: f64,
}

impl RideMeanSquares {
    /// RMS ratios of `self` to `reference`: body acc, deflection, tire load.
    pub fn rms_ratios(&self, reference: &RideMeanSquares) -> [f64; 3] {
        [
            libm::sqrt(self.body_acc_m2ps4 / reference.body_acc_m2ps4),
            libm::sqrt(self.deflection_m2 / reference.deflection_m2),
            libm::sqrt(self.tire_load_n2 / reference.tire_load_n2),
        ]
    }
}

/// The best an unconstrained actuator with full state can do for one weighting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveOptimum {
    /// Gain `K` of `u = −K x`.
    pub gain: Col,
    /// Its stationary mean squares.
    pub mean_squares: RideMeanSquares,
    /// `J*(w)`: its cost, in squared ratios to passive.
    pub cost: f64,
}

/// The floor at one deflection and tire load, and where it comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyAccFloor {
    /// No causal controller has a lower RMS body acc, as a ratio to passive.
    pub body_acc_ratio: f64,
    /// The dual weights `(w_x, w_t)` that give it.
    pub weights: (f64, f64),
    /// RMS ratios (body acc, deflection, tire load) of the active LQR at those weights: it
    /// reaches the floor at deflection and tire load at most the given ones (up to the search's
    /// precision).
    pub active_ratios: [f64; 3],
}

/// The model of one car on one road, with its passive reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CausalBound {
    a: Mat,
    b: Col,
    /// Noise column times √W.
    g: Col,
    /// Body acceleration = `c·x + d u`.
    c: Col,
    d: f64,
    tire_stiffness_npm: f64,
    passive: RideMeanSquares,
    /// Gain of the passive damper, the Newton–Kleinman start.
    passive_gain: Col,
}

impl CausalBound {
    /// The model of `car` on `road`, with passive reference the linear damper
    /// `passive_damping_nspm` (both already validated; the damping is checked here).
    pub fn new(car: &QuarterCarParams, road: &IsoRoadParams, passive_damping_nspm: f64) -> Result<Self, ParamError> {
        positive("passive_damping_nspm", passive_damping_nspm)?;
        let (ms, mu, ks, kt) =
            (car.sprung_mass_kg, car.unsprung_mass_kg, car.suspension_stiffness_npm, car.tire_stiffness_npm);
        let lambda = road.corner_rad_per_s();
        let sigma = road.stationary_std_m();
        let root_w = libm::sqrt(2.0 * lambda) * sigma;
        let a = [
            [0.0, 1.0, 0.0, -1.0, 0.0],
            [-ks / ms, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, lambda],
            [ks / mu, 0.0, -kt / mu, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, -lambda],
        ];
        let b = [0.0, -1.0 / ms, 0.0, 1.0 / mu, 0.0];
        let g = [0.0, 0.0, -root_w, 0.0, root_w];
        let c = [-ks / ms, 0.0, 0.0, 0.0, 0.0];
        let mut out = Self {
            a,
            b,
            g,
            c,
            d: -1.0 / ms,
            tire_stiffness_npm: kt,
            passive: RideMeanSquares { body_acc_m2ps4: 1.0, deflection_m2: 1.0, tire_load_n2: 1.0 },
            passive_gain: [0.0, -passive_damping_nspm, 0.0, passive_damping_nspm, 0.0],
        };
        let passive_gain = out.passive_gain;
        out.passive = out.closed_loop(&passive_gain).ok_or(ParamError::new(
            "passive_damping_nspm",
            ParamErrorKind::Inconsistent,
            passive_damping_nspm,
        ))?;
        Ok(out)
    }

    /// The passive car's stationary mean squares.
    pub fn passive(&self) -> RideMeanSquares {
        self.passive
    }

    /// Stationary mean squares of the loop `u = −K x`, or None when it is not stable.
    pub fn closed_loop(&self, gain: &Col) -> Option<RideMeanSquares> {
        let ak = self.closed_matrix(gain);
        if !is_hurwitz(&ak) {
            return None;
        }
        // A_k X + X A_kᵀ + g gᵀ = 0, i.e. the Lyapunov form with A_kᵀ.
        let akt: Mat = core::array::from_fn(|i| core::array::from_fn(|j| ak[j][i]));
        let ggt: Mat = core::array::from_fn(|i| core::array::from_fn(|j| self.g[i] * self.g[j]));
        let x = lyapunov(&akt, &ggt)?;
        let ck: Col = core::array::from_fn(|j| self.c[j] - self.d * gain[j]);
        let acc = quad(&x, &ck);
        let kt = self.tire_stiffness_npm;
        Some(RideMeanSquares { body_acc_m2ps4: acc, deflection_m2: x[0][0], tire_load_n2: kt * kt * x[2][2] })
            .filter(|m| m.body_acc_m2ps4 >= 0.0 && m.deflection_m2 >= 0.0 && m.tire_load_n2 >= 0.0)
    }

    /// The full-state LQR for `E[a²/ā² + w_x x²/x̄² + w_t t²/t̄²]` (bars: passive RMS), or None
    /// when the Riccati iteration finds no stabilising solution.
    pub fn active_optimum(&self, w_deflection: f64, w_tire_load: f64) -> Option<ActiveOptimum> {
        self.active_optimum_from(w_deflection, w_tire_load, &self.passive_gain)
    }

    /// [`Self::active_optimum`] with the Newton–Kleinman iteration started from `start`, which
    /// must stabilise the car (any earlier optimum's gain does: stability does not depend on
    /// the weights).
    fn active_optimum_from(&self, w_deflection: f64, w_tire_load: f64, start: &Col) -> Option<ActiveOptimum> {
        if !(w_deflection >= 0.0 && w_tire_load >= 0.0 && w_deflection.is_finite() && w_tire_load.is_finite()) {
            return None;
        }
        let p = &self.passive;
        let (wa, wx, wt) = (1.0 / p.body_acc_m2ps4, w_deflection / p.deflection_m2, w_tire_load / p.tire_load_n2);
        let kt = self.tire_stiffness_npm;
        let mut q: Mat = core::array::from_fn(|i| core::array::from_fn(|j| wa * self.c[i] * self.c[j]));
        q[0][0] += wx;
        q[2][2] += wt * kt * kt;
        let n: Col = core::array::from_fn(|i| wa * self.c[i] * self.d);
        let r = wa * self.d * self.d;
        let mut k = *start;
        for _ in 0..NEWTON_MAX_ITER {
            let ak = self.closed_matrix(&k);
            let qk: Mat = core::array::from_fn(|i| {
                core::array::from_fn(|j| q[i][j] - n[i] * k[j] - k[i] * n[j] + k[i] * r * k[j])
            });
            let pm = lyapunov(&ak, &qk)?;
            let next: Col = core::array::from_fn(|j| ((0..N).map(|i| self.b[i] * pm[i][j]).sum::<f64>() + n[j]) / r);
            let delta = (0..N).map(|i| libm::fabs(next[i] - k[i])).fold(0.0, f64::max);
            let size = next.iter().map(|v| libm::fabs(*v)).fold(0.0, f64::max);
            if !size.is_finite() {
                return None;
            }
            k = next;
            if delta <= NEWTON_TOL * size.max(1e-300) {
                let ms = self.closed_loop(&k)?;
                let cost = ms.body_acc_m2ps4 * wa + ms.deflection_m2 * wx + ms.tire_load_n2 * wt;
                return Some(ActiveOptimum { gain: k, mean_squares: ms, cost });
            }
        }
        None
    }

    /// The floor on body acc (RMS ratio to passive) of every causal controller whose
    /// deflection and tire-load RMS ratios are at most `deflection_ratio` and
    /// `tire_load_ratio`. Errors name a ratio that is not finite and positive.
    pub fn body_acc_floor(&self, deflection_ratio: f64, tire_load_ratio: f64) -> Result<BodyAccFloor, ParamError> {
        positive("deflection_ratio", deflection_ratio)?;
        positive("tire_load_ratio", tire_load_ratio)?;
        let (dx, dt) = (deflection_ratio * deflection_ratio, tire_load_ratio * tire_load_ratio);
        let p = self.passive;
        // Each solve starts from the last optimum's gain (a few Newton steps instead of ~15);
        // the search's sequence of solves is fixed, so the result still depends only on the
        // arguments.
        let last = core::cell::Cell::new(self.passive_gain);
        let solve = |wx: f64, wt: f64| -> Option<ActiveOptimum> {
            // (from a near-marginal optimum at an end of the weights' range the iteration can
            // fail; the passive start always serves)
            let o = self
                .active_optimum_from(wx, wt, &last.get())
                .or_else(|| self.active_optimum_from(wx, wt, &self.passive_gain))?;
            last.set(o.gain);
            Some(o)
        };
        // Inner problem: the best w_t for one w_x (the dual's w_t-gradient E[t²] − t₀² falls
        // with w_t); its value and the optimum there.
        let inner = |wx: f64| -> Option<(f64, f64, ActiveOptimum)> {
            let lagrangian = |o: &ActiveOptimum, wt: f64| o.cost - wx * dx - wt * dt;
            let at_zero = solve(wx, 0.0)?;
            if at_zero.mean_squares.tire_load_n2 / p.tire_load_n2 <= dt {
                return Some((lagrangian(&at_zero, 0.0), 0.0, at_zero));
            }
            let wt = bisect_log(|wt| Some(solve(wx, wt)?.mean_squares.tire_load_n2 / p.tire_load_n2 - dt))?;
            let o = solve(wx, wt)?;
            Some((lagrangian(&o, wt), wt, o))
        };
        let wx = bisect_log(|wx| {
            let (_, _, o) = inner(wx)?;
            Some(o.mean_squares.deflection_m2 / p.deflection_m2 - dx)
        })
        .ok_or(ParamError::new("deflection_ratio", ParamErrorKind::Inconsistent, deflection_ratio))?;
        let (value, wt, o) =
            inner(wx).ok_or(ParamError::new("deflection_ratio", ParamErrorKind::Inconsistent, deflection_ratio))?;
        Ok(BodyAccFloor {
            body_acc_ratio: libm::sqrt(value.max(0.0)),
            weights: (wx, wt),
            active_ratios: o.mean_squares.rms_ratios(&p),
        })
    }

    fn closed_matrix(&self, k: &Col) -> Mat {
        core::array::from_fn(|i| core::array::from_fn(|j| self.a[i][j] - self.b[i] * k[j]))
    }
}

/// The root in [`DUAL_WEIGHT_RANGE`] of the non-increasing `slope` (log-space bisection), or an
/// end of the range when the slope keeps one sign there; None when `slope` fails.
fn bisect_log(slope: impl Fn(f64) -> Option<f64>) -> Option<f64> {
    let (lo, hi) = (libm::log(DUAL_WEIGHT_RANGE.0), libm::log(DUAL_WEIGHT_RANGE.1));
    if slope(libm::exp(lo))? <= 0.0 {
        return Some(libm::exp(lo));
    }
    if slope(libm::exp(hi))? >= 0.0 {
        return Some(libm::exp(hi));
    }
    let (mut lo, mut hi) = (lo, hi);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if slope(libm::exp(mid))? > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(libm::exp(0.5 * (lo + hi)))
}

/// `vᵀ M v`.
fn quad(m: &Mat, v: &Col) -> f64 {
    (0..N).map(|i| (0..N).map(|j| v[i] * m[i][j] * v[j]).sum::<f64>()).sum()
}

/// Solves `Aᵀ P + P A + Q = 0` (symmetrised), or None if singular or not finite.
fn lyapunov(a: &Mat, q: &Mat) -> Option<Mat> {
    lqr::lyapunov::<N, { N * N }>(a, q)
}

/// True when every eigenvalue of `a` has a negative real part: the Lyapunov test, `Aᵀ P + P A
/// + I = 0` has a positive-definite solution exactly then (checked by Cholesky).
fn is_hurwitz(a: &Mat) -> bool {
    let eye: Mat = core::array::from_fn(|i| core::array::from_fn(|j| if i == j { 1.0 } else { 0.0 }));
    match lyapunov(a, &eye) {
        Some(p) => is_positive_definite(&p),
        None => false,
    }
}

fn is_positive_definite(m: &Mat) -> bool {
    let mut l = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            if i == j {
                let v = m[i][i] - s;
                if v.is_nan() || v <= 0.0 {
                    return false;
                }
                l[i][i] = libm::sqrt(v);
            } else {
                l[i][j] = (m[i][j] - s) / l[j][j];
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::RoadClass;

    fn bound(class: RoadClass) -> CausalBound {
        let road = IsoRoadParams::new(class, 20.0, 0.005).unwrap();
        CausalBound::new(&QuarterCarParams::default(), &road, 1_500.0).unwrap()
    }

    #[test]
    fn passive_matches_the_stationary_reference_values() {
        // MODEL.md §3 (and OBJECTIVE_SCALES): 1.400 m/s², 10.87 mm, 783.6 N on C at 20 m/s.
        let p = bound(RoadClass::C).passive();
        let rel = |x: f64, want: f64| (x - want).abs() / want;
        assert!(rel(p.body_acc_m2ps4.sqrt(), 1.400) < 0.01, "{p:?}");
        assert!(rel(p.deflection_m2.sqrt(), 0.010_87) < 0.01, "{p:?}");
        assert!(rel(p.tire_load_n2.sqrt(), 783.6) < 0.01, "{p:?}");
    }

    #[test]
    fn the_floor_is_reached_by_the_active_optimum_at_its_weights() {
        let b = bound(RoadClass::C);
        for (x0, t0) in [(1.0, 1.0), (1.021, 1.339), (0.84, 1.18)] {
            let f = b.body_acc_floor(x0, t0).unwrap();
            let [a, x, t] = f.active_ratios;
            assert!((a - f.body_acc_ratio).abs() < 1e-6, "{f:?}");
            assert!(x <= x0 * (1.0 + 1e-6) && t <= t0 * (1.0 + 1e-6), "{f:?}");
            assert!(f.body_acc_ratio > 0.3 && f.body_acc_ratio < 1.0, "{f:?}");
        }
    }

    #[test]
    fn every_weighting_gives_a_floor_below_the_tightest() {
        // Weak duality: any (w_x, w_t) is a valid floor, none above the maximised one.
        let b = bound(RoadClass::C);
        let (x0, t0) = (1.0, 1.0);
        let best = b.body_acc_floor(x0, t0).unwrap().body_acc_ratio;
        for wx in [0.01, 0.1, 1.0, 10.0] {
            for wt in [0.0, 0.01, 0.3, 3.0] {
                let o = b.active_optimum(wx, wt).unwrap();
                let floor = (o.cost - wx * x0 * x0 - wt * t0 * t0).max(0.0).sqrt();
                assert!(floor <= best + 1e-9, "w = ({wx}, {wt}): {floor} > {best}");
            }
        }
    }

    #[test]
    fn passive_lies_above_its_own_floor_and_looser_limits_lower_it() {
        let b = bound(RoadClass::C);
        let at_passive = b.body_acc_floor(1.0, 1.0).unwrap().body_acc_ratio;
        assert!(at_passive < 1.0);
        assert!(b.body_acc_floor(1.2, 1.0).unwrap().body_acc_ratio < at_passive);
        assert!(b.body_acc_floor(1.0, 1.3).unwrap().body_acc_ratio < at_passive);
        assert!(b.body_acc_floor(0.8, 1.0).unwrap().body_acc_ratio > at_passive);
    }

    #[test]
    fn ratios_do_not_depend_on_the_road_class() {
        let (c, d) = (bound(RoadClass::C), bound(RoadClass::D));
        let (fc, fd) = (c.body_acc_floor(1.02, 1.34).unwrap(), d.body_acc_floor(1.02, 1.34).unwrap());
        assert!((fc.body_acc_ratio - fd.body_acc_ratio).abs() < 1e-9);
        assert!((d.passive().body_acc_m2ps4 / c.passive().body_acc_m2ps4 - 4.0).abs() < 1e-9);
    }

    #[test]
    fn bad_ratios_are_errors() {
        let b = bound(RoadClass::C);
        assert_eq!(b.body_acc_floor(0.0, 1.0).unwrap_err().field, "deflection_ratio");
        assert_eq!(b.body_acc_floor(1.0, f64::NAN).unwrap_err().field, "tire_load_ratio");
        assert!(b.closed_loop(&[0.0, 1_500.0, 0.0, -1_500.0, 0.0]).is_none(), "negative damping is unstable");
    }
}
