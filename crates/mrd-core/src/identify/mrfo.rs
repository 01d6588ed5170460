//! Manta ray foraging optimisation (Zhao, Zhang & Wang 2020), as in MODEL.md §6.
//!
//! Minimises a [`BatchObjective`] within box bounds. Every random number comes from one
//! xoshiro256++ stream drawn in a fixed order, and each iteration evaluates its candidates as
//! one batch, so the caller may evaluate a batch in parallel and the result is the same to the
//! bit whatever the thread count. No allocation: the caller provides the [`MrfoWorkspace`].
//!
//! Each iteration moves every agent by chain or cyclone foraging (probability ½ each) from the
//! positions at the start of the iteration, keeps a move only if it improves, then applies
//! somersault foraging around the best point with the same greedy rule.

use crate::rng::Xoshiro256PlusPlus;

/// An objective evaluated on many points at once.
pub trait BatchObjective {
    /// Writes `values[k]` = objective at `points[k * dims .. (k + 1) * dims]`. Non-finite
    /// values are treated as +∞.
    fn evaluate(&mut self, points: &[f64], dims: usize, values: &mut [f64]);
}

/// Settings of the optimiser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MrfoParams {
    /// Number of manta rays N.
    pub population: usize,
    /// Iterations T.
    pub iterations: usize,
    /// Somersault factor S.
    pub somersault_factor: f64,
}

impl MrfoParams {
    /// Settings that spend about `budget` evaluations with `population` agents:
    /// `N + 2 N T ≤ budget`.
    pub fn for_budget(budget: usize, population: usize) -> Self {
        let population = population.max(2);
        let iterations = budget.saturating_sub(population) / (2 * population);
        Self { population, iterations: iterations.max(1), somersault_factor: 2.0 }
    }

    /// Objective evaluations these settings spend.
    pub fn evaluations(&self) -> usize {
        self.population * (1 + 2 * self.iterations)
    }
}

/// Caller-owned buffers: `positions` and `candidates` hold `population × dims` values,
/// `fitness` and `candidate_fitness` `population`, `best` `dims`.
pub struct MrfoWorkspace<'a> {
    /// Current positions, row-major.
    pub positions: &'a mut [f64],
    /// Objective at each position.
    pub fitness: &'a mut [f64],
    /// Candidate positions of a move.
    pub candidates: &'a mut [f64],
    /// Objective at each candidate.
    pub candidate_fitness: &'a mut [f64],
    /// Best point found.
    pub best: &'a mut [f64],
}

/// Outcome of a run; the best point is in the workspace's `best`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MrfoOutcome {
    /// Objective at the best point.
    pub best_value: f64,
    /// Objective evaluations spent.
    pub evaluations: usize,
}

fn sanitize(values: &mut [f64]) {
    for v in values {
        if !v.is_finite() {
            *v = f64::INFINITY;
        }
    }
}

/// Keeps candidates that improve on their agent; returns the index of the best agent.
fn greedy(ws: &mut MrfoWorkspace<'_>, dims: usize) -> usize {
    let n = ws.fitness.len();
    let mut best = 0;
    for i in 0..n {
        if ws.candidate_fitness[i] < ws.fitness[i] {
            ws.fitness[i] = ws.candidate_fitness[i];
            ws.positions[i * dims..(i + 1) * dims].copy_from_slice(&ws.candidates[i * dims..(i + 1) * dims]);
        }
        if ws.fitness[i] < ws.fitness[best] {
            best = i;
        }
    }
    best
}

/// Evaluates the candidates, keeps those that improve on their agent and updates the best
/// point; returns the new best value.
fn evaluate_and_keep<O: BatchObjective>(
    objective: &mut O,
    ws: &mut MrfoWorkspace<'_>,
    d: usize,
    best_value: f64,
) -> f64 {
    objective.evaluate(ws.candidates, d, ws.candidate_fitness);
    sanitize(ws.candidate_fitness);
    let best_i = greedy(ws, d);
    if ws.fitness[best_i] < best_value {
        ws.best.copy_from_slice(&ws.positions[best_i * d..(best_i + 1) * d]);
        return ws.fitness[best_i];
    }
    best_value
}

