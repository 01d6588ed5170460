//! `preview_bound`: the non-causal `preview-optimal` bound on a seeded road, and the LQR gain
//! of the clipped-optimal baseline (for checks against an independent Riccati solver).

use crate::config::{parse, parse_env};
use crate::errors::{diverged, param_error, value_error};
use crate::simulate::{drive, result_dict, steps_for, History, Recorder};
use mrd_core::damper::MrDamper;
use mrd_core::preview::{preview_weighting, PreviewBlocks, PreviewRun, PreviewWeights, PREVIEW_WEIGHTINGS};
use mrd_core::road::{IsoRoad, RoadProfile};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Most road samples the bound pre-generates (160 MB of f64).
const MAX_ROAD_SAMPLES: u64 = 20_000_000;

/// A weighting: one of the names of `preview_weightings()` or `(w_a, w_x, w_t)`.
#[derive(FromPyObject)]
pub enum Weighting {
    Named(String),
    Custom(f64, f64, f64),
}

/// The named weightings of the bound, `(name, (w_a, w_x, w_t))`, comfort first.
#[pyfunction]
pub fn preview_weightings() -> Vec<(&'static str, (f64, f64, f64))> {
    PREVIEW_WEIGHTINGS.iter().map(|(n, w)| (*n, (w.body_acc, w.deflection, w.tire_load))).collect()
}

fn weights_of(w: Weighting) -> PyResult<PreviewWeights> {
    let w = match w {
        Weighting::Named(name) => preview_weighting(&name).ok_or_else(|| {
            let names: Vec<&str> = PREVIEW_WEIGHTINGS.iter().map(|(n, _)| *n).collect();
            value_error(format!("weights: unknown weighting {name:?}; choose one of {}", names.join(", ")))
        })?,
        Weighting::Custom(body_acc, deflection, tire_load) => PreviewWeights { body_acc, deflection, tire_load },
    };
    w.validate().map_err(|e| value_error(format!("weights: {e}")))
}

/// Runs the `preview-optimal` bound for `[sim] warmup_s` plus `duration_s` on the `[road]` of
/// `config` for `seed` (the road `simulate` drives on for that seed), choosing among
/// `[env] current_levels_a` through the MR damper, with `[control] preview_*` search settings.
/// Returns `simulate`'s dict (`"metrics"`, with `"mean_reward"`, and `"history"` when
/// recorded) plus `"search"`: the move-blocking and the work done. With `causal`, the
/// `mpc-causal` variant: the rollouts drive on the road's conditional mean given its present
/// height instead of the road ahead.
#[pyfunction]
#[pyo3(signature = (config, weights, duration_s, seed, record = false, causal = false))]
pub fn preview_bound<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    weights: Weighting,
    duration_s: f64,
    seed: u64,
    record: bool,
    causal: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = parse(config)?;
    let levels = parse_env(config)?.levels;
    let weights = weights_of(weights)?;
    let period = cfg.integrator.control_period_s;
    let warmup_steps = steps_for(cfg.warmup_s, period, "[sim] warmup_s", 0)?;
    let steps = steps_for(duration_s, period, "duration_s", 1)?;
    let blocks = PreviewBlocks::new(&cfg.preview, period);
    let samples_needed = warmup_steps + steps + u64::from(blocks.horizon_periods()) + 1;
    if samples_needed > MAX_ROAD_SAMPLES {
        return Err(value_error(format!(
            "duration_s: the bound pre-generates its road ({samples_needed} samples at {period} s); at most \
             {MAX_ROAD_SAMPLES} samples ({:.0} s at this control period)",
            MAX_ROAD_SAMPLES as f64 * period
        )));
    }
    let mut history = record.then(History::default);
    type Quality = Result<mrd_core::ride_quality::RideQuality, String>;
    type Outcome = (Result<(), f64>, mrd_core::metrics::RideMetrics, Quality, f64, u64);
    let (outcome, metrics, quality, mean_reward, work) = py.detach(|| -> PyResult<Outcome> {
        // Samples for the run and the look-ahead at its end, as `simulate`'s IsoRoad yields them.
        let mut road = IsoRoad::seeded(cfg.road, seed);
        let samples: Vec<f64> = (0..samples_needed).map(|_| road.next_m()).collect();
        let damper = MrDamper::new(cfg.damper).map_err(|e| param_error("damper", e))?;
        let mut run = PreviewRun::new(cfg.car, cfg.integrator, damper, levels, weights, cfg.preview, &samples)
            .map_err(|e| param_error("control", e))?;
        if causal {
            // The road is sampled at the control period, so one sample is one period.
            run = run.with_predicted_road(cfg.road.decay_per_sample()).map_err(|e| param_error("road", e))?;
        }
        let mut rec = Recorder::new(&cfg, history.as_mut());
        let outcome = drive(&mut run, warmup_steps, steps, &mut rec);
        let mean_reward = if outcome.is_ok() { rec.mean_reward() } else { 0.0 };
        Ok((outcome, rec.metrics, rec.quality, mean_reward, run.rollout_periods()))
    })?;
    outcome.map_err(|t| diverged("preview_bound", t))?;
    let out = result_dict(py, &metrics, &quality, mean_reward, history)?;
    let search = PyDict::new(py);
    search.set_item("horizon_periods", blocks.horizon_periods())?;
    search.set_item("replan_periods", blocks.replan_periods())?;
    search.set_item("block_periods", blocks.lengths().to_vec())?;
    search.set_item("sweeps", cfg.preview.sweeps)?;
    search.set_item("rollout_periods", work)?;
    search.set_item("causal", causal)?;
    out.set_item("search", search)?;
    Ok(out)
}

/// The gain K of the clipped-optimal LQR for `config` (`u = −K x`, state
/// `[z_s − z_u, ż_s, z_u − z_r, ż_u]`; N/m, N·s/m, N/m, N·s/m).
#[pyfunction]
pub fn lqr_gain(config: &Bound<'_, PyDict>) -> PyResult<Vec<f64>> {
    Ok(parse(config)?.lqr_gain.to_vec())
}

/// The reference scales of the dimensionless LQR and preview weights:
/// `{"body_acc_mps2", "deflection_m", "tire_load_n", "damper_force_n"}`.
#[pyfunction]
pub fn objective_scales(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let s = mrd_core::lqr::OBJECTIVE_SCALES;
    let d = PyDict::new(py);
    d.set_item("body_acc_mps2", s.body_acc_mps2)?;
    d.set_item("deflection_m", s.deflection_m)?;
    d.set_item("tire_load_n", s.tire_load_n)?;
    d.set_item("damper_force_n", s.damper_force_n)?;
    Ok(d)
}
