"""``lqr-rollout`` at several values of one of its ``[control]`` settings (docs/results.md,
seventeenth and eighteenth rounds).

For three weightings of the clipped LQR (comfort, the tuned all-better point, the second
imitation's teacher) it runs ``lqr-clipped`` and ``lqr-rollout`` at each value of the setting
on road seeds 201-202 x 30 s of classes B, C and D at the agents' 5 ms, and prints each law's
body acc / deflection / tire load RMS as ratios to the passive car on the same roads, and its
closed-loop LQR cost (the mean stage cost of ``mrd_core::rollout``, damper force included) as a
ratio to ``lqr-clipped``'s, means over the seeds, one JSON line per law.

Usage::

    python docs/experiments/rollout_settings.py rollout_confirm_samples 0,16 --weighting comfort
    python docs/experiments/rollout_settings.py rollout_terminal_weight 0,1 --set '{"rollout_confirm_samples": 0}'

``--weighting`` keeps one weighting; ``--set`` fixes other ``[control]`` keys of every law
(JSON). About 25 CPU-min for two values and every weighting (the rollout law is slow by
design).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
from mrd import default_config
from mrd.simulate import SimulationResult, rollout_law, simulate

ROADS = "BCD"
SEEDS = (201, 202)
DURATION_S = 30.0
WEIGHTINGS: dict[str, dict[str, float]] = {
    "comfort": {},
    "all-better": {"lqr_tire_load_weight": 1.0, "lqr_force_weight": 0.1},
    "a2-teacher": {"lqr_tire_load_weight": 0.8, "lqr_force_weight": 0.01},
}
KEYS = ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n")
#: The reference scales of the LQR cost (``mrd_core::lqr::OBJECTIVE_SCALES``).
SCALES = {
    "rms_body_acc_mps2": ("lqr_body_acc_weight", 1.400),
    "rms_suspension_deflection_m": ("lqr_deflection_weight", 0.010_87),
    "rms_dynamic_tire_load_n": ("lqr_tire_load_weight", 783.6),
    "rms_damper_force_n": ("lqr_force_weight", 381.0),
}


def config(control: dict[str, Any]) -> dict[str, Any]:
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=10)
    cfg["control"].update(control)
    return cfg


def lqr_cost(metrics: dict[str, float], control: dict[str, Any]) -> float:
    return sum(control[w] * (metrics[k] / s) ** 2 for k, (w, s) in SCALES.items())


def runs(law: str, cfg: dict[str, Any]) -> dict[tuple[str, int], SimulationResult]:
    def one(road: str, seed: int) -> SimulationResult:
        kw: dict[str, Any] = {"road_class": road, "duration_s": DURATION_S, "seed": seed, "config": cfg}
        return rollout_law(**kw) if law == "lqr-rollout" else simulate(law, **kw)

    return {(road, seed): one(road, seed) for road in ROADS for seed in SEEDS}


def main(key: str, values: list[Any], only: str | None, fixed: dict[str, Any]) -> None:
    passive = runs("passive", config({}))

    def summary(got: dict[tuple[str, int], SimulationResult], base: dict[tuple[str, int], SimulationResult]) -> dict:
        ratios, costs = {}, {}
        for road in ROADS:
            rows = [[got[(road, s)].metrics[k] / passive[(road, s)].metrics[k] for k in KEYS] for s in SEEDS]
            ratios[road] = [round(float(v), 4) for v in np.mean(rows, axis=0)]
            own = [lqr_cost(got[(road, s)].metrics, got[(road, s)].config["control"]) for s in SEEDS]
            ref = [lqr_cost(base[(road, s)].metrics, base[(road, s)].config["control"]) for s in SEEDS]
            costs[road] = round(float(np.mean(own) / np.mean(ref)), 4)
        return {"ratios": ratios, "lqr_cost_vs_clipped": costs}

    for name, weights in WEIGHTINGS.items():
        if only is not None and name != only:
            continue
        clipped = runs("lqr-clipped", config({**weights, **fixed}))
        print(json.dumps({"law": f"lqr-clipped@{name}", **summary(clipped, clipped)}), flush=True)
        for value in values:
            got = runs("lqr-rollout", config({**weights, **fixed, key: value}))
            print(json.dumps({"law": f"lqr-rollout@{name}", key: value, **summary(got, clipped)}), flush=True)


def parse(text: str) -> Any:
    """An integer where the text is one, else a float (the schema refuses a float count)."""
    try:
        return int(text)
    except ValueError:
        return float(text)


if __name__ == "__main__":
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("key", help="the [control] key to vary, e.g. rollout_confirm_samples")
    cli.add_argument("values", help="comma-separated values of the key")
    cli.add_argument("--weighting", choices=sorted(WEIGHTINGS), help="run this weighting only")
    cli.add_argument("--set", default="{}", help="other [control] keys of every law, as JSON")
    args = cli.parse_args()
    main(args.key, [parse(x) for x in args.values.split(",")], args.weighting, json.loads(args.set))
