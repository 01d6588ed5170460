//! Damper identification: the rig-test objective evaluated in parallel, MRFO, and the "true"
//! Spencer damper that synthesises rig data.

use crate::config::parse;
use crate::errors::{param_error, value_error};
use mrd_core::damper::{MrDamper, MrDamperParams};
use mrd_core::identify::fit::{
    from_vector, replay, rms_force_error, RigTest, PARAMETER_BOUNDS, PARAMETER_COUNT, PARAMETER_NAMES,
};
use mrd_core::identify::mrfo::{minimize, BatchObjective, MrfoParams, MrfoWorkspace};
use mrd_core::identify::rig::{sinusoid_test, SinusoidTest, SpencerParams};
use mrd_core::rng::Xoshiro256PlusPlus;
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

/// One test copied out of Python: current, times, velocities, forces.
struct OwnedTest {
    current_a: f64,
    time_s: Vec<f64>,
    velocity_mps: Vec<f64>,
    force_n: Vec<f64>,
}

impl OwnedTest {
    fn view(&self) -> RigTest<'_> {
        RigTest {
            current_a: self.current_a,
            time_s: &self.time_s,
            velocity_mps: &self.velocity_mps,
            force_n: &self.force_n,
        }
    }
}

type TestTuple<'py> = (f64, PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>);

fn own_tests(tests: Vec<TestTuple<'_>>) -> PyResult<Vec<OwnedTest>> {
    if tests.is_empty() {
        return Err(value_error("tests: no rig tests given"));
    }
    tests
        .into_iter()
        .enumerate()
        .map(|(i, (current_a, t, v, f))| {
            let (t, v, f) = (t.as_slice()?.to_vec(), v.as_slice()?.to_vec(), f.as_slice()?.to_vec());
            if t.len() != v.len() || t.len() != f.len() || t.len() < 2 {
                return Err(value_error(format!("tests[{i}]: time, velocity and force need the same length >= 2")));
            }
            // Finite values are checked first, so the `<=` below never sees a NaN.
            if [&t, &v, &f].iter().any(|a| a.iter().any(|x| !x.is_finite())) || t.windows(2).any(|w| w[1] <= w[0]) {
                return Err(value_error(format!("tests[{i}]: times must increase and every value must be finite")));
            }
            Ok(OwnedTest { current_a, time_s: t, velocity_mps: v, force_n: f })
        })
        .collect()
}

fn pool(num_threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    let n = num_threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get().min(2)).unwrap_or(1));
    if n == 0 || n > 256 {
        return Err(value_error(format!("num_threads: must be in 1..=256, got {n}")));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("cannot start {n} threads: {e}")))
}

/// The objective over a population, evaluated in parallel (each value is independent, so the
/// result does not depend on the thread count).
struct ParallelObjective<'a> {
    template: MrDamperParams,
    tests: &'a [RigTest<'a>],
    pool: &'a rayon::ThreadPool,
    evaluations: usize,
}

impl BatchObjective for ParallelObjective<'_> {
    fn evaluate(&mut self, points: &[f64], dims: usize, values: &mut [f64]) {
        let (template, tests) = (self.template, self.tests);
        self.pool.install(|| {
            values.par_iter_mut().enumerate().for_each(|(k, out)| {
                let mut theta = [0.0; PARAMETER_COUNT];
                theta.copy_from_slice(&points[k * dims..(k + 1) * dims]);
                *out = rms_force_error(&from_vector(&theta, &template), tests);
            })
        });
        self.evaluations += values.len();
    }
}

/// Names of θ in order.
#[pyfunction]
pub fn identified_parameter_names() -> Vec<&'static str> {
    PARAMETER_NAMES.to_vec()
}

/// The default search box `(lower, upper)` of each parameter, in θ's order.
#[pyfunction]
pub fn identification_bounds() -> Vec<(f64, f64)> {
    PARAMETER_BOUNDS.to_vec()
}

/// Pooled RMS force error (N) of each row θ of `thetas` (shape `(S, 9)`) over `tests`
/// (`[(current_a, t_s, velocity_mps, force_n)]`), with the other damper fields from `config`.
#[pyfunction]
#[pyo3(signature = (config, tests, thetas, num_threads = None))]
pub fn rig_fitness<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    tests: Vec<TestTuple<'py>>,
    thetas: PyReadonlyArray2<'py, f64>,
    num_threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let template = parse(config)?.damper;
    let owned = own_tests(tests)?;
    let shape = thetas.shape();
    if shape[1] != PARAMETER_COUNT {
        return Err(value_error(format!("thetas: expected shape (S, {PARAMETER_COUNT}), got {shape:?}")));
    }
    let points = thetas.as_array().iter().copied().collect::<Vec<f64>>();
    let pool = pool(num_threads)?;
    let mut values = vec![0.0; shape[0]];
    py.detach(|| {
        let views: Vec<RigTest<'_>> = owned.iter().map(OwnedTest::view).collect();
        let mut objective = ParallelObjective { template, tests: &views, pool: &pool, evaluations: 0 };
        objective.evaluate(&points, PARAMETER_COUNT, &mut values);
    });
    Ok(PyArray1::from_vec(py, values))
}

