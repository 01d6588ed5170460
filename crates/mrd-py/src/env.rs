//! `Env` (one environment) and `EnvBatch` (N environments stepped in Rust per call, writing
//! into NumPy arrays allocated once, GIL released, same-step autoreset).

use crate::config::{parse, parse_env};
use crate::errors::{param_error, value_error};
use mrd_core::control::{ClippedLqr, SkyhookPassive};
use mrd_core::damper::MrDamperParams;
use mrd_core::env::{
    step_batch, BatchOutput, EnvBuildError, EnvError, EnvParams, EpisodeSetup, EpisodeSummary, ObservationKind,
    QuarterCarEnv, OBSERVATION_LIMIT, OBSERVATION_NAMES, OBSERVATION_SCALE, OBSERVATION_SIZE, REWARD_TERMS,
};
use mrd_core::rollout::RolloutLaw;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

/// Batches at least this large are split over threads; smaller ones step on the caller's
/// thread, where waking a worker costs more than it saves (measured on the 2-core target:
/// at 64 envs one thread was 25–35 % faster than two; see docs/benchmarks.md).
const MIN_ENVS_FOR_THREADS: usize = 128;

/// Version of the byte layout `EnvBatch.get_state` writes; bumped whenever a state type changes.
const STATE_FORMAT_VERSION: u32 = 3;
/// Largest state blob `set_state` accepts (a 4 096-env batch needs about 3 MB).
const STATE_LIMIT_BYTES: u64 = 64 << 20;

fn state_codec() -> impl bincode::Options {
    use bincode::Options;
    bincode::DefaultOptions::new().with_fixint_encoding().with_limit(STATE_LIMIT_BYTES).reject_trailing_bytes()
}

/// Names of the reward terms, in the order of the `terms` arrays.
pub const REWARD_TERM_NAMES: [&str; REWARD_TERMS] =
    ["constant", "body_acc", "suspension_deflection", "dynamic_tire_load"];

fn diverged(e: EnvError) -> PyErr {
    crate::errors::diverged_error(e)
}

fn build_error(e: EnvBuildError) -> PyErr {
    match e {
        EnvBuildError::Param(p) => param_error("env", p),
        EnvBuildError::Diverged(d) => diverged(d),
    }
}

fn setup_dict<'py>(py: Python<'py>, s: &EpisodeSetup) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("road_class", s.road_class.letter().to_string())?;
    d.set_item("road_seed", s.road_seed)?;
    d.set_item("car_scale", s.car_scale.to_vec())?;
    d.set_item("sprung_mass_kg", s.car.sprung_mass_kg)?;
    d.set_item("unsprung_mass_kg", s.car.unsprung_mass_kg)?;
    d.set_item("suspension_stiffness_npm", s.car.suspension_stiffness_npm)?;
    d.set_item("tire_stiffness_npm", s.car.tire_stiffness_npm)?;
    Ok(d)
}

/// The per-episode info: length, return, RMS metrics, reward term sums and the episode's draws.
fn summary_dict<'py>(py: Python<'py>, s: &EpisodeSummary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("length", s.length)?;
    d.set_item("return", s.episode_return)?;
    let m = &s.metrics;
    d.set_item("rms_body_acc_mps2", m.body_acc_mps2.rms())?;
    d.set_item("rms_suspension_deflection_m", m.suspension_deflection_m.rms())?;
    d.set_item("rms_dynamic_tire_load_n", m.dynamic_tire_load_n.rms())?;
    d.set_item("mean_current_a", m.current_a.mean())?;
    let terms = PyDict::new(py);
    for (name, v) in REWARD_TERM_NAMES.iter().zip(s.term_sums) {
        terms.set_item(*name, v)?;
    }
    d.set_item("reward_terms", terms)?;
    d.set_item("setup", setup_dict(py, &s.setup)?)?;
    Ok(d)
}

