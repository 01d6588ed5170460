//! `ClosedLoop`: several closed-loop runs (one per road class and seed) whose current is chosen
//! from outside at every control period, for evaluating a learned policy on exactly the roads
//! the baselines of `simulate` see (road seed `s` is `IsoRoad::seeded(params, s)` in both).

use crate::config::{parse, parse_env, road_class};
use crate::errors::{param_error, value_error};
use mrd_core::closed_loop::{periods_in, ClosedLoopError, ClosedLoopRun};
use mrd_core::damper::MrDamper;
use mrd_core::env::{CurrentLevels, MAX_OBSERVATION_SIZE};
use mrd_core::road::IsoRoadParams;
use mrd_core::road_holding::DEFAULT_WORKING_SPACE_M;
use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// K runs (`mrd_core::closed_loop::ClosedLoopRun`, shared with `policy-runner --simulate`)
/// stepped together with one action (an index into `[env] current_levels_a`) each.
/// The first `[sim] warmup_s` of steps are not recorded, as in `simulate`.
#[pyclass(module = "mrd._core")]
pub struct ClosedLoop {
    runs: Vec<ClosedLoopRun>,
    levels: CurrentLevels,
    warmup_steps: u64,
    /// Per run, the step just taken: `STEP_SIGNALS` (body acc., deflection, dynamic tire
    /// load, damper force, commanded current at the period's end; then the means of body acc.,
    /// deflection and dynamic tire load over the period).
    last: Vec<[f64; STEP_SIGNALS]>,
    /// Why the runs have no comfort and road-holding metrics (a control period too long for
    /// the W_k weighting), if so.
    quality_error: Option<String>,
}

/// Signals per run of `last_step()`.
const STEP_SIGNALS: usize = 8;

#[pymethods]
impl ClosedLoop {
    /// One run per `(road_classes[k], seeds[k])` pair; `car_scales[k]`, when given, multiplies
    /// `[m_s, m_u, k_s, k_t]` of run `k` (robustness studies).
    #[new]
    #[pyo3(signature = (config, road_classes, seeds, car_scales = None))]
    fn new(
        config: &Bound<'_, PyDict>,
        road_classes: Vec<String>,
        seeds: Vec<u64>,
        car_scales: Option<Vec<[f64; 4]>>,
    ) -> PyResult<Self> {
        let cfg = parse(config)?;
        let env = parse_env(config)?;
        if road_classes.len() != seeds.len() || seeds.is_empty() {
            return Err(value_error("road_classes and seeds need the same, non-zero length"));
        }
        let period = cfg.integrator.control_period_s;
        let warmup_steps = periods_in(cfg.warmup_s, period);
        if let Some(c) = &car_scales {
            if c.len() != seeds.len() {
                return Err(value_error(format!("car_scales: expected {} rows, got {}", seeds.len(), c.len())));
            }
        }
        let mut runs = Vec::with_capacity(seeds.len());
        let mut quality_error = None;
        for (k, (letter, &seed)) in road_classes.iter().zip(&seeds).enumerate() {
            let class = road_class(letter, "road class")?;
            let road = IsoRoadParams::new(class, cfg.road.speed_mps, period).map_err(|e| param_error("road", e))?;
            let damper = MrDamper::new(cfg.damper).map_err(|e| param_error("damper", e))?;
            let car = match &car_scales {
                Some(c) => cfg.car.scaled(c[k]).map_err(|e| param_error(&format!("car_scales[{k}]"), e))?,
                None => cfg.car,
            };
            let mut run = ClosedLoopRun::new(car, cfg.integrator, damper, road, seed, warmup_steps);
            if let Err(e) = run.enable_ride_quality(DEFAULT_WORKING_SPACE_M) {
                quality_error = Some(crate::simulate::ride_quality_error(e));
            }
            runs.push(run);
        }
        Ok(Self { last: vec![[0.0; STEP_SIGNALS]; runs.len()], runs, levels: env.levels, warmup_steps, quality_error })
    }