/// MRFO over θ within `lower ..= upper`; `callback(iteration, best_fitness_n)` after each
/// iteration. Returns `{"theta", "fitness_n", "evaluations", "history"}`.
#[pyfunction]
#[pyo3(signature = (config, tests, lower, upper, population, iterations, seed, num_threads = None, callback = None))]
#[allow(clippy::too_many_arguments)]
pub fn mrfo_identify<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    tests: Vec<TestTuple<'py>>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    population: usize,
    iterations: usize,
    seed: u64,
    num_threads: Option<usize>,
    callback: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let template = parse(config)?.damper;
    let owned = own_tests(tests)?;
    if lower.len() != PARAMETER_COUNT || upper.len() != PARAMETER_COUNT {
        return Err(value_error(format!("lower/upper: expected {PARAMETER_COUNT} bounds each")));
    }
    if let Some(j) =
        (0..PARAMETER_COUNT).find(|&j| !(lower[j].is_finite() && upper[j].is_finite() && lower[j] <= upper[j]))
    {
        return Err(value_error(format!(
            "bounds of {}: need finite lower <= upper, got {} and {}",
            PARAMETER_NAMES[j], lower[j], upper[j]
        )));
    }
    if !(2..=100_000).contains(&population) || !(1..=1_000_000).contains(&iterations) {
        return Err(value_error("population must be in 2..=100000 and iterations in 1..=1000000"));
    }
    let pool = pool(num_threads)?;
    let params = MrfoParams { population, iterations, somersault_factor: 2.0 };
    let n = population;
    let d = PARAMETER_COUNT;
    let (mut pos, mut cand) = (vec![0.0; n * d], vec![0.0; n * d]);
    let (mut fit, mut cfit, mut best) = (vec![0.0; n], vec![0.0; n], vec![0.0; d]);
    let mut history = Vec::with_capacity(iterations);
    let outcome = py.detach(|| {
        let views: Vec<RigTest<'_>> = owned.iter().map(OwnedTest::view).collect();
        let mut objective = ParallelObjective { template, tests: &views, pool: &pool, evaluations: 0 };
        let mut ws = MrfoWorkspace {
            positions: &mut pos,
            fitness: &mut fit,
            candidates: &mut cand,
            candidate_fitness: &mut cfit,
            best: &mut best,
        };
        let mut rng = Xoshiro256PlusPlus::new(seed, 0);
        let mut on_iteration = |t: usize, b: f64| {
            history.push(b);
            if let Some(cb) = &callback {
                Python::attach(|py| {
                    let _ = cb.call1(py, (t, b));
                });
            }
        };
        minimize(&mut objective, &lower, &upper, &params, &mut rng, &mut ws, &mut on_iteration)
    });
    let outcome = outcome.ok_or_else(|| value_error("mrfo: inconsistent sizes"))?;
    let out = PyDict::new(py);
    out.set_item("theta", best)?;
    out.set_item("fitness_n", outcome.best_value)?;
    out.set_item("evaluations", outcome.evaluations)?;
    out.set_item("history", history)?;
    Ok(out)
}

/// Model force (N) of the `[damper]` of `config` replaying one test from rest.
#[pyfunction]
pub fn model_force<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    current_a: f64,
    time_s: PyReadonlyArray1<'py, f64>,
    velocity_mps: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p = parse(config)?.damper;
    let mut damper = MrDamper::new(p).map_err(|e| param_error("damper", e))?;
    mrd_core::error::in_range("current_a", current_a, 0.0, p.max_current_a).map_err(|e| param_error("damper", e))?;
    let (t, v) = (time_s.as_slice()?, velocity_mps.as_slice()?);
    if t.len() != v.len() {
        return Err(value_error("time_s and velocity_mps need the same length"));
    }
    let zeros = vec![0.0; t.len()];
    let mut out = vec![0.0; t.len()];
    replay(&mut damper, &RigTest { current_a, time_s: t, velocity_mps: v, force_n: &zeros }, |k, f| out[k] = f);
    Ok(PyArray1::from_vec(py, out))
}

/// Samples `(t_s, x_m, v_mps, force_n)` of the full Spencer model (core parameters from the
/// `[damper]` of `config`, plus `k0_npm`, `k1_npm`, `x0_m`) under a sinusoid.
#[pyfunction]
#[pyo3(signature = (config, k0_npm, k1_npm, x0_m, current_a, amplitude_m, frequency_hz, duration_s, sample_period_s, preroll_s = 0.5, step_s = 1e-6))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn spencer_sinusoid<'py>(
    config: &Bound<'py, PyDict>,
    k0_npm: f64,
    k1_npm: f64,
    x0_m: f64,
    current_a: f64,
    amplitude_m: f64,
    frequency_hz: f64,
    duration_s: f64,
    sample_period_s: f64,
    preroll_s: f64,
    step_s: f64,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
)> {
    let py = config.py();
    let core = parse(config)?.damper;
    let params = SpencerParams { core, k0_npm, k1_npm, x0_m };
    if (duration_s + preroll_s) / step_s > 1e10 {
        return Err(value_error("spencer_sinusoid: too many integration steps"));
    }
    let test = SinusoidTest { current_a, amplitude_m, frequency_hz, duration_s, sample_period_s, preroll_s, step_s };
    let mut cols: [Vec<f64>; 4] = Default::default();
    py.detach(|| {
        sinusoid_test(&params, &test, |t, x, v, f| {
            for (c, val) in cols.iter_mut().zip([t, x, v, f]) {
                c.push(val);
            }
        })
    })
    .map_err(|e| param_error("rig", e))?;
    let [t, x, v, f] = cols;
    Ok((PyArray1::from_vec(py, t), PyArray1::from_vec(py, x), PyArray1::from_vec(py, v), PyArray1::from_vec(py, f)))
}