/// Actions as indices: an integer array of shape `(n,)` with every value in `0..levels`.
fn read_actions(actions: &Bound<'_, PyAny>, n: usize, levels: usize, out: &mut Vec<usize>) -> PyResult<()> {
    out.clear();
    let check = |i: usize, v: i64, out: &mut Vec<usize>| -> PyResult<()> {
        if v < 0 || v as usize >= levels {
            return Err(value_error(format!("actions[{i}] = {v} is out of range 0..{levels}")));
        }
        out.push(v as usize);
        Ok(())
    };
    let describe = || -> String {
        match actions.getattr("dtype").and_then(|d| d.str()) {
            Ok(d) => {
                format!("dtype {d}, shape {}", actions.getattr("shape").map(|s| s.to_string()).unwrap_or_default())
            }
            Err(_) => format!("a {}", actions.get_type().name().map(|n| n.to_string()).unwrap_or_default()),
        }
    };
    if let Ok(a) = actions.extract::<PyReadonlyArray1<'_, i64>>() {
        if a.len() != n {
            return Err(value_error(format!("actions: expected shape ({n},), got ({},)", a.len())));
        }
        for (i, &v) in a.as_array().iter().enumerate() {
            check(i, v, out)?;
        }
        return Ok(());
    }
    if let Ok(a) = actions.extract::<PyReadonlyArray1<'_, i32>>() {
        if a.len() != n {
            return Err(value_error(format!("actions: expected shape ({n},), got ({},)", a.len())));
        }
        for (i, &v) in a.as_array().iter().enumerate() {
            check(i, v as i64, out)?;
        }
        return Ok(());
    }
    Err(value_error(format!("actions: expected an int64 or int32 array of shape ({n},), got {}", describe())))
}

/// One environment without autoreset (the Gymnasium single-env front end).
#[pyclass(module = "mrd._core")]
pub struct Env {
    env: QuarterCarEnv,
}

#[pymethods]
impl Env {
    /// An env from `config` using random stream `index`.
    #[new]
    #[pyo3(signature = (config, seed = 0, index = 0))]
    fn new(config: &Bound<'_, PyDict>, seed: u64, index: u64) -> PyResult<Self> {
        let params = parse_env(config)?;
        Ok(Self { env: QuarterCarEnv::new(params, seed, index).map_err(build_error)? })
    }

    /// Starts an episode; returns its first observation.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let o = self.env.params().observation.len();
        Ok(PyArray1::from_slice(py, &self.env.reset(seed).map_err(diverged)?[..o]))
    }

    /// `(observation, reward, terminated, truncated, terms, current_a)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyArray1<f64>>, f64)> {
        let levels = self.env.params().levels.len();
        if action < 0 || action as usize >= levels {
            return Err(value_error(format!("action {action} is out of range 0..{levels}")));
        }
        let r = self.env.step(action as usize).map_err(diverged)?;
        Ok((
            PyArray1::from_slice(py, self.env.observation()),
            r.reward,
            r.terminated,
            r.truncated,
            PyArray1::from_slice(py, &r.terms),
            r.current_a,
        ))
    }

    /// Summary of the episode so far.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        summary_dict(py, &self.env.summary())
    }

    /// The current levels of the action table, A.
    #[getter]
    fn current_levels_a(&self) -> Vec<f64> {
        self.env.params().levels.levels().to_vec()
    }

    /// The latest observation (`[env] observation` components).
    #[getter]
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.env.observation())
    }

    /// Control periods per episode.
    #[getter]
    fn episode_steps(&self) -> u32 {
        self.env.params().episode_steps
    }

    /// Control period, s.
    #[getter]
    fn control_period_s(&self) -> f64 {
        self.env.params().integrator.control_period_s
    }
}

/// N environments; env `i` uses random stream `i`, so its trajectory does not depend on N.
#[pyclass(module = "mrd._core")]
pub struct EnvBatch {
    envs: Vec<QuarterCarEnv>,
    params: EnvParams,
    pool: Option<rayon::ThreadPool>,
    num_threads: usize,
    actions: Vec<usize>,
    summaries: Vec<Option<EpisodeSummary>>,
    observations: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f64>>,
    terms: Py<PyArray2<f64>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    currents_a: Py<PyArray1<f64>>,
    final_observations: Py<PyArray2<f32>>,
    /// The teachers of `teacher_levels`, with the config's `[control]` gains.
    teachers: Teachers,
}

