"""Closed-loop runs of the baseline controllers (the dynamics run in Rust)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt
from typing_extensions import Unpack

from mrd import _core
from mrd.config import Config, default_config
from mrd.errors import ConfigError, check_seed

#: Baseline controller names and what each one is.
CONTROLLERS: dict[str, str] = dict(_core.controllers())

#: The named weightings of the preview-optimal bound, ``name -> (w_a, w_x, w_t)``.
PREVIEW_WEIGHTINGS: dict[str, tuple[float, float, float]] = dict(_core.preview_weightings())

#: The main RMS metrics, in table order, with their units.
RMS_METRICS: dict[str, str] = {
    "rms_body_acc_mps2": "m/s^2",
    "rms_suspension_deflection_m": "m",
    "rms_dynamic_tire_load_n": "N",
}


class RoadRun(TypedDict, total=False):
    """The keyword arguments :func:`simulate` and :func:`preview_bound` share, all optional."""

    road_class: str | None
    """ISO 8608 class A-H; overrides ``config["road"]["class"]``."""
    speed_mps: float | None
    """Vehicle speed, m/s; overrides ``config["road"]["speed_mps"]``."""
    duration_s: float
    """Seconds simulated after the ``[sim] warmup_s`` (default 120)."""
    seed: int
    """Road seed (default 1)."""
    config: Config | None
    """The physics config (default: the defaults)."""
    record: bool
    """Keep the time histories (default false)."""


#: The defaults of the :class:`RoadRun` keywords that have one.
ROAD_RUN_DEFAULTS: dict[str, Any] = {"duration_s": 120.0, "seed": 1, "record": False}


@dataclass
class SimulationResult:
    """One run: what was simulated, the metrics, and (when recorded) the time histories."""

    controller: str
    road_class: str
    speed_mps: float
    duration_s: float
    seed: int
    config: Config
    metrics: dict[str, float]
    history: dict[str, npt.NDArray[np.float64]] = field(default_factory=dict)
    #: Why metrics are missing (a run too short for the ISO 2631-1 comfort metrics, a control
    #: period too long for the W_k weighting); empty when every metric is there.
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The JSON object ``mrd simulate --json`` prints."""
        return {
            "controller": self.controller,
            "road_class": self.road_class,
            "speed_mps": self.speed_mps,
            "duration_s": self.duration_s,
            "seed": self.seed,
            "config": self.config,
            "metrics": self.metrics,
            "notes": self.notes,
        }


