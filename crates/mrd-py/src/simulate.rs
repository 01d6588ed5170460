//! `simulate`: one closed-loop run of a named baseline controller.

use crate::config::{parse, Config};
use crate::errors::{diverged, param_error, value_error};
use mrd_core::closed_loop::periods_in;
use mrd_core::control::{
    ClippedLqr, ConstantCurrent, Controller, HookController, HookLaw, MixedSkyhookAdd, SkyhookOnOff, SkyhookPassive,
};
use mrd_core::damper::{Damper, LinearDamper, MrDamper, VariableLinearDamper};
use mrd_core::env::{reward_from_terms, RewardParams};
use mrd_core::metrics::{RideMetrics, SAMPLES_NAME, SUMMARY_NAMES};
use mrd_core::preview::PreviewRun;
use mrd_core::quarter_car::{CarState, Outputs};
use mrd_core::ride_quality::{RideQuality, COMFORT_NAMES, MARGIN_NAMES};
use mrd_core::road::{IsoRoad, RoadProfile, SampledRoad};
use mrd_core::road_holding::DEFAULT_WORKING_SPACE_M;
use mrd_core::rollout::RolloutRun;
use mrd_core::simulation::{Simulation, StepRecord};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub use mrd_core::control::BASELINE_CONTROLLERS as CONTROLLERS;

/// Names and descriptions of the baseline controllers.
#[pyfunction]
pub fn controllers() -> Vec<(&'static str, &'static str)> {
    CONTROLLERS.to_vec()
}

/// Either road source.
enum AnyRoad<'a> {
    Iso(IsoRoad),
    Sampled(SampledRoad<'a>),
}

impl RoadProfile for AnyRoad<'_> {
    #[inline]
    fn next_m(&mut self) -> f64 {
        match self {
            AnyRoad::Iso(r) => r.next_m(),
            AnyRoad::Sampled(r) => r.next_m(),
        }
    }
}

/// Time histories, one sample per control period.
/// Most control periods a recorded run keeps (9 f64 channels each: 1.2 GB at the limit).
const MAX_RECORDED_STEPS: u64 = 1 << 24;

#[derive(Default)]
pub struct History {
    channels: [Vec<f64>; HISTORY_CHANNELS.len()],
}

/// The recorded signals: at the end of each period, then the means over it of the three ride
/// outputs (`*_period_mean_*`; what `mrd.frequency` samples, since the mean over the period
/// rejects the content a period-end sample aliases).
const HISTORY_CHANNELS: [&str; 12] = [
    "t_s",
    "road_m",
    "body_acc_mps2",
    "suspension_deflection_m",
    "dynamic_tire_load_n",
    "damper_force_n",
    "current_a",
    "body_vel_mps",
    "wheel_vel_mps",
    "body_acc_period_mean_mps2",
    "suspension_deflection_period_mean_m",
    "dynamic_tire_load_period_mean_n",
];

impl History {
    fn push(&mut self, r: &StepRecord, body_vel_mps: f64, wheel_vel_mps: f64) {
        let values = [
            r.time_s,
            r.road_m,
            r.outputs.body_acc_mps2,
            r.outputs.suspension_deflection_m,
            r.outputs.dynamic_tire_load_n,
            r.damper_force_n,
            r.effective_current_a,
            body_vel_mps,
            wheel_vel_mps,
            r.period.body_acc_mps2.mean,
            r.period.suspension_deflection_m.mean,
            r.period.dynamic_tire_load_n.mean,
        ];
        for (c, v) in self.channels.iter_mut().zip(values) {
            c.push(v);
        }
    }
}

/// The ISO 2631-1 comfort and road-holding accumulators of a run with `cfg`, sampled at the
/// integration substeps (`RideQuality::for_integrator`), or why there are none
/// (an integration step too long for the W_k weighting).
pub fn ride_quality_for(cfg: &Config) -> Result<RideQuality, String> {
    RideQuality::for_integrator(&cfg.car, &cfg.integrator, DEFAULT_WORKING_SPACE_M).map_err(ride_quality_error)
}

