//! The reinforcement-learning environment of MODEL.md §4: a quarter car with the MR damper
//! whose current an agent picks from a level table at every control period.
//!
//! Observation, reward and episode logic are plain functions over [`EnvParams`], so the
//! batched Python front end, the exported controller and the tests all share them. No heap
//! allocation: a batch is a slice of [`QuarterCarEnv`] stepped by [`step_batch`].

use crate::control::{ConstantCurrent, Controller, Measurement};
use crate::damper::{MrDamper, MrDamperParams};
use crate::error::{in_range, positive, ParamError, ParamErrorKind};
use crate::integrate::IntegratorParams;
use crate::metrics::RideMetrics;
use crate::quarter_car::{CarState, PeriodOutputs, QuarterCarParams};
use crate::rng::Xoshiro256PlusPlus;
use crate::road::{IsoRoad, IsoRoadParams, RoadClass};
use crate::rollout::RolloutLaw;
use crate::simulation::Simulation;

/// Most observation components any [`ObservationKind`] has.
pub const MAX_OBSERVATION_SIZE: usize = 7;

/// Components of the paper's observation ([`ObservationKind::Paper`]).
pub const OBSERVATION_SIZE: usize = 4;

/// The signals an observation is made of, in the order of every observation vector (raw
/// units in the names): an [`ObservationKind`] of `n` components takes the first `n`.
/// `previous_current_a` is the current the controller commanded over the period that just
/// ended (0 A after the warm-up); `wheel_acc_mps2` is a hub accelerometer's z̈_u;
/// `coil_current_a` is the current in the coil now, the commanded one after the coil's lag.
pub const OBSERVATION_NAMES: [&str; MAX_OBSERVATION_SIZE] = [
    "body_acc_mps2",
    "body_vel_mps",
    "wheel_vel_mps",
    "suspension_deflection_m",
    "previous_current_a",
    "wheel_acc_mps2",
    "coil_current_a",
];

/// Divisors that scale the raw observation (in the order of [`OBSERVATION_NAMES`]) to order
/// one on B–D roads. The exported controller applies the same constants; this is their only
/// definition.
pub const OBSERVATION_SCALE: [f64; MAX_OBSERVATION_SIZE] = [5.0, 0.25, 1.0, 0.025, 3.0, 20.0, 3.0];

/// Bound of every scaled observation component; a state beyond it is reported as diverged,
/// so observations always lie in `[-OBSERVATION_LIMIT, OBSERVATION_LIMIT]`.
pub const OBSERVATION_LIMIT: f32 = 1e6;

/// The road classes episodes are drawn from by default (`[env] road_classes`): the three the
/// evaluation reports, so no class is out of the training distribution.
pub const TRAINING_ROAD_CLASSES: [RoadClass; 3] = [RoadClass::B, RoadClass::C, RoadClass::D];

/// Most current levels a level table may hold.
pub const MAX_CURRENT_LEVELS: usize = 16;

/// Number of reward terms (constant, body acceleration, deflection, tire load).
pub const REWARD_TERMS: usize = 4;

use crate::simulation::DIVERGENCE_LIMIT;

/// What the agent observes (`[env] observation`): a prefix of [`OBSERVATION_NAMES`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum ObservationKind {
    /// The paper's four measurements `[z̈_s, ż_s, ż_u, z_s − z_u]`.
    Paper,
    /// The paper's four and the previous commanded current.
    PaperCurrent,
    /// The paper's four, the previous commanded current and the wheel acceleration z̈_u (the
    /// default: with both accelerometers the agent sees the dynamic tire load it is rewarded
    /// on, docs/results.md).
    #[default]
    PaperCurrentWheelAcc,
    /// Those six and the current in the coil: with a coil lag (`[damper] current_lag_s`) the
    /// commanded current of one period does not tell what the damper responds to
    /// (docs/results.md, twenty-first round).
    PaperCurrentWheelAccCoil,
}

impl ObservationKind {
    /// Every kind, shortest first.
    pub const ALL: [ObservationKind; 4] = [
        ObservationKind::Paper,
        ObservationKind::PaperCurrent,
        ObservationKind::PaperCurrentWheelAcc,
        ObservationKind::PaperCurrentWheelAccCoil,
    ];

    /// Number of components.
    pub const fn len(self) -> usize {
        match self {
            ObservationKind::Paper => 4,
            ObservationKind::PaperCurrent => 5,
            ObservationKind::PaperCurrentWheelAcc => 6,
            ObservationKind::PaperCurrentWheelAccCoil => 7,
        }
    }

    /// Never true.
    pub const fn is_empty(self) -> bool {
        false
    }

    /// The config name (`[env] observation`).
    pub const fn name(self) -> &'static str {
        match self {
            ObservationKind::Paper => "paper",
            ObservationKind::PaperCurrent => "paper+current",
            ObservationKind::PaperCurrentWheelAcc => "paper+current+wheel_acc",
            ObservationKind::PaperCurrentWheelAccCoil => "paper+current+wheel_acc+coil_current",
        }
    }

    /// The kind called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The kind with `n` components (how a weights file's input count names its observation).
    pub fn from_len(n: usize) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.len() == n)
    }
}

