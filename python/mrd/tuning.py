"""Fair tuning of the baselines: a sweep of the gain ``c_sky`` of the Skyhook laws (MODEL.md §5,
:func:`tune_skyhook`), and a grid sweep of every law's gains for three objectives
(:func:`tune_baselines`: comfort, the training reward, and comfort while better than passive
on all three metrics).

The comparison the paper makes is against "Skyhook"; a weak gain would flatter any other
controller, so each Skyhook law is swept over ``c_sky`` on common road realisations and the
gain with the lowest mean body-acceleration RMS (relative to passive, averaged over the roads)
is kept.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from mrd import _core
from mrd.config import Config, default_config
from mrd.errors import ConfigError
from mrd.simulate import simulate

#: The Skyhook laws that have a gain to tune.
TUNED_LAWS = ("skyhook", "skyhook-ideal")
#: Default sweep, N s/m.
DEFAULT_GAINS_NSPM = tuple(float(g) for g in np.geomspace(500.0, 16_000.0, 11).round())


@dataclass
class SkyhookTuning:
    """The sweep and its winners."""

    roads: str
    seeds: tuple[int, ...]
    duration_s: float
    gains_nspm: tuple[float, ...]
    #: ``relative[law][road][k]``: body-acc RMS at gain k over passive (mean over seeds).
    relative: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    #: Best gain per law (lowest mean over roads).
    best_gain_nspm: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "roads": self.roads,
            "seeds": list(self.seeds),
            "duration_s": self.duration_s,
            "gains_nspm": list(self.gains_nspm),
            "relative_body_acc": self.relative,
            "best_gain_nspm": self.best_gain_nspm,
        }


def tune_skyhook(
    roads: str = "CD",
    seeds: tuple[int, ...] = (1, 2),
    duration_s: float = 60.0,
    gains_nspm: tuple[float, ...] = DEFAULT_GAINS_NSPM,
    config: Config | None = None,
    progress: bool = True,
) -> SkyhookTuning:
    """Sweep ``c_sky`` for every law in :data:`TUNED_LAWS` on ``roads`` and ``seeds``."""
    cfg = default_config() if config is None else config
    if not roads or not seeds or not gains_nspm:
        raise ConfigError("tune_skyhook: give at least one road class, one seed and one gain")
    passive = {
        (r, s): simulate("passive", road_class=r, duration_s=duration_s, seed=s, config=cfg).metrics[
            "rms_body_acc_mps2"
        ]
        for r in roads
        for s in seeds
    }
    out = SkyhookTuning(roads, tuple(seeds), duration_s, tuple(gains_nspm))
    jobs = [(law, g) for law in TUNED_LAWS for g in gains_nspm]
    values: dict[tuple[str, float, str], list[float]] = {}
    for law, gain in tqdm(jobs, desc="Skyhook sweep", unit="gain", disable=not progress):
        c = {k: dict(v) for k, v in cfg.items()}
        c["control"]["skyhook_nspm"] = gain
        for r in roads:
            values[(law, gain, r)] = [
                simulate(law, road_class=r, duration_s=duration_s, seed=s, config=c).metrics["rms_body_acc_mps2"]
                / passive[(r, s)]
                for s in seeds
            ]
    for law in TUNED_LAWS:
        out.relative[law] = {r: [float(np.mean(values[(law, g, r)])) for g in gains_nspm] for r in roads}
        score = [np.mean([out.relative[law][r][k] for r in roads]) for k in range(len(gains_nspm))]
        out.best_gain_nspm[law] = float(gains_nspm[int(np.argmin(score))])
    return out


# --- Every baseline law, two objectives --------------------------------------------------------

#: Tuning roads and seeds: disjoint from the evaluation seeds 1-5.
TUNING_ROADS = "CD"
TUNING_SEEDS = (101, 102)
#: The objectives: ``comfort`` minimises the mean body-acc RMS relative to passive,
#: ``reward`` maximises the mean env reward per step (``[reward]`` of the config), and
#: ``all-better`` minimises the mean body-acc RMS relative to passive among the points whose
#: deflection and tire-load RMS are below passive's on every tuning road (the law that
#: answers issue 11's second-weighting target; a law with no such point has no entry).
OBJECTIVES = ("comfort", "reward", "all-better")

_SKY = tuple(float(g) for g in np.geomspace(500.0, 16_000.0, 7).round())
_SKY_PASSIVE = (1_000.0, 2_000.0, 3_000.0, 4_500.0, 7_000.0, 10_000.0)
_LQR_DEFLECTION = (0.01, 0.03, 0.1, 0.3, 1.0)
_LQR_TIRE = (0.0, 0.1, 0.3, 1.0)
_LQR_FORCE = (0.01, 0.1, 1.0)
_GROUNDHOOK: dict[str, tuple[float, ...]] = {"groundhook_nspm": (500.0, 1_000.0, 2_000.0, 4_000.0, 8_000.0)}
_HYBRID: dict[str, tuple[float, ...]] = {
    "skyhook_nspm": (1_000.0, 2_000.0, 4_000.0, 8_000.0),
    "groundhook_nspm": (500.0, 1_500.0, 4_000.0),
    "hybrid_sky_weight": (0.5, 0.7, 0.9),
}

#: The ``[control]`` keys swept for each law and their grids (coarse: every grid point is run
#: on every tuning road and seed). Laws without gains (passive, constant currents, on-off
#: Skyhook) are not listed.
GAIN_GRIDS: dict[str, dict[str, tuple[float, ...]]] = {
    "skyhook": {"skyhook_nspm": _SKY},
    "skyhook-ideal": {"skyhook_nspm": _SKY},
    "groundhook": _GROUNDHOOK,
    "groundhook-ideal": _GROUNDHOOK,
    "hybrid": _HYBRID,
    "hybrid-ideal": _HYBRID,
    "skyhook-passive": {"skyhook_nspm": _SKY_PASSIVE, "passive_part_nspm": (0.0, 150.0, 300.0, 600.0, 900.0)},
    "skyhook-passive-ideal": {"skyhook_nspm": _SKY_PASSIVE, "passive_part_nspm": (0.0, 300.0, 600.0, 900.0, 1_200.0)},
    "sh-add": {"add_crossover_radps": (2.0, 4.0, 6.0, 9.0, 13.0, 20.0, 30.0, 45.0)},
    "sh-add-ideal": {"add_crossover_radps": (2.0, 4.0, 6.0, 9.0, 13.0, 20.0, 30.0, 45.0)},
    "lqr-clipped": {
        "lqr_deflection_weight": _LQR_DEFLECTION,
        "lqr_tire_load_weight": _LQR_TIRE,
        "lqr_force_weight": _LQR_FORCE,
    },
    "lqr-clipped-ideal": {
        "lqr_deflection_weight": _LQR_DEFLECTION,
        "lqr_tire_load_weight": _LQR_TIRE,
        "lqr_force_weight": _LQR_FORCE,
    },
}

#: Laws whose gains a direct search on the closed loop finds instead of a grid (their gain has
#: too many entries for one): each law -> the grid law whose tuned point, for the same
#: objective, gives the search its start (its LQR gain, through :func:`mrd._core.lqr_gain`).
GAIN_SEARCHES: dict[str, str] = {"linear-clipped": "lqr-clipped", "linear-clipped-ideal": "lqr-clipped-ideal"}
#: The ``[control]`` keys of the gain K of ``linear-clipped`` (u = -K x, x = [z_s - z_u, z_s',
#: z_u - z_r, z_u']), in the order of :func:`mrd._core.lqr_gain`.
LINEAR_GAIN_KEYS = (
    "linear_gain_deflection_npm",
    "linear_gain_body_vel_nspm",
    "linear_gain_tire_deflection_npm",
    "linear_gain_wheel_vel_nspm",
)
#: Closed-loop evaluations per objective of a direct search (Nelder-Mead on the gain's relative
#: change from its start; about 10 ms each per road and seed of 30 s at 5 ms).
SEARCH_EVALUATIONS = 300
#: Size of the search's first steps, as a relative change of each gain entry.
SEARCH_FIRST_STEP = 0.25
#: First step of a gain entry that starts at 0 (where a relative change cannot move it), N/m
#: or N s/m.
SEARCH_ZERO_STEP = 1_000.0
#: How far below passive's deflection and tire load (as a ratio) a searched ``all-better``
#: point must be on the tuning roads: a search runs onto the constraint (the first one stopped
#: 5e-8 below it), where other roads put it above passive.
SEARCH_PASSIVE_MARGIN = 0.005
#: Largest magnitude of a ``linear_gain_*`` entry the config takes
#: (``mrd_core::control::MAX_STATE_FEEDBACK_GAIN``).
MAX_LINEAR_GAIN = _core.MAX_LINEAR_GAIN


@dataclass
class GainPoint:
    """One grid point of one law: its ``[control]`` values and what it scored."""

    gains: dict[str, float]
    #: Mean over roads and seeds of body-acc RMS / passive body-acc RMS.
    relative_body_acc: float
    #: Mean over roads and seeds of the mean reward per step.
    mean_reward: float
    #: Largest over the tuning roads of the mean over seeds of deflection RMS / passive's.
    worst_relative_deflection: float
    #: Largest over the tuning roads of the mean over seeds of tire-load RMS / passive's.
    worst_relative_tire_load: float

    @property
    def better_than_passive(self) -> bool:
        """Deflection and tire load below passive on every tuning road (body acc is compared
        by the objective itself)."""
        return self.below_passive(0.0)

    def excess_over(self, limits: tuple[float, float]) -> float:
        """How far the worse of deflection and tire load is above ``limits`` (deflection, tire
        load ratios; 0 or less when the point is within both)."""
        return max(self.worst_relative_deflection - limits[0], self.worst_relative_tire_load - limits[1])

    def below_passive(self, margin: float) -> bool:
        """Deflection and tire load below ``1 - margin`` of passive's on every tuning road."""
        return max(self.worst_relative_deflection, self.worst_relative_tire_load) < 1.0 - margin


