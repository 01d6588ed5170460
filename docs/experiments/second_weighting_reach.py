"""How comfortable a causal law through the MR damper gets while it stays below passive in
deflection and tire load on every road (docs/results.md, twentieth round): the ceiling the
second-weighting target (body acc <= -10 % with the other two below passive, on B, C and D)
meets.

It runs ``lqr-clipped`` over a grid of its ``[control]`` weights (w_a = 1; w_x, w_t, w_u from
the options), and ``lqr-rollout`` (the look on, as ``mrd reproduce`` runs it) at the weights
given with ``--rollout``, on the roads of ``rollout_settings.py`` (road seeds 201-202 x 30 s of
classes B, C and D at the agents' 5 ms). It prints one JSON line per law, its body acc /
deflection / tire load RMS as ratios to the passive car on the same roads (means over the
seeds), and last the most comfortable law below passive in deflection and tire load on each
road and on every road at once.

Usage::

    python docs/experiments/second_weighting_reach.py --w-x 0.01,0.03,0.1 --w-t 0.8,1,1.2 \\
        --w-u 0.001,0.01,0.05 --rollout '[[0.03, 1.0, 0.01, 0.0]]'

About 2 CPU s per clipped LQR and 4 CPU-min per rollout law (a `--rollout` entry is
w_x, w_t, w_u and the terminal charge ω; ``--set '{"rollout_horizon_s": 0.5}'`` changes
another setting of every rollout law).
"""

from __future__ import annotations

import argparse
import itertools
import json
from typing import Any

import numpy as np
from rollout_settings import KEYS, ROADS, SEEDS, config, runs  # the sibling script, on the path when run as one

WEIGHT_KEYS = ("lqr_deflection_weight", "lqr_tire_load_weight", "lqr_force_weight")


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def most_comfortable_below_passive(laws: list[dict[str, Any]]) -> dict[str, Any]:
    """Per road, the law with the least body acc among those below passive in deflection and
    tire load there (``law[road]`` holds the three ratios), and under ``"every road"`` the one
    below passive on every road whose worst road has the least body acc; None where no law is."""

    def below(law: dict[str, Any], road: str) -> bool:
        return law[road][1] < 1.0 and law[road][2] < 1.0

    best: dict[str, Any] = {}
    for road in ROADS:
        ok = [law for law in laws if below(law, road)]
        best[road] = min(ok, key=lambda law: law[road][0]) if ok else None
    every = [law for law in laws if all(below(law, r) for r in ROADS)]
    best["every road"] = min(every, key=lambda law: max(law[r][0] for r in ROADS)) if every else None
    return best


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("--w-x", type=floats, default=[0.01, 0.03, 0.1], help="deflection weights")
    cli.add_argument("--w-t", type=floats, default=[0.8, 1.0, 1.2, 1.5, 2.0], help="tire-load weights")
    cli.add_argument("--w-u", type=floats, default=[0.001, 0.01, 0.05], help="damper-force weights")
    cli.add_argument("--rollout", default="[]", help="JSON list of [w_x, w_t, w_u, omega] for lqr-rollout")
    cli.add_argument("--set", default="{}", help="other [control] keys of every lqr-rollout law, as JSON")
    args = cli.parse_args()
    passive = runs("passive", config({}))

    def ratios(control: dict[str, Any], law: str) -> dict[str, list[float]]:
        got = runs(law, config(control))
        return {
            road: [
                round(float(np.mean([got[(road, s)].metrics[k] / passive[(road, s)].metrics[k] for s in SEEDS])), 4)
                for k in KEYS
            ]
            for road in ROADS
        }

    laws: list[dict[str, Any]] = []
    for w in itertools.product(args.w_x, args.w_t, args.w_u):
        control = dict(zip(WEIGHT_KEYS, w, strict=True))
        laws.append({"law": "lqr-clipped", "control": control, **ratios(control, "lqr-clipped")})
        print(json.dumps(laws[-1]), flush=True)
    for *w, omega in json.loads(args.rollout):
        control = {**dict(zip(WEIGHT_KEYS, w, strict=True)), "rollout_terminal_weight": omega, **json.loads(args.set)}
        laws.append({"law": "lqr-rollout", "control": control, **ratios(control, "lqr-rollout")})
        print(json.dumps(laws[-1]), flush=True)

    best = most_comfortable_below_passive(laws)
    print(json.dumps({"most comfortable below passive in deflection and tire load": best}), flush=True)


if __name__ == "__main__":
    main()