/// The full-state laws `EnvBatch.teacher_levels` can ask, through the MR damper.
#[derive(Debug, Clone, Copy)]
struct Teachers {
    lqr_clipped: ClippedLqr<MrDamperParams>,
    /// The clipped linear law with the given gain (`[control] linear_gain_*`).
    linear_clipped: ClippedLqr<MrDamperParams>,
    skyhook_passive: SkyhookPassive<MrDamperParams>,
    /// The clipped LQR (or `linear-clipped`, `[control] rollout_base_law`) improved by
    /// stochastic rollout (`[control] rollout_*`).
    lqr_rollout: RolloutLaw,
}

impl Teachers {
    /// The teachers with the `[control]` gains and the damper of `config`.
    fn from_config(config: &Bound<'_, PyDict>) -> PyResult<Self> {
        let cfg = parse(config)?;
        let lqr_clipped = ClippedLqr { gain: cfg.lqr_gain, map: cfg.damper };
        let levels = parse_env(config)?.levels;
        let period = cfg.integrator.control_period_s;
        let base = ClippedLqr { gain: cfg.rollout_base_gain, map: cfg.damper };
        Ok(Self {
            lqr_rollout: RolloutLaw::new(&cfg.car, base, cfg.baseline.lqr, levels, cfg.rollout, period)
                .map_err(|e| param_error("control", e))?,
            lqr_clipped,
            linear_clipped: ClippedLqr { gain: cfg.baseline.linear.as_array(), map: cfg.damper },
            skyhook_passive: SkyhookPassive {
                skyhook_nspm: cfg.gains.skyhook_nspm,
                passive_part_nspm: cfg.baseline.passive_part_nspm,
                map: cfg.damper,
            },
        })
    }
}

/// Names of the teachers of `EnvBatch.teacher_levels`.
pub const TEACHERS: [&str; 4] = ["lqr-clipped", "linear-clipped", "skyhook-passive", "lqr-rollout"];

impl EnvBatch {
    fn threads_for_step(&self) -> usize {
        if self.envs.len() >= MIN_ENVS_FOR_THREADS {
            self.num_threads
        } else {
            1
        }
    }
}

