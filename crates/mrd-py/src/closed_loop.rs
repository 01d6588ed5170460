//! `ClosedLoop`: several closed-loop runs (one per road class and seed) whose current is chosen
//! from outside at every control period, for evaluating a learned policy on exactly the roads
//! the baselines of `simulate` see (road seed `s` is `IsoRoad::seeded(params, s)` in both).

use crate::config::{parse, parse_env, road_class};
use crate::errors::{param_error, value_error};
use mrd_core::control::ConstantCurrent;
use mrd_core::damper::{Damper, MrDamper};
use mrd_core::env::{observe, CurrentLevels, OBSERVATION_SIZE};
use mrd_core::metrics::RideMetrics;
use mrd_core::road::{IsoRoad, IsoRoadParams};
use mrd_core::simulation::Simulation;
use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

type Run = Simulation<MrDamper, ConstantCurrent, IsoRoad>;

/// K runs stepped together with one action (an index into `[env] current_levels_a`) each.
/// The first `[sim] warmup_s` of steps are not recorded, as in `simulate`.
#[pyclass(module = "mrd._core")]
pub struct ClosedLoop {
    runs: Vec<Run>,
    metrics: Vec<RideMetrics>,
    levels: CurrentLevels,
    warmup_steps: u64,
    steps_taken: u64,
}

#[pymethods]
impl ClosedLoop {
    /// One run per `(road_classes[k], seeds[k])` pair.
    #[new]
    fn new(config: &Bound<'_, PyDict>, road_classes: Vec<String>, seeds: Vec<u64>) -> PyResult<Self> {
        let cfg = parse(config)?;
        let env = parse_env(config)?;
        if road_classes.len() != seeds.len() || seeds.is_empty() {
            return Err(value_error("road_classes and seeds need the same, non-zero length"));
        }
        let period = cfg.integrator.control_period_s;
        let mut runs = Vec::with_capacity(seeds.len());
        for (letter, &seed) in road_classes.iter().zip(&seeds) {
            let class = road_class(letter, "road class")?;
            let road = IsoRoadParams::new(class, cfg.road.speed_mps, period).map_err(|e| param_error("road", e))?;
            let damper = MrDamper::new(cfg.damper).map_err(|e| param_error("damper", e))?;
            runs.push(Simulation::new(
                cfg.car,
                cfg.integrator,
                damper,
                ConstantCurrent { current_a: 0.0 },
                IsoRoad::seeded(road, seed),
            ));
        }
        Ok(Self {
            metrics: vec![RideMetrics::default(); runs.len()],
            runs,
            levels: env.levels,
            warmup_steps: (cfg.warmup_s / period).round() as u64,
            steps_taken: 0,
        })
    }

    /// `(K, 4)` float32 scaled observations of every run now.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let out = PyArray2::<f32>::zeros(py, [self.runs.len(), OBSERVATION_SIZE], false);
        {
            let mut w = out.readwrite();
            for (row, run) in w.as_slice_mut()?.chunks_exact_mut(OBSERVATION_SIZE).zip(&self.runs) {
                row.copy_from_slice(&observe(&run.measurement()));
            }
        }
        Ok(out)
    }

    /// One control period of every run; `actions` is an int64 array of shape `(K,)`.
    fn step(&mut self, py: Python<'_>, actions: PyReadonlyArray1<'_, i64>) -> PyResult<()> {
        let n = self.levels.len();
        if actions.len() != self.runs.len() {
            return Err(value_error(format!(
                "actions: expected shape ({},), got ({},)",
                self.runs.len(),
                actions.len()
            )));
        }
        let currents = actions
            .as_array()
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                if a < 0 || a as usize >= n {
                    Err(value_error(format!("actions[{i}] = {a} is out of range 0..{n}")))
                } else {
                    Ok(self.levels.levels()[a as usize])
                }
            })
            .collect::<PyResult<Vec<f64>>>()?;
        let record = self.steps_taken >= self.warmup_steps;
        let (runs, metrics) = (&mut self.runs, &mut self.metrics);
        let diverged = py.detach(|| {
            for (k, ((run, m), current)) in runs.iter_mut().zip(metrics.iter_mut()).zip(currents).enumerate() {
                let meas = run.measurement();
                let r = run.step_with_current(meas, current);
                if !run.is_finite() {
                    return Some((k, run.time_s()));
                }
                if record {
                    m.push(&r.outputs, r.damper_force_n, r.effective_current_a);
                }
            }
            None
        });
        if let Some((k, t)) = diverged {
            return Err(PyRuntimeError::new_err(format!("closed-loop run {k} diverged at t = {t:.4} s")));
        }
        self.steps_taken += 1;
        Ok(())
    }

    /// Metrics of every run so far (same keys as `simulate`).
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.metrics.iter().map(|m| crate::simulate::metrics_dict(py, m)).collect()
    }

    /// Recorded steps per run so far.
    #[getter]
    fn recorded_steps(&self) -> u64 {
        self.steps_taken.saturating_sub(self.warmup_steps)
    }

    /// Unrecorded warm-up steps at the start.
    #[getter]
    fn warmup_steps(&self) -> u64 {
        self.warmup_steps
    }

    /// Effective current of every run now, A.
    fn currents_a(&self) -> Vec<f64> {
        self.runs.iter().map(|r| r.damper().effective_current_a()).collect()
    }
}
