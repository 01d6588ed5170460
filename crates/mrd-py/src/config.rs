//! Config dicts (sections of the TOML file, already merged onto the defaults by
//! `python/mrd/config.py`) to validated core parameters, and the defaults back to Python.

use crate::errors::{param_error, value_error};
use mrd_core::closed_loop::DEFAULT_WARMUP_S;
use mrd_core::control::{BaselineGains, ClippedLqr, HookGains};
use mrd_core::damper::MrDamperParams;
use mrd_core::env::{CurrentLevels, EnvParams, ObservationKind, RewardForm, RewardParams, RoadClassSet};
use mrd_core::integrate::{IntegratorParams, Scheme};
use mrd_core::lqr::LqrWeights;
use mrd_core::preview::PreviewParams;
use mrd_core::quarter_car::QuarterCarParams;
use mrd_core::road::{IsoRoadParams, RoadClass, DEFAULT_ROAD_CLASS, DEFAULT_SPEED_MPS};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};

/// Every section, validated.
#[derive(Debug, Clone, Copy)]
pub struct Config {
    pub car: QuarterCarParams,
    pub passive_damping_nspm: f64,
    pub damper: MrDamperParams,
    pub road: IsoRoadParams,
    pub integrator: IntegratorParams,
    pub warmup_s: f64,
    pub gains: HookGains,
    pub constant_current_a: f64,
    /// Gains of the Skyhook-with-passive-part, Mixed Skyhook–ADD and LQR laws.
    pub baseline: BaselineGains,
    /// The LQR gain K solved from `baseline.lqr` for `car` (u = −K x).
    pub lqr_gain: [f64; 4],
    /// Search settings of the preview bound.
    pub preview: PreviewParams,
    /// The `[reward]` section (the env's reward, also reported by `simulate`).
    pub reward: RewardParams,
}

fn section<'py>(config: &Bound<'py, PyDict>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let item = config.get_item(name)?.ok_or_else(|| value_error(format!("config: missing section [{name}]")))?;
    item.cast_into::<PyDict>().map_err(|_| value_error(format!("config: [{name}] must be a table")))
}

/// A number (int or float, never bool or str) under `key`.
fn number(sec: &Bound<'_, PyDict>, name: &str, key: &str) -> PyResult<f64> {
    let item = sec.get_item(key)?.ok_or_else(|| value_error(format!("[{name}] {key}: missing")))?;
    if item.is_instance_of::<PyBool>() || !(item.is_instance_of::<PyFloat>() || item.is_instance_of::<PyInt>()) {
        return Err(value_error(format!("[{name}] {key}: expected a number, got {}", item.get_type().name()?)));
    }
    item.extract::<f64>()
}

fn integer(sec: &Bound<'_, PyDict>, name: &str, key: &str) -> PyResult<i64> {
    let item = sec.get_item(key)?.ok_or_else(|| value_error(format!("[{name}] {key}: missing")))?;
    if item.is_instance_of::<PyBool>() || !item.is_instance_of::<PyInt>() {
        return Err(value_error(format!("[{name}] {key}: expected an integer, got {}", item.get_type().name()?)));
    }
    item.extract::<i64>().map_err(|_| value_error(format!("[{name}] {key}: integer out of range")))
}

fn number_list(sec: &Bound<'_, PyDict>, name: &str, key: &str) -> PyResult<Vec<f64>> {
    let item = sec.get_item(key)?.ok_or_else(|| value_error(format!("[{name}] {key}: missing")))?;
    let list = item
        .cast_into::<pyo3::types::PyList>()
        .map_err(|_| value_error(format!("[{name}] {key}: expected a list of numbers")))?;
    list.iter()
        .enumerate()
        .map(|(i, v)| {
            if v.is_instance_of::<PyBool>() || !(v.is_instance_of::<PyFloat>() || v.is_instance_of::<PyInt>()) {
                Err(value_error(format!("[{name}] {key}[{i}]: expected a number, got {}", v.get_type().name()?)))
            } else {
                v.extract::<f64>()
            }
        })
        .collect()
}

