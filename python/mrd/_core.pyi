"""Type stub of the native module built from ``crates/mrd-py`` (checked by ``mypy.stubtest``)."""

from collections.abc import Callable
from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "MAX_LINEAR_GAIN",
    "MAX_RUNNER_CURRENT_LAG_S",
    "ClosedLoop",
    "DivergedError",
    "Env",
    "EnvBatch",
    "InputError",
    "RoadGenerator",
    "__version__",
    "causal_bound",
    "comfort_reaction",
    "config_docs",
    "controllers",
    "damper_force",
    "damper_summary",
    "default_config",
    "emit_c",
    "encode_weights",
    "identification_bounds",
    "identified_parameter_names",
    "int_policy_levels",
    "iso_psd_m3",
    "lqr_gain",
    "model_force",
    "mrfo_identify",
    "objective_scales",
    "observation_kinds",
    "observation_limit",
    "observation_names",
    "observation_scale",
    "policy_logits",
    "policy_runner",
    "preview_bound",
    "preview_weightings",
    "quantize_weights",
    "reward_term_names",
    "ride_quality_limits",
    "rig_fitness",
    "road_profile",
    "rollout_law",
    "simulate",
    "spencer_sinusoid",
    "substeps_for_period",
    "teacher_names",
    "validate_config",
    "wk_gain",
]

__version__: str
#: Largest coil lag ``policy-runner --simulate --current-lag`` takes, s.
MAX_RUNNER_CURRENT_LAG_S: float
#: Largest magnitude of a ``[control] linear_gain_*`` entry, N/m or N s/m.
MAX_LINEAR_GAIN: float

class InputError(ValueError):
    """Bad input; the message names the thing and where it is."""

class DivergedError(RuntimeError):
    """A simulation left the finite range."""

def default_config() -> dict[str, dict[str, Any]]:
    """Every default parameter, by section."""

def config_docs() -> dict[str, dict[str, str]]:
    """The documentation (with unit) of every key, by section: the same schema as the defaults."""

def validate_config(config: dict[str, dict[str, Any]]) -> None:
    """Check every section of ``config``; raises ``ValueError`` naming the field."""

def simulate(
    config: dict[str, dict[str, Any]],
    controller: str,
    duration_s: float,
    seed: int,
    record: bool = False,
    road_samples_m: npt.NDArray[np.float64] | None = None,
    ride_quality: bool = True,
    car_scales: list[float] | None = None,
) -> dict[str, Any]:
    """One closed-loop run: ``{"metrics": {...}, "notes": [...]}`` plus ``"history"`` arrays when recorded.
    ``car_scales`` (``[m_s, m_u, k_s, k_t]`` multipliers) perturbs the plant, not the laws' design."""

def comfort_reaction(a_w_mps2: float) -> str:
    """The ISO 2631-1 Annex C comfort reaction(s) whose range holds ``a_w_mps2``."""

def wk_gain(sample_period_s: float, frequencies_hz: list[float]) -> list[float]:
    """|W_k| of the discrete ISO 2631-1 weighting filter at each frequency."""

def ride_quality_limits() -> dict[str, float]:
    """The constants behind the comfort and road-holding metrics."""

def controllers() -> list[tuple[str, str]]:
    """(name, description) of every baseline controller."""

def preview_bound(
    config: dict[str, dict[str, Any]],
    weights: str | tuple[float, float, float],
    duration_s: float,
    seed: int,
    record: bool = False,
    causal: bool = False,
) -> dict[str, Any]:
    """The non-causal preview-optimal bound on the seeded ``[road]``: ``simulate``'s dict plus ``"search"``;
    with ``causal``, the ``mpc-causal`` variant, whose rollouts see only the road's present height."""

def causal_bound(config: dict[str, dict[str, Any]], deflection_ratio: float, tire_load_ratio: float) -> dict[str, Any]:
    """The least RMS body acc (ratio to the linear passive car) any causal controller of the car can reach on the
    ``[road]`` at deflection and tire-load ratios no worse than these: ``"body_acc_ratio"``, the dual ``"weights"``,
    the ``"active_ratios"`` of the active LQR that reaches it, and the passive ``"passive_rms"``."""

def rollout_law(
    config: dict[str, dict[str, Any]], duration_s: float, seed: int, record: bool = False
) -> dict[str, Any]:
    """The causal lqr-rollout law (the clipped LQR improved by one step of stochastic rollout) on the
    seeded ``[road]``: ``simulate``'s dict plus ``"search"``."""

def preview_weightings() -> list[tuple[str, tuple[float, float, float]]]:
    """(name, (w_a, w_x, w_t)) of the bound's named weightings, comfort first."""

