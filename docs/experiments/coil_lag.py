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
roads. ``--train-keys`` gives the students other ``[train]`` keys (a JSON object), ``--name``
their directory and ``--train-seed`` their training seed; the student's line also gives its
agreement with its teacher on its own states (``warm_start.json``) and, under ``departures``,
where the two part: on 300 decisions of the student driving 16 training envs, the share of
states where the teacher departs from its base law, how far above the base law's level it goes
there, and the student's agreement and mean level difference there and elsewhere.

Usage (``--train`` needs the training extra)::

    python docs/experiments/coil_lag.py --lags 0.01 --rollout '[[0.1, 0.0, 0.01], [0.1, 0.1, 0.01]]'
    python docs/experiments/coil_lag.py --lags 0,0.01 --train runs/lag --no-grid
    python docs/experiments/coil_lag.py --lags 0.01 --no-grid --train runs/lag \
        --train-keys '{"warm_start_rounds": 8}' --name rounds8

About 1 CPU-min for the grid, 4 CPU-min per rollout law and 10 min of 2 cores per student.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
from mrd.evaluate import evaluation_config, run_policy, torch_predictor
from rollout_settings import DURATION_S, ROADS, SEEDS, config  # the sibling scripts, on the path when run as one
from second_weighting_reach import WEIGHT_KEYS, floats
from student_departure_weight import law_runs, ratios, train_with


def lagged(lag_s: float, control: dict[str, Any]) -> dict[str, Any]:
    cfg = config(control)
    cfg["damper"]["current_lag_s"] = lag_s
    return cfg


def train_keys(text: str) -> dict[str, Any]:
    """``--train-keys``: a JSON object of ``[train]`` keys, e.g. ``{"warm_start_rounds": 8}``."""
    keys = json.loads(text)
    if not isinstance(keys, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object of [train] keys, got {text!r}")
    return keys


def student(
    out: Path, lag_s: float, observation: str | None, keys: dict[str, Any], seed: int = 1
) -> tuple[dict[tuple[str, int], dict[str, float]], float]:
    """Trains (unless done) and runs one student on the plant with the lag (and the
    ``[env] observation`` kind and ``[train]`` keys, when given); its metrics per (road, seed)
    and its agreement with the teacher on its own states (``warm_start.json``)."""
    env = "" if observation is None else f"[env]\nobservation = {json.dumps(observation)}\n"
    train = "".join(f"{k} = {json.dumps(v)}\n" for k, v in keys.items())
    train = f"[train]\n{train}" if train else ""
    model = train_with(out, f"[damper]\ncurrent_lag_s = {lag_s!r}\n{env}{train}", seed=seed)
    cfg = evaluation_config([model])
    pol = run_policy(torch_predictor(model), list(ROADS), list(SEEDS), DURATION_S, cfg)
    agreement = float(json.loads((out / "warm_start.json").read_text())["student_agreement"])
    return {(road, s): m for road in ROADS for s, m in zip(SEEDS, pol.metrics[road], strict=True)}, agreement


def departures(model: Path, steps: int = 300, envs: int = 16, seed: int = 999) -> dict[str, float]:
    """Where the student and its teacher part: the student drives ``envs`` training envs (its
    run's config, batch seed ``seed``) for ``steps`` decisions, and at each state the teacher's
    and its base law's levels are asked too. The share of states where the teacher departs from
    its base law, how far up it goes there, and how often and by how much the student follows."""
    import tomllib

    from mrd.imitation import _student_levels
    from mrd.sb3 import RustVecEnv
    from stable_baselines3 import PPO

    run = tomllib.loads((model.parent / "config.toml").read_text())
    env = RustVecEnv(envs, config={k: v for k, v in run.items() if k != "train"}, seed=seed)
    policy = PPO.load(model, device="cpu").policy
    obs = env.reset()
    rows = []
    for _ in range(steps):
        act = _student_levels(policy, obs)
        rows.append((act, env.batch.teacher_levels("lqr-rollout"), env.batch.teacher_levels("lqr-clipped")))
        obs, *_ = env.step(act)
    s, t, b = (np.concatenate(c).astype(float) for c in zip(*rows, strict=True))
    away = t != b
    return {
        "teacher_departs": round(float(away.mean()), 4),
        "teacher_above_base_where_it_departs": round(float((t - b)[away].mean()), 3),
        "student_agrees_where_teacher_departs": round(float((s == t)[away].mean()), 4),
        "student_agrees_elsewhere": round(float((s == t)[~away].mean()), 4),
        "student_minus_teacher_where_it_departs": round(float((s - t)[away].mean()), 3),
        "student_minus_teacher_elsewhere": round(float((s - t)[~away].mean()), 3),
    }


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
    cli.add_argument(
        "--train-keys",
        type=train_keys,
        default={},
        help="JSON object of the students' [train] keys, e.g. '{\"warm_start_rounds\": 8}' (default: mrd train's)",
    )
    cli.add_argument("--name", help="the student's directory under --train (default: from the lag and observation)")
    cli.add_argument("--train-seed", type=int, default=1, help="the students' training seed")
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
            name = args.name or f"lag{1000 * lag:g}" + ("" if args.observation is None else f"_{args.observation}")
            taught, agreement = student(args.train / name, lag, args.observation, args.train_keys, args.train_seed)
            row = {
                "lag_s": lag,
                "law": "student",
                "observation": args.observation,
                "train_keys": args.train_keys,
                "train_seed": args.train_seed,
                "agreement": round(agreement, 4),
                **ratios(taught, passive),
                "departures": departures(args.train / name / "model.zip"),
            }
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
