"""The trained policy on the torch side: the PPO ``model.zip`` (found and loaded), the settings of
the run that trained it (its ``config.toml``), its actor's dense layers, and those layers as a
torch module computing exactly what ``actor.onnx`` computes.

torch, gymnasium and stable-baselines3 are imported inside the functions (the ``train`` extra)."""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mrd.config import Config, default_config, validate
from mrd.env import OBSERVATION_KINDS, OBSERVATION_NAMES
from mrd.errors import ConfigError
from mrd.export.layers import DenseLayer
from mrd.export.limits import check_control_period

if TYPE_CHECKING:
    import torch


# -- the SB3 actor as a torch module -----------------------------------------------------------


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _model_path(model_zip: str | Path) -> Path:
    path = Path(model_zip)
    if path.is_dir():
        path = path / "model.zip"
    if not path.is_file():
        raise ConfigError(f"{path}: no such model file (expected the model.zip that `mrd train` writes)")
    return path


def _load_ppo(path: Path) -> Any:
    from stable_baselines3 import PPO

    from mrd.io import MAX_MODEL_BYTES, check_size

    check_size(path, "model", MAX_MODEL_BYTES)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return PPO.load(path, device="cpu")
    except Exception as e:  # SB3 raises many kinds (zip, pickle, key, value errors)
        raise ConfigError(f"{path}: not a readable stable-baselines3 PPO model ({type(e).__name__}: {e})") from e


def actor_layers(model: Any, source: str) -> list[DenseLayer]:
    """The dense layers of a PPO model's actor (``mlp_extractor.policy_net`` then ``action_net``),
    checked to be Flatten → (Linear, ReLU)* → Linear on a 4-component Box observation and a
    Discrete action; anything else is a :class:`ConfigError` naming ``source``."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = getattr(model, "policy", None)
    if not isinstance(policy, ActorCriticPolicy):
        raise ConfigError(f"{source}: expected a PPO actor-critic policy, got {type(policy).__name__}")
    obs_space = policy.observation_space
    shape = getattr(obs_space, "shape", None)
    if (
        not isinstance(obs_space, spaces.Box)
        or shape is None
        or len(shape) != 1
        or shape[0] not in OBSERVATION_KINDS.values()
    ):
        kinds = ", ".join(f"{k} ({n})" for k, n in OBSERVATION_KINDS.items())
        raise ConfigError(
            f"{source}: observation space {obs_space} has shape {shape}; the exported actor takes the first n of "
            f"{', '.join(OBSERVATION_NAMES)} for an observation kind ({kinds})"
        )
    n_obs = int(shape[0])
    if not isinstance(policy.action_space, spaces.Discrete):
        raise ConfigError(f"{source}: action space {policy.action_space} is not Discrete (one action per level)")
    extractor = policy.pi_features_extractor
    if not isinstance(extractor, FlattenExtractor):
        raise ConfigError(f"{source}: features extractor {type(extractor).__name__} is not supported (only Flatten)")
    modules = list(policy.mlp_extractor.policy_net)
    layers: list[DenseLayer] = []
    i = 0
    while i < len(modules):
        lin = modules[i]
        act = modules[i + 1] if i + 1 < len(modules) else None
        if not isinstance(lin, torch.nn.Linear) or not isinstance(act, torch.nn.ReLU):
            found = " → ".join(type(m).__name__ for m in modules)
            raise ConfigError(
                f"{source}: actor network {found or '(empty)'} is not the supported (Linear → ReLU)* chain"
            )
        layers.append(_dense(lin, relu=True))
        i += 2
    head = policy.action_net
    if not isinstance(head, torch.nn.Linear):
        raise ConfigError(f"{source}: action_net is {type(head).__name__}, expected Linear")
    layers.append(_dense(head, relu=False))
    width = n_obs
    for k, layer in enumerate(layers):
        if layer.weight.shape[1] != width:
            raise ConfigError(f"{source}: actor layer {k} takes {layer.weight.shape[1]} inputs, expected {width}")
        width = layer.weight.shape[0]
    if width != int(policy.action_space.n):
        raise ConfigError(f"{source}: action_net has {width} outputs but the action space {int(policy.action_space.n)}")
    return layers


def _dense(lin: Any, relu: bool) -> DenseLayer:
    w = lin.weight.detach().cpu().numpy().astype(np.float32)
    b = lin.bias.detach().cpu().numpy().astype(np.float32) if lin.bias is not None else np.zeros(w.shape[0], np.float32)
    return DenseLayer(np.ascontiguousarray(w), np.ascontiguousarray(b), relu)


def actor_module(layers: Sequence[DenseLayer], obs_scale: Sequence[float]) -> torch.nn.Module:
    """A torch module ``obs_raw (N, n) float32 → (logits, level)`` computing the scaled input in
    f64 (as ``mrd_core::env::observe``) and then the dense chain in f32."""
    import torch

    class Actor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("obs_scale", torch.tensor(list(obs_scale), dtype=torch.float64))
            mods: list[torch.nn.Module] = []
            for layer in layers:
                lin = torch.nn.Linear(layer.weight.shape[1], layer.weight.shape[0])
                with torch.no_grad():
                    lin.weight.copy_(torch.from_numpy(layer.weight))
                    lin.bias.copy_(torch.from_numpy(layer.bias))
                mods.append(lin)
                if layer.relu:
                    mods.append(torch.nn.ReLU())
            self.net = torch.nn.Sequential(*mods)

        def forward(self, obs_raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            x = (obs_raw.to(torch.float64) / self.get_buffer("obs_scale")).to(torch.float32)
            logits = self.net(x)
            return logits, torch.argmax(logits, dim=1)

    return Actor().eval()


# -- the run's settings -------------------------------------------------------------------------


def run_env_config(
    model_path: Path, levels_a: Sequence[float] | None = None, control_period_s: float | None = None
) -> Config:
    """The physics config of the run that trained ``model_path`` (its ``config.toml``), with the
    level table replaced by ``levels_a`` and the control period (``[sim] control_period_s``, with
    the substeps of the default integration step) by ``control_period_s`` when given. Without
    ``config.toml`` the defaults are used, but then ``levels_a`` must be given: the table is part
    of the policy."""
    from mrd import _core
    from mrd.train import load_train_config

    cfg_path = model_path.parent / "config.toml"
    if cfg_path.is_file():
        _, cfg = load_train_config(cfg_path)
    elif levels_a is None:
        raise ConfigError(
            f"{cfg_path}: missing; the current-level table ([env] current_levels_a) of the run that "
            f"trained {model_path.name} is needed (or pass the levels explicitly)"
        )
    else:
        cfg = default_config()
    if levels_a is not None:
        cfg["env"]["current_levels_a"] = [float(v) for v in levels_a]
        validate(cfg, f"levels_a {list(levels_a)}")
    if control_period_s is not None:
        period = check_control_period(control_period_s, "control_period_s")
        cfg["sim"]["control_period_s"] = period
        cfg["sim"]["substeps"] = _core.substeps_for_period(period)
        validate(cfg, f"control_period_s {period!r}")
    return cfg