fn string(sec: &Bound<'_, PyDict>, name: &str, key: &str) -> PyResult<String> {
    let item = sec.get_item(key)?.ok_or_else(|| value_error(format!("[{name}] {key}: missing")))?;
    if !item.is_instance_of::<PyString>() {
        return Err(value_error(format!("[{name}] {key}: expected a string, got {}", item.get_type().name()?)));
    }
    item.extract::<String>()
}

/// The reward form called `name` (`[reward] form`).
fn reward_form(name: &str) -> PyResult<RewardForm> {
    RewardForm::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = RewardForm::ALL.iter().map(|f| f.name()).collect();
        value_error(format!("[reward] form: unknown form {name:?} (use one of {})", names.join(", ")))
    })
}

/// The observation kind called `name` (`[env] observation`).
fn observation_kind(name: &str) -> PyResult<ObservationKind> {
    ObservationKind::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = ObservationKind::ALL.iter().map(|k| k.name()).collect();
        value_error(format!("[env] observation: unknown kind {name:?} (use one of {})", names.join(", ")))
    })
}

/// The road class named by `letter` (one of A–H).
pub fn road_class(letter: &str, what: &str) -> PyResult<RoadClass> {
    let mut chars = letter.chars();
    match (chars.next(), chars.next()) {
        (Some(c), None) => RoadClass::from_letter(c),
        _ => None,
    }
    .ok_or_else(|| value_error(format!("{what}: unknown ISO 8608 road class {letter:?} (use A-H)")))
}

fn scheme(name: &str) -> PyResult<Scheme> {
    match name {
        "split" => Ok(Scheme::Split),
        "rk4" => Ok(Scheme::Rk4),
        other => Err(value_error(format!("[sim] integrator: unknown scheme {other:?} (use \"split\" or \"rk4\")"))),
    }
}