/// The raw observables of a measurement and the previous commanded current, in the order
/// of [`OBSERVATION_NAMES`].
#[inline]
pub fn observables(m: &Measurement, previous_current_a: f64) -> [f64; MAX_OBSERVATION_SIZE] {
    [
        m.body_acc_mps2,
        m.body_vel_mps,
        m.wheel_vel_mps,
        m.deflection_m,
        previous_current_a,
        m.wheel_acc_mps2,
        m.coil_current_a,
    ]
}

/// The scaled observation of a measurement and the previous commanded current: every
/// observable, of which an [`ObservationKind`] uses the first [`ObservationKind::len`].
#[inline]
pub fn observe(m: &Measurement, previous_current_a: f64) -> [f32; MAX_OBSERVATION_SIZE] {
    let raw = observables(m, previous_current_a);
    core::array::from_fn(|i| (raw[i] / OBSERVATION_SCALE[i]) as f32)
}

/// The discrete action table: action `k` commands `levels()[k]` amperes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CurrentLevels {
    levels_a: [f64; MAX_CURRENT_LEVELS],
    len: usize,
}

impl CurrentLevels {
    /// A table from `levels_a` (1 to 16 entries, each within `0 ..= max_current_a`, strictly
    /// increasing).
    pub fn new(levels_a: &[f64], max_current_a: f64) -> Result<Self, ParamError> {
        if levels_a.is_empty() || levels_a.len() > MAX_CURRENT_LEVELS {
            return Err(ParamError {
                field: "current_levels_a",
                kind: ParamErrorKind::OutOfRange,
                value: levels_a.len() as f64,
                bounds: (1.0, MAX_CURRENT_LEVELS as f64),
            });
        }
        let mut table = [0.0; MAX_CURRENT_LEVELS];
        let mut previous = f64::NEG_INFINITY;
        for (slot, &level) in table.iter_mut().zip(levels_a) {
            *slot = in_range("current_levels_a", level, 0.0, max_current_a)?;
            if level <= previous {
                // The weights file and the runner need strictly increasing levels: refuse
                // such a table when the config is loaded, not at export.
                return Err(ParamError::new("current_levels_a", ParamErrorKind::NotIncreasing, level));
            }
            previous = level;
        }
        Ok(Self { levels_a: table, len: levels_a.len() })
    }

    /// `steps + 1` evenly spaced levels from 0 to `max_current_a`.
    pub fn evenly_spaced(max_current_a: f64, steps: usize) -> Result<Self, ParamError> {
        let n = (steps + 1).min(MAX_CURRENT_LEVELS);
        let mut table = [0.0; MAX_CURRENT_LEVELS];
        for (k, slot) in table.iter_mut().enumerate().take(n) {
            *slot = max_current_a * k as f64 / (n - 1).max(1) as f64;
        }
        Self::new(&table[..n], max_current_a)
    }

    /// The levels, A.
    pub fn levels(&self) -> &[f64] {
        &self.levels_a[..self.len]
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Never true for a validated table.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The index of the level nearest to `current_a` (ties and NaN to the lower level).
    pub fn nearest(&self, current_a: f64) -> usize {
        let mut best = 0;
        for (k, &level) in self.levels().iter().enumerate() {
            if libm::fabs(level - current_a) < libm::fabs(self.levels_a[best] - current_a) {
                best = k;
            }
        }
        best
    }
}

/// Reward `r = C − (K1 |a_s|/ā + K2 |x_d|/x̄ + K3 |F_t|/F̄)` (MODEL.md §4).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RewardParams {
    /// C.
    pub constant: f64,
    /// K1.
    pub body_acc_weight: f64,
    /// K2.
    pub deflection_weight: f64,
    /// K3.
    pub tire_load_weight: f64,
    /// ā, m/s².
    pub body_acc_scale_mps2: f64,
    /// x̄, m.
    pub deflection_scale_m: f64,
    /// F̄, N.
    pub tire_load_scale_n: f64,
    /// How each normalised output is penalised: `|y|` (the paper) or `y²`.
    pub form: RewardForm,
    /// Whether ā, x̄ and F̄ hold on every road class or grow with the episode's class.
    pub scaling: RewardScaling,
}

/// How the reward's scales ā, x̄ and F̄ follow the episode's road class (`[reward] scaling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum RewardScaling {
    /// The same scales on every class (the default): a class-D episode's squared penalties
    /// are 16 times a class-B one's, so the rough roads dominate the return.
    #[default]
    Fixed,
    /// The scales are those of class C, multiplied on each episode by the ratio of its class's
    /// passive RMS to class C's, `√(G_q(class) / G_q(C))` (2 per class): every class then
    /// weighs the same in the return, as each does in the evaluation's ratios to passive.
    RoadClass,
}

