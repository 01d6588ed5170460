"""Whether a history of the student's inputs predicts ``lqr-rollout``'s levels under a coil lag
better than the present inputs do (docs/results.md, twenty-second round).

The teacher drives ``--envs`` training envs (``[damper] current_lag_s = --lag``, the seven-input
observation ``paper+current+wheel_acc+coil_current``, batch seed 4242) for ``--steps``
decisions. Every state is labelled with the teacher's level and whether it departs from its base
law's (the clipped LQR's). Two students of the paper's 64 x 3 network are fitted offline to the
first four fifths of the labels (in time order, by the cross-entropy of ``mrd.imitation`` with
the departure weight 3, 40 epochs, inputs standardised): one on the present inputs, one on them
and the ``--history`` inputs before (repeated at an episode's start). Printed as one JSON line:
each student's agreement with the teacher on its training labels and on the held-out fifth, on
the held-out states where the teacher departs and where it keeps its base law's level, and its
mean level minus the teacher's where it departs.

Usage::

    python docs/experiments/student_history.py --steps 2500 --history 2

About 7 min of 2 cores for the labels (40 000 at the defaults) and 2 min per fit.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from mrd.config import default_config
from mrd.sb3 import RustVecEnv

OBSERVATION = "paper+current+wheel_acc+coil_current"
DEPARTURE_WEIGHT = 3.0
EPOCHS = 40


def labels(lag_s: float, envs: int, steps: int, history: int) -> tuple[npt.NDArray[Any], ...]:
    """The inputs with their history (``(steps * envs, 7 * (history + 1))``, present first), the
    teacher's levels and whether it departs, in time order."""
    cfg = default_config()
    cfg["damper"]["current_lag_s"] = lag_s
    cfg["env"]["observation"] = OBSERVATION
    env = RustVecEnv(envs, config=cfg, seed=4242)
    obs = env.reset()
    past = [obs.copy() for _ in range(history)]
    rows, levels, departs = [], [], []
    for _ in range(steps):
        teacher = env.batch.teacher_levels("lqr-rollout")
        rows.append(np.concatenate([obs, *past], axis=1))
        levels.append(teacher)
        departs.append(teacher != env.batch.teacher_levels("lqr-clipped"))
        past = [obs.copy(), *past[:-1]] if history else []
        obs, _, done, _ = env.step(teacher)
        for p in past:
            p[done] = obs[done]
    return np.concatenate(rows), np.concatenate(levels), np.concatenate(departs)


def fit(x_raw: npt.NDArray[Any], y: npt.NDArray[Any], away: npt.NDArray[Any]) -> dict[str, float]:
    """A 64 x 3 student fitted to the first four fifths; its agreements (module docs)."""
    torch.manual_seed(0)
    split = int(0.8 * len(y))
    mean, std = x_raw[:split].mean(axis=0), x_raw[:split].std(axis=0) + 1e-8
    x = torch.as_tensor((x_raw - mean) / std, dtype=torch.float32)
    target = torch.as_tensor(y)
    layers: list[torch.nn.Module] = []
    width = x.shape[1]
    for _ in range(3):
        layers += [torch.nn.Linear(width, 64), torch.nn.ReLU()]
        width = 64
    net = torch.nn.Sequential(*layers, torch.nn.Linear(width, 16))
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    weight = torch.as_tensor(np.where(away, DEPARTURE_WEIGHT, 1.0), dtype=torch.float32)
    rng = np.random.default_rng(0)
    for _ in range(EPOCHS):
        for chunk in np.array_split(rng.permutation(split), max(1, split // 1024)):
            idx = torch.as_tensor(chunk)
            each = torch.nn.functional.cross_entropy(net(x[idx]), target[idx], reduction="none")
            loss = (weight[idx] * each).sum() / weight[idx].sum()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        picks = net(x).argmax(dim=1).numpy()
    hit = picks == y
    test = np.arange(len(y)) >= split
    return {
        "train": round(float(hit[~test].mean()), 4),
        "held_out": round(float(hit[test].mean()), 4),
        "held_out_where_teacher_departs": round(float(hit[test & away].mean()), 4),
        "held_out_elsewhere": round(float(hit[test & ~away].mean()), 4),
        "held_out_student_minus_teacher_where_it_departs": round(float((picks - y)[test & away].mean()), 3),
    }


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_argument("--lag", type=float, default=0.01, help="coil lag, s")
    cli.add_argument("--envs", type=int, default=16, help="envs driven by the teacher")
    cli.add_argument("--steps", type=int, default=2500, help="decisions per env")
    cli.add_argument("--history", type=int, default=2, help="past inputs the second student also sees")
    args = cli.parse_args()
    if args.history < 1 or args.steps < 10 or args.envs < 1:
        cli.error("--history >= 1, --steps >= 10 and --envs >= 1")
    torch.set_num_threads(1)
    x, y, away = labels(args.lag, args.envs, args.steps, args.history)
    n_now = x.shape[1] // (args.history + 1)
    print(
        json.dumps(
            {
                "lag_s": args.lag,
                "labels": len(y),
                "teacher_departs": round(float(away.mean()), 4),
                "present": fit(x[:, :n_now], y, away),
                f"present_and_{args.history}_before": fit(x, y, away),
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()
