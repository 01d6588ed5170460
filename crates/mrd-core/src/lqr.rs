//! Linear-quadratic regulator of the linear quarter car with the damper force as its input,
//! for the clipped-optimal baseline (Tseng & Hedrick 1994).
//!
//! State `x = [z_s − z_u, ż_s, z_u − z_r, ż_u]` (m, m/s, m, m/s), input `u = F_d` (N, the
//! damper force, downward on the body), road velocity `ż_r` as the disturbance:
//!
//! ```text
//! ẋ1 = x2 − x4
//! ẋ2 = (−k_s x1 − u) / m_s
//! ẋ3 = x4 − ż_r
//! ẋ4 = (k_s x1 + u − k_t x3) / m_u
//! ```
//!
//! Cost `J = ∫ w_a (z̈_s/ā)² + w_x (x1/x̄)² + w_t (k_t x3/F̄)² + w_u (u/ū)² dt` with the
//! reference scales of [`OBJECTIVE_SCALES`]. Body acceleration depends on `u`, so the cost has
//! a cross term: `J = ∫ xᵀQx + 2xᵀNu + R u²`. The optimal law is `u = −K x` with
//! `K = R⁻¹ (BᵀP + Nᵀ)` and `P` the stabilising solution of the Riccati equation
//! `AᵀP + PA − (PB + N) R⁻¹ (BᵀP + Nᵀ) + Q = 0`, found here by Newton–Kleinman iteration
//! (each step a 4×4 Lyapunov equation, solved as a 16×16 linear system) from the stabilising
//! gain of a passive damper.

use crate::error::{non_negative, ParamError, ParamErrorKind};
use crate::quarter_car::QuarterCarParams;

/// Number of LQR states.
pub const LQR_STATES: usize = 4;

/// Reference scales that make the cost weights of the LQR and of the preview bound
/// dimensionless: the passive car's (c_s = 1 500 N·s/m) RMS values on the default road
/// (class C at 20 m/s). The three ride outputs are the stationary values of MODEL.md §3;
/// the damper force is simulated (`mrd simulate --controller passive --road C --duration 200`:
/// 381.0 N). On any other road class every passive RMS scales by the same factor, so these
/// scales weigh the objectives as the class's own passive RMS would.
pub const OBJECTIVE_SCALES: ObjectiveScales =
    ObjectiveScales { body_acc_mps2: 1.400, deflection_m: 0.010_87, tire_load_n: 783.6, damper_force_n: 381.0 };

/// Reference magnitudes of the objectives (see [`OBJECTIVE_SCALES`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectiveScales {
    /// Body acceleration, m/s².
    pub body_acc_mps2: f64,
    /// Suspension deflection, m.
    pub deflection_m: f64,
    /// Dynamic tire load, N.
    pub tire_load_n: f64,
    /// Damper force, N.
    pub damper_force_n: f64,
}

/// Dimensionless cost weights of the LQR, on each quantity divided by its
/// [`OBJECTIVE_SCALES`] entry.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LqrWeights {
    /// w_a, on (z̈_s / ā)².
    pub body_acc: f64,
    /// w_x, on ((z_s − z_u) / x̄)².
    pub deflection: f64,
    /// w_t, on (k_t (z_u − z_r) / F̄)².
    pub tire_load: f64,
    /// w_u, on (F_d / ū)².
    pub force: f64,
}

impl Default for LqrWeights {
    /// Comfort-weighted: the comfort-tuned weights of the MR-damper law at 5 ms
    /// (`mrd.tuning.tune_baselines`, 2026-12-15); `mrd.tuning` re-tunes them per objective.
    fn default() -> Self {
        Self { body_acc: 1.0, deflection: 0.1, tire_load: 0.0, force: 0.01 }
    }
}

impl LqrWeights {
    /// Every weight finite and ≥ 0, each at most 1e6, and `w_a + w_u > 0` (so the input
    /// weight `R` is positive).
    pub fn validate(self) -> Result<Self, ParamError> {
        for (name, w) in [
            ("lqr_body_acc_weight", self.body_acc),
            ("lqr_deflection_weight", self.deflection),
            ("lqr_tire_load_weight", self.tire_load),
            ("lqr_force_weight", self.force),
        ] {
            crate::error::in_range(name, non_negative(name, w)?, 0.0, 1e6)?;
        }
        if self.body_acc + self.force <= 0.0 {
            return Err(ParamError::new("lqr_force_weight", ParamErrorKind::Inconsistent, self.force));
        }
        Ok(self)
    }
}

