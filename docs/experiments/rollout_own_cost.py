"""Does ``lqr-rollout`` lower its own cost in closed loop? (docs/results.md, seventeenth round).

For the comfort and the all-better weightings of the clipped LQR it runs ``lqr-clipped`` and
``lqr-rollout`` (no charge beyond the horizon) on road seeds 201-202 x 30 s of classes B, C and
D at the agents' 5 ms, and prints the closed loop's LQR cost, the sum of each weight times the
RMS value squared over its scale squared (damper force included: the mean stage cost of
``mrd_core::rollout``), for both laws, mean over the seeds, one JSON line per road.

Usage::

    python docs/experiments/rollout_own_cost.py
    python docs/experiments/rollout_own_cost.py '{"rollout_samples": 32}' all-better:C

The optional first argument overrides ``[control]`` keys of both laws (JSON); the second
restricts the run to one weighting and some road classes. About 10 CPU-min for the whole run.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import numpy as np
from mrd.simulate import rollout_law, simulate
from rollout_settings import config, lqr_cost  # the sibling script, on the path when run as one

WEIGHTINGS: dict[str, dict[str, float]] = {
    "all-better": {"lqr_tire_load_weight": 1.0, "lqr_force_weight": 0.1},
    "comfort": {},
}


def main(overrides: dict[str, Any], only: str | None) -> None:
    wanted, roads = only.split(":") if only else (None, "BCD")
    for name, weights in WEIGHTINGS.items():
        if wanted is not None and name != wanted:
            continue
        cfg = config({**weights, **overrides})
        for road in roads:
            rows = []
            for seed in (201, 202):
                a = simulate("lqr-clipped", road_class=road, duration_s=30.0, seed=seed, config=cfg).metrics
                b = rollout_law(road_class=road, duration_s=30.0, seed=seed, config=cfg).metrics
                rows.append(
                    [
                        lqr_cost(a, cfg["control"]),
                        lqr_cost(b, cfg["control"]),
                        a["rms_damper_force_n"],
                        b["rms_damper_force_n"],
                    ]
                )
            clipped, rollout, f_clipped, f_rollout = np.mean(rows, axis=0)
            row = {"weighting": name, "road": road, "control": overrides, "lqr_cost_clipped": round(float(clipped), 4)}
            row |= {"lqr_cost_rollout": round(float(rollout), 4), "ratio": round(float(rollout / clipped), 4)}
            row |= {
                "force_rms_clipped_n": round(float(f_clipped), 1),
                "force_rms_rollout_n": round(float(f_rollout), 1),
            }
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main(json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}, sys.argv[2] if len(sys.argv) > 2 else None)
