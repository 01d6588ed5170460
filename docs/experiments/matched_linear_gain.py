"""The clipped linear law searched at a student's own deflection and tire load (docs/results.md,
twenty-sixth round).

The 3-point target compares a learned controller with the best clipped-LQR point at no worse
deflection and tire load. This asks the sharper question: at the student's operating point,
how much body acc does the best clipped linear law (``linear-clipped``, u = -K x through the
MR damper) need? The answer says what the student learnt beyond a linear law.

For each road class it runs the student (``--student DIR``: ``DIR/model.zip``), or a causal law at
the default gains (``--law lqr-rollout``, the students' teacher), on the tuning roads of that class
(seeds 101-102 x 30 s, the agents' 5 ms), then searches the gain K of ``linear-clipped`` for
the least body acc with deflection and tire load no worse than the student's on those roads:
the comfort search of :func:`mrd.tuning.search_linear_gain` from the default gain (the comfort
optimum) with the student's deflection and tire load (ratios to passive) as its limits,
``--evaluations`` runs, then ``--restarts`` more searches from the best point so far. The law
is tuned per road class here, an advantage the student (one policy for every road) does not
have.

Then it runs the matched gain and the student on the evaluation roads of the sibling scripts
(seeds 201-202 x 30 s) and prints both, as ratios to passive (body acc / deflection / tire
load, means over the seeds), one JSON line per road class and student.

Usage::

    python docs/experiments/matched_linear_gain.py --student runs/lag0/defaults_seed1
    python docs/experiments/matched_linear_gain.py --law lqr-rollout

About 20 CPU-s per road class and student, 3 CPU-min with ``lqr-rollout``.
"""

from __future__ import annotations

import argparse
import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mrd.evaluate import run_policy, torch_predictor
from mrd.simulate import rollout_law, simulate
from mrd.tuning import LINEAR_GAIN_KEYS, TUNING_SEEDS, GainPoint, TuningRuns, search_linear_gain
from rollout_settings import DURATION_S, KEYS, SEEDS, config  # the sibling scripts, on the path when run as one

Runs = Callable[[str, tuple[int, ...]], dict[int, dict[str, float]]]


def student(directory: Path, cfg: dict[str, Any]) -> Runs:
    """The metrics per seed of a trained run (``DIR/model.zip``) on one road class."""
    predictor = torch_predictor(directory / "model.zip")

    def runs(road: str, seeds: tuple[int, ...]) -> dict[int, dict[str, float]]:
        pol = run_policy(predictor, [road], list(seeds), DURATION_S, cfg)
        return dict(zip(seeds, pol.metrics[road], strict=True))

    return runs


def causal_law(law: str, cfg: dict[str, Any]) -> Runs:
    """The metrics per seed of ``law`` at the config's gains on one road class."""

    def runs(road: str, seeds: tuple[int, ...]) -> dict[int, dict[str, float]]:
        run = rollout_law if law == "lqr-rollout" else functools.partial(simulate, law)
        return {s: run(road_class=road, duration_s=DURATION_S, seed=s, config=cfg).metrics for s in seeds}

    return runs


def ratios(runs: Runs, road: str, seeds: tuple[int, ...], cfg: dict[str, Any]) -> list[float]:
    """Body acc / deflection / tire load RMS over passive's, means over ``seeds``."""
    passive = TuningRuns.of(road, seeds, DURATION_S, cfg).passive
    metrics = runs(road, seeds)
    return [float(np.mean([metrics[s][k] / passive[(road, s)][k] for s in seeds])) for k in KEYS]


def matched_gain(
    runs: TuningRuns, start: np.ndarray, deflection: float, tire_load: float, evaluations: int, restarts: int
) -> GainPoint:
    """The searched gain with the least body acc at deflection and tire load no worse than
    the given ratios (the least-penalised point when none is feasible): the comfort search of
    :func:`mrd.tuning.search_linear_gain` with these limits, then ``restarts`` more from the
    best point so far (Nelder-Mead stalls on the penalty's kink)."""
    limits = (deflection, tire_load)

    def inside(p: GainPoint) -> bool:
        return p.worst_relative_deflection <= deflection and p.worst_relative_tire_load <= tire_load

    def key(p: GainPoint) -> tuple[bool, float]:
        return (
            not inside(p),
            p.relative_body_acc
            if inside(p)
            else max(p.worst_relative_deflection - deflection, p.worst_relative_tire_load - tire_load),
        )

    score = functools.partial(runs.score, "linear-clipped")
    best: GainPoint | None = None
    for _ in range(1 + restarts):
        pts = search_linear_gain(score, start, "comfort", evaluations, limits=limits)
        best = min([*pts, *([best] if best else [])], key=key)
        start = np.array([best.gains[k] for k in LINEAR_GAIN_KEYS])
    assert best is not None
    return best


def main(students: list[Path], laws: list[str], roads: str, evaluations: int, restarts: int) -> None:
    cfg = config({})
    start = np.array([float(cfg["control"][k]) for k in LINEAR_GAIN_KEYS])
    named = [(str(d), student(d, cfg)) for d in students] + [(law, causal_law(law, cfg)) for law in laws]
    for name, runs in named:
        for road in roads:
            tuning = TuningRuns.of(road, TUNING_SEEDS, DURATION_S, cfg)
            on_tuning = ratios(runs, road, TUNING_SEEDS, cfg)
            best = matched_gain(tuning, start, on_tuning[1], on_tuning[2], evaluations, restarts)
            evaluation = TuningRuns.of(road, SEEDS, DURATION_S, cfg)
            law = evaluation.score("linear-clipped", best.gains)
            own = ratios(runs, road, SEEDS, cfg)
            tuned = [best.relative_body_acc, best.worst_relative_deflection, best.worst_relative_tire_load]
            print(
                json.dumps(
                    {
                        "run": name,
                        "road": road,
                        "run_on_tuning_roads": [round(v, 4) for v in on_tuning],
                        "matched_on_tuning_roads": [round(v, 4) for v in tuned],
                        "gain": [round(best.gains[k], 1) for k in LINEAR_GAIN_KEYS],
                        "run_on_evaluation_roads": [round(v, 4) for v in own],
                        "matched_on_evaluation_roads": [
                            round(v, 4)
                            for v in (
                                law.relative_body_acc,
                                law.worst_relative_deflection,
                                law.worst_relative_tire_load,
                            )
                        ],
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("--student", type=Path, action="append", default=[], help="a trained run's directory")
    cli.add_argument("--law", action="append", default=[], help="a causal law at the default gains (lqr-rollout)")
    cli.add_argument("--roads", default="BCD", help="road classes (default BCD)")
    cli.add_argument("--evaluations", type=int, default=300, help="closed-loop runs per search (default 300)")
    cli.add_argument("--restarts", type=int, default=2, help="searches from the best point so far (default 2)")
    args = cli.parse_args()
    main(args.student, args.law, args.roads, args.evaluations, args.restarts)