/// The note that says why a run has no comfort and road-holding metrics.
pub fn ride_quality_error(e: mrd_core::ParamError) -> String {
    format!(
        "the ISO 2631-1 comfort and road-holding metrics are not computed: the integration step [sim] \
         control_period_s / substeps is too long for the W_k weighting ({e})"
    )
}

/// What a run accumulates: metrics, comfort and margins, the env's reward, and histories when
/// asked.
pub struct Recorder<'h> {
    pub metrics: RideMetrics,
    /// Comfort and margins, or why they are not computed.
    pub quality: Result<RideQuality, String>,
    reward: RewardParams,
    reward_sum: f64,
    history: Option<&'h mut History>,
}

impl<'h> Recorder<'h> {
    pub fn new(cfg: &Config, history: Option<&'h mut History>) -> Self {
        Self {
            metrics: RideMetrics::default(),
            quality: ride_quality_for(cfg),
            reward: cfg.reward.on_road_class(cfg.road.class),
            reward_sum: 0.0,
            history,
        }
    }

    /// Records one step (`body_vel_mps`, `wheel_vel_mps`: the state at its end); [`drive`]
    /// feeds the comfort and margin accumulators every substep.
    pub fn push(&mut self, r: &StepRecord, body_vel_mps: f64, wheel_vel_mps: f64) {
        self.metrics.push(&r.period, r.effective_current_a);
        self.reward_sum += reward_from_terms(&self.reward.terms(&r.period));
        if let Some(h) = self.history.as_deref_mut() {
            h.push(r, body_vel_mps, wheel_vel_mps);
        }
    }

    /// Mean reward per recorded step (0 when none).
    pub fn mean_reward(&self) -> f64 {
        let n = self.metrics.samples();
        if n == 0 {
            0.0
        } else {
            self.reward_sum / n as f64
        }
    }
}

/// A closed loop that [`drive`] advances one control period at a time: a [`Simulation`] of a
/// baseline, or a law that plans on copies of one (`PreviewRun`, `RolloutRun`).
pub trait ClosedLoop {
    /// One control period, handing `on_substep` the outputs at every integration substep's end.
    fn step_period(&mut self, on_substep: impl FnMut(&Outputs)) -> StepRecord;
    /// Whether the plant's state is finite.
    fn state_is_finite(&self) -> bool;
    /// Simulated time, s.
    fn now_s(&self) -> f64;
    /// The plant's state after the last period.
    fn car_state(&self) -> &CarState;
}

impl<D: Damper, C: Controller, R: RoadProfile> ClosedLoop for Simulation<D, C, R> {
    fn step_period(&mut self, on_substep: impl FnMut(&Outputs)) -> StepRecord {
        self.step_observed(on_substep)
    }
    fn state_is_finite(&self) -> bool {
        self.is_finite()
    }
    fn now_s(&self) -> f64 {
        self.time_s()
    }
    fn car_state(&self) -> &CarState {
        self.state()
    }
}

impl ClosedLoop for PreviewRun<'_> {
    fn step_period(&mut self, on_substep: impl FnMut(&Outputs)) -> StepRecord {
        self.step_observed(on_substep)
    }
    fn state_is_finite(&self) -> bool {
        self.is_finite()
    }
    fn now_s(&self) -> f64 {
        self.simulation().time_s()
    }
    fn car_state(&self) -> &CarState {
        self.simulation().state()
    }
}

impl<R: RoadProfile> ClosedLoop for RolloutRun<R> {
    fn step_period(&mut self, on_substep: impl FnMut(&Outputs)) -> StepRecord {
        self.step_observed(on_substep)
    }
    fn state_is_finite(&self) -> bool {
        self.is_finite()
    }
    fn now_s(&self) -> f64 {
        self.simulation().time_s()
    }
    fn car_state(&self) -> &CarState {
        self.simulation().state()
    }
}

