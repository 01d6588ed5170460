"""The clipped linear law with a searched gain, ``linear-clipped``, against the clipped LQR
(docs/results.md, twenty-fifth round).

It tunes ``lqr-clipped`` (the grid of :data:`mrd.tuning.GAIN_GRIDS`) and ``linear-clipped``
(the direct search of :func:`mrd.tuning.search_linear_gain`, from the tuned LQR point of each
objective) as ``mrd reproduce`` does, on the tuning roads (C and D, seeds 101-102 x 30 s, the
agents' 5 ms), and prints each tuned point. With ``--starts N`` it also runs the comfort search
from N random gains (each entry of the LQR's comfort gain times ``1 + U(-0.5, 0.8)``, numpy
seed 0), to see whether the search finds one optimum or several.

Then it runs the tuned laws, and with ``--rollout`` ``lqr-rollout`` at the comfort weights on
each base law (``[control] rollout_base_law``: the comfort ``lqr-clipped`` and ``linear-clipped``), on
road seeds 201-202 x 30 s of classes B, C and D (the roads of ``rollout_settings.py``) and
prints each one's body acc / deflection / tire load RMS as ratios to the passive car on the
same roads, means over the seeds, one JSON line per law. ``--student DIR`` (repeatable) adds a
trained model's run on the same roads (``DIR/model.zip``; needs the training extra).

Usage::

    python docs/experiments/linear_gain_search.py --starts 12
    python docs/experiments/linear_gain_search.py --student runs/lag0/defaults_seed1 --rollout

About 1 CPU-min for the tuning, 8 s per random start, 5 CPU-min per rollout law.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from mrd import _core
from mrd.tuning import (
    LINEAR_GAIN_KEYS,
    OBJECTIVES,
    TUNING_ROADS,
    TUNING_SEEDS,
    TuningRuns,
    search_linear_gain,
    tune_baselines,
)
from rollout_settings import DURATION_S, ROADS, SEEDS, config  # the sibling scripts, on the path when run as one
from student_departure_weight import law_runs, ratios

LAWS = ("lqr-clipped", "linear-clipped")


def main(starts: int, rollout: bool, students: list[Path]) -> None:
    cfg = config({})
    tuning = tune_baselines(laws=LAWS, config=cfg, progress=True)
    for law in LAWS:
        for objective in OBJECTIVES:
            gains = tuning.best[objective].get(law)
            if gains is None:
                print(json.dumps({"law": f"{law}@{objective}", "tuned": None}))
                continue
            (p,) = [p for p in tuning.points[law] if p.gains == gains]
            tuned = [p.relative_body_acc, p.worst_relative_deflection, p.worst_relative_tire_load, p.mean_reward]
            print(json.dumps({"law": f"{law}@{objective}", "gains": gains, "tuned": [round(v, 4) for v in tuned]}))
    if starts:
        comfort = tuning.config_for("lqr-clipped", "comfort", cfg)
        lqr = np.array(_core.lqr_gain(comfort))
        tuning_runs = TuningRuns.of(TUNING_ROADS, TUNING_SEEDS, 30.0, cfg)
        rng = np.random.default_rng(0)
        for _ in range(starts):
            start = lqr * (1.0 + rng.uniform(-0.5, 0.8, len(lqr)))
            pts = search_linear_gain(lambda g: tuning_runs.score("linear-clipped", g), start, "comfort")
            best = min(pts, key=lambda p: p.relative_body_acc)
            gain = [round(best.gains[key], 1) for key in LINEAR_GAIN_KEYS]
            print(
                json.dumps(
                    {"start": start.round(1).tolist(), "gain": gain, "body_acc": round(best.relative_body_acc, 4)}
                )
            )
    passive = law_runs("passive", config({}))

    def show(name: str, got: dict) -> None:
        print(json.dumps({"law": name, **ratios(got, passive)}), flush=True)

    for law in LAWS:
        for objective in OBJECTIVES:
            if law in tuning.best[objective]:
                show(f"{law}@{objective}", law_runs(law, tuning.config_for(law, objective, cfg)))
    if rollout:
        comfort = tuning.config_for("linear-clipped", "comfort", tuning.config_for("lqr-clipped", "comfort", cfg))
        for base in ("lqr-clipped", "linear-clipped"):
            comfort["control"]["rollout_base_law"] = base
            show(f"lqr-rollout@comfort on {base}", law_runs("lqr-rollout", comfort))
    for directory in students:
        from mrd.evaluate import run_policy, torch_predictor

        pol = run_policy(torch_predictor(directory / "model.zip"), list(ROADS), list(SEEDS), DURATION_S, cfg)
        got = {(road, s): m for road in ROADS for s, m in zip(SEEDS, pol.metrics[road], strict=True)}
        show(f"student {directory}", got)


if __name__ == "__main__":
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("--starts", type=int, default=0, help="random starts of the comfort search (default 0)")
    cli.add_argument("--rollout", action="store_true", help="also run lqr-rollout@comfort (slow)")
    cli.add_argument("--student", type=Path, action="append", default=[], help="a trained run's directory")
    args = cli.parse_args()
    main(args.starts, args.rollout, args.student)
