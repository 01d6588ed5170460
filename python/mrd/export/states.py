"""The check states the runtimes are compared on (closed-loop states of the policy itself, states
under random currents, uniform draws) and the comparison of two runtimes' logits on them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mrd.config import Config
from mrd.env import OBSERVATION_SCALE
from mrd.export.layers import F32

#: Check states (:func:`check_states`): closed-loop runs on these ISO 8608 road classes x seeds, ...
CHECK_ROADS, CHECK_SEEDS = "BCD", (1, 2)
#: ... steps recorded per run under the policy and under random levels, and uniform draws ...
CHECK_POLICY_STEPS, CHECK_RANDOM_STEPS, CHECK_UNIFORM = 1500, 1000, 2000
#: ... in ``[-UNIFORM_BOX, UNIFORM_BOX]`` of the *scaled* observation.
UNIFORM_BOX = 3.0
#: Number of check states.
CHECK_STATES = len(CHECK_ROADS) * len(CHECK_SEEDS) * (CHECK_POLICY_STEPS + CHECK_RANDOM_STEPS) + CHECK_UNIFORM
#: Decisions are compared except where the reference's top two logits are closer than this.
TIE_TOLERANCE = 1e-6


def check_states(
    predict: Any,
    cfg: Config,
    seed: int = 0,
    roads: str = CHECK_ROADS,
    seeds: Sequence[int] = CHECK_SEEDS,
    n_inputs: int = 4,
) -> tuple[F32, dict[str, tuple[int, int]]]:
    """Raw float32 observations ``(N, n_inputs)`` (the first ``n_inputs`` observables) to compare
    the runtimes on, and where each block of rows came from (``{name: (start, stop)}``):

    * ``closed_loop_policy``: the policy ``predict`` (scaled obs ``(K, n_inputs)`` → levels) in closed loop on the
      roads ``roads`` x ``seeds`` (:data:`CHECK_POLICY_STEPS` steps after ``[sim] warmup_s`` each);
    * ``closed_loop_random``: the same roads under uniformly random levels (:data:`CHECK_RANDOM_STEPS`);
    * ``uniform``: :data:`CHECK_UNIFORM` draws uniform in ±:data:`UNIFORM_BOX` of the scaled observation.

    The env gives scaled observations; they are multiplied back by the f64 scale and rounded to f32.
    """
    from mrd import _core

    rng = np.random.default_rng(seed)
    n_levels = len(cfg["env"]["current_levels_a"])
    scale = np.asarray(OBSERVATION_SCALE[:n_inputs], dtype=np.float64)
    pairs = [(r, s) for r in roads for s in seeds]
    blocks: list[F32] = []
    sources: dict[str, tuple[int, int]] = {}
    start = 0
    for name, steps in (("closed_loop_policy", CHECK_POLICY_STEPS), ("closed_loop_random", CHECK_RANDOM_STEPS)):
        loop = _core.ClosedLoop(cfg, [r for r, _ in pairs], [s for _, s in pairs])
        rows = []
        for k in range(loop.warmup_steps + steps):
            obs = loop.observations()[:, :n_inputs]
            if k >= loop.warmup_steps:
                rows.append(obs.copy())
            if name == "closed_loop_policy":
                actions = np.asarray(predict(obs), dtype=np.int64).reshape(len(pairs))
            else:
                actions = rng.integers(0, n_levels, size=len(pairs), dtype=np.int64)
            loop.step(actions)
        scaled = np.concatenate(rows).astype(np.float64)
        blocks.append((scaled * scale).astype(np.float32))
        sources[name] = (start, start + scaled.shape[0])
        start += scaled.shape[0]
    uniform = rng.uniform(-UNIFORM_BOX, UNIFORM_BOX, size=(CHECK_UNIFORM, scale.size)) * scale
    blocks.append(uniform.astype(np.float32))
    sources["uniform"] = (start, start + uniform.shape[0])
    return np.ascontiguousarray(np.concatenate(blocks), dtype=np.float32), sources


def compare_decisions(reference: F32, other: F32, tie_tolerance: float = TIE_TOLERANCE) -> dict[str, Any]:
    """Agreement figures of two logit arrays ``(N, L)``: ``max_abs_logit_diff``, decisions
    (first index of the largest logit) that agree, the reference's ties (top two logits within
    ``tie_tolerance``) and the disagreements at and outside ties."""
    ref_level = np.argmax(reference, axis=1)
    other_level = np.argmax(other, axis=1)
    if reference.shape[1] > 1:
        top2 = np.sort(reference, axis=1)[:, -2:]
        tie = (top2[:, 1] - top2[:, 0]) < tie_tolerance
    else:
        tie = np.zeros(reference.shape[0], dtype=bool)
    differ = ref_level != other_level
    n = int(reference.shape[0])
    diff = np.abs(reference.astype(np.float64) - other.astype(np.float64))
    return {
        "states": n,
        "max_abs_logit_diff": float(np.max(diff)),
        "max_rel_logit_diff": float(np.max(diff / np.maximum(1.0, np.abs(reference.astype(np.float64))))),
        "argmax_agree": int(n - differ.sum()),
        "argmax_agreement": float(1.0 - differ.mean()),
        "ties": int(tie.sum()),
        "disagreements_at_ties": int((differ & tie).sum()),
        "disagreements_outside_ties": int((differ & ~tie).sum()),
    }