/// Steps `run` for `warmup_steps` periods that only the comfort filter sees, then `steps`
/// periods recorded into `rec`; the comfort filter and the margins see every integration
/// substep. Err(time) when the state stops being finite (the diverged period's metrics are not
/// recorded; the run is over).
pub fn drive(run: &mut impl ClosedLoop, warmup_steps: u64, steps: u64, rec: &mut Recorder<'_>) -> Result<(), f64> {
    for k in 0..warmup_steps + steps {
        let recorded = k >= warmup_steps;
        let quality = rec.quality.as_mut().ok();
        let r = match quality {
            Some(q) => run.step_period(|o| q.observe_substep(o, recorded)),
            None => run.step_period(|_| {}),
        };
        if !run.state_is_finite() {
            return Err(run.now_s());
        }
        if recorded {
            let s = run.car_state();
            rec.push(&r, s.body_vel_mps, s.wheel_vel_mps);
        }
    }
    Ok(())
}

fn run_named(
    cfg: &Config,
    controller: &str,
    road: AnyRoad<'_>,
    warmup_steps: u64,
    steps: u64,
    rec: &mut Recorder<'_>,
) -> PyResult<Result<(), f64>> {
    let car = cfg.car;
    let integ = cfg.integrator;
    let mrd = || MrDamper::new(cfg.damper).map_err(|e| param_error("damper", e));
    let max_i = cfg.damper.max_current_a;
    let hook = |law| HookController { law, gains: cfg.gains, map: cfg.damper };
    let ideal = || {
        VariableLinearDamper::new(
            cfg.damper.equivalent_damping_nspm(0.0),
            cfg.damper.equivalent_damping_nspm(max_i),
            max_i,
        )
        .map_err(|e| param_error("damper", e))
    };
    let (c_sky, c_p) = (cfg.gains.skyhook_nspm, cfg.baseline.passive_part_nspm);
    let sh_add = MixedSkyhookAdd { crossover_radps: cfg.baseline.add_crossover_radps, max_current_a: max_i };
    let (w, n) = (warmup_steps, steps);
    Ok(match controller {
        "passive" => {
            let d = LinearDamper::new(cfg.passive_damping_nspm).map_err(|e| param_error("car", e))?;
            drive(&mut Simulation::new(car, integ, d, ConstantCurrent { current_a: 0.0 }, road), w, n, rec)
        }
        "mrd-min" | "mrd-max" | "constant" => {
            let current_a = match controller {
                "mrd-min" => 0.0,
                "mrd-max" => max_i,
                _ => cfg.constant_current_a,
            };
            drive(&mut Simulation::new(car, integ, mrd()?, ConstantCurrent { current_a }, road), w, n, rec)
        }
        "skyhook-onoff" => {
            drive(&mut Simulation::new(car, integ, mrd()?, SkyhookOnOff { max_current_a: max_i }, road), w, n, rec)
        }
        "skyhook" => drive(&mut Simulation::new(car, integ, mrd()?, hook(HookLaw::Skyhook), road), w, n, rec),
        "groundhook" => drive(&mut Simulation::new(car, integ, mrd()?, hook(HookLaw::Groundhook), road), w, n, rec),
        "hybrid" => drive(&mut Simulation::new(car, integ, mrd()?, hook(HookLaw::Hybrid), road), w, n, rec),
        "skyhook-ideal" => {
            let d = ideal()?;
            let c = HookController { law: HookLaw::Skyhook, gains: cfg.gains, map: d };
            drive(&mut Simulation::new(car, integ, d, c, road), w, n, rec)
        }
        "skyhook-onoff-ideal" => {
            drive(&mut Simulation::new(car, integ, ideal()?, SkyhookOnOff { max_current_a: max_i }, road), w, n, rec)
        }
        "groundhook-ideal" | "hybrid-ideal" => {
            let d = ideal()?;
            let law = if controller == "groundhook-ideal" { HookLaw::Groundhook } else { HookLaw::Hybrid };
            drive(
                &mut Simulation::new(car, integ, d, HookController { law, gains: cfg.gains, map: d }, road),
                w,
                n,
                rec,
            )
        }
        "skyhook-passive" => {
            let c = SkyhookPassive { skyhook_nspm: c_sky, passive_part_nspm: c_p, map: cfg.damper };
            drive(&mut Simulation::new(car, integ, mrd()?, c, road), w, n, rec)
        }
        "skyhook-passive-ideal" => {
            let d = ideal()?;
            let c = SkyhookPassive { skyhook_nspm: c_sky, passive_part_nspm: c_p, map: d };
            drive(&mut Simulation::new(car, integ, d, c, road), w, n, rec)
        }
        "sh-add" => drive(&mut Simulation::new(car, integ, mrd()?, sh_add, road), w, n, rec),
        "sh-add-ideal" => drive(&mut Simulation::new(car, integ, ideal()?, sh_add, road), w, n, rec),
        "lqr-clipped" => {
            let c = ClippedLqr { gain: cfg.lqr_gain, map: cfg.damper };
            drive(&mut Simulation::new(car, integ, mrd()?, c, road), w, n, rec)
        }
        "lqr-clipped-ideal" => {
            let d = ideal()?;
            drive(&mut Simulation::new(car, integ, d, ClippedLqr { gain: cfg.lqr_gain, map: d }, road), w, n, rec)
        }
        "linear-clipped" => {
            let c = ClippedLqr { gain: cfg.baseline.linear.as_array(), map: cfg.damper };
            drive(&mut Simulation::new(car, integ, mrd()?, c, road), w, n, rec)
        }
        "linear-clipped-ideal" => {
            let d = ideal()?;
            let c = ClippedLqr { gain: cfg.baseline.linear.as_array(), map: d };
            drive(&mut Simulation::new(car, integ, d, c, road), w, n, rec)
        }
        other => {
            let names: Vec<&str> = CONTROLLERS.iter().map(|(n, _)| *n).collect();
            return Err(value_error(format!("unknown controller {other:?}; choose one of {}", names.join(", "))));
        }
    })
}