/// The car, damper, road, integrator and controller gains of `config`.
pub fn parse(config: &Bound<'_, PyDict>) -> PyResult<Config> {
    let car = section(config, "car")?;
    let carp = QuarterCarParams {
        sprung_mass_kg: number(&car, "car", "sprung_mass_kg")?,
        unsprung_mass_kg: number(&car, "car", "unsprung_mass_kg")?,
        suspension_stiffness_npm: number(&car, "car", "suspension_stiffness_npm")?,
        tire_stiffness_npm: number(&car, "car", "tire_stiffness_npm")?,
    }
    .validate()
    .map_err(|e| param_error("car", e))?;
    let passive_damping_nspm =
        mrd_core::error::non_negative("passive_damping_nspm", number(&car, "car", "passive_damping_nspm")?)
            .map_err(|e| param_error("car", e))?;

    let d = section(config, "damper")?;
    let n = |k: &str| number(&d, "damper", k);
    let damper = MrDamperParams {
        alpha_a_npm: n("alpha_a_npm")?,
        alpha_b_npm_per_a: n("alpha_b_npm_per_a")?,
        c0_a_nspm: n("c0_a_nspm")?,
        c0_b_nspm_per_a: n("c0_b_nspm_per_a")?,
        c1_a_nspm: n("c1_a_nspm")?,
        c1_b_nspm_per_a: n("c1_b_nspm_per_a")?,
        beta_per_m2: n("beta_per_m2")?,
        gamma_per_m2: n("gamma_per_m2")?,
        a_hysteresis: n("a_hysteresis")?,
        max_current_a: n("max_current_a")?,
        current_lag_s: n("current_lag_s")?,
    }
    .validate()
    .map_err(|e| param_error("damper", e))?;

    let sim = section(config, "sim")?;
    let substeps = integer(&sim, "sim", "substeps")?;
    let integrator = IntegratorParams {
        scheme: scheme(&string(&sim, "sim", "integrator")?)?,
        control_period_s: number(&sim, "sim", "control_period_s")?,
        substeps: u32::try_from(substeps)
            .map_err(|_| value_error(format!("[sim] substeps: must be between 1 and 1000000, got {substeps}")))?,
    }
    .validate()
    .map_err(|e| param_error("sim", e))?;
    let warmup_s = mrd_core::error::in_range("warmup_s", number(&sim, "sim", "warmup_s")?, 0.0, 3600.0)
        .map_err(|e| param_error("sim", e))?;

    let r = section(config, "road")?;
    let class = road_class(&string(&r, "road", "class")?, "[road] class")?;
    let road = IsoRoadParams::new(class, number(&r, "road", "speed_mps")?, integrator.control_period_s)
        .map_err(|e| param_error("road", e))?;

    let c = section(config, "control")?;
    let gains = HookGains {
        skyhook_nspm: number(&c, "control", "skyhook_nspm")?,
        groundhook_nspm: number(&c, "control", "groundhook_nspm")?,
        hybrid_sky_weight: number(&c, "control", "hybrid_sky_weight")?,
    }
    .validate()
    .map_err(|e| param_error("control", e))?;
    let constant_current_a = mrd_core::error::in_range(
        "constant_current_a",
        number(&c, "control", "constant_current_a")?,
        0.0,
        damper.max_current_a,
    )
    .map_err(|e| param_error("control", e))?;
    let baseline = BaselineGains {
        passive_part_nspm: number(&c, "control", "passive_part_nspm")?,
        add_crossover_radps: number(&c, "control", "add_crossover_radps")?,
        lqr: LqrWeights {
            body_acc: number(&c, "control", "lqr_body_acc_weight")?,
            deflection: number(&c, "control", "lqr_deflection_weight")?,
            tire_load: number(&c, "control", "lqr_tire_load_weight")?,
            force: number(&c, "control", "lqr_force_weight")?,
        },
    }
    .validate()
    .map_err(|e| param_error("control", e))?;
    let lqr_gain = ClippedLqr::new(&carp, &baseline.lqr, damper)
        .map_err(|_| {
            value_error(
                "[control] lqr_deflection_weight, lqr_tire_load_weight: the LQR problem has no stabilising solution \
                 with these weights (give the deflection or the tire load a positive weight)",
            )
        })?
        .gain;
    let sweeps = integer(&c, "control", "preview_sweeps")?;
    let preview = PreviewParams {
        horizon_s: number(&c, "control", "preview_horizon_s")?,
        replan_s: number(&c, "control", "preview_replan_s")?,
        sweeps: u32::try_from(sweeps)
            .map_err(|_| value_error(format!("[control] preview_sweeps: must be between 1 and 16, got {sweeps}")))?,
    }
    .validate()
    .map_err(|e| param_error("control", e))?;
    if preview.horizon_s < integrator.control_period_s {
        return Err(value_error(format!(
            "[control] preview_horizon_s: {} s is shorter than one control period ({} s)",
            preview.horizon_s, integrator.control_period_s
        )));
    }

    let r = section(config, "reward")?;
    let n = |k: &str| number(&r, "reward", k);
    let reward = RewardParams {
        constant: n("constant")?,
        body_acc_weight: n("body_acc_weight")?,
        deflection_weight: n("deflection_weight")?,
        tire_load_weight: n("tire_load_weight")?,
        body_acc_scale_mps2: n("body_acc_scale_mps2")?,
        deflection_scale_m: n("deflection_scale_m")?,
        tire_load_scale_n: n("tire_load_scale_n")?,
        form: reward_form(&string(&r, "reward", "form")?)?,
    }
    .validate()
    .map_err(|e| param_error("reward", e))?;

    Ok(Config {
        car: carp,
        passive_damping_nspm,
        damper,
        road,
        integrator,
        warmup_s,
        gains,
        constant_current_a,
        baseline,
        lqr_gain,
        preview,
        reward,
    })
}

