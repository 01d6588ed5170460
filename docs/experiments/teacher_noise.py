"""How much of ``lqr-rollout``'s choice is the road futures it happened to draw
(docs/results.md, twenty-third round).

The rollout law picks a level by simulating every candidate over a few sampled road futures, so
at one state another draw of futures (``[control] rollout_seed``) can pick another level. Two
measurements, at the agents' 5 ms on training envs of B, C and D roads (``[damper]
current_lag_s = --lag``, the seven-input observation ``paper+current+wheel_acc+coil_current``):

- ``agreement``: ``--draws`` copies of the teacher, each with its own ``rollout_seed``, are asked
  at the same states (``--envs`` envs, batch seed 4242, driven by the first copy for
  ``--steps`` decisions). Printed: how often another copy picks the first copy's level, overall,
  where the first copy departs from its base law (the clipped LQR) and elsewhere. A student
  cannot agree with one copy more often than the copies agree with each other, except by
  chance.
- ``closed-loop`` (``--rules``): the same ``--envs`` episodes (batch seed 777, 5 s each) driven
  by the base law, by one copy (``teacher``) and by the nearest level to the mean current of
  ``--draws`` copies (``mean``: ``mrd.imitation.draws_labels``, the labels of ``[train]
  warm_start_teacher_draws``) or their median level (``median``). Printed: each rule's body
  acc / deflection / tire load RMS as a ratio to the base law's on the same episode, the mean
  over the episodes of each road class.

Usage::

    python docs/experiments/teacher_noise.py agreement --lag 0.01 --envs 16 --steps 300 --draws 3
    python docs/experiments/teacher_noise.py closed-loop --lag 0.01 --envs 16 --draws 3

About 2 min of 2 cores for the agreement and 2 min per draw and rule for the closed loop at
these sizes.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
import numpy.typing as npt
from mrd.config import default_config
from mrd.imitation import draws_labels
from mrd.sb3 import RustVecEnv

OBSERVATION = "paper+current+wheel_acc+coil_current"
KEYS = ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n")


def copies(lag_s: float, envs: int, draws: int, seed: int) -> list[RustVecEnv]:
    """``draws`` batches of the same envs whose teachers draw other road futures."""
    out = []
    for k in range(draws):
        cfg = default_config()
        cfg["sim"].update(control_period_s=0.005, substeps=10)
        cfg["damper"]["current_lag_s"] = lag_s
        cfg["env"]["observation"] = OBSERVATION
        cfg["control"]["rollout_seed"] = k
        env = RustVecEnv(envs, config=cfg, seed=seed)
        env.reset()
        out.append(env)
    return out


def agreement(lag_s: float, envs: int, steps: int, draws: int) -> dict[str, Any]:
    runs = copies(lag_s, envs, draws, 4242)
    first, others, base = [], [], []
    for _ in range(steps):
        levels = [r.batch.teacher_levels("lqr-rollout") for r in runs]
        first.append(levels[0])
        others.append(np.stack(levels[1:]))
        base.append(runs[0].batch.teacher_levels("lqr-clipped"))
        for r in runs:  # every copy in the same state: the first copy drives
            r.step(levels[0])
    a, b, o = np.concatenate(first), np.concatenate(base), np.concatenate(others, axis=1)
    away = a != b
    return {
        "measure": "agreement",
        "lag_s": lag_s,
        "labels": int(a.size),
        "teacher_departs": round(float(away.mean()), 4),
        "copies_agree": round(float((o == a).mean()), 4),
        "copies_agree_where_it_departs": round(float((o[:, away] == a[away]).mean()), 4),
        "copies_agree_elsewhere": round(float((o[:, ~away] == a[~away]).mean()), 4),
        "another_copy_departs_where_it_departs": round(float((o[:, away] != b[away]).mean()), 4),
    }


def act(rule: str, runs: list[RustVecEnv], draws: int) -> npt.NDArray[np.int64]:
    if rule == "base":
        return runs[0].batch.teacher_levels("lqr-clipped")
    if rule == "teacher":
        return runs[0].batch.teacher_levels("lqr-rollout")
    if rule == "mean":  # the labels of [train] warm_start_teacher_draws
        return draws_labels(runs[0].batch, "lqr-rollout", runs[0].config, draws)
    levels = np.stack([r.batch.teacher_levels("lqr-rollout") for r in runs])
    return np.median(levels, axis=0).astype(np.int64)


def closed_loop(lag_s: float, envs: int, draws: int, rule: str) -> list[dict[str, float]]:
    runs = copies(lag_s, envs, draws if rule == "median" else 1, 777)
    done: list[dict[str, Any] | None] = [None] * envs
    while any(s is None for s in done):
        a = act(rule, runs, draws)
        for r in runs:
            _, _, _, infos = r.step(a)
        for i, info in enumerate(infos):
            if done[i] is None and "episode_summary" in info:
                done[i] = info["episode_summary"]
    return [s for s in done if s is not None]


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("measure", choices=("agreement", "closed-loop"))
    cli.add_argument("--lag", type=float, default=0.01, help="[damper] current_lag_s, s (default 0.01)")
    cli.add_argument("--envs", type=int, default=16, help="envs (closed loop: episodes) (default 16)")
    cli.add_argument("--steps", type=int, default=300, help="agreement: decisions (default 300)")
    cli.add_argument("--draws", type=int, default=3, help="copies of the teacher (default 3)")
    cli.add_argument("--rules", default="base,teacher,mean,median", help="closed-loop rules, comma-separated")
    args = cli.parse_args()
    if args.measure == "agreement":
        print(json.dumps(agreement(args.lag, args.envs, args.steps, args.draws)), flush=True)
        return
    rules = args.rules.split(",")
    if "base" not in rules:
        rules.insert(0, "base")
    got = {rule: closed_loop(args.lag, args.envs, args.draws, rule) for rule in rules}
    classes = [s["setup"]["road_class"] for s in got["base"]]
    for rule, summaries in got.items():
        ratio = np.array([[s[k] / b[k] for k in KEYS] for s, b in zip(summaries, got["base"], strict=True)])
        per_class = {
            c: [round(float(v), 4) for v in ratio[[x == c for x in classes]].mean(axis=0)] for c in sorted(set(classes))
        }
        episodes = {str(c): classes.count(c) for c in sorted(set(classes))}
        draws = args.draws if rule in ("mean", "median") else 1
        line = {"measure": "closed-loop", "rule": rule, "draws": draws, "lag_s": args.lag, "episodes": episodes}
        print(json.dumps(line | {"ratios_to_base": per_class}), flush=True)


if __name__ == "__main__":
    main()