@dataclass
class BaselineTuning:
    """The sweep of every law and the tuned gains per objective."""

    roads: str
    seeds: tuple[int, ...]
    duration_s: float
    points: dict[str, list[GainPoint]] = field(default_factory=dict)
    #: ``best[objective][law]``: the ``[control]`` overrides of the law's best point.
    best: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    #: Passive reference per road and seed: body-acc RMS and mean reward.
    passive: dict[str, dict[str, float]] = field(default_factory=dict)

    def config_for(self, law: str, objective: str, config: Config | None = None) -> Config:
        """A copy of ``config`` (defaults if None) with ``law``'s tuned gains for ``objective``
        (unchanged for a law without gains)."""
        cfg = default_config() if config is None else {k: dict(v) for k, v in config.items()}
        cfg["control"].update(self.best.get(objective, {}).get(law, {}))
        return cfg

    def causal_front(self) -> list[tuple[str, dict[str, float]]]:
        """The grid points of the laws through the MR damper (not their ``-ideal`` references)
        that no other such point dominates on the tuning roads, in (mean body-acc ratio, worst
        deflection ratio, worst tire-load ratio): ``(law, gains)``, lowest body acc first.
        Of points with equal figures the first swept is kept.

        The evaluation runs them as the ``front`` baselines (:data:`mrd.pareto.CAUSAL_KINDS`):
        chosen on the tuning seeds like the tuned laws, they fill the causal trade-off curve
        between the three tuned points of each law, so "no causal law at no worse deflection
        and tire load" is asked of the whole curve."""
        from mrd.pareto import dominates

        cands = [
            (law, p, (p.relative_body_acc, p.worst_relative_deflection, p.worst_relative_tire_load))
            for law, pts in self.points.items()
            if not law.endswith("-ideal")
            for p in pts
            if all(map(math.isfinite, (p.relative_body_acc, p.worst_relative_deflection, p.worst_relative_tire_load)))
        ]
        kept: list[tuple[str, GainPoint, tuple[float, float, float]]] = []
        for law, p, v in cands:
            if any(dominates(w, v) for _, _, w in cands) or any(w == v for _, _, w in kept):
                continue
            kept.append((law, p, v))
        kept.sort(key=lambda e: e[2])
        return [(law, dict(p.gains)) for law, p, _ in kept]

    def to_json(self) -> dict[str, Any]:
        return {
            "roads": self.roads,
            "seeds": list(self.seeds),
            "duration_s": self.duration_s,
            "passive": self.passive,
            "best": self.best,
            "points": {
                law: [
                    {
                        "gains": p.gains,
                        "relative_body_acc": p.relative_body_acc,
                        "mean_reward": p.mean_reward,
                        "worst_relative_deflection": p.worst_relative_deflection,
                        "worst_relative_tire_load": p.worst_relative_tire_load,
                    }
                    for p in pts
                ]
                for law, pts in self.points.items()
            },
        }