#[pymethods]
impl EnvBatch {
    /// `num_envs` envs from `config`, seeded with `seed`; `num_threads` (default: up to 2, the
    /// cores of the target machine) for batches of 128 envs or more.
    #[new]
    #[pyo3(signature = (config, num_envs, seed = 0, num_threads = None))]
    fn new(
        py: Python<'_>,
        config: &Bound<'_, PyDict>,
        num_envs: usize,
        seed: u64,
        num_threads: Option<usize>,
    ) -> PyResult<Self> {
        if num_envs == 0 || num_envs > 1 << 20 {
            return Err(value_error(format!("num_envs: must be in 1..=1048576, got {num_envs}")));
        }
        let params = parse_env(config)?;
        let teachers = Teachers::from_config(config)?;
        let envs = (0..num_envs)
            .map(|i| QuarterCarEnv::new(params, seed, i as u64))
            .collect::<Result<Vec<_>, _>>()
            .map_err(build_error)?;
        let available = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        let num_threads = num_threads.unwrap_or(available.min(2));
        if num_threads == 0 || num_threads > 256 {
            return Err(value_error(format!("num_threads: must be in 1..=256, got {num_threads}")));
        }
        let pool = if num_threads > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(num_threads)
                    .build()
                    .map_err(|e| PyRuntimeError::new_err(format!("cannot start {num_threads} threads: {e}")))?,
            )
        } else {
            None
        };
        let o = params.observation.len();
        let obs = PyArray2::<f32>::zeros(py, [num_envs, o], false);
        {
            let mut w = obs.readwrite();
            let s = w.as_slice_mut()?;
            for (row, env) in s.chunks_exact_mut(o).zip(&envs) {
                row.copy_from_slice(env.observation());
            }
        }
        Ok(Self {
            envs,
            params,
            pool,
            num_threads,
            actions: Vec::with_capacity(num_envs),
            summaries: vec![None; num_envs],
            observations: obs.unbind(),
            rewards: PyArray1::zeros(py, num_envs, false).unbind(),
            terms: PyArray2::zeros(py, [num_envs, REWARD_TERMS], false).unbind(),
            terminated: PyArray1::from_vec(py, vec![false; num_envs]).unbind(),
            truncated: PyArray1::from_vec(py, vec![false; num_envs]).unbind(),
            currents_a: PyArray1::zeros(py, num_envs, false).unbind(),
            final_observations: PyArray2::zeros(py, [num_envs, o], false).unbind(),
            teachers,
        })
    }

    /// Replaces the teachers' gains (and damper) by those of `config` (`[control]`, `[damper]`),
    /// leaving the envs untouched: a warm start can tune its teacher after the batch is built.
    fn set_teachers(&mut self, config: &Bound<'_, PyDict>) -> PyResult<()> {
        self.teachers = Teachers::from_config(config)?;
        Ok(())
    }

    /// `(num_envs,)` int64: per env, the level nearest to the current `teacher` (one of
    /// `teacher_names()`, with the config's `[control]` gains, through the MR damper) would
    /// command in the present state; it sees the whole plant state. The labels of imitation
    /// learning (`[train] warm_start`).
    fn teacher_levels<'py>(&self, py: Python<'py>, teacher: &str) -> PyResult<Bound<'py, PyArray1<i64>>> {
        // (the laws are stateless; each env asks a copy)
        let levels: Vec<i64> = match teacher {
            "lqr-clipped" => {
                self.envs.iter().map(|e| e.teacher_level(&mut self.teachers.lqr_clipped.clone()) as i64).collect()
            }
            "linear-clipped" => {
                self.envs.iter().map(|e| e.teacher_level(&mut self.teachers.linear_clipped.clone()) as i64).collect()
            }
            "skyhook-passive" => {
                self.envs.iter().map(|e| e.teacher_level(&mut self.teachers.skyhook_passive.clone()) as i64).collect()
            }
            "lqr-rollout" => {
                // Thousands of simulated periods per label: the envs are split over the pool.
                let (law, envs, pool) = (self.teachers.lqr_rollout, &self.envs, self.pool.as_ref());
                py.detach(|| rollout_labels(pool, &law, envs))
            }
            other => {
                return Err(value_error(format!("teacher: unknown law {other:?} (use one of {})", TEACHERS.join(", "))))
            }
        };
        Ok(PyArray1::from_vec(py, levels))
    }

    /// `(num_envs, levels)` float64: per env and current level, `lqr-rollout`'s estimate of
    /// the level's cost in the present state (one period at the level, then its base law over
    /// the horizon, as a mean cost per period over the screen's and the second look's road
    /// futures; infinity for a diverged rollout). The labels of cost-weighted imitation
    /// (`[train] warm_start_labels = "costs"`). Only `lqr-rollout` has them.
    fn teacher_costs<'py>(&self, py: Python<'py>, teacher: &str) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if teacher != "lqr-rollout" {
            return Err(value_error(format!(
                "teacher_costs: only \"lqr-rollout\" estimates each level's cost, not {teacher:?}"
            )));
        }
        let n = self.params.levels.len();
        let (law, envs, pool) = (self.teachers.lqr_rollout, &self.envs, self.pool.as_ref());
        let costs = py.detach(|| rollout_costs(pool, &law, envs, n));
        PyArray1::from_vec(py, costs).reshape([envs.len(), n])
    }

    /// Resets every env (reseeding the batch when `seed` is given) into `observations`.
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        let obs = self.observations.bind(py);
        let mut w = obs.readwrite();
        let s = w.as_slice_mut()?;
        let envs = &mut self.envs;
        let o = self.params.observation.len();
        py.detach(|| {
            for (row, env) in s.chunks_exact_mut(o).zip(envs.iter_mut()) {
                row.copy_from_slice(&env.reset(seed)?[..o]);
            }
            Ok(())
        })
        .map_err(diverged)?;
        self.summaries.iter_mut().for_each(|x| *x = None);
        Ok(())
    }

    /// Everything that decides the batch's future, as bytes: the parameters and each env's plant,
    /// damper, road, random stream and episode progress. `set_state` of these bytes on a batch
    /// built from the same config continues bit-identically (training checkpoints use it).
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        use bincode::Options;
        let blob = state_codec()
            .serialize(&(STATE_FORMAT_VERSION, &self.params, &self.envs))
            .map_err(|e| PyRuntimeError::new_err(format!("env state: cannot encode: {e}")))?;
        Ok(PyBytes::new(py, &blob))
    }

    /// Restores a state from `get_state`; refused when it was written by another format
    /// version, for another config or for another number of envs.
    fn set_state(&mut self, py: Python<'_>, state: &[u8]) -> PyResult<()> {
        use bincode::Options;
        let (version, params, envs): (u32, EnvParams, Vec<QuarterCarEnv>) =
            state_codec().deserialize(state).map_err(|e| value_error(format!("env state: not a valid state ({e})")))?;
        if version != STATE_FORMAT_VERSION {
            return Err(value_error(format!(
                "env state: format version {version}, this build reads {STATE_FORMAT_VERSION}"
            )));
        }
        if params != self.params {
            return Err(value_error("env state: written for a different env config"));
        }
        if envs.len() != self.envs.len() {
            return Err(value_error(format!(
                "env state: holds {} envs, this batch has {}",
                envs.len(),
                self.envs.len()
            )));
        }
        if let Some(k) = envs.iter().position(|e| *e.params() != self.params || !e.is_healthy()) {
            return Err(value_error(format!("env state: env {k} is inconsistent (corrupt state)")));
        }
        self.envs = envs;
        let obs = self.observations.bind(py);
        let mut w = obs.readwrite();
        for (row, env) in w.as_slice_mut()?.chunks_exact_mut(self.params.observation.len()).zip(&self.envs) {
            row.copy_from_slice(env.observation());
        }
        self.summaries.iter_mut().for_each(|x| *x = None);
        Ok(())
    }

    /// Steps every env with `actions` (integer array of shape `(num_envs,)`) and writes the
    /// output arrays in place. Returns how many episodes ended (their summaries are in
    /// `episode_summaries()`).
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<usize> {
        let n = self.envs.len();
        read_actions(actions, n, self.params.levels.len(), &mut self.actions)?;
        let threads = self.threads_for_step();
        let (obs, rew, terms, term, trunc, cur, fin) = (
            self.observations.bind(py),
            self.rewards.bind(py),
            self.terms.bind(py),
            self.terminated.bind(py),
            self.truncated.bind(py),
            self.currents_a.bind(py),
            self.final_observations.bind(py),
        );
        let (mut obs, mut rew, mut terms, mut term, mut trunc, mut cur, mut fin) = (
            obs.readwrite(),
            rew.readwrite(),
            terms.readwrite(),
            term.readwrite(),
            trunc.readwrite(),
            cur.readwrite(),
            fin.readwrite(),
        );
        let out = BatchOutput {
            observations: obs.as_slice_mut()?,
            rewards: rew.as_slice_mut()?,
            terms: terms.as_slice_mut()?,
            terminated: term.as_slice_mut()?,
            truncated: trunc.as_slice_mut()?,
            currents_a: cur.as_slice_mut()?,
            final_observations: fin.as_slice_mut()?,
            summaries: &mut self.summaries,
        };
        let envs = &mut self.envs;
        let actions = &self.actions;
        let pool = self.pool.as_ref();
        let result = py.detach(move || match pool {
            Some(pool) if threads > 1 => step_parallel(pool, threads, envs, actions, out),
            _ => step_batch(envs, actions, out),
        });
        result.map_err(diverged)?;
        Ok(self.summaries.iter().filter(|s| s.is_some()).count())
    }

    /// `[(env_index, summary dict)]` of the episodes that ended in the last step.
    fn episode_summaries<'py>(&self, py: Python<'py>) -> PyResult<Vec<(usize, Bound<'py, PyDict>)>> {
        self.summaries
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.as_ref().map(|s| summary_dict(py, s).map(|d| (i, d))))
            .collect()
    }

    /// The draws of each env's current episode.
    fn setups<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.envs.iter().map(|e| setup_dict(py, e.setup())).collect()
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }
    /// Threads used for batches of at least 128 envs.
    #[getter]
    fn num_threads(&self) -> usize {
        self.num_threads
    }
    /// The action table, A.
    #[getter]
    fn current_levels_a(&self) -> Vec<f64> {
        self.params.levels.levels().to_vec()
    }
    /// Control periods per episode.
    #[getter]
    fn episode_steps(&self) -> u32 {
        self.params.episode_steps
    }
    /// Control period, s.
    #[getter]
    fn control_period_s(&self) -> f64 {
        self.params.integrator.control_period_s
    }
    /// `(num_envs, 4)` float32 observations (written in place).
    #[getter]
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.observations.bind(py).clone()
    }
    /// `(num_envs,)` rewards.
    #[getter]
    fn rewards<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.rewards.bind(py).clone()
    }
    /// `(num_envs, 4)` reward terms.
    #[getter]
    fn terms<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.terms.bind(py).clone()
    }
    /// `(num_envs,)` terminations.
    #[getter]
    fn terminated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.terminated.bind(py).clone()
    }
    /// `(num_envs,)` truncations.
    #[getter]
    fn truncated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.truncated.bind(py).clone()
    }
    /// `(num_envs,)` applied currents, A.
    #[getter]
    fn currents_a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.currents_a.bind(py).clone()
    }
    /// `(num_envs, 4)` last observations of the episodes that ended in the last step.
    #[getter]
    fn final_observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.final_observations.bind(py).clone()
    }
}

