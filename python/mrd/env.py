"""Reinforcement-learning front ends over the Rust environment (MODEL.md §4).

* :class:`QuarterCarEnv` — one ``gymnasium.Env``, registered as ``mrd/QuarterCar-v0``.
* :class:`QuarterCarVectorEnv` — a ``gymnasium.vector.VectorEnv`` over the Rust batch.
* :class:`mrd.sb3.RustVecEnv` — a stable-baselines3 ``VecEnv`` over the same batch.

Observation (``[env] observation``): the paper's ``[z̈_s, ż_s, ż_u, z_s - z_u]``, optionally
followed by the previous commanded current and the wheel acceleration z̈_u (the order of
:data:`OBSERVATION_NAMES`), each divided by its :data:`OBSERVATION_SCALE` (float32).
Action: an index into the ``[env] current_levels_a`` table. Reward: MODEL.md §4, with its four
terms in ``info["reward_terms"]`` (they sum to the reward exactly). Episodes are truncated after
``[env] episode_duration_s``; nothing terminates them (a diverged simulation raises
``RuntimeError`` instead of returning NaN).

Batches autoreset in Gymnasium's ``AutoresetMode.SAME_STEP``: the step that ends an episode
returns the next episode's first observation; the ended episode's last observation is in
``infos["final_obs"]`` and its summary in ``infos["final_info"]``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mrd import _core
from mrd.config import Config, default_config
from mrd.errors import ConfigError, check_seed

#: Divisors of the raw observation components (defined once, in ``mrd-core``), in the order
#: of :data:`OBSERVATION_NAMES`.
OBSERVATION_SCALE: tuple[float, ...] = tuple(_core.observation_scale())
#: Every observable, with its raw unit: an observation kind of ``n`` components takes the first ``n``.
OBSERVATION_NAMES: tuple[str, ...] = tuple(_core.observation_names())
#: ``[env] observation`` kinds and their component counts.
OBSERVATION_KINDS: dict[str, int] = dict(_core.observation_kinds())
#: Bound of every observation component (a state beyond it raises ``RuntimeError``).
OBSERVATION_LIMIT: float = float(_core.observation_limit())
#: Names of the reward terms, in the order of the ``terms`` arrays.
REWARD_TERMS: tuple[str, ...] = tuple(_core.reward_term_names())
#: Environment id registered on ``import mrd``.
ENV_ID = "mrd/QuarterCar-v0"


def observation_space(size: int) -> spaces.Box:
    """The float32 observation space of one env observing ``size`` components."""
    lim = np.float32(OBSERVATION_LIMIT)
    return spaces.Box(-lim, lim, shape=(size,), dtype=np.float32)


def observation_kind_of(size: int) -> str:
    """The ``[env] observation`` kind with ``size`` components (a model's input count)."""
    for name, n in OBSERVATION_KINDS.items():
        if n == size:
            return name
    known = ", ".join(f"{k} ({n})" for k, n in OBSERVATION_KINDS.items())
    raise ConfigError(f"no observation kind has {size} components (known: {known})")


def _config(config: Config | None, overrides: dict[str, Any] | None) -> Config:
    cfg = default_config() if config is None else {k: dict(v) for k, v in config.items()}
    for key, value in (overrides or {}).items():
        if key not in cfg["env"]:
            raise ConfigError(f"unknown [env] key {key!r} (known: {', '.join(cfg['env'])})")
        cfg["env"][key] = value
    return cfg


def _check_batch_args(num_envs: Any, num_threads: Any) -> None:
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not 1 <= num_envs <= 2**20:
        raise ConfigError(f"num_envs: expected an integer in 1..=1048576, got {num_envs!r}")
    if num_threads is not None and (
        isinstance(num_threads, bool) or not isinstance(num_threads, int) or not 1 <= num_threads <= 256
    ):
        raise ConfigError(f"num_threads: expected an integer in 1..=256, got {num_threads!r}")


def _seed_value(seed: int | None) -> int | None:
    return None if seed is None else check_seed(seed)


class QuarterCarEnv(gym.Env[npt.NDArray[np.float32], np.int64]):
    """One quarter car with the MR damper; the agent picks the current level each period.

    ``config`` is a full config (defaults if None); keyword ``env_overrides`` update its
    ``[env]`` section (for example ``randomization=0.2``). ``env_index`` selects the random
    stream, so this env reproduces env ``env_index`` of a batch with the same seed.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, config: Config | None = None, env_index: int = 0, **env_overrides: Any) -> None:
        self.config = _config(config, env_overrides)
        self._env = _core.Env(self.config, 0, check_seed(env_index, "env_index"))
        self.current_levels_a = list(self._env.current_levels_a)
        self.control_period_s = float(self._env.control_period_s)
        self.observation_space = observation_space(len(self._env.observation))  # type: ignore[assignment]
        self.action_space = spaces.Discrete(len(self.current_levels_a))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        obs = self._env.reset(_seed_value(seed))
        return obs, {}

    def step(self, action: Any) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if isinstance(action, bool | float) or not isinstance(action, int | np.integer):
            if not (isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu"):
                raise ValueError(f"action: expected an integer index, got {type(action).__name__} {action!r}")
        if not 0 <= int(action) < len(self.current_levels_a):
            raise ValueError(f"action {int(action)} is out of range 0..{len(self.current_levels_a)}")
        obs, reward, terminated, truncated, terms, current = self._env.step(int(action))
        info: dict[str, Any] = {
            "reward_terms": dict(zip(REWARD_TERMS, terms.tolist(), strict=True)),
            "current_a": current,
        }
        if truncated or terminated:
            info["episode_summary"] = self._env.summary()
        return obs, reward, terminated, truncated, info


class QuarterCarVectorEnv(VectorEnv[npt.NDArray[np.float32], npt.NDArray[np.int64], npt.NDArray[Any]]):
    """``num_envs`` envs stepped together in Rust (same-step autoreset).

    Env ``i`` uses random stream ``i``: its trajectory equals that of
    ``QuarterCarEnv(env_index=i)`` with the same seed, whatever ``num_envs`` is.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int,
        config: Config | None = None,
        num_threads: int | None = None,
        **env_overrides: Any,
    ) -> None:
        _check_batch_args(num_envs, num_threads)
        self.config = _config(config, env_overrides)
        self.batch = _core.EnvBatch(self.config, num_envs, 0, num_threads)
        self.num_envs = num_envs
        self.current_levels_a = list(self.batch.current_levels_a)
        self.single_observation_space = observation_space(self.batch.observations.shape[1])
        self.single_action_space = spaces.Discrete(len(self.current_levels_a))
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        if isinstance(seed, list):
            raise ValueError("seed: the batch takes one seed (env i uses stream i of it), not a list")
        self.batch.reset(_seed_value(seed))
        return self.batch.observations.copy(), {}

    def step(
        self, actions: npt.NDArray[np.int64]
    ) -> tuple[
        npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], dict[str, Any]
    ]:
        b = self.batch
        ended = b.step(actions)
        infos: dict[str, Any] = {"reward_terms": b.terms.copy(), "current_a": b.currents_a.copy()}
        if ended:
            done = b.truncated | b.terminated
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_info = np.full(self.num_envs, None, dtype=object)
            for i, summary in b.episode_summaries():
                final_obs[i] = b.final_observations[i].copy()
                final_info[i] = summary
            infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
        return b.observations.copy(), b.rewards.copy(), b.terminated.copy(), b.truncated.copy(), infos


def register() -> None:
    """Register ``mrd/QuarterCar-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="mrd.env:QuarterCarEnv")
