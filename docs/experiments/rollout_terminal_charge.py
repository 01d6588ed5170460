"""``lqr-rollout`` with and without its charge beyond the horizon (docs/results.md, seventeenth round).

For three weightings of the clipped LQR (comfort, the tuned all-better point, the second
imitation's teacher) it runs ``lqr-clipped`` and ``lqr-rollout`` at each terminal weight
(``[control] rollout_terminal_weight``) on road seeds 201-202 x 30 s of classes B, C and D at
the agents' 5 ms, and prints each law's body acc / deflection / tire load RMS as ratios to the
passive car on the same roads (mean over the seeds), one JSON line per law.

Usage::

    python docs/experiments/rollout_terminal_charge.py 0,1

About 25 CPU-min with two terminal weights (the rollout law is slow by design).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
from mrd import default_config
from mrd.simulate import rollout_law, simulate

ROADS = "BCD"
SEEDS = (201, 202)
DURATION_S = 30.0
WEIGHTINGS: dict[str, dict[str, float]] = {
    "comfort": {},
    "all-better": {"lqr_tire_load_weight": 1.0, "lqr_force_weight": 0.1},
    "a2-teacher": {"lqr_tire_load_weight": 0.8, "lqr_force_weight": 0.01},
}
KEYS = ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n")


def config(control: dict[str, float]) -> dict[str, Any]:
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=10)
    cfg["control"].update(control)
    return cfg


def main(terminal_weights: list[float]) -> None:
    passive = {
        (road, seed): simulate("passive", road_class=road, duration_s=DURATION_S, seed=seed, config=config({})).metrics
        for road in ROADS
        for seed in SEEDS
    }

    def ratios(run: Callable[..., Any], cfg: dict[str, Any]) -> dict[str, list[float]]:
        out = {}
        for road in ROADS:
            rows = []
            for seed in SEEDS:
                m = run(road_class=road, duration_s=DURATION_S, seed=seed, config=cfg).metrics
                rows.append([m[k] / passive[(road, seed)][k] for k in KEYS])
            out[road] = [round(float(v), 4) for v in np.mean(rows, axis=0)]
        return out

    for name, weights in WEIGHTINGS.items():
        clipped = ratios(lambda **k: simulate("lqr-clipped", **k), config(weights))
        print(json.dumps({"law": f"lqr-clipped@{name}", "ratios": clipped}), flush=True)
        for omega in terminal_weights:
            cfg = config({**weights, "rollout_terminal_weight": omega})
            row = {"law": f"lqr-rollout@{name}", "terminal_weight": omega, "ratios": ratios(rollout_law, cfg)}
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main([float(x) for x in (sys.argv[1] if len(sys.argv) > 1 else "0,1").split(",")])