/// The linear model and cost matrices of the problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrProblem {
    /// State matrix A.
    pub a: [[f64; LQR_STATES]; LQR_STATES],
    /// Input matrix B (one column).
    pub b: [f64; LQR_STATES],
    /// State weight Q (symmetric).
    pub q: [[f64; LQR_STATES]; LQR_STATES],
    /// Cross weight N (one column).
    pub n: [f64; LQR_STATES],
    /// Input weight R (> 0).
    pub r: f64,
}

impl LqrProblem {
    /// The problem of `car` with `weights` (both already validated).
    pub fn new(car: &QuarterCarParams, weights: &LqrWeights) -> Self {
        let (ms, mu, ks, kt) =
            (car.sprung_mass_kg, car.unsprung_mass_kg, car.suspension_stiffness_npm, car.tire_stiffness_npm);
        let s = OBJECTIVE_SCALES;
        let a = [[0.0, 1.0, 0.0, -1.0], [-ks / ms, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [ks / mu, 0.0, -kt / mu, 0.0]];
        let b = [0.0, -1.0 / ms, 0.0, 1.0 / mu];
        // Body acceleration = c x + d u.
        let c = [-ks / ms, 0.0, 0.0, 0.0];
        let d = -1.0 / ms;
        let wa = weights.body_acc / (s.body_acc_mps2 * s.body_acc_mps2);
        let mut q = [[0.0; LQR_STATES]; LQR_STATES];
        for (i, row) in q.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = wa * c[i] * c[j];
            }
        }
        q[0][0] += weights.deflection / (s.deflection_m * s.deflection_m);
        q[2][2] += weights.tire_load * kt * kt / (s.tire_load_n * s.tire_load_n);
        let n = core::array::from_fn(|i| wa * c[i] * d);
        let r = wa * d * d + weights.force / (s.damper_force_n * s.damper_force_n);
        Self { a, b, q, n, r }
    }

    /// The stabilising Riccati solution `P` and gain `K` (so `u = −K x`), or an error naming
    /// `lqr_deflection_weight` when the iteration does not converge to a stabilising solution
    /// (for example with only body acceleration weighted, where the optimum would let the
    /// body drift).
    pub fn solve(&self) -> Result<LqrSolution, ParamError> {
        let fail = Err(ParamError::new("lqr_deflection_weight", ParamErrorKind::Inconsistent, f64::NAN));
        // Stabilising start: a passive damper u = c (x2 − x4), c of the order of c_s.
        let c0 = 1_500.0;
        let mut k = [0.0, -c0, 0.0, c0];
        for _ in 0..NEWTON_MAX_ITER {
            let p = match self.lyapunov_for_gain(&k) {
                Some(p) => p,
                None => return fail,
            };
            let next = self.gain_from(&p);
            let delta = (0..LQR_STATES).map(|i| libm::fabs(next[i] - k[i])).fold(0.0, f64::max);
            let size = next.iter().map(|v| libm::fabs(*v)).fold(0.0, f64::max);
            k = next;
            if !size.is_finite() {
                return fail;
            }
            if delta <= NEWTON_TOL * size.max(1e-300) {
                let p = match self.lyapunov_for_gain(&k) {
                    Some(p) => p,
                    None => return fail,
                };
                if !self.closed_loop_is_stable(&k) {
                    return fail;
                }
                return Ok(LqrSolution { p, k });
            }
        }
        fail
    }

    /// True when every eigenvalue of `A − B K` has a real part below `−1e-6` of the system's
    /// own frequency scale (Routh–Hurwitz on the characteristic polynomial from
    /// Faddeev–LeVerrier).
    pub fn closed_loop_is_stable(&self, k: &[f64; LQR_STATES]) -> bool {
        let m: [[f64; LQR_STATES]; LQR_STATES] =
            core::array::from_fn(|i| core::array::from_fn(|j| self.a[i][j] - self.b[i] * k[j]));
        // det(sI − M) = s⁴ + c1 s³ + c2 s² + c3 s + c4.
        let mut c = [1.0, 0.0, 0.0, 0.0, 0.0];
        let mut mk = [[0.0; LQR_STATES]; LQR_STATES]; // M_0 = 0
        for step in 1..=LQR_STATES {
            // M_k = M M_{k−1} + c_{k−1} I; c_k = −tr(M M_k) / k.
            let mut next = [[0.0; LQR_STATES]; LQR_STATES];
            for i in 0..LQR_STATES {
                for j in 0..LQR_STATES {
                    next[i][j] = (0..LQR_STATES).map(|l| m[i][l] * mk[l][j]).sum::<f64>();
                }
                next[i][i] += c[step - 1];
            }
            mk = next;
            let tr: f64 = (0..LQR_STATES).map(|i| (0..LQR_STATES).map(|l| m[i][l] * mk[l][i]).sum::<f64>()).sum();
            c[step] = -tr / step as f64;
        }
        // Shift s → s − σ with a small σ, so "stable" means a margin, not just Re < 0.
        let w = libm::pow(libm::fabs(c[4]).max(1e-300), 0.25);
        let sigma = 1e-6 * w;
        let a = shift_quartic(&c, sigma);
        let (a1, a2, a3, a4) = (a[1], a[2], a[3], a[4]);
        a1 > 0.0 && a2 > 0.0 && a3 > 0.0 && a4 > 0.0 && a1 * a2 > a3 && a1 * a2 * a3 > a3 * a3 + a1 * a1 * a4
    }

    /// `R⁻¹ (BᵀP + Nᵀ)`.
    fn gain_from(&self, p: &[[f64; LQR_STATES]; LQR_STATES]) -> [f64; LQR_STATES] {
        core::array::from_fn(|j| {
            let bp: f64 = (0..LQR_STATES).map(|i| self.b[i] * p[i][j]).sum();
            (bp + self.n[j]) / self.r
        })
    }

    /// Cost matrix of the closed loop `u = −K x`: solves `A_kᵀ P + P A_k + Q_k = 0` with
    /// `A_k = A − B K`, `Q_k = Q − N K − Kᵀ Nᵀ + Kᵀ R K`. None if singular or not finite.
    fn lyapunov_for_gain(&self, k: &[f64; LQR_STATES]) -> Option<[[f64; LQR_STATES]; LQR_STATES]> {
        let ak: [[f64; LQR_STATES]; LQR_STATES] =
            core::array::from_fn(|i| core::array::from_fn(|j| self.a[i][j] - self.b[i] * k[j]));
        let qk: [[f64; LQR_STATES]; LQR_STATES] = core::array::from_fn(|i| {
            core::array::from_fn(|j| self.q[i][j] - self.n[i] * k[j] - k[i] * self.n[j] + k[i] * self.r * k[j])
        });
        lyapunov::<LQR_STATES, { LQR_STATES * LQR_STATES }>(&ak, &qk)
    }
}

