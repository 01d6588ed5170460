//! `rollout_law`: the causal `lqr-rollout` law (the clipped LQR improved by one step of
//! stochastic rollout, `mrd_core::rollout`) on a seeded road.

use crate::config::{parse, parse_env};
use crate::errors::{diverged, param_error};
use crate::simulate::{drive, result_dict, steps_for, History, Recorder};
use mrd_core::control::ClippedLqr;
use mrd_core::damper::MrDamper;
use mrd_core::road::IsoRoad;
use mrd_core::rollout::{RolloutLaw, RolloutRun};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Runs `lqr-rollout` for `[sim] warmup_s` plus `duration_s` on the `[road]` of `config` for
/// `seed` (the road `simulate` drives on for that seed). Its base law is `lqr-clipped` with
/// the `[control] lqr_*` weights, whose cost it charges; its candidates are the base law's
/// current and `[env] current_levels_a`; its settings are `[control] rollout_*`. Returns
/// `simulate`'s dict plus `"search"`: the horizon, the futures per decision (screen and second
/// look), the work done, the share of decisions at which it departed from the base law and the
/// share at which the second look overturned the screen's pick.
#[pyfunction]
#[pyo3(signature = (config, duration_s, seed, record = false))]
pub fn rollout_law<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    duration_s: f64,
    seed: u64,
    record: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = parse(config)?;
    let levels = parse_env(config)?.levels;
    let period = cfg.integrator.control_period_s;
    let warmup_steps = steps_for(cfg.warmup_s, period, "[sim] warmup_s", 0)?;
    let steps = steps_for(duration_s, period, "duration_s", 1)?;
    let mut history = record.then(History::default);
    type Quality = Result<mrd_core::ride_quality::RideQuality, String>;
    type Outcome = (Result<(), f64>, mrd_core::metrics::RideMetrics, Quality, f64, [u64; 5]);
    let (outcome, metrics, quality, mean_reward, work) = py.detach(|| -> PyResult<Outcome> {
        let damper = MrDamper::new(cfg.damper).map_err(|e| param_error("damper", e))?;
        let base = ClippedLqr { gain: cfg.rollout_base_gain, map: cfg.damper };
        let road = IsoRoad::seeded(cfg.road, seed);
        let law = RolloutLaw::new(&cfg.car, base, cfg.baseline.lqr, levels, cfg.rollout, period)
            .map_err(|e| param_error("control", e))?;
        let mut run = RolloutRun::new(cfg.car, cfg.integrator, damper, law, cfg.road, road);
        let mut rec = Recorder::new(&cfg, history.as_mut());
        let work = |run: &RolloutRun<IsoRoad>| {
            [
                u64::from(run.law().horizon_periods()),
                run.rollout_periods(),
                run.decisions(),
                run.changed_decisions(),
                run.overturned_decisions(),
            ]
        };
        let outcome = drive(&mut run, warmup_steps, steps, &mut rec);
        let mean_reward = if outcome.is_ok() { rec.mean_reward() } else { 0.0 };
        Ok((outcome, rec.metrics, rec.quality, mean_reward, work(&run)))
    })?;
    outcome.map_err(|t| diverged("rollout_law", t))?;
    let out = result_dict(py, &metrics, &quality, mean_reward, history)?;
    let search = PyDict::new(py);
    let [horizon_periods, rollout_periods, decisions, changed, overturned] = work;
    search.set_item("horizon_periods", horizon_periods)?;
    search.set_item("samples", cfg.rollout.samples)?;
    search.set_item("confirm_samples", cfg.rollout.confirm_samples)?;
    search.set_item("rollout_periods", rollout_periods)?;
    search.set_item("decisions", decisions)?;
    search.set_item("changed_share", changed as f64 / decisions.max(1) as f64)?;
    search.set_item("overturned_share", overturned as f64 / decisions.max(1) as f64)?;
    out.set_item("search", search)?;
    Ok(out)
}