def _grid(spec: dict[str, tuple[float, ...]]) -> list[dict[str, float]]:
    keys = list(spec)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*(spec[k] for k in keys))]


@dataclass
class TuningRuns:
    """The tuning roads and seeds with the passive car's runs on them: scores one law's gains
    the way :func:`tune_baselines` does."""

    roads: str
    seeds: tuple[int, ...]
    duration_s: float
    config: Config
    #: The passive car's metrics per (road, seed).
    passive: dict[tuple[str, int], dict[str, float]]

    @classmethod
    def of(cls, roads: str, seeds: tuple[int, ...], duration_s: float, config: Config) -> TuningRuns:
        """The runs of ``config`` (copied) with its passive car simulated on each road."""
        cfg = {k: dict(v) for k, v in config.items()}
        passive = {
            (r, s): simulate("passive", road_class=r, duration_s=duration_s, seed=s, config=cfg).metrics
            for r in roads
            for s in seeds
        }
        return cls(roads, tuple(seeds), duration_s, cfg, passive)

    def score(self, law: str, gains: dict[str, float]) -> GainPoint:
        """``law`` with ``[control]`` ``gains`` on every road and seed: the mean body-acc ratio
        and reward, and the worst road's mean deflection and tire-load ratios to passive."""
        c = {k: dict(v) for k, v in self.config.items()}
        c["control"].update(gains)
        rel, rew = [], []
        per_road: dict[str, list[tuple[float, float]]] = {}
        for (r, s), p in self.passive.items():
            m = simulate(law, road_class=r, duration_s=self.duration_s, seed=s, config=c).metrics
            rel.append(m["rms_body_acc_mps2"] / p["rms_body_acc_mps2"])
            rew.append(m["mean_reward"])
            per_road.setdefault(r, []).append(
                (
                    m["rms_suspension_deflection_m"] / p["rms_suspension_deflection_m"],
                    m["rms_dynamic_tire_load_n"] / p["rms_dynamic_tire_load_n"],
                )
            )
        worst = np.max([np.mean(v, axis=0) for v in per_road.values()], axis=0)
        return GainPoint(gains, float(np.mean(rel)), float(np.mean(rew)), float(worst[0]), float(worst[1]))