/// Minimises `objective` over the box `lower ..= upper` (equal lengths, `lower ≤ upper`).
/// `on_iteration(t, best_value)` is called after each iteration. Returns `None` when the
/// workspace or bounds have inconsistent sizes.
pub fn minimize<O: BatchObjective>(
    objective: &mut O,
    lower: &[f64],
    upper: &[f64],
    params: &MrfoParams,
    rng: &mut Xoshiro256PlusPlus,
    ws: &mut MrfoWorkspace<'_>,
    on_iteration: &mut dyn FnMut(usize, f64),
) -> Option<MrfoOutcome> {
    let d = lower.len();
    let n = params.population;
    if d == 0
        || upper.len() != d
        || n < 2
        || ws.positions.len() != n * d
        || ws.candidates.len() != n * d
        || ws.fitness.len() != n
        || ws.candidate_fitness.len() != n
        || ws.best.len() != d
        || lower.iter().zip(upper).any(|(l, u)| !(l.is_finite() && u.is_finite() && l <= u))
    {
        return None;
    }
    let clip = |x: f64, j: usize| x.clamp(lower[j], upper[j]);
    for (k, x) in ws.positions.iter_mut().enumerate() {
        let j = k % d;
        *x = lower[j] + rng.next_f64() * (upper[j] - lower[j]);
    }
    objective.evaluate(ws.positions, d, ws.fitness);
    sanitize(ws.fitness);
    let mut evaluations = n;
    let best_i = (0..n).fold(0, |b, i| if ws.fitness[i] < ws.fitness[b] { i } else { b });
    ws.best.copy_from_slice(&ws.positions[best_i * d..(best_i + 1) * d]);
    let mut best_value = ws.fitness[best_i];
    let t_max = params.iterations as f64;
    for t in 1..=params.iterations {
        let progress = t as f64 / t_max;
        for i in 0..n {
            let cyclone = rng.next_f64() < 0.5;
            let toward_best = progress > rng.next_f64();
            for j in 0..d {
                let x = ws.positions[i * d + j];
                let prev = if i == 0 { ws.best[j] } else { ws.positions[(i - 1) * d + j] };
                let r = rng.next_f64();
                let value = if cyclone {
                    let r1 = rng.next_f64();
                    let beta =
                        2.0 * libm::exp(r1 * (t_max - t as f64 + 1.0) / t_max) * libm::sin(core::f64::consts::TAU * r1);
                    let reference =
                        if toward_best { ws.best[j] } else { lower[j] + rng.next_f64() * (upper[j] - lower[j]) };
                    reference + r * (prev - x) + beta * (reference - x)
                } else {
                    let alpha = 2.0 * r * libm::sqrt(libm::fabs(libm::log(r.max(f64::MIN_POSITIVE))));
                    x + r * (prev - x) + alpha * (ws.best[j] - x)
                };
                ws.candidates[i * d + j] = clip(value, j);
            }
        }
        best_value = evaluate_and_keep(objective, ws, d, best_value);
        evaluations += n;
        for i in 0..n {
            for j in 0..d {
                let x = ws.positions[i * d + j];
                let (r2, r3) = (rng.next_f64(), rng.next_f64());
                ws.candidates[i * d + j] = clip(x + params.somersault_factor * (r2 * ws.best[j] - r3 * x), j);
            }
        }
        best_value = evaluate_and_keep(objective, ws, d, best_value);
        evaluations += n;
        on_iteration(t, best_value);
    }
    Some(MrfoOutcome { best_value, evaluations })
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Sphere;
    impl BatchObjective for Sphere {
        fn evaluate(&mut self, p: &[f64], d: usize, v: &mut [f64]) {
            for (k, out) in v.iter_mut().enumerate() {
                *out = p[k * d..(k + 1) * d].iter().map(|x| (x - 1.5) * (x - 1.5)).sum();
            }
        }
    }

    struct Rastrigin;
    impl BatchObjective for Rastrigin {
        fn evaluate(&mut self, p: &[f64], d: usize, v: &mut [f64]) {
            for (k, out) in v.iter_mut().enumerate() {
                *out = 10.0 * d as f64
                    + p[k * d..(k + 1) * d]
                        .iter()
                        .map(|x| x * x - 10.0 * libm::cos(core::f64::consts::TAU * x))
                        .sum::<f64>();
            }
        }
    }

    fn run<O: BatchObjective>(o: &mut O, d: usize, lo: f64, hi: f64, n: usize, t: usize, seed: u64) -> (f64, [f64; 8]) {
        let (lower, upper) = ([lo; 8], [hi; 8]);
        let mut pos = [0.0; 8 * 40];
        let mut cand = [0.0; 8 * 40];
        let (mut fit, mut cfit, mut best) = ([0.0; 40], [0.0; 40], [0.0; 8]);
        let mut ws = MrfoWorkspace {
            positions: &mut pos[..n * d],
            fitness: &mut fit[..n],
            candidates: &mut cand[..n * d],
            candidate_fitness: &mut cfit[..n],
            best: &mut best[..d],
        };
        let params = MrfoParams { population: n, iterations: t, somersault_factor: 2.0 };
        let mut rng = Xoshiro256PlusPlus::new(seed, 0);
        let mut last = f64::INFINITY;
        let out = minimize(o, &lower[..d], &upper[..d], &params, &mut rng, &mut ws, &mut |_, b| {
            assert!(b <= last);
            last = b;
        })
        .unwrap();
        assert_eq!(out.evaluations, params.evaluations());
        (out.best_value, best)
    }

    #[test]
    fn sphere_reaches_its_minimum() {
        let (v, x) = run(&mut Sphere, 8, -10.0, 10.0, 30, 300, 1);
        assert!(v < 1e-12, "{v}");
        assert!(x.iter().all(|xi| (xi - 1.5).abs() < 1e-5));
    }

    #[test]
    fn rastrigin_reaches_the_global_optimum() {
        for seed in 0..3 {
            let (v, _) = run(&mut Rastrigin, 5, -5.12, 5.12, 40, 500, seed);
            assert!(v < 1e-6, "seed {seed}: {v}");
        }
    }

    #[test]
    fn same_seed_same_result() {
        assert_eq!(run(&mut Rastrigin, 4, -5.12, 5.12, 20, 50, 9), run(&mut Rastrigin, 4, -5.12, 5.12, 20, 50, 9));
    }

    #[test]
    fn budget_arithmetic() {
        let p = MrfoParams::for_budget(6000, 30);
        assert!(p.evaluations() <= 6000 && p.evaluations() > 5900);
    }
}
