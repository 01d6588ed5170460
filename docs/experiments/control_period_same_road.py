"""The decision period's own effect on the causal laws, on one road (docs/results.md,
twenty-first round).

The seeded ISO road is sampled at the control period (``[road]``, docs/model.md): a run at
2.5 ms drives on another realisation, with more content at high frequencies, than one at 5 ms
from the same seed. So comparing periods with ``mrd sweep`` or ``mrd simulate`` changes the
road as well. This script holds the road: it generates each road seed once, sampled at the
coarsest period asked for, and replays that piecewise-linear profile at every period
(``simulate(road_samples_m=...)``; at a finer period the samples lie on the same lines, so
the car sees exactly the same input).

On road seeds 201-202 x 30 s of classes B, C and D (the roads of ``rollout_settings.py``) it
runs ``lqr-clipped`` over a grid of its ``[control]`` weights (w_a = 1) at each period, and
prints one JSON line per law and period, with its body acc / deflection / tire load RMS as
ratios to the passive car on the same road and period (means over the seeds). Last, per
period, it prints the most comfortable weighting below passive in deflection and tire load
on each road and on every road at once (the second weighting's target asks for <= 0.90 there).

Usage::

    python docs/experiments/control_period_same_road.py --periods 0.005,0.0025,0.002,0.001
    python docs/experiments/control_period_same_road.py --periods 0.01,0.005 --laws lqr-clipped,skyhook-passive,skyhook

About 2 CPU s per law, period and weighting.
"""

from __future__ import annotations

import argparse
import itertools
import json
from typing import Any

import numpy as np
from mrd import _core, default_config
from mrd.road import resample, road_profile
from mrd.simulate import simulate
from rollout_settings import DURATION_S, KEYS, ROADS, SEEDS  # the sibling scripts, on the path when run as one
from second_weighting_reach import WEIGHT_KEYS, most_comfortable_below_passive

SPEED_MPS = 20.0


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def config(period_s: float, control: dict[str, Any]) -> dict[str, Any]:
    cfg = default_config()
    cfg["sim"].update(control_period_s=period_s, substeps=_core.substeps_for_period(period_s))
    cfg["control"].update(control)
    return cfg


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("--periods", type=floats, default=[0.005, 0.0025, 0.002, 0.001], help="control periods, s")
    cli.add_argument("--w-x", type=floats, default=[0.01, 0.03, 0.1], help="deflection weights")
    cli.add_argument("--w-t", type=floats, default=[0.8, 1.0, 1.2], help="tire-load weights")
    cli.add_argument("--w-u", type=floats, default=[0.001, 0.01, 0.05], help="damper-force weights")
    cli.add_argument("--laws", default="lqr-clipped", help="comma-separated laws of `mrd simulate`")
    args = cli.parse_args()
    coarsest = max(args.periods)
    # Warm-up (1 s by default) and the run, with a margin the replay does not reach.
    length_s = DURATION_S + float(default_config()["sim"]["warmup_s"]) + 1.0
    profiles = {(road, s): road_profile(road, SPEED_MPS, length_s, s, coarsest) for road in ROADS for s in SEEDS}
    for period in args.periods:
        replay = {key: resample(t, z, period, length_s - 0.5) for key, (t, z) in profiles.items()}

        def run(law: str, control: dict[str, Any], period: float = period, replay: Any = replay) -> dict:
            cfg = config(period, control)
            return {
                key: simulate(law, road_samples_m=z, duration_s=DURATION_S, seed=key[1], config=cfg).metrics
                for key, z in replay.items()
            }

        passive = run("passive", {})
        laws: list[dict[str, Any]] = []
        for law in args.laws.split(","):
            grid = itertools.product(args.w_x, args.w_t, args.w_u) if law.startswith("lqr") else [()]
            for w in grid:
                control = dict(zip(WEIGHT_KEYS, w, strict=True)) if w else {}
                got = run(law, control)
                ratios = {
                    road: [
                        round(float(np.mean([got[(road, s)][k] / passive[(road, s)][k] for s in SEEDS])), 4)
                        for k in KEYS
                    ]
                    for road in ROADS
                }
                laws.append({"period_s": period, "law": law, "control": control, **ratios})
                print(json.dumps(laws[-1]), flush=True)

        best = {"period_s": period, **most_comfortable_below_passive(laws)}
        print(json.dumps({"most comfortable below passive in deflection and tire load": best}), flush=True)


if __name__ == "__main__":
    main()
