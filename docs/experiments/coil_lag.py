"""The causal laws, and optionally a student of ``lqr-rollout``, with a lag in the damper's coil
(docs/results.md, twenty-first round).

``[damper] current_lag_s`` (0 by default) makes the current the damper feels follow the
commanded one with a first-order lag; MODEL.md cites 10-20 ms for real MR dampers. The
classical laws command the current for the force they want now, so a lag costs them; the
rollout law simulates the lag with the rest of the plant, so it can plan around it.

For each lag it runs, on road seeds 201-202 x 30 s of classes B, C and D at the agents' 5 ms
(the roads of ``rollout_settings.py``): ``skyhook-passive`` at its default gains,
``lqr-clipped`` over a grid of its weights (w_a = 1), and ``lqr-rollout`` (the defaults: look
on, terminal charge 1) at the weightings given with ``--rollout``. Each law's body acc /
deflection / tire load RMS is printed as ratios to the passive car on the same roads (means
over the seeds), one JSON line per law. For each rollout law it then prints, per road, the
clipped-LQR points it is no worse than in deflection and tire load, and the least body acc
among them (none: every clipped point has less deflection or tire load).

With ``--train DIR`` it also trains, per lag, one student with ``mrd train``'s default recipe
(DAgger of ``lqr-rollout``, then one PPO update; training seed 1) on the lagged plant into
``DIR/lag<ms>/`` (``DIR/lag<ms>_<kind>/`` with ``--observation KIND``, e.g.
``paper+current+wheel_acc+coil_current``), unless it is already there, and runs it on the same
roads.

Usage (``--train`` needs the training extra)::

    python docs/experiments/coil_lag.py --lags 0.01 --rollout '[[0.1, 0.0, 0.01], [0.1, 0.1, 0.01]]'
    python docs/experiments/coil_lag.py --lags 0,0.01 --train runs/lag --no-grid

About 1 CPU-min for the grid, 4 CPU-min per rollout law and 10 min of 2 cores per student.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any

from mrd.evaluate import evaluation_config, run_policy, torch_predictor
from rollout_settings import DURATION_S, ROADS, SEEDS, config  # the sibling scripts, on the path when run as one
from second_weighting_reach import WEIGHT_KEYS, floats
from student_departure_weight import law_runs, ratios, train_with


def lagged(lag_s: float, control: dict[str, Any]) -> dict[str, Any]:
    cfg = config(control)
    cfg["damper"]["current_lag_s"] = lag_s
    return cfg


def student(out: Path, lag_s: float, observation: str | None) -> dict[tuple[str, int], dict[str, float]]:
    """Trains (unless done) and runs one student on the plant with the lag (and the
    ``[env] observation`` kind, when given)."""
    env = "" if observation is None else f"[env]\nobservation = {json.dumps(observation)}\n"
    model = train_with(out, f"[damper]\ncurrent_lag_s = {lag_s!r}\n{env}", seed=1)
    cfg = evaluation_config([model])
    pol = run_policy(torch_predictor(model), list(ROADS), list(SEEDS), DURATION_S, cfg)
    return {(road, s): m for road in ROADS for s, m in zip(SEEDS, pol.metrics[road], strict=True)}


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("--lags", type=floats, default=[0.01], help="coil lags, s (0: none)")
    cli.add_argument("--w-x", type=floats, default=[0.01, 0.03, 0.1], help="deflection weights of the grid")
    cli.add_argument("--w-t", type=floats, default=[0.0, 0.03, 0.1, 0.3, 1.0], help="tire-load weights")
    cli.add_argument("--w-u", type=floats, default=[0.001, 0.01, 0.1], help="damper-force weights")
    cli.add_argument("--no-grid", action="store_true", help="skip the clipped-LQR grid")
    cli.add_argument("--rollout", default="[]", help="JSON list of [w_x, w_t, w_u] for lqr-rollout")
    cli.add_argument("--train", type=Path, help="also train and run one student per lag under this directory")
    cli.add_argument("--observation", help="the students' [env] observation kind (default: mrd train's)")
    args = cli.parse_args()
    for lag in args.lags:
        passive = law_runs("passive", lagged(lag, {}))

        def line(law: str, control: dict[str, Any], lag: float = lag, passive: Any = passive) -> dict[str, Any]:
            row = {"lag_s": lag, "law": law, "control": control, **ratios(law_runs(law, lagged(lag, control)), passive)}
            print(json.dumps(row), flush=True)
            return row

        line("skyhook-passive", {})
        grid = [] if args.no_grid else itertools.product(args.w_x, args.w_t, args.w_u)
        clipped = [line("lqr-clipped", dict(zip(WEIGHT_KEYS, w, strict=True))) for w in grid]
        for w in json.loads(args.rollout):
            got = line("lqr-rollout", dict(zip(WEIGHT_KEYS, w, strict=True)))
            against: dict[str, Any] = {}
            for road in ROADS:
                worse = [c for c in clipped if c[road][1] >= got[road][1] and c[road][2] >= got[road][2]]
                best = min(worse, key=lambda c: c[road][0]) if worse else None
                against[road] = None if best is None else {"control": best["control"], "ratios": best[road]}
            print(json.dumps({"lag_s": lag, "rollout": w, "least clipped body acc it is no worse than": against}))
        if args.train is not None:
            name = f"lag{1000 * lag:g}" + ("" if args.observation is None else f"_{args.observation}")
            taught = student(args.train / name, lag, args.observation)
            row = {"lag_s": lag, "law": "student", "observation": args.observation, **ratios(taught, passive)}
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
