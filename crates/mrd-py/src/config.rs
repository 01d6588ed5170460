//! Config dicts (sections of the TOML file, already merged onto the defaults by
//! `python/mrd/config.py`) to validated core parameters, and the defaults back to Python.

use crate::errors::{param_error, value_error};
use mrd_core::closed_loop::DEFAULT_WARMUP_S;
use mrd_core::control::{BaselineGains, ClippedLqr, HookGains, StateFeedbackGain, DEFAULT_CONSTANT_CURRENT_A};
use mrd_core::damper::MrDamperParams;
use mrd_core::env::{CurrentLevels, EnvParams, ObservationKind, RewardForm, RewardParams, RewardScaling, RoadClassSet};
use mrd_core::integrate::{IntegratorParams, Scheme};
use mrd_core::lqr::LqrWeights;
use mrd_core::preview::PreviewParams;
use mrd_core::quarter_car::QuarterCarParams;
use mrd_core::quarter_car::DEFAULT_PASSIVE_DAMPING_NSPM;
use mrd_core::road::{IsoRoadParams, RoadClass, DEFAULT_ROAD_CLASS, DEFAULT_SPEED_MPS};
use mrd_core::rollout::RolloutParams;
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
    /// The gain of the clipped linear law `lqr-rollout` improves (`[control] rollout_base_law`):
    /// `lqr_gain`, or `baseline.linear`'s for `"linear-clipped"`.
    pub rollout_base_gain: [f64; 4],
    /// Search settings of the preview bound.
    pub preview: PreviewParams,
    /// Settings of the `lqr-rollout` law.
    pub rollout: RolloutParams,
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

