"""Imitation students of ``lqr-rollout`` at several ``[train] warm_start_departure_weight``
values (docs/results.md, nineteenth round).

Each value trains one student with ``mrd train``'s default recipe (DAgger of the rollout law,
then one PPO update) at the given training seed, into ``OUT/w<value>/``, unless that run is
already there. Every student, ``lqr-clipped`` and ``lqr-rollout`` (optional: it is the slow
one) are then run on road seeds 201-202 x 30 s of classes B, C and D, the roads of
``rollout_settings.py``, and each law's body acc / deflection / tire load RMS as ratios to the
passive car on the same roads (means over the seeds) is printed as one JSON line, with the
student's warm-start figures (its share of departing labels, its agreement with the teacher).

Usage (the training extra installed)::

    python docs/experiments/student_departure_weight.py 1,3 --out runs/departure --rollout

About 4 min of 2 cores per student, and 4 CPU-min for the rollout law.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from mrd.cli import main
from mrd.evaluate import evaluation_config, run_policy, torch_predictor
from mrd.io import atomic_write_text
from rollout_settings import DURATION_S, KEYS, ROADS, SEEDS, runs  # the sibling script, on the path when run as one


def train_with(out: Path, config_text: str, seed: int) -> Path:
    """``mrd train`` at ``seed`` into ``out`` with the config file ``config_text`` (written
    beside ``out``), unless ``out`` already holds a model; its ``model.zip``."""
    if not (out / "model.zip").is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        cfg = out.parent / f"{out.name}.toml"
        atomic_write_text(cfg, config_text)
        code = main(["train", "--seed", str(seed), "--out", str(out), "--config", str(cfg), "--quiet"])
        if code != 0:
            raise SystemExit(f"mrd train for {out} exited with {code}")
    return out / "model.zip"


def train(out: Path, weight: float, seed: int) -> Path:
    return train_with(out, f"[train]\nwarm_start_departure_weight = {weight!r}\n", seed)


def ratios(metrics: dict[tuple[str, int], dict[str, float]], passive: dict) -> dict[str, list[float]]:
    return {
        road: [round(float(np.mean([metrics[(road, s)][k] / passive[(road, s)][k] for s in SEEDS])), 4) for k in KEYS]
        for road in ROADS
    }


def law_runs(law: str, cfg: dict[str, Any]) -> dict[tuple[str, int], dict[str, float]]:
    return {pair: r.metrics for pair, r in runs(law, cfg).items()}


def run() -> None:
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("weights", help="comma-separated departure weights, e.g. 1,3")
    cli.add_argument("--out", required=True, type=Path, help="directory of the students' runs")
    cli.add_argument("--seed", type=int, default=1, help="training seed of every student")
    cli.add_argument("--rollout", action="store_true", help="also run the teacher (slow)")
    args = cli.parse_args()
    models = {float(w): train(args.out / f"w{w}", float(w), args.seed) for w in args.weights.split(",")}
    cfg = evaluation_config([next(iter(models.values()))])
    passive = law_runs("passive", cfg)
    for law in ("lqr-clipped", *(["lqr-rollout"] if args.rollout else [])):
        print(json.dumps({"law": law, "ratios": ratios(law_runs(law, cfg), passive)}), flush=True)
    for weight, model in models.items():
        pol = run_policy(torch_predictor(model), list(ROADS), list(SEEDS), DURATION_S, cfg)
        got = {(road, s): m for road in ROADS for s, m in zip(SEEDS, pol.metrics[road], strict=True)}
        ws = json.loads((model.parent / "warm_start.json").read_text())
        print(
            json.dumps(
                {
                    "law": f"student w={weight:g}",
                    "ratios": ratios(got, passive),
                    "departure_share": ws["departure_share"],
                    "student_agreement": ws["student_agreement"],
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    run()