def simulate(
    controller: str,
    *,
    road_samples_m: npt.NDArray[np.float64] | None = None,
    car_scales: Sequence[float] | None = None,
    **run: Unpack[RoadRun],
) -> SimulationResult:
    """Run ``controller`` (a key of :data:`CONTROLLERS`) on a seeded ISO road.

    ``run`` holds the :class:`RoadRun` keywords (``road_class``, ``speed_mps``, ``duration_s``,
    ``seed``, ``config``, ``record``). ``road_samples_m`` replays a profile instead of the seeded
    road (one sample per control period). ``car_scales`` multiplies ``[m_s, m_u, k_s, k_t]`` of
    the simulated plant and nothing else: a law designed from a model (``lqr-clipped``'s gain)
    keeps the design for the config's ``[car]``, as on a car that differs from its model. The
    metrics include ``mean_reward``, the env's reward per step with the config's ``[reward]``.
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller {controller!r}; choose one of {', '.join(CONTROLLERS)}")
    scales = None
    if car_scales is not None:
        items = list(car_scales)
        if len(items) != 4 or any(isinstance(f, bool) or not isinstance(f, int | float | np.number) for f in items):
            raise ConfigError(f"car_scales: expected 4 numbers [m_s, m_u, k_s, k_t], got {car_scales!r}")
        scales = [float(f) for f in items]
    cfg, duration_s, seed, record = _run_config("simulate", run)
    samples = None
    if road_samples_m is not None:
        samples = np.ascontiguousarray(road_samples_m, dtype=np.float64)
        if samples.ndim != 1:
            raise ConfigError(f"road_samples_m: expected a 1-D array, got shape {samples.shape}")
    try:
        out = _core.simulate(cfg, controller, float(duration_s), seed, record, samples, car_scales=scales)
    except ValueError as e:
        raise ConfigError(str(e)) from e
    road = "replayed profile" if samples is not None else str(cfg["road"]["class"])
    return _result(controller, road, duration_s, seed, cfg, out)


def _result(name: str, road: str, duration_s: float, seed: int, cfg: Config, out: dict[str, Any]) -> SimulationResult:
    """A :class:`SimulationResult` from the dict of ``_core.simulate`` or ``_core.preview_bound``."""
    return SimulationResult(
        controller=name,
        road_class=road,
        speed_mps=float(cfg["road"]["speed_mps"]),
        duration_s=float(duration_s),
        seed=seed,
        config=cfg,
        metrics=dict(out["metrics"]),
        history=dict(out.get("history", {})),
        notes=[str(n) for n in out.get("notes", [])],
    )


def _run_config(caller: str, run: RoadRun) -> tuple[Config, float, int, bool]:
    """The :class:`RoadRun` keywords of ``caller``, checked, with their defaults: a copy of the
    config (or the defaults) with the road overrides, the duration, the seed and ``record``.
    An unknown keyword is a ``TypeError``, as for any function."""
    unknown = sorted(set(run) - set(RoadRun.__annotations__))
    if unknown:
        raise TypeError(f"{caller}() got an unexpected keyword argument {unknown[0]!r}")
    opts: dict[str, Any] = {**ROAD_RUN_DEFAULTS, **run}
    seed, config, road_class, speed_mps = (
        opts["seed"],
        opts.get("config"),
        opts.get("road_class"),
        opts.get("speed_mps"),
    )
    check_seed(seed)
    if config is not None and not (isinstance(config, dict) and all(isinstance(v, dict) for v in config.values())):
        raise ConfigError(f"config: expected a dict of sections, got {type(config).__name__}")
    if road_class is not None and not isinstance(road_class, str):
        raise ConfigError(f"road_class: expected a letter A-H, got {road_class!r}")
    cfg = default_config() if config is None else {k: dict(v) for k, v in config.items()}
    if road_class is not None:
        cfg["road"]["class"] = road_class.upper()
    if speed_mps is not None:
        cfg["road"]["speed_mps"] = float(speed_mps)
    return cfg, float(opts["duration_s"]), seed, bool(opts["record"])


def preview_bound(
    weights: str | tuple[float, float, float] = "comfort", *, causal: bool = False, **run: Unpack[RoadRun]
) -> SimulationResult:
    """The non-causal ``preview-optimal`` bound on the road ``simulate`` drives for the same
    :class:`RoadRun` keywords ``run``.

    ``weights`` is a key of :data:`PREVIEW_WEIGHTINGS` or ``(w_a, w_x, w_t)``, the weights of
    body acceleration, deflection and tire load, each normalised by the passive RMS
    (:func:`mrd._core.objective_scales`). The result's ``controller`` is
    ``preview-optimal[<weights>]``; the search's own figures (blocking, work) are in the dict of
    :func:`mrd._core.preview_bound`. A bound, not a competitor: it knows the road ahead.

    With ``causal``, the same search drives its rollouts on the road's conditional mean given
    its present height (``mpc-causal[<weights>]``): a causal controller with the whole plant
    state and the exact damper model, but a weak one (myopic: docs/results.md, fifth round).
    """
    cfg, duration_s, seed, record = _run_config("preview_bound", run)
    if isinstance(weights, str):
        if weights not in PREVIEW_WEIGHTINGS:
            raise ConfigError(f"weights: unknown weighting {weights!r}; choose one of {', '.join(PREVIEW_WEIGHTINGS)}")
        label = weights
    else:
        if len(weights) != 3:
            raise ConfigError(f"weights: expected (w_a, w_x, w_t), got {weights!r}")
        weights = (float(weights[0]), float(weights[1]), float(weights[2]))
        label = ",".join(f"{w:g}" for w in weights)
    try:
        out = _core.preview_bound(cfg, weights, float(duration_s), seed, record, causal)
    except ValueError as e:
        raise ConfigError(str(e)) from e
    name = "mpc-causal" if causal else "preview-optimal"
    return _result(f"{name}[{label}]", str(cfg["road"]["class"]), duration_s, seed, cfg, out)


def rollout_law(**run: Unpack[RoadRun]) -> SimulationResult:
    """The causal ``lqr-rollout`` law on the road ``simulate`` drives for the same
    :class:`RoadRun` keywords ``run``.

    At every decision it tries the clipped LQR's own current and each ``[env]
    current_levels_a`` for one control period, follows the clipped LQR (``[control] lqr_*``)
    for the rest of ``[control] rollout_horizon_s``, and applies the current with the lowest
    mean LQR cost over ``[control] rollout_samples`` draws of the road's future given its
    present height (``mrd_core::rollout``). It never sees the road ahead. It costs about
    ``(levels + 1) * samples * horizon periods`` simulated periods per decision, so it is a
    reference for what a causal law with the whole plant state and an exact damper model
    reaches, not a law for a controller board. The search's own figures (work, the share of
    decisions that depart from the LQR) are in the dict of :func:`mrd._core.rollout_law`.
    """
    cfg, duration_s, seed, record = _run_config("rollout_law", run)
    try:
        out = _core.rollout_law(cfg, float(duration_s), seed, record)
    except ValueError as e:
        raise ConfigError(str(e)) from e
    return _result("lqr-rollout", str(cfg["road"]["class"]), duration_s, seed, cfg, out)


@dataclass(frozen=True)
class CausalFloor:
    """What no causal controller can beat (:func:`causal_floor`)."""

    deflection_ratio: float
    """The deflection RMS ratio to passive the controllers may not exceed."""
    tire_load_ratio: float
    """The tire-load RMS ratio to passive they may not exceed."""
    body_acc_ratio: float
    """No causal controller with deflection and tire load at most those has a lower RMS body-acc
    ratio to passive (in expectation, on the stationary linear car)."""
    weights: tuple[float, float]
    """The dual weights ``(w_deflection, w_tire_load)`` that give it."""
    active_ratios: tuple[float, float, float]
    """Body acc, deflection, tire load ratios of the full-state active LQR that reaches it."""
    passive_rms: dict[str, float]
    """The linear passive car's stationary RMS values (the ratios' reference)."""


def causal_floor(
    deflection_ratio: float, tire_load_ratio: float, *, config: Config | None = None, speed_mps: float | None = None
) -> CausalFloor:
    """The least RMS body acc (ratio to the linear passive car, ``[car] passive_damping_nspm``)
    that any causal controller of ``config``'s car (the defaults without it) on its road can
    have with deflection and tire-load ratios at most ``deflection_ratio`` and
    ``tire_load_ratio``: semi-active or fully active, linear or not, with the whole state.

    It is the Lagrangian dual of the full-state LQR on the Ornstein-Uhlenbeck road
    (``mrd_core::causal_bound``, docs/model.md): a floor on expected mean squares of the
    stationary linear car, reached by an active actuator, which the MR damper (it can only
    dissipate) stays above. The ratios do not depend on the road class; they depend on the
    speed a little. Unlike :func:`preview_bound` it does not see the road ahead, so it says
    what causality alone rules out. Takes about 0.05 s."""
    for name, v in (("deflection_ratio", deflection_ratio), ("tire_load_ratio", tire_load_ratio)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise ConfigError(f"causal_floor: {name} must be a finite number > 0, got {v!r}")
    cfg, _, _, _ = _run_config("causal_floor", {"config": config, "speed_mps": speed_mps})
    out = _core.causal_bound(cfg, float(deflection_ratio), float(tire_load_ratio))
    a, x, t = (float(v) for v in out["active_ratios"])
    return CausalFloor(
        deflection_ratio=float(deflection_ratio),
        tire_load_ratio=float(tire_load_ratio),
        body_acc_ratio=float(out["body_acc_ratio"]),
        weights=(float(out["weights"][0]), float(out["weights"][1])),
        active_ratios=(a, x, t),
        passive_rms={k: float(v) for k, v in out["passive_rms"].items()},
    )
