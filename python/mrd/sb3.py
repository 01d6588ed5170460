"""A stable-baselines3 ``VecEnv`` over the Rust batch (SB3's same-step reset convention).

Import this module only when SB3 is wanted: it imports torch through stable-baselines3.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn, VecEnvWrapper

from mrd import _core
from mrd.config import Config
from mrd.constraints import PassiveLagrangian
from mrd.env import _check_batch_args, _config, _seed_value, observation_space
from mrd.errors import ConfigError
from mrd.normalization import ObservationStats


class RustVecEnv(VecEnv):
    """``num_envs`` quarter-car envs stepped in Rust; plugs straight into SB3's PPO.

    Done envs are reset in the same step: ``infos[i]["terminal_observation"]`` holds the last
    observation, ``infos[i]["TimeLimit.truncated"]`` says the episode was cut by its length,
    and ``infos[i]["episode"]`` (``r``, ``l``, ``t``) plus ``infos[i]["episode_summary"]`` (RMS
    metrics, reward term sums, the episode's draws) describe it. ``seed(s)`` reseeds the whole
    batch at the next reset: env ``i`` uses stream ``i`` of ``s``. ``reward_scale`` multiplies
    the rewards PPO sees (not the episode returns reported in ``infos``).
    """

    def __init__(
        self,
        num_envs: int,
        config: Config | None = None,
        num_threads: int | None = None,
        seed: int | None = None,
        reward_scale: float = 1.0,
        **env_overrides: Any,
    ) -> None:
        _check_batch_args(num_envs, num_threads)
        if not (isinstance(reward_scale, int | float) and np.isfinite(reward_scale) and reward_scale > 0):
            raise ConfigError(f"reward_scale: expected a positive number, got {reward_scale!r}")
        self.reward_scale = float(reward_scale)
        self.config = _config(config, env_overrides)
        try:
            self.batch = _core.EnvBatch(self.config, num_envs, _seed_value(seed) or 0, num_threads)
        except ValueError as e:
            raise ConfigError(str(e)) from e
        self.current_levels_a = list(self.batch.current_levels_a)
        self.render_mode = None
        self._batch_seed: int | None = _seed_value(seed)
        self._actions: npt.NDArray[np.int64] | None = None
        self._elapsed_s = 0.0
        super().__init__(
            num_envs, observation_space(self.batch.observations.shape[1]), spaces.Discrete(len(self.current_levels_a))
        )

    # -- VecEnv API ----------------------------------------------------------------------
    def reset(self) -> npt.NDArray[np.float32]:
        self.batch.reset(self._batch_seed)
        self._batch_seed = None
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        obs: npt.NDArray[np.float32] = self.batch.observations.copy()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        b = self.batch
        ended = b.step(self._actions)
        self._actions = None
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if ended:
            for i, summary in b.episode_summaries():
                info = infos[i]
                info["terminal_observation"] = b.final_observations[i].copy()
                info["TimeLimit.truncated"] = bool(b.truncated[i] and not b.terminated[i])
                info["episode"] = {
                    "r": summary["return"],
                    "l": summary["length"],
                    "t": summary["length"] * b.control_period_s,
                }
                info["episode_summary"] = summary
        dones = b.terminated | b.truncated
        rewards = b.rewards if self.reward_scale == 1.0 else b.rewards * self.reward_scale
        return b.observations.copy(), rewards.astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._batch_seed = _seed_value(seed)
        return [seed] * self.num_envs

    def close(self) -> None:
        pass

    # -- checkpoints ---------------------------------------------------------------------
    def get_state(self) -> bytes:
        """Everything that decides the batch's future (the Rust envs' full state), for
        checkpoints that continue bit-identically."""
        if self._actions is not None:
            raise RuntimeError("get_state() between step_async() and step_wait()")
        return self.batch.get_state()

    def set_state(self, state: bytes) -> None:
        """Restore :meth:`get_state`; the batch must have the same config and size."""
        try:
            self.batch.set_state(state)
        except ValueError as e:
            raise ConfigError(str(e)) from e
        self._batch_seed = None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = list(self._get_indices(indices))
        if attr_name == "render_mode":
            return [None for _ in idx]
        if attr_name in ("current_levels_a", "config"):
            return [getattr(self, attr_name) for _ in idx]
        if attr_name == "episode_setup":
            setups = self.batch.setups()
            return [setups[i] for i in idx]
        raise AttributeError(f"RustVecEnv envs have no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"RustVecEnv envs do not support setting {attr_name!r}; build a new batch instead")

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        idx = list(self._get_indices(indices))
        if method_name == "episode_setup":
            setups = self.batch.setups()
            return [setups[i] for i in idx]
        if method_name == "current_levels_a":
            return [list(self.current_levels_a) for _ in idx]
        raise AttributeError(f"RustVecEnv envs have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        return super()._get_indices(indices)


class NormalizedObservations(VecEnvWrapper):
    """``venv`` (a :class:`RustVecEnv`) with every observation, terminal ones included, mapped to
    ``(obs - mean) / std`` by fixed statistics (``[train] observation_normalization``,
    :mod:`mrd.normalization`). Attributes the wrapper lacks (``batch``, ``get_state``,
    ``current_levels_a``, ...) are the wrapped env's."""

    def __init__(self, venv: RustVecEnv, stats: ObservationStats) -> None:
        space = venv.observation_space
        if not isinstance(space, spaces.Box):
            raise ConfigError(f"observation normalisation needs a Box observation space, got {space}")
        if len(stats.mean) != space.shape[0]:
            raise ConfigError(f"observation statistics for {len(stats.mean)} components, the env has {space.shape[0]}")
        self.stats = stats
        low = stats.normalize(space.low[None, :])[0]
        high = stats.normalize(space.high[None, :])[0]
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))

    def reset(self) -> npt.NDArray[np.float32]:
        return self.stats.normalize(np.asarray(self.venv.reset(), dtype=np.float32))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self.stats.normalize(info["terminal_observation"][None, :])[0]
        return self.stats.normalize(np.asarray(obs, dtype=np.float32)), rewards, dones, infos