impl RewardScaling {
    /// Every scaling.
    pub const ALL: [RewardScaling; 2] = [RewardScaling::Fixed, RewardScaling::RoadClass];

    /// The config name.
    pub const fn name(self) -> &'static str {
        match self {
            RewardScaling::Fixed => "fixed",
            RewardScaling::RoadClass => "road_class",
        }
    }

    /// The scaling called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// The penalty of a reward term on its normalised output `y` (`[reward] form`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum RewardForm {
    /// `|y|`, the paper's: the return is a mean absolute value of each output.
    Absolute,
    /// `y²` (the default): the return is a mean square, so maximising it minimises the RMS
    /// values the evaluation reports (and the quadratic cost an LQR minimises). With `|y|`
    /// PPO out-scored the reward-tuned clipped LQR on its return and still lost to it on all
    /// three RMS values (docs/results.md).
    #[default]
    Squared,
}

impl RewardForm {
    /// Every form.
    pub const ALL: [RewardForm; 2] = [RewardForm::Absolute, RewardForm::Squared];

    /// The config name.
    pub const fn name(self) -> &'static str {
        match self {
            RewardForm::Absolute => "absolute",
            RewardForm::Squared => "squared",
        }
    }

    /// The form called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }
}

impl Default for RewardParams {
    /// The paper's weights. The scales are chosen (the paper's are lost): ā is the passive
    /// car's stationary RMS body acceleration on the default training road (class C at 20 m/s,
    /// MODEL.md §3: 1.400 m/s²); x̄ = 80 mm and F̄ = 4 000 N, a comfort weighting, come from
    /// `mrd sweep` (docs/results.md, issue 11, third round): with the warm start from the clipped
    /// LQR tuned for this reward, PPO lands about 6 points of body acceleration closer to the
    /// comfort-tuned clipped LQR than at x̄ = 20 mm, F̄ = 1 000 N (the second round's
    /// defaults), with 8–12 points less tire load than that law and dominated by none.
    fn default() -> Self {
        Self {
            constant: 5.0,
            body_acc_weight: 1.0,
            deflection_weight: 0.5,
            tire_load_weight: 0.5,
            body_acc_scale_mps2: 1.400,
            deflection_scale_m: 0.080,
            tire_load_scale_n: 4000.0,
            form: RewardForm::Squared,
            scaling: RewardScaling::Fixed,
        }
    }
}

impl RewardParams {
    /// Checks that weights are finite and scales positive.
    pub fn validate(self) -> Result<Self, ParamError> {
        in_range("constant", self.constant, -1e9, 1e9)?;
        in_range("body_acc_weight", self.body_acc_weight, -1e9, 1e9)?;
        in_range("deflection_weight", self.deflection_weight, -1e9, 1e9)?;
        in_range("tire_load_weight", self.tire_load_weight, -1e9, 1e9)?;
        positive("body_acc_scale_mps2", self.body_acc_scale_mps2)?;
        positive("deflection_scale_m", self.deflection_scale_m)?;
        positive("tire_load_scale_n", self.tire_load_scale_n)?;
        Ok(self)
    }

    /// The reward of an episode on `class`: `self` with [`RewardScaling::Fixed`], else with
    /// its three scales multiplied by the class's passive RMS relative to class C.
    pub fn on_road_class(self, class: RoadClass) -> Self {
        match self.scaling {
            RewardScaling::Fixed => self,
            RewardScaling::RoadClass => {
                let k = libm::sqrt(class.psd_at_n0_m3() / RoadClass::C.psd_at_n0_m3());
                Self {
                    body_acc_scale_mps2: self.body_acc_scale_mps2 * k,
                    deflection_scale_m: self.deflection_scale_m * k,
                    tire_load_scale_n: self.tire_load_scale_n * k,
                    ..self
                }
            }
        }
    }

    /// The four terms `[C, −K1 p(a/ā), −K2 p(x/x̄), −K3 p(F/F̄)]` over one control period,
    /// with the penalty `p` of [`RewardParams::form`] (`|y|` for the paper's form) averaged
    /// over the period (`period`, the trapezoid rule over its substeps): its mean absolute value
    /// or mean square.
    #[inline]
    pub fn terms(&self, period: &PeriodOutputs) -> [f64; REWARD_TERMS] {
        let (a, x, t) = (&period.body_acc_mps2, &period.suspension_deflection_m, &period.dynamic_tire_load_n);
        let (sa, sx, st) = (self.body_acc_scale_mps2, self.deflection_scale_m, self.tire_load_scale_n);
        match self.form {
            RewardForm::Absolute => [
                self.constant,
                -self.body_acc_weight * a.mean_abs / sa,
                -self.deflection_weight * x.mean_abs / sx,
                -self.tire_load_weight * t.mean_abs / st,
            ],
            RewardForm::Squared => [
                self.constant,
                -self.body_acc_weight * (a.mean_square / (sa * sa)),
                -self.deflection_weight * (x.mean_square / (sx * sx)),
                -self.tire_load_weight * (t.mean_square / (st * st)),
            ],
        }
    }
}