def _objective_key(objective: str) -> Callable[[GainPoint], float]:
    """What ``objective`` minimises over a law's points (``all-better``: among the feasible)."""
    if objective == "reward":
        return lambda p: -p.mean_reward
    return lambda p: p.relative_body_acc


def _best_of(pts: list[GainPoint], objective: str, margin: float = 0.0) -> GainPoint | None:
    """``objective``'s best of ``pts`` (the first of equals, so the result does not depend on
    float noise in the order), None when no point is feasible for it (``all-better``: below
    ``1 - margin`` of passive's deflection and tire load)."""
    if objective == "all-better":
        pts = [p for p in pts if p.below_passive(margin)]
    return min(pts, key=_objective_key(objective)) if pts else None


def tune_baselines(
    laws: tuple[str, ...] | None = None,
    roads: str = TUNING_ROADS,
    seeds: tuple[int, ...] = TUNING_SEEDS,
    duration_s: float = 30.0,
    config: Config | None = None,
    grids: dict[str, dict[str, tuple[float, ...]]] | None = None,
    progress: bool = True,
    searches: dict[str, str] | None = None,
    search_evaluations: int = SEARCH_EVALUATIONS,
    search_objectives: tuple[str, ...] = OBJECTIVES,
) -> BaselineTuning:
    """Sweep every law of ``grids`` (default :data:`GAIN_GRIDS`) on ``roads`` x ``seeds`` and
    keep, per objective of :data:`OBJECTIVES`, the best grid point (for ``all-better``, only
    among the points better than passive in deflection and tire load on every road; a law
    without one has no ``all-better`` entry). Then search the gain of every law of
    ``searches`` (default :data:`GAIN_SEARCHES` with the default grids, none with grids of the
    caller's) for each objective, see :func:`search_linear_gain`, with ``search_evaluations``
    runs each, for each objective of ``search_objectives`` (the others keep only their grid
    points); a search starts from its start law's tuned point for the objective, or from the
    config's LQR weights where that law is not tuned in the same call or has no point for the
    objective. A searched ``all-better`` point must be :data:`SEARCH_PASSIVE_MARGIN` below
    passive. ``laws`` picks a subset of both.

    The config's other sections (control period, car, reward...) apply to every run, so tune
    with the config of the evaluation. The default seeds 101-102 are disjoint from the
    evaluation seeds 1-5.
    """
    cfg = default_config() if config is None else {k: dict(v) for k, v in config.items()}
    check_evaluations("search_evaluations", search_evaluations)
    unknown_objectives = [o for o in search_objectives if o not in OBJECTIVES]
    if unknown_objectives or not search_objectives:
        raise ValueError(f"search_objectives: expected some of {', '.join(OBJECTIVES)}, got {search_objectives!r}")
    searches = (GAIN_SEARCHES if grids is None else {}) if searches is None else searches
    grids = GAIN_GRIDS if grids is None else grids
    known = [*grids, *(law for law in searches if law not in grids)]
    chosen = tuple(known) if laws is None else laws
    unknown = [law for law in chosen if law not in known]
    if unknown:
        raise ValueError(f"laws: no gain grid or search for {', '.join(unknown)} (known: {', '.join(known)})")
    tuning_runs = TuningRuns.of(roads, seeds, duration_s, cfg)
    score = tuning_runs.score
    out = BaselineTuning(roads, tuple(seeds), duration_s)
    out.passive = {
        f"{r}{s}": {"rms_body_acc_mps2": m["rms_body_acc_mps2"], "mean_reward": m["mean_reward"]}
        for (r, s), m in tuning_runs.passive.items()
    }

    jobs = [(law, gains) for law in chosen if law in grids for gains in _grid(grids[law])]
    for law, gains in tqdm(jobs, desc="baseline sweep", unit="point", disable=not progress):
        out.points.setdefault(law, []).append(score(law, gains))
    out.best = {objective: {} for objective in OBJECTIVES}
    for law, pts in out.points.items():
        for objective in OBJECTIVES:
            best = _best_of(pts, objective)
            if best is not None:
                out.best[objective][law] = dict(best.gains)
    searched = [law for law in chosen if law in searches and law not in grids]
    bar = tqdm(
        total=len(searched) * len(search_objectives) * search_evaluations,
        desc="gain search",
        unit="run",
        disable=not progress or not searched,
    )
    for law in searched:
        start_law = searches[law]
        for objective in search_objectives:
            start_cfg = {k: dict(v) for k, v in cfg.items()}
            start_cfg["control"].update(out.best[objective].get(start_law, {}))
            start = np.array(_core.lqr_gain(start_cfg))
            pts = search_linear_gain(functools.partial(score, law), start, objective, search_evaluations, bar.update)
            bar.update(search_evaluations - len(pts))  # a search that converged early
            best = _best_of(pts, objective, SEARCH_PASSIVE_MARGIN)
            if best is not None:
                out.best[objective][law] = dict(best.gains)
                if best not in out.points.setdefault(law, []):
                    out.points[law].append(best)
    bar.close()
    return out


