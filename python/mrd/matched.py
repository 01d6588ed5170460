"""The clipped linear law matched to a controller's own operating point (``mrd match-linear``).

Issue 11's 3-point target compares a learned controller with the best clipped-LQR point at no
worse deflection and tire load. :func:`match_linear` asks the sharper question: at the
controller's own deflection and tire load, how much body acc does the best clipped linear law
``linear-clipped`` (u = -K x through the MR damper) need? The difference says what the
controller adds beyond a linear law (docs/results.md, twenty-sixth round).

For each road class the controller runs on the tuning roads of that class; the gain K of
``linear-clipped`` is then searched for the least body acc with deflection and tire load no
worse than the controller's there (:func:`mrd.tuning.search_linear_gain` from the config's
gain, with the controller's ratios as its limits, then more searches from the best point so
far). Both then run on the evaluation roads. The linear law is tuned per road class, an
advantage a learned controller (one policy for every road) does not have.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mrd.config import Config
from mrd.errors import ConfigError
from mrd.tuning import LINEAR_GAIN_KEYS, TUNING_SEEDS, GainPoint, TuningRuns, check_evaluations, search_linear_gain

#: The three RMS metrics of a ratio triple, in order: body acc, deflection, tire load.
RATIO_KEYS = ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n")
#: Evaluation road seeds (those of the docs/experiments scripts), seconds per run.
EVALUATION_SEEDS = (201, 202)
DURATION_S = 30.0
#: Closed-loop runs per search, and searches restarted from the best point so far.
EVALUATIONS = 300
RESTARTS = 2
#: The causal law that looks ahead through sampled road futures (not a ``simulate`` law).
ROLLOUT_LAW = "lqr-rollout"

#: One controller's metrics per road seed on one road class: ``runs(road, seeds, duration_s)``.
ControllerRuns = Callable[[str, tuple[int, ...], float], dict[int, dict[str, float]]]
Ratios = tuple[float, float, float]


def model_runs(model: str | Path, config: Config) -> ControllerRuns:
    """The greedy policy of a trained model (``model.zip`` or its run directory) under ``config``."""
    from mrd.evaluate import run_policy, torch_predictor

    predictor = torch_predictor(model_file(model))

    def runs(road: str, seeds: tuple[int, ...], duration_s: float) -> dict[int, dict[str, float]]:
        pol = run_policy(predictor, [road], list(seeds), duration_s, config)
        return dict(zip(seeds, pol.metrics[road], strict=True))

    return runs


def law_runs(law: str, config: Config) -> ControllerRuns:
    """The causal law ``law`` (a ``mrd simulate`` law, or ``lqr-rollout``) at ``config``'s gains."""
    from mrd.simulate import CONTROLLERS, rollout_law, simulate

    if law != ROLLOUT_LAW and law not in CONTROLLERS:
        raise ConfigError(f"--law {law!r}: unknown law; expected one of {', '.join([*CONTROLLERS, ROLLOUT_LAW])}")
    run = rollout_law if law == ROLLOUT_LAW else functools.partial(simulate, law)

    def runs(road: str, seeds: tuple[int, ...], duration_s: float) -> dict[int, dict[str, float]]:
        return {s: run(road_class=road, duration_s=duration_s, seed=s, config=config).metrics for s in seeds}

    return runs


def model_file(model: str | Path) -> Path:
    """``model`` itself, or ``model/model.zip`` for a run directory."""
    p = Path(model)
    return p / "model.zip" if p.is_dir() else p


def ratios(runs: ControllerRuns, on: TuningRuns) -> Ratios:
    """Body acc / deflection / tire load RMS over the passive car's on ``on``'s road and seeds,
    means over the seeds (one road class)."""
    road = on.roads
    if len(road) != 1:
        raise ValueError(f"ratios: expected runs on one road class, got {road!r}")
    metrics = runs(road, on.seeds, on.duration_s)
    r = [float(np.mean([metrics[s][k] / on.passive[(road, s)][k] for s in on.seeds])) for k in RATIO_KEYS]
    return (r[0], r[1], r[2])


def point_ratios(p: GainPoint) -> Ratios:
    """A gain point's ratios on one road class (its worst road is that road)."""
    return (p.relative_body_acc, p.worst_relative_deflection, p.worst_relative_tire_load)