/// Coefficients of `p(s − σ)` for the monic quartic `p` with coefficients `c` (highest first).
fn shift_quartic(c: &[f64; 5], sigma: f64) -> [f64; 5] {
    // Horner-style Taylor shift: repeated synthetic division by (s + σ)... here by s − (−σ).
    let mut a = *c;
    let x0 = -sigma;
    for i in 0..4 {
        for j in 1..5 - i {
            a[j] += x0 * a[j - 1];
        }
    }
    a
}

/// Newton–Kleinman iteration cap (it converges quadratically; 10–20 steps in practice).
const NEWTON_MAX_ITER: usize = 100;
/// Relative change of the gain at which the iteration stops.
const NEWTON_TOL: f64 = 1e-12;

/// Riccati solution and gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrSolution {
    /// Stabilising solution P of the Riccati equation.
    pub p: [[f64; LQR_STATES]; LQR_STATES],
    /// Gain K, so that `u = −K x` (N/m, N·s/m, N/m, N·s/m).
    pub k: [f64; LQR_STATES],
}

/// Solves the Lyapunov equation `Aᵀ P + P A + Q = 0` for `P` (symmetrised), as one linear
/// system of `M = N²` unknowns; None if singular or not finite.
pub(crate) fn lyapunov<const N: usize, const M: usize>(a: &[[f64; N]; N], q: &[[f64; N]; N]) -> Option<[[f64; N]; N]> {
    const { assert!(M == N * N, "lyapunov: M must be N * N") };
    // Row (i, j) of Σ_m A[m][i] P[m][j] + Σ_m P[i][m] A[m][j] = −Q[i][j].
    let mut mat = [[0.0; M]; M];
    let mut rhs = [0.0; M];
    for i in 0..N {
        for j in 0..N {
            let row = i * N + j;
            for m in 0..N {
                mat[row][m * N + j] += a[m][i];
                mat[row][i * N + m] += a[m][j];
            }
            rhs[row] = -q[i][j];
        }
    }
    let x = solve_linear(&mut mat, &mut rhs)?;
    let p: [[f64; N]; N] = core::array::from_fn(|i| core::array::from_fn(|j| 0.5 * (x[i * N + j] + x[j * N + i])));
    p.iter().flatten().all(|v| v.is_finite()).then_some(p)
}

