"""Closed-loop evaluation of a learned policy on the roads the baselines see.

:func:`run_policy` steps one run per (road class, seed) in Rust and asks ``predict`` for all
actions at once each control period; road seed ``s`` gives the same road realisation as
``mrd.simulate(..., seed=s)``, so agents and baselines are compared on common roads.

Status (issue 5): this is the evaluation loop; the tables, figures, robustness study and the
``mrd evaluate`` command are still to come.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from mrd import _core
from mrd.config import Config, ConfigError, default_config

Predict = Callable[[npt.NDArray[np.float32]], npt.NDArray[np.int64]]


def run_policy(
    predict: Predict,
    roads: Sequence[str],
    seeds: Sequence[int],
    duration_s: float,
    config: Config | None = None,
    progress: bool = False,
) -> dict[str, list[dict[str, float]]]:
    """``{road: [metrics of seed 1, seed 2, ...]}`` of the policy ``predict`` (observations of
    shape ``(K, 4)`` to action indices of shape ``(K,)``) after ``[sim] warmup_s``."""
    cfg = default_config() if config is None else config
    pairs = [(r, s) for r in roads for s in seeds]
    try:
        loop = _core.ClosedLoop(cfg, [r for r, _ in pairs], [s for _, s in pairs])
    except ValueError as e:
        raise ConfigError(str(e)) from e
    steps = round(duration_s / float(cfg["sim"]["control_period_s"]))
    if steps < 1:
        raise ConfigError(f"duration_s: {duration_s} s is shorter than one control period")
    for _ in tqdm(range(loop.warmup_steps + steps), desc="evaluating", unit="step", disable=not progress):
        actions = np.asarray(predict(loop.observations()), dtype=np.int64).reshape(len(pairs))
        loop.step(actions)
    out: dict[str, list[dict[str, float]]] = {r: [] for r in roads}
    for (road, _), metrics in zip(pairs, loop.metrics(), strict=True):
        out[road].append(metrics)
    return out


def sb3_predictor(model_path: str | Path) -> Predict:
    """The deterministic (argmax) policy of a stable-baselines3 PPO model file."""
    import torch
    from stable_baselines3 import PPO

    model = PPO.load(model_path, device="cpu")

    def predict(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        with torch.no_grad():
            action, _ = model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.int64)

    return predict


def constant_predictor(action: int) -> Predict:
    """A policy that always picks ``action`` (for checks against ``simulate``)."""

    def predict(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        return np.full(obs.shape[0], action, dtype=np.int64)

    return predict


def summarize(per_seed: list[dict[str, float]]) -> dict[str, Any]:
    """Mean and standard deviation over seeds of each metric."""
    keys = per_seed[0].keys()
    return {
        k: {"mean": float(np.mean([m[k] for m in per_seed])), "std": float(np.std([m[k] for m in per_seed]))}
        for k in keys
    }