/// The `lqr-rollout` label of every env (see [`per_env`]).
fn rollout_labels(pool: Option<&rayon::ThreadPool>, law: &RolloutLaw, envs: &[QuarterCarEnv]) -> Vec<i64> {
    let mut labels = vec![0i64; envs.len()];
    per_env(pool, envs, &mut labels, 1, |env, slot| slot[0] = env.rollout_teacher_level(law) as i64);
    labels
}

/// The `lqr-rollout` cost of every level for every env: `levels` values per env, row-major
/// (see [`per_env`]).
fn rollout_costs(
    pool: Option<&rayon::ThreadPool>,
    law: &RolloutLaw,
    envs: &[QuarterCarEnv],
    levels: usize,
) -> Vec<f64> {
    let mut costs = vec![0.0; envs.len() * levels];
    per_env(pool, envs, &mut costs, levels, |env, row| {
        env.rollout_teacher_costs(law, row);
    });
    costs
}

/// Runs `fill` on every env and its `width`-value slot of `out` (row-major, one slot per env),
/// the envs split into contiguous chunks over `pool`. Each slot depends on its env alone, so
/// `out` does not depend on the thread count.
fn per_env<T: Send>(
    pool: Option<&rayon::ThreadPool>,
    envs: &[QuarterCarEnv],
    out: &mut [T],
    width: usize,
    fill: impl Fn(&QuarterCarEnv, &mut [T]) + Sync,
) {
    debug_assert_eq!(out.len(), envs.len() * width);
    let fill = &fill;
    match pool {
        Some(pool) if envs.len() > 1 => {
            let chunk = envs.len().div_ceil(pool.current_num_threads());
            pool.scope(|scope| {
                for (e, o) in envs.chunks(chunk).zip(out.chunks_mut(chunk * width)) {
                    scope.spawn(move |_| {
                        for (env, slot) in e.iter().zip(o.chunks_mut(width)) {
                            fill(env, slot);
                        }
                    });
                }
            });
        }
        _ => {
            for (env, slot) in envs.iter().zip(out.chunks_mut(width)) {
                fill(env, slot);
            }
        }
    }
}

