//! `mrd._core`: thin PyO3 bindings of `mrd-core`. No physics lives here; every function
//! converts arguments, calls the core with the GIL released, and converts results back.

mod causal_bound;
mod closed_loop;
mod comfort;
mod config;
mod damper;
mod env;
mod errors;
mod identify;
mod preview;
mod road;
mod rollout;
mod runner;
mod simulate;
mod weights;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_RUNNER_CURRENT_LAG_S", policy_runner::simulate::MAX_CURRENT_LAG_S)?;
    m.add("MAX_LINEAR_GAIN", mrd_core::control::MAX_STATE_FEEDBACK_GAIN)?;
    errors::register(m)?;
    m.add_function(wrap_pyfunction!(config::default_config, m)?)?;
    m.add_function(wrap_pyfunction!(config::config_docs, m)?)?;
    m.add_function(wrap_pyfunction!(config::validate_config, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::controllers, m)?)?;
    m.add_function(wrap_pyfunction!(preview::preview_bound, m)?)?;
    m.add_function(wrap_pyfunction!(causal_bound::causal_bound, m)?)?;
    m.add_function(wrap_pyfunction!(rollout::rollout_law, m)?)?;
    m.add_function(wrap_pyfunction!(preview::preview_weightings, m)?)?;
    m.add_function(wrap_pyfunction!(preview::lqr_gain, m)?)?;
    m.add_function(wrap_pyfunction!(preview::objective_scales, m)?)?;
    m.add_function(wrap_pyfunction!(road::road_profile, m)?)?;
    m.add_function(wrap_pyfunction!(road::iso_psd_m3, m)?)?;
    m.add_function(wrap_pyfunction!(damper::damper_force, m)?)?;
    m.add_function(wrap_pyfunction!(damper::damper_summary, m)?)?;
    m.add_class::<closed_loop::ClosedLoop>()?;
    m.add_function(wrap_pyfunction!(comfort::comfort_reaction, m)?)?;
    m.add_function(wrap_pyfunction!(comfort::wk_gain, m)?)?;
    m.add_function(wrap_pyfunction!(comfort::ride_quality_limits, m)?)?;
    m.add_class::<road::RoadGenerator>()?;
    m.add_class::<env::Env>()?;
    m.add_class::<env::EnvBatch>()?;
    m.add_function(wrap_pyfunction!(env::observation_scale, m)?)?;
    m.add_function(wrap_pyfunction!(env::observation_names, m)?)?;
    m.add_function(wrap_pyfunction!(env::observation_kinds, m)?)?;
    m.add_function(wrap_pyfunction!(env::teacher_names, m)?)?;
    m.add_function(wrap_pyfunction!(env::substeps_for_period, m)?)?;
    m.add_function(wrap_pyfunction!(env::observation_limit, m)?)?;
    m.add_function(wrap_pyfunction!(env::reward_term_names, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identified_parameter_names, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identification_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(identify::rig_fitness, m)?)?;
    m.add_function(wrap_pyfunction!(identify::mrfo_identify, m)?)?;
    m.add_function(wrap_pyfunction!(identify::model_force, m)?)?;
    m.add_function(wrap_pyfunction!(identify::spencer_sinusoid, m)?)?;
    m.add_function(wrap_pyfunction!(runner::policy_runner, m)?)?;
    m.add_function(wrap_pyfunction!(weights::encode_weights, m)?)?;
    m.add_function(wrap_pyfunction!(weights::policy_logits, m)?)?;
    m.add_function(wrap_pyfunction!(weights::quantize_weights, m)?)?;
    m.add_function(wrap_pyfunction!(weights::int_policy_levels, m)?)?;
    m.add_function(wrap_pyfunction!(weights::emit_c, m)?)?;
    Ok(())
}
