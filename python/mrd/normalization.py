"""Observation normalisation of a training run (``[train] observation_normalization``).

The env's observations are already divided by fixed physical scales (``OBSERVATION_SCALE`` in
mrd-core), which put each component near unit order on a typical road but leave it off centre
and with unequal spread under a given controller. With ``"rollout"``:

1. before any learning, the envs are driven for :data:`STATS_DECISIONS_PER_ENV` decisions each by
   the policy training starts from (the warm-start teacher with the config's ``[control]`` gains,
   as the teacher's tuning comes later, or uniformly random levels without a warm start), and the
   mean and standard deviation of every observation component are measured;
2. PPO (and the warm start) then see ``(obs - mean) / std``, with these statistics fixed for the
   whole run (unlike a running normaliser, they cannot drift away from what the warm start fitted);
   they are written to :data:`STATS_FILE` in the run directory, which a resumed run reads back;
3. when training ends, the affine map is folded into the first dense layer of the actor and of
   the critic (``W' = W / std``, ``b' = b - W' mean``, in float64), so ``model.zip`` takes the env's
   own observations and every later stage (evaluation, ONNX export, weights, the runner) is
   unchanged. The fold changes the float32 weights by rounding only.

The statistics are computed here (NumPy on observations the Rust env returned); no dynamics are
involved.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mrd.errors import ConfigError

#: The ``[train] observation_normalization`` kinds.
NORMALIZATION_KINDS = ("none", "rollout")
#: Decisions per env of the measuring rollout (one 5 s episode at the default 5 ms period).
STATS_DECISIONS_PER_ENV = 1000
#: Smallest standard deviation used (a component that hardly moves is not blown up).
STD_FLOOR = 1e-3
#: The statistics' file in a run directory.
STATS_FILE = "observation_normalization.json"


@dataclass(frozen=True)
class ObservationStats:
    """Per-component mean and standard deviation of the (scaled) observation."""

    mean: tuple[float, ...]
    std: tuple[float, ...]
    #: Decisions of the measuring rollout, all envs together.
    decisions: int
    #: What drove the measuring rollout: a teacher's name, or "uniform" (random levels).
    policy: str

    def as_dict(self) -> dict[str, Any]:
        return {"mean": list(self.mean), "std": list(self.std), "decisions": self.decisions, "policy": self.policy}

    @cached_property
    def _arrays(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        # Built once: normalize runs on every env step of training.
        return np.asarray(self.mean, dtype=np.float64), np.asarray(self.std, dtype=np.float64)

    def normalize(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """``(obs - mean) / std`` (computed in float64), as float32, for a batch ``(N, n)``."""
        mean, std = self._arrays
        out: npt.NDArray[np.float32] = ((obs.astype(np.float64) - mean) / std).astype(np.float32)
        return out

    @staticmethod
    def read(path: Path, n_obs: int) -> ObservationStats:
        """The statistics saved in ``path`` for an observation of ``n_obs`` components; a missing
        or damaged file is a :class:`ConfigError` naming it."""
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{path}: missing; a run with observation_normalization = 'rollout' keeps it") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ConfigError(f"{path}: not readable JSON ({e})") from e
        try:
            mean = tuple(float(v) for v in data["mean"])
            std = tuple(float(v) for v in data["std"])
            decisions = int(data["decisions"])
            policy = str(data["policy"])
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"{path}: expected mean, std, decisions and policy ({type(e).__name__}: {e})") from e
        if len(mean) != n_obs or len(std) != n_obs:
            raise ConfigError(f"{path}: holds {len(mean)} means and {len(std)} deviations, the run observes {n_obs}")
        if not all(np.isfinite(mean)) or not all(np.isfinite(s) and s >= STD_FLOOR for s in std):
            raise ConfigError(f"{path}: every mean must be finite and every deviation >= {STD_FLOOR}")
        return ObservationStats(mean, std, decisions, policy)


def measure(env: Any, teacher: str, seed: int, decisions_per_env: int = STATS_DECISIONS_PER_ENV) -> ObservationStats:
    """The observation statistics of ``env`` (a :class:`mrd.sb3.RustVecEnv`, left reset) driven by
    ``teacher``'s levels (``EnvBatch.teacher_levels``), or by uniformly random levels when
    ``teacher`` is "" (seeded by ``seed``)."""
    rng = np.random.default_rng(seed)
    n_envs = int(env.num_envs)
    n_levels = len(env.current_levels_a)
    obs = env.reset()
    rows = [obs.astype(np.float64)]
    for _ in range(decisions_per_env):
        act = env.batch.teacher_levels(teacher) if teacher else rng.integers(0, n_levels, n_envs)
        obs, _, _, _ = env.step(act)
        rows.append(obs.astype(np.float64))
    env.reset()
    x = np.concatenate(rows)
    std = np.maximum(x.std(axis=0), STD_FLOOR)
    return ObservationStats(
        tuple(float(v) for v in x.mean(axis=0)),
        tuple(float(v) for v in std),
        decisions_per_env * n_envs,
        teacher or "uniform",
    )


def fold_into_policy(policy: Any, stats: ObservationStats) -> None:
    """Fold ``(obs - mean) / std`` into the first dense layer of ``policy``'s actor and critic
    (an SB3 ``ActorCriticPolicy`` with separate ``pi`` and ``vf`` networks), in place: afterwards
    the policy on ``obs`` computes what it computed on the normalised ``obs`` (up to float32
    rounding of the new weights)."""
    import torch

    mean = torch.tensor(stats.mean, dtype=torch.float64)
    std = torch.tensor(stats.std, dtype=torch.float64)
    for name in ("policy_net", "value_net"):
        net = getattr(policy.mlp_extractor, name)
        first = net[0] if len(net) else None
        if not isinstance(first, torch.nn.Linear) or first.in_features != len(stats.mean):
            raise ConfigError(f"mlp_extractor.{name}: expected a first Linear layer over {len(stats.mean)} inputs")
        with torch.no_grad():
            w = first.weight.to(torch.float64) / std
            b = first.bias.to(torch.float64) - w @ mean
            first.weight.copy_(w.to(torch.float32))
            first.bias.copy_(b.to(torch.float32))