/// Whole control periods in `seconds` (within `0 ..= max_s`, and a multiple of the control
/// period, so nothing is silently rounded), for `[section] key`.
fn periods(seconds: f64, period_s: f64, max_s: f64, section: &str, key: &'static str) -> PyResult<u32> {
    let s = mrd_core::error::in_range(key, seconds, 0.0, max_s).map_err(|e| param_error(section, e))?;
    let n = (s / period_s).round();
    if (n * period_s - s).abs() > 1e-9 * period_s.max(s) {
        return Err(value_error(format!(
            "[{section}] {key}: {s} s is not a whole number of control periods ({period_s} s)"
        )));
    }
    Ok(n as u32)
}

/// The environment of `config` (its `[env]` and `[reward]` sections plus car, damper, road
/// speed and integrator).
pub fn parse_env(config: &Bound<'_, PyDict>) -> PyResult<EnvParams> {
    let base = parse(config)?;
    let e = section(config, "env")?;
    let period = base.integrator.control_period_s;
    let episode_steps = periods(number(&e, "env", "episode_duration_s")?, period, 3600.0, "env", "episode_duration_s")?;
    let warmup_steps = periods(number(&e, "env", "warmup_s")?, period, 600.0, "env", "warmup_s")?;
    let classes_text = string(&e, "env", "road_classes")?;
    let mut classes = Vec::new();
    for c in classes_text.chars().filter(|c| !matches!(c, ',' | ' ')) {
        classes.push(road_class(&c.to_string(), "[env] road_classes")?);
    }
    if classes.is_empty() {
        return Err(value_error("[env] road_classes: must name at least one ISO 8608 class (A-H)"));
    }
    let road_classes = RoadClassSet::new(&classes).map_err(|e| param_error("env", e))?;
    let levels = CurrentLevels::new(&number_list(&e, "env", "current_levels_a")?, base.damper.max_current_a)
        .map_err(|e| param_error("env", e))?;
    let reward = base.reward;
    let params = EnvParams {
        car: base.car,
        damper: base.damper,
        integrator: base.integrator,
        speed_mps: base.road.speed_mps,
        road_classes,
        episode_steps,
        warmup_steps,
        randomization: number(&e, "env", "randomization")?,
        levels,
        observation: observation_kind(&string(&e, "env", "observation")?)?,
        reward,
    };
    // Car, damper, road and reward were validated above; what is left belongs to [env].
    params.validate().map_err(|err| param_error("env", err))
}

/// Checks every section of `config` (structure, types and values) without running anything.
#[pyfunction]
pub fn validate_config(config: &Bound<'_, PyDict>) -> PyResult<()> {
    parse_env(config).map(|_| ())
}