/// Gaussian elimination with partial pivoting, in place; None if (numerically) singular.
pub(crate) fn solve_linear<const M: usize>(mat: &mut [[f64; M]; M], rhs: &mut [f64; M]) -> Option<[f64; M]> {
    let scale = mat.iter().flatten().map(|v| libm::fabs(*v)).fold(0.0, f64::max);
    if scale <= 0.0 || !scale.is_finite() {
        return None;
    }
    for col in 0..M {
        let pivot = (col..M).max_by(|&a, &b| libm::fabs(mat[a][col]).total_cmp(&libm::fabs(mat[b][col])))?;
        if libm::fabs(mat[pivot][col]) <= 1e-14 * scale {
            return None;
        }
        mat.swap(col, pivot);
        rhs.swap(col, pivot);
        for row in col + 1..M {
            let f = mat[row][col] / mat[col][col];
            if f != 0.0 {
                let pivot_row = mat[col];
                for (v, p) in mat[row][col..].iter_mut().zip(&pivot_row[col..]) {
                    *v -= f * p;
                }
                rhs[row] -= f * rhs[col];
            }
        }
    }
    let mut x = [0.0; M];
    for row in (0..M).rev() {
        let s: f64 = (row + 1..M).map(|c| mat[row][c] * x[c]).sum();
        x[row] = (rhs[row] - s) / mat[row][row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(pr: &LqrProblem, s: &LqrSolution) -> f64 {
        // AᵀP + PA − (PB + N) R⁻¹ (BᵀP + Nᵀ) + Q, relative to |Q| + |R| scale.
        let p = &s.p;
        let mut worst: f64 = 0.0;
        let pb: [f64; 4] = core::array::from_fn(|i| (0..4).map(|m| p[i][m] * pr.b[m]).sum::<f64>() + pr.n[i]);
        let qscale = pr.q.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
        for i in 0..4 {
            for j in 0..4 {
                let atp: f64 = (0..4).map(|m| pr.a[m][i] * p[m][j]).sum();
                let pa: f64 = (0..4).map(|m| p[i][m] * pr.a[m][j]).sum();
                let r = atp + pa - pb[i] * pb[j] / pr.r + pr.q[i][j];
                worst = worst.max(r.abs() / qscale);
            }
        }
        worst
    }

    #[test]
    fn riccati_residual_is_small_and_loop_is_stable() {
        let car = QuarterCarParams::default();
        for w in [
            LqrWeights::default(),
            LqrWeights { body_acc: 1.0, deflection: 1.0, tire_load: 1.0, force: 0.0 },
            LqrWeights { body_acc: 0.0, deflection: 1.0, tire_load: 0.0, force: 1.0 },
        ] {
            let pr = LqrProblem::new(&car, &w.validate().unwrap());
            let s = pr.solve().unwrap();
            assert!(residual(&pr, &s) < 1e-8, "{w:?}: {}", residual(&pr, &s));
            // The Lyapunov cost of the closed loop is positive semi-definite on the diagonal.
            assert!((0..4).all(|i| s.p[i][i] >= 0.0));
        }
    }

    #[test]
    fn acceleration_only_has_no_stabilising_solution() {
        let w = LqrWeights { body_acc: 1.0, deflection: 0.0, tire_load: 0.0, force: 0.0 };
        let pr = LqrProblem::new(&QuarterCarParams::default(), &w.validate().unwrap());
        assert_eq!(pr.solve().unwrap_err().field, "lqr_deflection_weight");
        let w = LqrWeights { body_acc: 0.0, force: 0.0, ..LqrWeights::default() };
        assert_eq!(w.validate().unwrap_err().field, "lqr_force_weight");
        let w = LqrWeights { tire_load: -1.0, ..LqrWeights::default() };
        assert_eq!(w.validate().unwrap_err().field, "lqr_tire_load_weight");
        let w = LqrWeights { deflection: f64::NAN, ..LqrWeights::default() };
        assert_eq!(w.validate().unwrap_err().field, "lqr_deflection_weight");
    }
}