/// The reward as the sum of its terms, always added in this order (so callers can check it
/// to the bit).
#[inline]
pub fn reward_from_terms(terms: &[f64; REWARD_TERMS]) -> f64 {
    ((terms[0] + terms[1]) + terms[2]) + terms[3]
}

/// A set of road classes, one drawn uniformly per episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RoadClassSet {
    mask: u8,
}

impl RoadClassSet {
    /// The set of the classes in `classes` (duplicates ignored); must not be empty.
    pub fn new(classes: &[RoadClass]) -> Result<Self, ParamError> {
        let mask = classes.iter().fold(0u8, |m, c| m | (1 << *c as u8));
        if mask == 0 {
            return Err(ParamError::new("road_classes", ParamErrorKind::OutOfRange, 0.0));
        }
        Ok(Self { mask })
    }

    /// Number of classes.
    pub fn len(&self) -> usize {
        self.mask.count_ones() as usize
    }

    /// Never true for a validated set.
    pub fn is_empty(&self) -> bool {
        self.mask == 0
    }

    /// The `k`-th class in A–H order (`k < len()`).
    pub fn nth(&self, k: usize) -> RoadClass {
        RoadClass::ALL.into_iter().filter(|c| self.mask & (1 << *c as u8) != 0).nth(k).unwrap_or(RoadClass::C)
    }

    /// True if `class` is in the set.
    pub fn contains(&self, class: RoadClass) -> bool {
        self.mask & (1 << class as u8) != 0
    }
}

/// Everything that defines the environment.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct EnvParams {
    /// Nominal car.
    pub car: QuarterCarParams,
    /// MR damper.
    pub damper: MrDamperParams,
    /// Control period and integration.
    pub integrator: IntegratorParams,
    /// Vehicle speed, m/s.
    pub speed_mps: f64,
    /// Road classes drawn from, one per episode.
    pub road_classes: RoadClassSet,
    /// Control periods per episode.
    pub episode_steps: u32,
    /// Control periods simulated at 0 A before the first observation of an episode.
    pub warmup_steps: u32,
    /// Relative half-width `r` of the uniform randomisation of m_s, m_u, k_s, k_t (0 ≤ r < 1).
    pub randomization: f64,
    /// Action table.
    pub levels: CurrentLevels,
    /// What the agent observes.
    pub observation: ObservationKind,
    /// Reward.
    pub reward: RewardParams,
}

/// Intervals of the default action table: 16 levels from 0 A to the damper's maximum (0.2 A
/// apart at 3 A). The paper gives no step (MODEL.md §4). Against 7 levels (0.5 A apart), the
/// imitation agent is better on all three metrics on every road, and the quick budget's
/// targets on C's dominance and the imitation pair's paired win rate are met with it
/// (docs/results.md, sixteenth round).
pub const DEFAULT_LEVEL_INTERVALS: usize = 15;

impl EnvParams {
    /// Defaults of every part, with episodes of 5 s on class C roads and no randomisation.
    pub fn default_for(damper: MrDamperParams) -> Result<Self, ParamError> {
        let damper = damper.validate()?;
        Ok(Self {
            car: QuarterCarParams::default(),
            damper,
            integrator: IntegratorParams::default(),
            speed_mps: crate::road::DEFAULT_SPEED_MPS,
            road_classes: RoadClassSet::new(&TRAINING_ROAD_CLASSES)?,
            episode_steps: 5_000,
            warmup_steps: 500,
            randomization: 0.0,
            levels: CurrentLevels::evenly_spaced(damper.max_current_a, DEFAULT_LEVEL_INTERVALS)?,
            observation: ObservationKind::default(),
            reward: RewardParams::default(),
        })
    }

    /// Checks every part and that the levels fit the damper.
    pub fn validate(self) -> Result<Self, ParamError> {
        self.car.validate()?;
        let damper = self.damper.validate()?;
        self.integrator.validate()?;
        IsoRoadParams::new(RoadClass::C, self.speed_mps, self.integrator.control_period_s)?;
        if self.episode_steps == 0 {
            return Err(ParamError::new("episode_duration_s", ParamErrorKind::NotPositive, 0.0));
        }
        in_range("randomization", self.randomization, 0.0, 0.9)?;
        CurrentLevels::new(self.levels.levels(), damper.max_current_a)?;
        self.reward.validate()?;
        Ok(self)
    }
}

/// A diverged environment, reported instead of returning non-finite numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvError {
    /// Index of the env in its batch.
    pub env_index: usize,
    /// Simulated time within the episode, s.
    pub time_s: f64,
    /// The car state when divergence was detected.
    pub state: CarState,
    /// The damper's hysteresis state, m.
    pub hysteresis_m: f64,
}