pub fn steps_for(duration_s: f64, period_s: f64, what: &str, min_steps: u64) -> PyResult<u64> {
    if !(0.0..=1e7).contains(&duration_s) {
        return Err(value_error(format!("{what}: must be a finite number of seconds in 0..=1e7, got {duration_s}")));
    }
    let steps = periods_in(duration_s, period_s);
    if steps < min_steps {
        return Err(value_error(format!("{what}: {duration_s} s is shorter than one control period ({period_s} s)")));
    }
    Ok(steps)
}

/// Key of the mean reward per recorded step (the env's reward with the config's `[reward]`)
/// in the metrics of `simulate` and `preview_bound`.
pub const MEAN_REWARD_NAME: &str = "mean_reward";

/// Metrics of a run as a dict (keys from `mrd_core::metrics::SUMMARY_NAMES`, then `samples`,
/// then the `mrd_core::ride_quality` margins and comfort values that `quality` has), and the
/// notes that say which ones are missing and why.
pub fn metrics_dict<'py>(
    py: Python<'py>,
    m: &RideMetrics,
    quality: &Result<RideQuality, String>,
) -> PyResult<(Bound<'py, PyDict>, Vec<String>)> {
    let d = PyDict::new(py);
    for (name, value) in SUMMARY_NAMES.iter().zip(m.summary()) {
        d.set_item(*name, value)?;
    }
    d.set_item(SAMPLES_NAME, m.samples())?;
    let mut notes = Vec::new();
    match quality {
        Ok(q) => {
            for (name, value) in MARGIN_NAMES.iter().zip(q.margin_summary()) {
                d.set_item(*name, value)?;
            }
            match q.comfort_summary() {
                Ok(values) => {
                    for (name, value) in COMFORT_NAMES.iter().zip(values) {
                        d.set_item(*name, value)?;
                    }
                }
                Err(short) => notes.push(format!("{}: {short}", COMFORT_NAMES.join(", "))),
            }
        }
        Err(why) => notes.push(why.clone()),
    }
    Ok((d, notes))
}