def lqr_gain(config: dict[str, dict[str, Any]]) -> list[float]:
    """Gain K of the clipped-optimal LQR (u = -K x, x = [zs-zu, zs', zu-zr, zu'])."""

def objective_scales() -> dict[str, float]:
    """Reference scales of the dimensionless LQR and preview weights."""

def road_profile(
    road_class_letter: str, speed_mps: float, duration_s: float, sample_period_s: float, seed: int
) -> npt.NDArray[np.float64]:
    """Road heights (m) of a seeded ISO 8608 road, one per sample period."""

@final
class RoadGenerator:
    """A seeded ISO 8608 road generated chunk by chunk (the same samples as ``road_profile``)."""

    def __new__(cls, road_class_letter: str, speed_mps: float, sample_period_s: float, seed: int) -> RoadGenerator: ...
    def next(self, n: int) -> npt.NDArray[np.float64]:
        """The next ``n`` samples, m."""

def iso_psd_m3(road_class_letter: str, n_cpm: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """One-sided ISO 8608 displacement PSD at spatial frequencies ``n_cpm``."""

def damper_force(
    config: dict[str, dict[str, Any]],
    current_a: float,
    velocity_mps: npt.NDArray[np.float64],
    sample_period_s: float,
    substeps: int = 4,
) -> npt.NDArray[np.float64]:
    """Force (N) of the MR damper under prescribed relative velocity samples."""

def damper_summary(config: dict[str, dict[str, Any]]) -> dict[str, float]:
    """``z_u``, ``c_eq`` and ``F_y`` at 0 A and at the maximum current."""

def substeps_for_period(control_period_s: float) -> int:
    """Integration substeps that keep the default 0.5 ms step at ``control_period_s``."""

def observation_scale() -> list[float]:
    """Divisors of every observable, in the order of :func:`observation_names`."""

def observation_names() -> list[str]:
    """Every observable (raw unit in the name), in the order of every observation vector."""

def teacher_names() -> list[str]:
    """The full-state laws :meth:`EnvBatch.teacher_levels` accepts."""

def observation_kinds() -> list[tuple[str, int]]:
    """``(name, components)`` of every ``[env] observation`` kind, shortest first."""

def observation_limit() -> float:
    """Bound of every observation component."""

def reward_term_names() -> list[str]:
    """Names of the reward terms in the order of the ``terms`` arrays."""

_RigTestTuple = tuple[float, npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]

def identification_bounds() -> list[tuple[float, float]]:
    """The default search box (lower, upper) of each identified parameter, in θ's order."""

def identified_parameter_names() -> list[str]:
    """Names of the identified vector theta, in order."""

def rig_fitness(
    config: dict[str, dict[str, Any]],
    tests: list[_RigTestTuple],
    thetas: npt.NDArray[np.float64],
    num_threads: int | None = None,
) -> npt.NDArray[np.float64]:
    """Pooled RMS force error (N) of each row of ``thetas``."""

def mrfo_identify(
    config: dict[str, dict[str, Any]],
    tests: list[_RigTestTuple],
    lower: list[float],
    upper: list[float],
    population: int,
    iterations: int,
    seed: int,
    num_threads: int | None = None,
    callback: Callable[[int, float], None] | None = None,
) -> dict[str, Any]:
    """MRFO over theta: ``{"theta", "fitness_n", "evaluations", "history"}``."""

def model_force(
    config: dict[str, dict[str, Any]],
    current_a: float,
    time_s: npt.NDArray[np.float64],
    velocity_mps: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """Model force replaying one test from rest."""

def spencer_sinusoid(
    config: dict[str, dict[str, Any]],
    k0_npm: float,
    k1_npm: float,
    x0_m: float,
    current_a: float,
    amplitude_m: float,
    frequency_hz: float,
    duration_s: float,
    sample_period_s: float,
    preroll_s: float = 0.5,
    step_s: float = 1e-6,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``(t_s, x_m, v_mps, force_n)`` of the full Spencer model under a sinusoid."""

def encode_weights(
    layers: list[tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], bool, str]],
    obs_scale: list[float],
    obs_limit: list[float],
    levels_a: list[float],
    fallback_level: int,
    control_period_s: float,
) -> bytes:
    """A weights file (format v1) written, quantised and validated by the runner's own code."""

def policy_logits(weights: bytes, x: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """The runner's logits ``(N, n_levels)`` for scaled observations ``x`` ``(N, n_inputs)``."""

def quantize_weights(weights: bytes, calibration: npt.NDArray[np.float64]) -> bytes:
    """The integer-only weights file (format v2) of a v1 file, calibrated on raw observations."""

def int_policy_levels(weights: bytes, obs_raw: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """The levels the integer path of a v2 file commands for raw observations ``(N, n_inputs)``."""

def emit_c(weights: bytes, source_name: str) -> tuple[str, str]:
    """``(mrd_policy.h, mrd_policy.c)``: the C99 of a v2 weights file."""

def policy_runner(argv: list[str]) -> tuple[int, str, str]:
    """Run ``policy-runner ARGV`` in process (the binary's own code): ``(exit_code, stdout, stderr)``."""

@final
class ClosedLoop:
    """Closed-loop runs whose current is chosen from outside each control period."""

    def __new__(
        cls,
        config: dict[str, dict[str, Any]],
        road_classes: list[str],
        seeds: list[int],
        car_scales: list[list[float]] | None = None,
    ) -> ClosedLoop: ...
    def observations(self) -> npt.NDArray[np.float32]:
        """``(K, 6)`` scaled observables now (a kind of ``n`` components takes the first ``n``)."""
    def measurements(self) -> npt.NDArray[np.float64]:
        """``(K, 6)`` raw observables now, in the order of :func:`observation_names`."""
    def last_step(self) -> npt.NDArray[np.float64]:
        """``(K, 8)``: body acc., deflection, dynamic tire load, damper force, commanded current at the
        period's end, then the means of body acc., deflection and dynamic tire load over the period."""
    def step(self, actions: npt.NDArray[np.int64]) -> None:
        """One control period of every run."""
    def metrics(self) -> list[dict[str, float]]:
        """Metrics of every run so far."""
    def currents_a(self) -> list[float]:
        """Effective current of every run, A."""
    @property
    def recorded_steps(self) -> int: ...
    @property
    def warmup_steps(self) -> int: ...

@final
class Env:
    """One environment without autoreset."""

    def __new__(cls, config: dict[str, dict[str, Any]], seed: int = 0, index: int = 0) -> Env: ...
    def reset(self, seed: int | None = None) -> npt.NDArray[np.float32]:
        """Start an episode; returns its first observation."""
    def step(self, action: int) -> tuple[npt.NDArray[np.float32], float, bool, bool, npt.NDArray[np.float64], float]:
        """``(observation, reward, terminated, truncated, terms, current_a)``."""
    def summary(self) -> dict[str, Any]:
        """Summary of the episode so far."""
    @property
    def current_levels_a(self) -> list[float]: ...
    @property
    def observation(self) -> npt.NDArray[np.float32]: ...
    @property
    def episode_steps(self) -> int: ...
    @property
    def control_period_s(self) -> float: ...

@final
class EnvBatch:
    """N environments stepped in Rust, writing into arrays allocated once."""

    def __new__(
        cls, config: dict[str, dict[str, Any]], num_envs: int, seed: int = 0, num_threads: int | None = None
    ) -> EnvBatch: ...
    def reset(self, seed: int | None = None) -> None:
        """Reset every env into ``observations``."""
    def step(self, actions: npt.NDArray[np.integer[Any]]) -> int:
        """Step every env in place; returns how many episodes ended."""
    def set_teachers(self, config: dict[str, dict[str, Any]]) -> None:
        """Take the teachers' gains (``[control]``) and damper from ``config``."""
    def teacher_levels(self, teacher: str) -> npt.NDArray[np.int64]:
        """Per env, the level nearest to the current ``teacher`` would command now."""
    def teacher_costs(self, teacher: str) -> npt.NDArray[np.float64]:
        """``(num_envs, levels)``: ``lqr-rollout``'s cost estimate of every level now."""
    def episode_summaries(self) -> list[tuple[int, dict[str, Any]]]:
        """``(env_index, summary)`` of the episodes that ended in the last step."""
    def get_state(self) -> bytes:
        """The batch's full state (envs, roads, random streams) for bit-identical continuation."""
    def set_state(self, state: bytes) -> None:
        """Restore a ``get_state`` blob written for the same config and number of envs."""
    def setups(self) -> list[dict[str, Any]]:
        """The draws of each env's current episode."""
    @property
    def num_envs(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
    @property
    def current_levels_a(self) -> list[float]: ...
    @property
    def episode_steps(self) -> int: ...
    @property
    def control_period_s(self) -> float: ...
    @property
    def observations(self) -> npt.NDArray[np.float32]: ...
    @property
    def rewards(self) -> npt.NDArray[np.float64]: ...
    @property
    def terms(self) -> npt.NDArray[np.float64]: ...
    @property
    def terminated(self) -> npt.NDArray[np.bool_]: ...
    @property
    def truncated(self) -> npt.NDArray[np.bool_]: ...
    @property
    def currents_a(self) -> npt.NDArray[np.float64]: ...
    @property
    def final_observations(self) -> npt.NDArray[np.float32]: ...