def check_evaluations(name: str, value: object) -> None:
    """A count of closed-loop runs: a whole number >= 1 (not a bool), else a ValueError naming
    ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name}: expected a whole number of runs >= 1, got {value!r}")


def search_linear_gain(
    score: Callable[[dict[str, float]], GainPoint],
    start: npt.NDArray[np.float64],
    objective: str,
    evaluations: int = SEARCH_EVALUATIONS,
    tick: Callable[[int], Any] | None = None,
    limits: tuple[float, float] | None = None,
) -> list[GainPoint]:
    """A direct search of the gain K of ``linear-clipped`` for ``objective``: Nelder-Mead over
    the relative change ``theta`` of each entry from ``start`` (K = start * (1 + theta), first
    steps of :data:`SEARCH_FIRST_STEP`; an entry that starts at 0 moves by theta *
    :data:`SEARCH_ZERO_STEP`), at most ``evaluations`` closed-loop runs of ``score`` (the
    tuning's scoring of one gain on every tuning road and seed, :meth:`TuningRuns.score`).

    Every evaluated point is returned, the start first; the caller keeps the objective's best
    of them (:func:`_best_of`), so a point the simplex passed over still counts. With
    ``limits`` (deflection, tire load; worst-road ratios to passive) the search adds ten times
    how far either is above its limit to the objective: ``all-better`` is body acc with limits
    ``1 -`` :data:`SEARCH_PASSIVE_MARGIN` by default, and other limits search the law at a
    given operating point (a learned controller's, :mod:`mrd.matched`, `mrd match-linear`). A
    gain beyond the config's limit (:data:`MAX_LINEAR_GAIN`) is not run and costs infinity.
    Deterministic: Nelder-Mead has no randomness and every run is seeded."""
    from scipy.optimize import minimize

    if start.shape != (len(LINEAR_GAIN_KEYS),) or not np.all(np.isfinite(start)):
        raise ValueError(f"start: expected {len(LINEAR_GAIN_KEYS)} finite gains, got {start!r}")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: expected one of {', '.join(OBJECTIVES)}, got {objective!r}")
    check_evaluations("evaluations", evaluations)
    if limits is None and objective == "all-better":
        limits = (1.0 - SEARCH_PASSIVE_MARGIN, 1.0 - SEARCH_PASSIVE_MARGIN)
    if limits is not None and (len(limits) != 2 or not all(math.isfinite(v) and v > 0 for v in limits)):
        raise ValueError(f"limits: expected two finite ratios > 0 (deflection, tire load), got {limits!r}")
    pts: list[GainPoint] = []
    moving = start != 0.0
    key = _objective_key(objective)

    def cost(theta: npt.NDArray[np.float64]) -> float:
        if len(pts) >= evaluations:
            # scipy may ask once past maxfev; answer without a run so the budget is exact.
            return math.inf
        k = np.where(moving, start * (1.0 + theta), SEARCH_ZERO_STEP * theta)
        if not np.all(np.abs(k) <= MAX_LINEAR_GAIN):
            return math.inf
        p = score({name: float(v) for name, v in zip(LINEAR_GAIN_KEYS, k, strict=True)})
        pts.append(p)
        if tick is not None:
            tick(1)
        c = key(p)
        if limits is not None:
            c += 10.0 * max(0.0, p.excess_over(limits))
        return c if math.isfinite(c) else math.inf

    n = len(LINEAR_GAIN_KEYS)
    x0 = np.zeros(n)
    simplex = np.vstack([x0, *(x0 + SEARCH_FIRST_STEP * np.eye(n)[j] for j in range(n))])
    options = {"maxfev": evaluations, "xatol": 1e-4, "fatol": 1e-7, "initial_simplex": simplex}
    minimize(cost, x0, method="Nelder-Mead", options=options)
    return pts