impl core::fmt::Display for EnvError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let s = &self.state;
        crate::error::Diverged { what: format_args!("env {}", self.env_index), time_s: self.time_s }.fmt(f)?;
        write!(
            f,
            ": body {:e} m, {:e} m/s; wheel {:e} m, {:e} m/s; z {:e} m",
            s.body_pos_m, s.body_vel_mps, s.wheel_pos_m, s.wheel_vel_mps, self.hysteresis_m
        )
    }
}

/// Why an env could not be built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EnvBuildError {
    /// A parameter was rejected.
    Param(ParamError),
    /// The first episode diverged during its warm-up.
    Diverged(EnvError),
}

impl core::fmt::Display for EnvBuildError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EnvBuildError::Param(e) => e.fmt(f),
            EnvBuildError::Diverged(e) => e.fmt(f),
        }
    }
}

impl From<ParamError> for EnvBuildError {
    fn from(e: ParamError) -> Self {
        EnvBuildError::Param(e)
    }
}

/// The draws that define one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct EpisodeSetup {
    /// Road class of this episode.
    pub road_class: RoadClass,
    /// Seed of the road realisation (stream 0 of [`IsoRoad::seeded`]).
    pub road_seed: u64,
    /// Multipliers of `[m_s, m_u, k_s, k_t]` applied to the nominal car.
    pub car_scale: [f64; 4],
    /// The car of this episode.
    pub car: QuarterCarParams,
}

/// What an episode ended with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSummary {
    /// The episode's draws.
    pub setup: EpisodeSetup,
    /// Control periods taken.
    pub length: u32,
    /// Sum of rewards.
    pub episode_return: f64,
    /// Sums of each reward term.
    pub term_sums: [f64; REWARD_TERMS],
    /// RMS and peaks over the episode.
    pub metrics: RideMetrics,
}

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// Observation after the step (every observable; the env's kind uses the first
    /// [`ObservationKind::len`]).
    pub observation: [f32; MAX_OBSERVATION_SIZE],
    /// Reward (equal to [`reward_from_terms`] of `terms`).
    pub reward: f64,
    /// The reward terms.
    pub terms: [f64; REWARD_TERMS],
    /// Always false: the task has no terminal state (divergence is an error instead).
    pub terminated: bool,
    /// True on the last step of an episode.
    pub truncated: bool,
    /// Current applied during the step, A.
    pub current_a: f64,
}

type EnvSim = Simulation<MrDamper, ConstantCurrent, IsoRoad>;

/// One environment. Its random stream is `(seed, index)`, so env `i` of a batch behaves the
/// same whatever the batch size.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct QuarterCarEnv {
    params: EnvParams,
    index: u64,
    rng: Xoshiro256PlusPlus,
    sim: EnvSim,
    setup: EpisodeSetup,
    /// `params.reward` on the episode's road class ([`RewardParams::on_road_class`]), set
    /// once per episode so that no step recomputes it.
    episode_reward: RewardParams,
    step_in_episode: u32,
    episode_return: f64,
    term_sums: [f64; REWARD_TERMS],
    metrics: RideMetrics,
    observation: [f32; MAX_OBSERVATION_SIZE],
    /// The measurement behind `observation`: the next step starts from it, so it is not
    /// recomputed there.
    measurement: Measurement,
    /// Current commanded over the last period, A (0 after the warm-up).
    previous_current_a: f64,
}

impl QuarterCarEnv {
    /// An env with validated `params`, stream `index`, seeded with `seed`, already reset.
    pub fn new(params: EnvParams, seed: u64, index: u64) -> Result<Self, EnvBuildError> {
        let params = params.validate()?;
        let damper = MrDamper::new(params.damper)?;
        let road =
            IsoRoad::seeded(IsoRoadParams::new(RoadClass::C, params.speed_mps, params.integrator.control_period_s)?, 0);
        let sim = Simulation::new(params.car, params.integrator, damper, ConstantCurrent { current_a: 0.0 }, road);
        let setup = EpisodeSetup { road_class: RoadClass::C, road_seed: 0, car_scale: [1.0; 4], car: params.car };
        let mut env = Self {
            params,
            index,
            rng: Xoshiro256PlusPlus::new(seed, index),
            sim,
            setup,
            episode_reward: params.reward,
            step_in_episode: 0,
            episode_return: 0.0,
            term_sums: [0.0; REWARD_TERMS],
            metrics: RideMetrics::default(),
            observation: [0.0; MAX_OBSERVATION_SIZE],
            measurement: Measurement::default(),
            previous_current_a: 0.0,
        };
        env.reset(None).map_err(EnvBuildError::Diverged)?;
        Ok(env)
    }

    /// True while the plant is bounded, the hysteresis state finite and the observation within
    /// [`OBSERVATION_LIMIT`] (what every step checks; also used to vet restored states).
    pub fn is_healthy(&self) -> bool {
        let z = crate::damper::Damper::internal_state(self.sim.damper());
        self.sim.state().is_bounded(DIVERGENCE_LIMIT)
            && z.is_finite()
            && self.observation().iter().all(|o| !o.is_nan() && libm::fabsf(*o) <= OBSERVATION_LIMIT)
    }