def matched_gain(
    on: TuningRuns,
    start: np.ndarray,
    limits: tuple[float, float],
    evaluations: int,
    restarts: int,
    tick: Callable[[int], Any] | None = None,
) -> GainPoint:
    """The searched gain of ``linear-clipped`` with the least body acc at deflection and tire load
    no worse than ``limits`` on ``on``'s roads (the least-exceeding point when none is within
    them): the comfort search of :func:`mrd.tuning.search_linear_gain` with these limits, then
    ``restarts`` more from the best point so far (Nelder-Mead stalls on the penalty's kink)."""
    check_evaluations("evaluations", evaluations)
    if restarts < 0:
        raise ValueError(f"restarts: expected an integer >= 0, got {restarts}")

    def key(p: GainPoint) -> tuple[bool, float]:
        excess = p.excess_over(limits)
        return (excess > 0, p.relative_body_acc if excess <= 0 else excess)

    score = functools.partial(on.score, "linear-clipped")
    best: GainPoint | None = None
    for _ in range(1 + restarts):
        pts = search_linear_gain(score, start, "comfort", evaluations, tick=tick, limits=limits)
        best = min([*pts, *([best] if best else [])], key=key)
        start = np.array([best.gains[k] for k in LINEAR_GAIN_KEYS])
    assert best is not None
    return best


@dataclass(frozen=True)
class MatchedLinear:
    """A controller and the clipped linear law matched to its operating point on one road class."""

    controller: str
    road: str
    controller_on_tuning: Ratios
    """The controller's body acc / deflection / tire load ratios to passive on the tuning roads."""
    matched_on_tuning: Ratios
    """The matched law's ratios there (its deflection and tire load are the search's limits)."""
    within_limits: bool
    """Whether the matched law's deflection and tire load are no worse than the controller's on
    the tuning roads (False: the search found no such gain, and this is the least-exceeding one)."""
    gain: dict[str, float]
    """The matched gain K (``[control] linear_gain_*``, N/m and N·s/m)."""
    controller_on_evaluation: Ratios
    matched_on_evaluation: Ratios

    @property
    def body_acc_margin_points(self) -> float:
        """The controller's body-acc ratio minus the matched law's on the evaluation roads, in
        points of passive (negative: the controller is better)."""
        return 100.0 * (self.controller_on_evaluation[0] - self.matched_on_evaluation[0])

    def to_json(self) -> dict[str, Any]:
        return {
            "controller": self.controller,
            "road": self.road,
            "controller_on_tuning_roads": list(self.controller_on_tuning),
            "matched_on_tuning_roads": list(self.matched_on_tuning),
            "within_limits": self.within_limits,
            "gain": self.gain,
            "controller_on_evaluation_roads": list(self.controller_on_evaluation),
            "matched_on_evaluation_roads": list(self.matched_on_evaluation),
            "body_acc_margin_points": self.body_acc_margin_points,
        }


def match_linear(
    name: str,
    runs: ControllerRuns,
    config: Config,
    roads: str = "BCD",
    tuning_seeds: Sequence[int] = TUNING_SEEDS,
    evaluation_seeds: Sequence[int] = EVALUATION_SEEDS,
    duration_s: float = DURATION_S,
    evaluations: int = EVALUATIONS,
    restarts: int = RESTARTS,
    tick: Callable[[int], Any] | None = None,
) -> list[MatchedLinear]:
    """The clipped linear law matched to the controller ``runs`` (named ``name``) on each road
    class of ``roads``: searched on ``tuning_seeds``, compared on ``evaluation_seeds``, every
    run ``duration_s`` long under ``config``. ``tick(n)`` is told of every search run.
    Deterministic: every run is seeded and the search has no randomness."""
    check_evaluations("evaluations", evaluations)
    if set(tuning_seeds) & set(evaluation_seeds):
        raise ValueError(
            f"the tuning seeds {list(tuning_seeds)} and the evaluation seeds {list(evaluation_seeds)} overlap"
        )
    start = np.array([float(config["control"][k]) for k in LINEAR_GAIN_KEYS])
    out = []
    for road in roads:
        tuning = TuningRuns.of(road, tuple(tuning_seeds), duration_s, config)
        own = ratios(runs, tuning)
        limits = (own[1], own[2])
        best = matched_gain(tuning, start, limits, evaluations, restarts, tick)
        evaluation = TuningRuns.of(road, tuple(evaluation_seeds), duration_s, config)
        out.append(
            MatchedLinear(
                controller=name,
                road=road,
                controller_on_tuning=own,
                matched_on_tuning=point_ratios(best),
                within_limits=best.excess_over(limits) <= 0,
                gain=dict(best.gains),
                controller_on_evaluation=ratios(runs, evaluation),
                matched_on_evaluation=point_ratios(evaluation.score("linear-clipped", best.gains)),
            )
        )
    return out