class ConstrainedRewards(VecEnvWrapper):
    """``venv`` (a :class:`RustVecEnv`, possibly wrapped) with its deflection and tire-load
    reward terms weighed by the per-class multipliers of ``lagrangian`` (``[train] constraint =
    "passive"``, :mod:`mrd.constraints`); every finished episode is fed to it.
    ``reward_scale`` is the factor the inner env applies (``[train] reward_scale``)."""

    def __init__(self, venv: VecEnv, lagrangian: PassiveLagrangian, reward_scale: float = 1.0) -> None:
        super().__init__(venv)
        self.lagrangian = lagrangian
        self.reward_scale = float(reward_scale)
        self._class_rows = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self) -> Any:
        obs = self.venv.reset()
        self._refresh_classes(range(self.num_envs))
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, _, dones, infos = self.venv.step_wait()
        weighted = self.lagrangian.weigh(self.batch.terms, self._class_rows)
        if self.reward_scale != 1.0:
            weighted = weighted * self.reward_scale
        ended = [i for i, info in enumerate(infos) if "episode_summary" in info]
        for i in ended:
            self.lagrangian.observe(infos[i]["episode_summary"])
        if ended:
            self._refresh_classes(ended)
        return obs, weighted.astype(np.float32), dones, infos

    def set_state(self, state: bytes) -> None:
        """``RustVecEnv.set_state`` of the inner env."""
        self.venv.set_state(state)  # type: ignore[attr-defined]
        self._refresh_classes(range(self.num_envs))

    def _refresh_classes(self, envs: Iterable[int]) -> None:
        setups = self.batch.setups()
        for i in envs:
            self._class_rows[i] = self.lagrangian.class_index(str(setups[i]["road_class"]), f"env {i}")