    fn diverged_if_unbounded(&self) -> Result<(), EnvError> {
        if self.is_healthy() {
            return Ok(());
        }
        let z = crate::damper::Damper::internal_state(self.sim.damper());
        Err(EnvError {
            env_index: self.index as usize,
            time_s: self.step_in_episode as f64 * self.params.integrator.control_period_s,
            state: *self.sim.state(),
            hysteresis_m: z,
        })
    }

    /// Starts a new episode (reseeding the stream first when `seed` is given) and returns its
    /// first observation, or the divergence of its warm-up.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<[f32; MAX_OBSERVATION_SIZE], EnvError> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::new(s, self.index);
        }
        let p = &self.params;
        let class = p.road_classes.nth((self.rng.next_u64() % p.road_classes.len() as u64) as usize);
        // 63 bits, so the seed fits a signed 64-bit integer wherever it is reported.
        let road_seed = self.rng.next_u64() >> 1;
        let r = p.randomization;
        let car_scale: [f64; 4] = core::array::from_fn(|_| self.rng.uniform(1.0 - r, 1.0 + r));
        let car = QuarterCarParams {
            sprung_mass_kg: p.car.sprung_mass_kg * car_scale[0],
            unsprung_mass_kg: p.car.unsprung_mass_kg * car_scale[1],
            suspension_stiffness_npm: p.car.suspension_stiffness_npm * car_scale[2],
            tire_stiffness_npm: p.car.tire_stiffness_npm * car_scale[3],
        };
        self.setup = EpisodeSetup { road_class: class, road_seed, car_scale, car };
        self.episode_reward = p.reward.on_road_class(class);
        // The parameters were validated at construction; positive multipliers keep them valid.
        let road_params =
            IsoRoadParams { class, speed_mps: p.speed_mps, sample_period_s: p.integrator.control_period_s };
        let mut damper = *self.sim.damper();
        crate::damper::Damper::reset(&mut damper);
        self.sim = Simulation::new(
            car,
            p.integrator,
            damper,
            ConstantCurrent { current_a: 0.0 },
            IsoRoad::seeded(road_params, road_seed),
        );
        for _ in 0..p.warmup_steps {
            let m = self.sim.measurement();
            self.sim.step_with_current(m, 0.0);
        }
        self.step_in_episode = 0;
        self.episode_return = 0.0;
        self.term_sums = [0.0; REWARD_TERMS];
        self.metrics = RideMetrics::default();
        self.measurement = self.sim.measurement();
        self.previous_current_a = 0.0;
        self.observation = observe(&self.measurement, self.previous_current_a);
        self.diverged_if_unbounded()?;
        Ok(self.observation)
    }

    /// One control period with action `action` (an index into the level table). An index out
    /// of range is treated as the lowest level; callers validate actions before stepping.
    pub fn step(&mut self, action: usize) -> Result<StepOutcome, EnvError> {
        let levels = self.params.levels.levels();
        let current = levels.get(action).copied().unwrap_or(levels[0]);
        let rec = self.sim.step_with_current(self.measurement, current);
        let terms = self.episode_reward.terms(&rec.period);
        let reward = reward_from_terms(&terms);
        self.step_in_episode += 1;
        self.episode_return += reward;
        for (acc, t) in self.term_sums.iter_mut().zip(terms) {
            *acc += t;
        }
        self.metrics.push(&rec.period, rec.effective_current_a);
        self.measurement = self.sim.measurement();
        self.previous_current_a = current;
        self.observation = observe(&self.measurement, current);
        self.diverged_if_unbounded()?;
        Ok(StepOutcome {
            observation: self.observation,
            reward,
            terms,
            terminated: false,
            truncated: self.step_in_episode >= self.params.episode_steps,
            current_a: current,
        })
    }

    /// The level nearest to the current `teacher` commands in the present state, given the
    /// measurement and the whole plant state (the label of imitation learning: a full-state
    /// law such as the clipped LQR is the teacher, the agent learns from its observation).
    pub fn teacher_level<C: Controller>(&self, teacher: &mut C) -> usize {
        let current_a = teacher.current_full_state_a(&self.measurement, &self.sim.plant_state());
        self.params.levels.nearest(current_a)
    }

    /// The level nearest to the current the rollout law `law` chooses in the present state
    /// (the label of imitation learning from `lqr-rollout`). Its road futures have this
    /// episode's road class; the decision is named by the episode's road seed and step, so a
    /// label depends only on the env's state and the law's seed.
    pub fn rollout_teacher_level(&self, law: &RolloutLaw) -> usize {
        let (road, decision) = self.rollout_decision();
        self.params.levels.nearest(law.decide(&self.sim, road, decision).current_a)
    }

    /// The rollout law's cost estimate of each current level in the present state
    /// ([`RolloutLaw::level_costs`], on the road futures of the decision
    /// [`Self::rollout_teacher_level`] takes): `out[k]` for level `k`, `out` one slot per level.
    /// Returns the periods simulated.
    pub fn rollout_teacher_costs(&self, law: &RolloutLaw, out: &mut [f64]) -> u64 {
        let (road, decision) = self.rollout_decision();
        law.level_costs(&self.sim, road, decision, out)
    }

    /// The road statistics of the rollout law's futures (this episode's class) and the name of
    /// the present decision (the episode's road seed and step).
    fn rollout_decision(&self) -> (IsoRoadParams, u64) {
        let road = IsoRoadParams {
            class: self.setup.road_class,
            speed_mps: self.params.speed_mps,
            sample_period_s: self.params.integrator.control_period_s,
        };
        (road, self.setup.road_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ u64::from(self.step_in_episode))
    }

    /// Summary of the episode so far.
    pub fn summary(&self) -> EpisodeSummary {
        EpisodeSummary {
            setup: self.setup,
            length: self.step_in_episode,
            episode_return: self.episode_return,
            term_sums: self.term_sums,
            metrics: self.metrics,
        }
    }

    /// Draws of the current episode.
    pub fn setup(&self) -> &EpisodeSetup {
        &self.setup
    }

    /// The latest observation (the env's [`ObservationKind::len`] components).
    pub fn observation(&self) -> &[f32] {
        &self.observation[..self.params.observation.len()]
    }

    /// The parameters.
    pub fn params(&self) -> &EnvParams {
        &self.params
    }

    /// Stream index.
    pub fn index(&self) -> u64 {
        self.index
    }
}