/// The defaults of every section, from the core's `Default` impls: the only copy.
#[pyfunction]
pub fn default_config(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let out = PyDict::new(py);
    let car = QuarterCarParams::default();
    let s = PyDict::new(py);
    s.set_item("sprung_mass_kg", car.sprung_mass_kg)?;
    s.set_item("unsprung_mass_kg", car.unsprung_mass_kg)?;
    s.set_item("suspension_stiffness_npm", car.suspension_stiffness_npm)?;
    s.set_item("tire_stiffness_npm", car.tire_stiffness_npm)?;
    s.set_item("passive_damping_nspm", DEFAULT_PASSIVE_DAMPING_NSPM)?;
    out.set_item("car", s)?;

    let d = MrDamperParams::default();
    let s = PyDict::new(py);
    for (k, v) in [
        ("alpha_a_npm", d.alpha_a_npm),
        ("alpha_b_npm_per_a", d.alpha_b_npm_per_a),
        ("c0_a_nspm", d.c0_a_nspm),
        ("c0_b_nspm_per_a", d.c0_b_nspm_per_a),
        ("c1_a_nspm", d.c1_a_nspm),
        ("c1_b_nspm_per_a", d.c1_b_nspm_per_a),
        ("beta_per_m2", d.beta_per_m2),
        ("gamma_per_m2", d.gamma_per_m2),
        ("a_hysteresis", d.a_hysteresis),
        ("max_current_a", d.max_current_a),
        ("current_lag_s", d.current_lag_s),
    ] {
        s.set_item(k, v)?;
    }
    out.set_item("damper", s)?;

    let s = PyDict::new(py);
    s.set_item("class", DEFAULT_ROAD_CLASS.letter().to_string())?;
    s.set_item("speed_mps", DEFAULT_SPEED_MPS)?;
    out.set_item("road", s)?;

    let i = IntegratorParams::default();
    let s = PyDict::new(py);
    s.set_item("control_period_s", i.control_period_s)?;
    s.set_item("substeps", i.substeps)?;
    s.set_item("integrator", i.scheme.name())?;
    s.set_item("warmup_s", DEFAULT_WARMUP_S)?;
    out.set_item("sim", s)?;

    let g = HookGains::default();
    let s = PyDict::new(py);
    s.set_item("skyhook_nspm", g.skyhook_nspm)?;
    s.set_item("groundhook_nspm", g.groundhook_nspm)?;
    s.set_item("hybrid_sky_weight", g.hybrid_sky_weight)?;
    s.set_item("constant_current_a", 1.0)?;
    let b = BaselineGains::default();
    s.set_item("passive_part_nspm", b.passive_part_nspm)?;
    s.set_item("add_crossover_radps", b.add_crossover_radps)?;
    s.set_item("lqr_body_acc_weight", b.lqr.body_acc)?;
    s.set_item("lqr_deflection_weight", b.lqr.deflection)?;
    s.set_item("lqr_tire_load_weight", b.lqr.tire_load)?;
    s.set_item("lqr_force_weight", b.lqr.force)?;
    let p = PreviewParams::default();
    s.set_item("preview_horizon_s", p.horizon_s)?;
    s.set_item("preview_replan_s", p.replan_s)?;
    s.set_item("preview_sweeps", p.sweeps)?;
    out.set_item("control", s)?;

    let env = EnvParams::default_for(MrDamperParams::default()).map_err(|e| param_error("env", e))?;
    let s = PyDict::new(py);
    s.set_item("episode_duration_s", env.episode_steps as f64 * env.integrator.control_period_s)?;
    s.set_item("warmup_s", env.warmup_steps as f64 * env.integrator.control_period_s)?;
    let classes: String =
        mrd_core::road::RoadClass::ALL.iter().filter(|c| env.road_classes.contains(**c)).map(|c| c.letter()).collect();
    s.set_item("road_classes", classes)?;
    s.set_item("randomization", env.randomization)?;
    s.set_item("current_levels_a", env.levels.levels().to_vec())?;
    s.set_item("observation", env.observation.name())?;
    out.set_item("env", s)?;

    let r = env.reward;
    let s = PyDict::new(py);
    s.set_item("constant", r.constant)?;
    s.set_item("body_acc_weight", r.body_acc_weight)?;
    s.set_item("deflection_weight", r.deflection_weight)?;
    s.set_item("tire_load_weight", r.tire_load_weight)?;
    s.set_item("body_acc_scale_mps2", r.body_acc_scale_mps2)?;
    s.set_item("deflection_scale_m", r.deflection_scale_m)?;
    s.set_item("tire_load_scale_n", r.tire_load_scale_n)?;
    s.set_item("form", r.form.name())?;
    out.set_item("reward", s)?;
    Ok(out)
}

/// Passive damping of MODEL.md §1, N·s/m.
pub const DEFAULT_PASSIVE_DAMPING_NSPM: f64 = 1_500.0;
