"""Behaviour cloning of a teacher's recorded runs, closed loop (docs/results.md, fourteenth round).

Does the preview bound's choice of current carry over to a controller that sees only the
present? The teacher drives seeded roads; a small network (the agents' 64-64 tanh actor) is
fitted by cross-entropy to the level it chose after every observation (the paper's four
signals and the previous current: the recorded runs have no wheel acceleration); the clone
then drives the evaluation roads of ``mrd reproduce`` (seeds 1-5, 100 s) and its RMS ratios to
passive are printed as JSON. The teachers:

- ``preview:<weighting>``: the non-causal preview-optimal bound (it knows the road ahead);
- ``rollout``: the causal ``lqr-rollout`` law (the whole plant state, the road's statistics).

Usage (the training extra installed)::

    python docs/experiments/clone_a_teacher.py preview:comfort --model runs/quick/agent_a_imitation/model.zip

The model only supplies the evaluation config (its control period, current levels and car).
Plain behavioural cloning, without DAgger: the clone meets states the teacher never visited.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from mrd import _core
from mrd.evaluate import evaluation_config, run_policy
from mrd.pareto import means, ratio_stats
from mrd.simulate import preview_bound, rollout_law, simulate

#: The observed signals (a prefix of ``_core.observation_names()``) and the history key of each.
SIGNALS = ("body_acc_mps2", "body_vel_mps", "wheel_vel_mps", "suspension_deflection_m", "current_a")


def teacher_runs(
    teacher: str, cfg: dict, classes: str, seeds: range, duration_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Observations (scaled like the env's) and the teacher's next level, over every run."""
    levels = np.asarray(cfg["env"]["current_levels_a"])
    scale = np.asarray(_core.observation_scale()[: len(SIGNALS)])
    xs, ys = [], []
    for road in classes:
        for seed in seeds:
            run = {"road_class": road, "duration_s": duration_s, "seed": seed, "config": cfg, "record": True}
            if teacher.startswith("preview:"):
                h = preview_bound(teacher.split(":", 1)[1], **run).history
            elif teacher == "rollout":
                h = rollout_law(**run).history
            else:
                raise SystemExit(f"teacher: {teacher!r} is neither preview:<weighting> nor rollout")
            raw = np.stack([np.asarray(h[s]) for s in SIGNALS], axis=1)
            xs.append((raw[:-1] / scale).astype(np.float32))
            ys.append(np.abs(raw[1:, -1:] - levels[None]).argmin(axis=1))
    return np.concatenate(xs), np.concatenate(ys)


def clone(x: np.ndarray, y: np.ndarray, n_levels: int, epochs: int) -> torch.nn.Module:
    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 64),
        torch.nn.Tanh(),
        torch.nn.Linear(64, 64),
        torch.nn.Tanh(),
        torch.nn.Linear(64, n_levels),
    )
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    xt, yt = torch.as_tensor(x), torch.as_tensor(y)
    rng = np.random.default_rng(0)
    for _ in range(epochs):
        order = rng.permutation(len(y))
        for start in range(0, len(y), 1024):
            idx = torch.as_tensor(order[start : start + 1024])
            opt.zero_grad()
            torch.nn.functional.cross_entropy(net(xt[idx]), yt[idx]).backward()
            opt.step()
    return net


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("teacher", help="preview:<weighting> (the bound) or rollout (lqr-rollout)")
    ap.add_argument("--model", required=True, help="an agent's model.zip: the evaluation config comes from it")
    ap.add_argument("--classes", default="BCD", help="road classes of the teacher's runs")
    ap.add_argument("--seeds", type=int, default=8, help="teacher road seeds per class (301, 302, ...)")
    ap.add_argument("--duration", type=float, default=60.0, help="seconds per teacher run")
    ap.add_argument("--epochs", type=int, default=30)
    args = ap.parse_args()
    cfg = evaluation_config([args.model])
    t0 = time.time()
    x, y = teacher_runs(args.teacher, cfg, args.classes, range(301, 301 + args.seeds), args.duration)
    teacher_s = time.time() - t0
    net = clone(x, y, len(cfg["env"]["current_levels_a"]), args.epochs)
    with torch.no_grad():
        agreement = float((net(torch.as_tensor(x)).argmax(1).numpy() == y).mean())

    def predict(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.as_tensor(obs[:, : len(SIGNALS)])).argmax(1).numpy()

    out: dict = {
        "teacher": args.teacher,
        "labels": len(y),
        "teacher_s": round(teacher_s, 1),
        "fit_agreement": round(agreement, 4),
        "vs_passive": {},
    }
    seeds = [1, 2, 3, 4, 5]
    for road in "CD":
        runs = run_policy(predict, [road], seeds, 100.0, cfg).metrics[road]
        passive = [simulate("passive", road_class=road, duration_s=100.0, seed=s, config=cfg).metrics for s in seeds]
        out["vs_passive"][road] = [round(r, 3) for r in means(ratio_stats(runs, passive))]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