/// Runs `controller` for `warmup_s` (from `[sim]`) plus `duration_s` on the `[road]` of
/// `config` (or on `road_samples_m`, one sample per control period) and returns
/// `{"metrics": {...}, "notes": [...]}`, plus `"history"` arrays when `record` is true.
/// `ride_quality = false` leaves out the comfort and road-holding metrics (for `mrd bench sim`,
/// which measures what they cost). `car_scales` multiplies `[m_s, m_u, k_s, k_t]` of the
/// simulated plant only: the controllers are the ones `config` designs for its `[car]`.
#[pyfunction]
#[pyo3(signature = (config, controller, duration_s, seed, record = false, road_samples_m = None, ride_quality = true, car_scales = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyDict>,
    controller: &str,
    duration_s: f64,
    seed: u64,
    record: bool,
    road_samples_m: Option<PyReadonlyArray1<'py, f64>>,
    ride_quality: bool,
    car_scales: Option<[f64; 4]>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut cfg = parse(config)?;
    if let Some(f) = car_scales {
        // The plant changes; every law keeps what it was designed with (the LQR gain stays the
        // one solved for `[car]`), as a controller tuned on the nominal car meets a perturbed one.
        cfg.car = cfg.car.scaled(f).map_err(|e| param_error("car_scales", e))?;
    }
    let period = cfg.integrator.control_period_s;
    let warmup_steps = steps_for(cfg.warmup_s, period, "[sim] warmup_s", 0)?;
    let steps = steps_for(duration_s, period, "duration_s", 1)?;
    if record && warmup_steps + steps > MAX_RECORDED_STEPS {
        return Err(value_error(format!(
            "duration_s: recording keeps {} signals per control period; at most {MAX_RECORDED_STEPS} periods \
             (here {}) may be recorded",
            HISTORY_CHANNELS.len(),
            warmup_steps + steps
        )));
    }
    let samples: Option<Vec<f64>> = match &road_samples_m {
        Some(a) => {
            Some(a.as_slice().map_err(|_| value_error("road_samples_m: must be a contiguous float64 array"))?.to_vec())
        }
        None => None,
    };
    if let Some(s) = &samples {
        let needed = warmup_steps + steps + 1;
        if (s.len() as u64) < needed {
            return Err(value_error(format!(
                "road_samples_m: {} samples cover less than warm-up + duration ({needed} samples at {period} s)",
                s.len()
            )));
        }
    }
    let controller = controller.to_owned();
    let mut history = record.then(History::default);
    type Outcome = (Result<(), f64>, RideMetrics, Result<RideQuality, String>, f64);
    let (outcome, metrics, quality, mean_reward) = py.detach(|| -> PyResult<Outcome> {
        let road = match &samples {
            Some(s) => AnyRoad::Sampled(SampledRoad::new(s).map_err(|e| param_error("road", e))?),
            None => AnyRoad::Iso(IsoRoad::seeded(cfg.road, seed)),
        };
        let mut rec = Recorder::new(&cfg, history.as_mut());
        if !ride_quality {
            rec.quality = Err("the comfort and road-holding metrics were not asked for".to_owned());
        }
        let outcome = run_named(&cfg, &controller, road, warmup_steps, steps, &mut rec)?;
        let mean_reward = rec.mean_reward();
        Ok((outcome, rec.metrics, rec.quality, mean_reward))
    })?;
    outcome.map_err(|t| diverged(&format!("simulate({controller})"), t))?;
    result_dict(py, &metrics, &quality, mean_reward, history)
}

/// `{"metrics": {..., "mean_reward"}, "notes": [...]}` plus `"history"` arrays when recorded.
pub fn result_dict<'py>(
    py: Python<'py>,
    metrics: &RideMetrics,
    quality: &Result<RideQuality, String>,
    mean_reward: f64,
    history: Option<History>,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let (m, notes) = metrics_dict(py, metrics, quality)?;
    m.set_item(MEAN_REWARD_NAME, mean_reward)?;
    out.set_item("metrics", m)?;
    out.set_item("notes", notes)?;
    if let Some(h) = history {
        let hd = PyDict::new(py);
        for (name, data) in HISTORY_CHANNELS.iter().zip(h.channels) {
            hd.set_item(*name, PyArray1::from_vec(py, data))?;
        }
        out.set_item("history", hd)?;
    }
    Ok(out)
}