/// Output slices of a batch step, one row per env (`observations` and `final_observations`
/// hold the envs' [`ObservationKind::len`] values per env, the same for every env of a
/// batch; `terms` `REWARD_TERMS`).
pub struct BatchOutput<'a> {
    /// Observations after the step (the next episode's first one where an episode ended).
    pub observations: &'a mut [f32],
    /// Rewards.
    pub rewards: &'a mut [f64],
    /// Reward terms.
    pub terms: &'a mut [f64],
    /// Terminations (always false).
    pub terminated: &'a mut [bool],
    /// Truncations (episode length reached).
    pub truncated: &'a mut [bool],
    /// Current applied, A.
    pub currents_a: &'a mut [f64],
    /// The last observation of an episode that ended in this step (others untouched).
    pub final_observations: &'a mut [f32],
    /// Summary of each episode that ended in this step (`None` elsewhere).
    pub summaries: &'a mut [Option<EpisodeSummary>],
}

/// Steps every env with its action and resets those whose episode ended in the same call
/// (Gymnasium's "same-step" autoreset). Stops at the first diverged env.
pub fn step_batch(envs: &mut [QuarterCarEnv], actions: &[usize], out: BatchOutput<'_>) -> Result<(), EnvError> {
    let o = envs.first().map_or(OBSERVATION_SIZE, |e| e.params.observation.len());
    for (i, (env, &action)) in envs.iter_mut().zip(actions).enumerate() {
        let r = env.step(action)?;
        out.rewards[i] = r.reward;
        out.terms[i * REWARD_TERMS..(i + 1) * REWARD_TERMS].copy_from_slice(&r.terms);
        out.terminated[i] = r.terminated;
        out.truncated[i] = r.truncated;
        out.currents_a[i] = r.current_a;
        let obs = if r.terminated || r.truncated {
            out.final_observations[i * o..(i + 1) * o].copy_from_slice(&r.observation[..o]);
            out.summaries[i] = Some(env.summary());
            env.reset(None)?
        } else {
            out.summaries[i] = None;
            r.observation
        };
        out.observations[i * o..(i + 1) * o].copy_from_slice(&obs[..o]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> EnvParams {
        EnvParams { episode_steps: 50, warmup_steps: 10, ..EnvParams::default_for(MrDamperParams::default()).unwrap() }
    }

    #[test]
    fn nearest_level_and_teacher_label() {
        let levels = CurrentLevels::evenly_spaced(3.0, 6).unwrap();
        assert_eq!(levels.nearest(-1.0), 0);
        assert_eq!(levels.nearest(0.26), 1);
        assert_eq!(levels.nearest(0.25), 0);
        assert_eq!(levels.nearest(2.9), 6);
        assert_eq!(levels.nearest(f64::NAN), 0);
        // The default table: 16 levels, 0.2 A apart.
        let env = QuarterCarEnv::new(params(), 3, 0).unwrap();
        assert_eq!(env.teacher_level(&mut ConstantCurrent { current_a: 1.45 }), 7);
        assert_eq!(env.teacher_level(&mut ConstantCurrent { current_a: 9.0 }), 15);
    }

    #[test]
    fn road_class_scaling_doubles_the_scales_per_class() {
        let fixed = RewardParams::default();
        assert_eq!(fixed.on_road_class(RoadClass::D), fixed);
        let scaled = RewardParams { scaling: RewardScaling::RoadClass, ..fixed };
        assert_eq!(scaled.on_road_class(RoadClass::C), scaled);
        for (class, k) in [(RoadClass::A, 0.25), (RoadClass::B, 0.5), (RoadClass::D, 2.0), (RoadClass::H, 32.0)] {
            let r = scaled.on_road_class(class);
            assert_eq!(r.body_acc_scale_mps2, fixed.body_acc_scale_mps2 * k, "{class:?}");
            assert_eq!(r.deflection_scale_m, fixed.deflection_scale_m * k, "{class:?}");
            assert_eq!(r.tire_load_scale_n, fixed.tire_load_scale_n * k, "{class:?}");
            assert_eq!((r.constant, r.body_acc_weight, r.form), (fixed.constant, fixed.body_acc_weight, fixed.form));
        }
        assert_eq!(RewardScaling::from_name("road_class"), Some(RewardScaling::RoadClass));
        assert_eq!(RewardScaling::from_name("x"), None);
    }

    #[test]
    fn reward_is_sum_of_terms() {
        let mut env = QuarterCarEnv::new(params(), 1, 0).unwrap();
        for k in 0..40 {
            let r = env.step(k % 7).unwrap();
            assert_eq!(r.reward.to_bits(), reward_from_terms(&r.terms).to_bits());
            assert!(r.terms[1] <= 0.0 && r.terms[2] <= 0.0 && r.terms[3] <= 0.0);
        }
    }

    #[test]
    fn stream_depends_on_index_not_batch() {
        let mut a = QuarterCarEnv::new(params(), 7, 3).unwrap();
        let mut b = QuarterCarEnv::new(params(), 7, 3).unwrap();
        let c = QuarterCarEnv::new(params(), 7, 4).unwrap();
        assert_eq!(a.setup(), b.setup());
        assert_ne!(a.setup().road_seed, c.setup().road_seed);
        for k in 0..60 {
            assert_eq!(a.step(k % 5).unwrap(), b.step(k % 5).unwrap());
        }
    }

    #[test]
    fn randomisation_stays_in_bounds() {
        let p = EnvParams { randomization: 0.2, ..params() };
        let mut env = QuarterCarEnv::new(p, 3, 0).unwrap();
        for _ in 0..200 {
            env.reset(None).unwrap();
            for s in env.setup().car_scale {
                assert!((0.8..1.2).contains(&s));
            }
        }
    }

    #[test]
    fn truncates_and_batch_autoresets() {
        let p = params();
        let mut envs = [QuarterCarEnv::new(p, 5, 0).unwrap(), QuarterCarEnv::new(p, 5, 1).unwrap()];
        let (mut obs, mut fin) = ([0f32; 12], [0f32; 12]);
        let (mut rew, mut terms, mut cur) = ([0.0; 2], [0.0; 8], [0.0; 2]);
        let (mut term, mut trunc) = ([false; 2], [false; 2]);
        let mut sums = [None; 2];
        for k in 0..50 {
            let out = BatchOutput {
                observations: &mut obs,
                rewards: &mut rew,
                terms: &mut terms,
                terminated: &mut term,
                truncated: &mut trunc,
                currents_a: &mut cur,
                final_observations: &mut fin,
                summaries: &mut sums,
            };
            step_batch(&mut envs, &[1, 15], out).unwrap();
            assert_eq!(trunc, [k == 49; 2]);
        }
        let s = sums[0].unwrap();
        assert_eq!(s.length, 50);
        assert_eq!(envs[0].summary().length, 0);
        assert_eq!(cur, [0.2, 3.0]);
        assert_ne!(&obs[..6], &fin[..6]);
    }

    #[test]
    fn rejects_bad_params() {
        assert!(CurrentLevels::new(&[], 3.0).is_err());
        assert!(CurrentLevels::new(&[0.0, 4.0], 3.0).is_err());
        assert!(RoadClassSet::new(&[]).is_err());
        let p = EnvParams { randomization: 1.5, ..params() };
        assert_eq!(p.validate().unwrap_err().field, "randomization");
        let p = EnvParams { reward: RewardParams { tire_load_scale_n: 0.0, ..Default::default() }, ..params() };
        assert_eq!(p.validate().unwrap_err().field, "tire_load_scale_n");
    }

    #[test]
    fn levels_are_evenly_spaced() {
        let l = CurrentLevels::evenly_spaced(3.0, 6).unwrap();
        assert_eq!(l.levels(), &[0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
    }

    #[test]
    fn levels_must_increase() {
        // Issue 12: such a table trained fine and only `mrd export` refused it.
        for bad in [&[3.0, 1.0, 1.0][..], &[0.0, 1.0, 1.0], &[1.0, 0.5]] {
            let e = CurrentLevels::new(bad, 3.0).unwrap_err();
            assert_eq!((e.field, e.kind), ("current_levels_a", ParamErrorKind::NotIncreasing));
        }
        assert!(CurrentLevels::new(&[0.0, 1.0, 3.0], 3.0).is_ok());
    }
}