/// The reward scaling called `name` (`[reward] scaling`).
fn reward_scaling(name: &str) -> PyResult<RewardScaling> {
    RewardScaling::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = RewardScaling::ALL.iter().map(|f| f.name()).collect();
        value_error(format!("[reward] scaling: unknown scaling {name:?} (use one of {})", names.join(", ")))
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
        linear: StateFeedbackGain {
            deflection_npm: number(&c, "control", "linear_gain_deflection_npm")?,
            body_vel_nspm: number(&c, "control", "linear_gain_body_vel_nspm")?,
            tire_deflection_npm: number(&c, "control", "linear_gain_tire_deflection_npm")?,
            wheel_vel_nspm: number(&c, "control", "linear_gain_wheel_vel_nspm")?,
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
    let rollout_base_gain = match string(&c, "control", "rollout_base_law")?.as_str() {
        "lqr-clipped" => lqr_gain,
        "linear-clipped" => baseline.linear.as_array(),
        other => {
            return Err(value_error(format!(
                "[control] rollout_base_law: unknown law {other:?} (use \"lqr-clipped\" or \"linear-clipped\")"
            )))
        }
    };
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
    let rollout_samples = integer(&c, "control", "rollout_samples")?;
    let rollout_seed = integer(&c, "control", "rollout_seed")?;
    let rollout_confirm = integer(&c, "control", "rollout_confirm_samples")?;
    let rollout = RolloutParams {
        horizon_s: number(&c, "control", "rollout_horizon_s")?,
        samples: u32::try_from(rollout_samples).map_err(|_| {
            value_error(format!("[control] rollout_samples: must be between 1 and 256, got {rollout_samples}"))
        })?,
        seed: u64::try_from(rollout_seed)
            .map_err(|_| value_error(format!("[control] rollout_seed: must be >= 0, got {rollout_seed}")))?,
        terminal_weight: number(&c, "control", "rollout_terminal_weight")?,
        confirm_samples: u32::try_from(rollout_confirm).map_err(|_| {
            value_error(format!("[control] rollout_confirm_samples: must be between 0 and 256, got {rollout_confirm}"))
        })?,
    }
    .validate()
    .map_err(|e| param_error("control", e))?;
    if rollout.horizon_s < integrator.control_period_s {
        return Err(value_error(format!(
            "[control] rollout_horizon_s: {} s is shorter than one control period ({} s)",
            rollout.horizon_s, integrator.control_period_s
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
        scaling: reward_scaling(&string(&r, "reward", "scaling")?)?,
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
        rollout_base_gain,
        preview,
        rollout,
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

/// The config schema, one line per key: its section, name, default (from the core's `Default`
/// impls, the only copy) and documentation with its unit. `default_config` and `config_docs`
/// are two views of it, so a key's default and doc cannot drift apart.
struct Schema<'py> {
    defaults: Bound<'py, PyDict>,
    docs: Bound<'py, PyDict>,
}

/// One section being declared.
struct Section<'s, 'py> {
    schema: &'s Schema<'py>,
    name: &'static str,
    values: Bound<'py, PyDict>,
    docs: Bound<'py, PyDict>,
}

impl<'py> Schema<'py> {
    fn section(&self, name: &'static str) -> Section<'_, 'py> {
        let py = self.defaults.py();
        Section { schema: self, name, values: PyDict::new(py), docs: PyDict::new(py) }
    }
}

impl<'py> Section<'_, 'py> {
    /// Declares `key` with its default `value` and its documentation `doc` (unit included).
    fn put<V: IntoPyObject<'py>>(&self, key: &str, value: V, doc: &str) -> PyResult<()> {
        self.values.set_item(key, value)?;
        self.docs.set_item(key, doc)
    }

    fn finish(self) -> PyResult<()> {
        self.schema.defaults.set_item(self.name, &self.values)?;
        self.schema.docs.set_item(self.name, &self.docs)
    }
}

/// Every section's keys, defaults and docs.
fn schema(py: Python<'_>) -> PyResult<Schema<'_>> {
    let schema = Schema { defaults: PyDict::new(py), docs: PyDict::new(py) };
    let car = QuarterCarParams::default();
    let s = schema.section("car");
    s.put("sprung_mass_kg", car.sprung_mass_kg, "body mass of the quarter car, kg")?;
    s.put("unsprung_mass_kg", car.unsprung_mass_kg, "wheel mass, kg")?;
    s.put("suspension_stiffness_npm", car.suspension_stiffness_npm, "suspension spring k_s, N/m")?;
    s.put("tire_stiffness_npm", car.tire_stiffness_npm, "tire stiffness k_t, N/m")?;
    s.put("passive_damping_nspm", DEFAULT_PASSIVE_DAMPING_NSPM, "damping c_s of the passive baseline, N s/m")?;
    s.finish()?;

    let d = MrDamperParams::default();
    let s = schema.section("damper");
    for (k, v, doc) in [
        ("alpha_a_npm", d.alpha_a_npm, "alpha at 0 A, N/m"),
        ("alpha_b_npm_per_a", d.alpha_b_npm_per_a, "slope of alpha with current, N/(m A)"),
        ("c0_a_nspm", d.c0_a_nspm, "c0 at 0 A, N s/m"),
        ("c0_b_nspm_per_a", d.c0_b_nspm_per_a, "slope of c0, N s/(m A)"),
        ("c1_a_nspm", d.c1_a_nspm, "c1 at 0 A, N s/m"),
        ("c1_b_nspm_per_a", d.c1_b_nspm_per_a, "slope of c1, N s/(m A)"),
        ("beta_per_m2", d.beta_per_m2, "Bouc-Wen beta, 1/m^2"),
        ("gamma_per_m2", d.gamma_per_m2, "Bouc-Wen gamma (>= beta), 1/m^2"),
        ("a_hysteresis", d.a_hysteresis, "Bouc-Wen A, dimensionless"),
        ("max_current_a", d.max_current_a, "largest coil current, A"),
        ("current_lag_s", d.current_lag_s, "first-order current lag time constant, s (0 = none)"),
    ] {
        s.put(k, v, doc)?;
    }
    s.finish()?;

    let s = schema.section("road");
    s.put("class", DEFAULT_ROAD_CLASS.letter().to_string(), "ISO 8608 class, one letter A-H")?;
    s.put("speed_mps", DEFAULT_SPEED_MPS, "vehicle speed, m/s (0 < v <= 40)")?;
    s.finish()?;

    let i = IntegratorParams::default();
    let s = schema.section("sim");
    s.put("control_period_s", i.control_period_s, "control and road sample period, s")?;
    s.put("substeps", i.substeps, "integration substeps per control period")?;
    s.put(
        "integrator",
        i.scheme.name(),
        "\"split\" (implicit damper, default) or \"rk4\" (reference, tiny steps only)",
    )?;
    s.put("warmup_s", DEFAULT_WARMUP_S, "simulated time before metrics are recorded, s")?;
    s.finish()?;

    let g = HookGains::default();
    let s = schema.section("control");
    s.put("skyhook_nspm", g.skyhook_nspm, "Skyhook gain c_sky, N s/m")?;
    s.put("groundhook_nspm", g.groundhook_nspm, "groundhook gain c_gnd, N s/m")?;
    s.put("hybrid_sky_weight", g.hybrid_sky_weight, "Skyhook share of the hybrid law, 0..1")?;
    s.put("constant_current_a", DEFAULT_CONSTANT_CURRENT_A, "current of the 'constant' controller, A")?;
    let b = BaselineGains::default();
    s.put(
        "passive_part_nspm",
        b.passive_part_nspm,
        "passive part c_p of skyhook-passive (c = c_p + c_sky zs'/(zs'-zu')), N s/m",
    )?;
    s.put(
        "add_crossover_radps",
        b.add_crossover_radps,
        "crossover frequency alpha of sh-add (Skyhook if zs''^2 <= alpha^2 zs'^2), rad/s",
    )?;
    s.put("lqr_body_acc_weight", b.lqr.body_acc, "lqr-clipped cost weight on (body acc / 1.400 m/s^2)^2")?;
    s.put("lqr_deflection_weight", b.lqr.deflection, "lqr-clipped cost weight on (deflection / 10.87 mm)^2")?;
    s.put("lqr_tire_load_weight", b.lqr.tire_load, "lqr-clipped cost weight on (dynamic tire load / 783.6 N)^2")?;
    s.put("lqr_force_weight", b.lqr.force, "lqr-clipped cost weight on (damper force / 381 N)^2")?;
    let k = b.linear;
    s.put(
        "linear_gain_deflection_npm",
        k.deflection_npm,
        "linear-clipped gain on the suspension deflection zs-zu (force u = -K x), N/m",
    )?;
    s.put("linear_gain_body_vel_nspm", k.body_vel_nspm, "linear-clipped gain on the body velocity zs', N s/m")?;
    s.put(
        "linear_gain_tire_deflection_npm",
        k.tire_deflection_npm,
        "linear-clipped gain on the tire deflection zu-zr, N/m",
    )?;
    s.put("linear_gain_wheel_vel_nspm", k.wheel_vel_nspm, "linear-clipped gain on the wheel velocity zu', N s/m")?;
    let p = PreviewParams::default();
    s.put("preview_horizon_s", p.horizon_s, "look-ahead of the preview-optimal bound, s")?;
    s.put("preview_replan_s", p.replan_s, "time between re-optimisations of the preview bound, s")?;
    s.put("preview_sweeps", p.sweeps, "coordinate-descent passes per re-optimisation of the preview bound")?;
    let r = RolloutParams::default();
    s.put("rollout_horizon_s", r.horizon_s, "look-ahead of each rollout of the causal lqr-rollout law, s")?;
    s.put("rollout_samples", r.samples, "road futures the lqr-rollout law draws per decision (1..256)")?;
    s.put("rollout_seed", r.seed, "seed of the lqr-rollout law's road futures (>= 0)")?;
    s.put(
        "rollout_terminal_weight",
        r.terminal_weight,
        "weight of the LQR cost-to-go x'Px charged at the end of each lqr-rollout rollout (0: none; 0..100)",
    )?;
    s.put(
        "rollout_base_law",
        "lqr-clipped",
        "the clipped linear law lqr-rollout improves: \"lqr-clipped\" (its gain from the lqr_* weights) or \"linear-clipped\" (the linear_gain_* gain); its cost is the lqr_* weights' either way",
    )?;
    s.put(
        "rollout_confirm_samples",
        r.confirm_samples,
        "fresh road futures on which lqr-rollout checks its pick against the base law's current before applying it (0: no check; 0..256)",
    )?;
    s.finish()?;

    let env = EnvParams::default_for(MrDamperParams::default()).map_err(|e| param_error("env", e))?;
    let s = schema.section("env");
    s.put(
        "episode_duration_s",
        env.episode_steps as f64 * env.integrator.control_period_s,
        "length of an RL episode, s",
    )?;
    s.put(
        "warmup_s",
        env.warmup_steps as f64 * env.integrator.control_period_s,
        "simulated at 0 A before an episode's first observation, s",
    )?;
    let classes: String =
        mrd_core::road::RoadClass::ALL.iter().filter(|c| env.road_classes.contains(**c)).map(|c| c.letter()).collect();
    s.put("road_classes", classes, "ISO 8608 classes drawn from per episode, e.g. \"C\" or \"BCD\"")?;
    s.put("randomization", env.randomization, "half-width r of the uniform draw of m_s, m_u, k_s, k_t (0.2 = +-20 %)")?;
    s.put("current_levels_a", env.levels.levels().to_vec(), "action table: the current of each discrete action, A")?;
    s.put("observation", env.observation.name(), "what the agent observes: \"paper\" (z_s acc, z_s vel, z_u vel, deflection), \"paper+current\" (and the previous commanded current), \"paper+current+wheel_acc\" (and the wheel acceleration) or \"paper+current+wheel_acc+coil_current\" (and the current in the coil, behind the commanded one when [damper] current_lag_s > 0)")?;
    s.finish()?;

    let r = env.reward;
    let s = schema.section("reward");
    s.put("constant", r.constant, "C in r = C - (K1 |a|/a_bar + K2 |x|/x_bar + K3 |F|/F_bar)")?;
    s.put("body_acc_weight", r.body_acc_weight, "K1")?;
    s.put("deflection_weight", r.deflection_weight, "K2")?;
    s.put("tire_load_weight", r.tire_load_weight, "K3")?;
    s.put("body_acc_scale_mps2", r.body_acc_scale_mps2, "a_bar, m/s^2 (passive RMS on the training road)")?;
    s.put("deflection_scale_m", r.deflection_scale_m, "x_bar, m (chosen by mrd sweep, docs/results.md)")?;
    s.put("tire_load_scale_n", r.tire_load_scale_n, "F_bar, N (chosen by mrd sweep, docs/results.md)")?;
    s.put(
        "form",
        r.form.name(),
        "penalty of each normalised term: \"absolute\" |y| (the paper) or \"squared\" y^2 (mean squares, as RMS)",
    )?;
    s.put(
        "scaling",
        r.scaling.name(),
        "\"fixed\": a_bar, x_bar, F_bar on every road class; \"road_class\": they are class C's, times 2 per class above C (the passive RMS ratio), so every class weighs alike",
    )?;
    s.finish()?;
    Ok(schema)
}

/// The defaults of every section (`mrd.config.default_config`).
#[pyfunction]
pub fn default_config(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    Ok(schema(py)?.defaults)
}

/// `{section: {key: documentation with unit}}` of every key (`mrd config` prints it).
#[pyfunction]
pub fn config_docs(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    Ok(schema(py)?.docs)
}