/// Splits the batch into `threads` contiguous chunks stepped in parallel. Each env is
/// independent, so the result is bit-identical to the sequential step; the reported error is
/// the one of the lowest env index, as it would be sequentially.
fn step_parallel(
    pool: &rayon::ThreadPool,
    threads: usize,
    envs: &mut [QuarterCarEnv],
    actions: &[usize],
    out: BatchOutput<'_>,
) -> Result<(), EnvError> {
    let o_len = envs.first().map_or(OBSERVATION_SIZE, |e| e.params().observation.len());
    const T: usize = REWARD_TERMS;
    let chunk = envs.len().div_ceil(threads);
    let mut results: Vec<Result<(), EnvError>> = Vec::with_capacity(threads);
    results.resize_with(envs.len().div_ceil(chunk), || Ok(()));
    pool.scope(|scope| {
        let parts = envs
            .chunks_mut(chunk)
            .zip(actions.chunks(chunk))
            .zip(out.observations.chunks_mut(chunk * o_len))
            .zip(out.rewards.chunks_mut(chunk))
            .zip(out.terms.chunks_mut(chunk * T))
            .zip(out.terminated.chunks_mut(chunk))
            .zip(out.truncated.chunks_mut(chunk))
            .zip(out.currents_a.chunks_mut(chunk))
            .zip(out.final_observations.chunks_mut(chunk * o_len))
            .zip(out.summaries.chunks_mut(chunk))
            .zip(results.iter_mut());
        for ((((((((((e, a), o), r), t), te), tr), c), f), s), res) in parts {
            scope.spawn(move |_| {
                let part = BatchOutput {
                    observations: o,
                    rewards: r,
                    terms: t,
                    terminated: te,
                    truncated: tr,
                    currents_a: c,
                    final_observations: f,
                    summaries: s,
                };
                *res = step_batch(e, a, part);
            });
        }
    });
    results.into_iter().collect()
}