    /// `(K, 6)` float32 scaled observables of every run now, in the order of
    /// `observation_names()`: a policy observing `n` of them takes the first `n` columns.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let out = PyArray2::<f32>::zeros(py, [self.runs.len(), MAX_OBSERVATION_SIZE], false);
        {
            let mut w = out.readwrite();
            for (row, run) in w.as_slice_mut()?.chunks_exact_mut(MAX_OBSERVATION_SIZE).zip(&self.runs) {
                row.copy_from_slice(&run.observation());
            }
        }
        Ok(out)
    }

    /// `(K, 6)` float64 raw observables of every run now (what `observations()` scales), in
    /// the order and units of `observation_names()`.
    fn measurements<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let out = PyArray2::<f64>::zeros(py, [self.runs.len(), MAX_OBSERVATION_SIZE], false);
        {
            let mut w = out.readwrite();
            for (row, run) in w.as_slice_mut()?.chunks_exact_mut(MAX_OBSERVATION_SIZE).zip(&self.runs) {
                row.copy_from_slice(&run.observables());
            }
        }
        Ok(out)
    }

    /// `(K, 8)` float64 of the step just taken, per run: body acceleration (m/s²), suspension
    /// deflection (m), dynamic tire load (N), damper force (N) at the end of the period, the
    /// commanded current (A), then the means of body acceleration, deflection and dynamic tire
    /// load over the period (what a frequency analysis samples: the mean rejects what the
    /// period-end sample would alias). Zeros before the first step.
    fn last_step<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let out = PyArray2::<f64>::zeros(py, [self.runs.len(), STEP_SIGNALS], false);
        {
            let mut w = out.readwrite();
            for (row, v) in w.as_slice_mut()?.chunks_exact_mut(STEP_SIGNALS).zip(&self.last) {
                row.copy_from_slice(v);
            }
        }
        Ok(out)
    }

    /// One control period of every run; `actions` is an int64 array of shape `(K,)`. Actions
    /// are checked before any run moves; after a divergence error the runs before the
    /// diverged one have advanced and the others not, so build a new `ClosedLoop` to go on.
    fn step(&mut self, py: Python<'_>, actions: PyReadonlyArray1<'_, i64>) -> PyResult<()> {
        let n = self.levels.len();
        if actions.len() != self.runs.len() {
            return Err(value_error(format!(
                "actions: expected shape ({},), got ({},)",
                self.runs.len(),
                actions.len()
            )));
        }
        // Every action is checked before any run moves.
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
        let (runs, last) = (&mut self.runs, &mut self.last);
        let diverged = py.detach(|| {
            for (k, ((run, current), out)) in runs.iter_mut().zip(currents).zip(last.iter_mut()).enumerate() {
                match run.step_with_current(current) {
                    Ok(r) => {
                        *out = [
                            r.outputs.body_acc_mps2,
                            r.outputs.suspension_deflection_m,
                            r.outputs.dynamic_tire_load_n,
                            r.damper_force_n,
                            r.commanded_current_a,
                            r.period.body_acc_mps2.mean,
                            r.period.suspension_deflection_m.mean,
                            r.period.dynamic_tire_load_n.mean,
                        ]
                    }
                    Err(e) => return Some((k, e)),
                }
            }
            None
        });
        match diverged {
            Some((k, ClosedLoopError::Diverged { time_s })) => {
                Err(crate::errors::diverged(&format!("closed-loop run {k}"), time_s))
            }
            Some((k, e)) => Err(crate::errors::value_error(format!("closed-loop run {k}: {e}"))),
            None => Ok(()),
        }
    }

    /// Metrics of every run so far (same keys as `simulate`).
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.runs
            .iter()
            .map(|r| {
                let quality = match (r.ride_quality(), &self.quality_error) {
                    (Some(q), _) => Ok(*q),
                    (None, why) => Err(why.clone().unwrap_or_default()),
                };
                crate::simulate::metrics_dict(py, r.metrics(), &quality).map(|(d, _)| d)
            })
            .collect()
    }

    /// Recorded steps per run so far.
    #[getter]
    fn recorded_steps(&self) -> u64 {
        self.runs.first().map_or(0, ClosedLoopRun::recorded_steps)
    }

    /// Unrecorded warm-up steps at the start.
    #[getter]
    fn warmup_steps(&self) -> u64 {
        self.warmup_steps
    }

    /// Effective current of every run now, A.
    fn currents_a(&self) -> Vec<f64> {
        self.runs.iter().map(ClosedLoopRun::effective_current_a).collect()
    }
}