/// Integration substeps that keep the default 0.5 ms integration step at `control_period_s`
/// (the rule of `mrd_core::integrate::substeps_for_period`).
#[pyfunction]
pub fn substeps_for_period(control_period_s: f64) -> u32 {
    mrd_core::integrate::substeps_for_period(control_period_s)
}

/// Observation divisors in the order of `observation_names()` (the only definition is in
/// `mrd-core`).
#[pyfunction]
pub fn observation_scale() -> Vec<f64> {
    OBSERVATION_SCALE.to_vec()
}

/// Names (with raw units) of every observable, in the order of every observation vector.
#[pyfunction]
pub fn observation_names() -> Vec<&'static str> {
    OBSERVATION_NAMES.to_vec()
}

/// Names of the laws `EnvBatch.teacher_levels` accepts.
#[pyfunction]
pub fn teacher_names() -> Vec<&'static str> {
    TEACHERS.to_vec()
}

/// `(name, components)` of every `[env] observation` kind, shortest first.
#[pyfunction]
pub fn observation_kinds() -> Vec<(&'static str, usize)> {
    ObservationKind::ALL.iter().map(|k| (k.name(), k.len())).collect()
}

/// Bound of every observation component (a larger state is reported as diverged).
#[pyfunction]
pub fn observation_limit() -> f32 {
    OBSERVATION_LIMIT
}

/// Names of the reward terms in the order of the `terms` arrays.
#[pyfunction]
pub fn reward_term_names() -> Vec<&'static str> {
    REWARD_TERM_NAMES.to_vec()
}
