"""Deployment export of a trained actor (``mrd export``): ONNX, then the compact weights files.

1. :func:`export_onnx` loads a stable-baselines3 PPO ``model.zip`` and writes ``actor.onnx``:
   input ``obs_raw`` (float32, ``(N, n)``, the first ``n`` observables of ``[env] observation`` in raw units),
   outputs ``logits`` (float32, ``(N, n_levels)``) and ``level`` (int64, ``(N,)``, the first index
   of the largest logit), dynamic batch axis, opset :data:`OPSET`. The graph scales the input as
   ``mrd_core::env::observe`` does: ``Cast`` to double, ``Div`` by the f64 observation scale,
   ``Cast`` back to float. The model's ``metadata_props`` carry the scale
   (:data:`META_OBS_SCALE`), the current-level table of the training run's ``config.toml``
   (:data:`META_LEVELS`) and its control period (``[sim] control_period_s``,
   :data:`META_CONTROL_PERIOD`), so the file alone is enough for step 2. The export is checked with
   ``onnx.checker`` and by comparing onnxruntime with torch on :func:`check_states` (closed-loop
   states of the policy itself, states under random currents, and uniform draws).
2. :func:`onnx_to_weights` reads ``actor.onnx`` (initializers and graph, never the pickle), checks
   that it is the chain it understands and writes ``docs/weights-format.md`` v1: ``f32``
   (``weights.bin``), ``int8`` (``weights-int8.bin``; optionally with an int16 input layer) or
   ``int16`` (``weights-int16.bin``); ``int8q`` is the integer-only v2 file
   (``weights-int8q.bin``), quantised by the runner (:func:`mrd._core.quantize_weights`) on the
   closed-loop check states, from which ``c_dir`` gets the generated C99
   (``mrd_policy.h``, ``mrd_policy.c``, :func:`mrd._core.emit_c`).
3. :func:`export_all` does both and writes ``export_check.json`` with every figure; it is what
   ``mrd export`` (:mod:`mrd.commands.export`) and later ``mrd reproduce`` call.

Every bad input (missing or unreadable model, an architecture or observation size the format
cannot hold, an ONNX graph that is not the expected chain) is a :class:`~mrd.config.ConfigError`
naming the file; a check that fails is a ``RuntimeError``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import warnings
import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mrd import _core
from mrd.config import Config, default_config, validate
from mrd.env import OBSERVATION_KINDS, OBSERVATION_NAMES, OBSERVATION_SCALE
from mrd.errors import ConfigError
from mrd.io import atomic_save, atomic_write_text
from mrd.onnx_policy import META_CONTROL_PERIOD, META_LEVELS

if TYPE_CHECKING:
    import onnx
    import torch

F32 = npt.NDArray[np.float32]

#: ONNX opset of ``actor.onnx`` (supported by the pinned onnxruntime; ``Gemm``/``ArgMax``/``Cast``/``Div``).
OPSET = 17
#: Largest ``control_period_s`` the weights format holds, s.
MAX_CONTROL_PERIOD_S = 1.0
#: Limits of the weights format.
MAX_INPUTS, MAX_LAYERS, MAX_WIDTH, MAX_LEVELS = 16, 8, 128, 16
#: Weight types of a layer record.
WEIGHT_TYPES = {"f32": 0, "int8": 1, "int16": 2}

#: Output file of each precision (``int8q``: the integer-only format v2).
WEIGHTS_FILES = {
    "f32": "weights.bin",
    "int8": "weights-int8.bin",
    "int16": "weights-int16.bin",
    "int8q": "weights-int8q.bin",
}
#: Check-state sources the integer file is calibrated on (closed-loop states, not the uniform draws).
CALIBRATION_SOURCES = ("closed_loop_policy", "closed_loop_random")
#: Files of the generated C (``--c``).
C_FILES = ("mrd_policy.h", "mrd_policy.c")
ONNX_FILE = "actor.onnx"
CHECK_FILE = "export_check.json"

#: Sensor range in raw units, in the order of :data:`mrd.env.OBSERVATION_NAMES` (|z̈_s| ≤ 100 m/s²,
#: |ż_s| ≤ 10 m/s, |ż_u| ≤ 20 m/s, |z_s - z_u| ≤ 0.5 m, previous current ≤ 10 A, |z̈_u| ≤ 1000 m/s²):
#: the default ``obs_limit`` of the weights file (its first ``n_inputs`` values); a reading outside
#: it takes the fallback level.
DEFAULT_OBS_LIMIT = (100.0, 10.0, 20.0, 0.5, 10.0, 1000.0)
#: Default fail-safe level: 0, the lowest current (0 A with the default table). An MR damper whose
#: driver loses power goes to 0 A, its soft passive mode, so commanding it is always safe.
DEFAULT_FALLBACK_LEVEL = 0

#: metadata_props keys of ``actor.onnx`` (values are JSON; floats written with ``repr`` so the
#: f64 values round-trip exactly).
META_FORMAT = "mrd.format"
META_OBS_SCALE = "mrd.obs_scale"
#: ``META_LEVELS`` and the control period ``META_CONTROL_PERIOD`` (s, ``repr`` of the float)
#: are defined with their reader, :mod:`mrd.onnx_policy`.
META_OBS_NAMES = "mrd.obs_names"
META_SOURCE_SHA256 = "mrd.source_sha256"
FORMAT_TAG = "mrd-actor/1"

#: Acceptance of the ONNX export: onnxruntime within this of torch on every logit ...
LOGIT_TOLERANCE = 1e-5
#: ... and the same decision except where the reference's top two logits are closer than this.
TIE_TOLERANCE = 1e-6
#: The weights file sums in its own fixed order (not the GEMM order of onnxruntime), so its
#: logits are held to the forward error bound of f32 arithmetic (:func:`f32_error_bound`, for
#: both runtimes: twice the bound), and its decisions to 100 % outside ties.
UNIT_ROUNDOFF_F32 = 2.0**-24
#: Check states (:func:`check_states`): closed-loop runs on these ISO 8608 road classes x seeds, ...
CHECK_ROADS, CHECK_SEEDS = "BCD", (1, 2)
#: ... steps recorded per run under the policy and under random levels, and uniform draws ...
CHECK_POLICY_STEPS, CHECK_RANDOM_STEPS, CHECK_UNIFORM = 1500, 1000, 2000
#: ... in ``[-UNIFORM_BOX, UNIFORM_BOX]`` of the *scaled* observation.
UNIFORM_BOX = 3.0
#: Number of check states.
CHECK_STATES = len(CHECK_ROADS) * len(CHECK_SEEDS) * (CHECK_POLICY_STEPS + CHECK_RANDOM_STEPS) + CHECK_UNIFORM


# -- the SB3 actor as a torch module -----------------------------------------------------------


@dataclass(frozen=True)
class DenseLayer:
    """One dense layer of the actor: ``y = act(weight @ x + bias)``."""

    weight: F32
    """``(n_out, n_in)``, float32."""
    bias: F32
    """``(n_out,)``, float32."""
    relu: bool
    """ReLU after the layer (the last layer has none: it gives the logits)."""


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


def check_control_period(value: object, where: str) -> float:
    """``value`` as the ``control_period_s`` of a weights file: a finite number, ``> 0`` and
    ``<= MAX_CONTROL_PERIOD_S`` (:class:`ConfigError` naming ``where`` otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: expected a number of seconds, got {value!r}")
    period = float(value)
    if not (math.isfinite(period) and 0 < period <= MAX_CONTROL_PERIOD_S):
        raise ConfigError(f"{where}: must be finite, > 0 and <= {MAX_CONTROL_PERIOD_S} s, got {value!r}")
    return period


def _check_levels(levels: Sequence[float], where: str) -> tuple[float, ...]:
    out = tuple(float(v) for v in levels)
    if not 1 <= len(out) <= MAX_LEVELS:
        raise ConfigError(f"{where}: {len(out)} current levels, the format holds 1..={MAX_LEVELS}")
    if not all(math.isfinite(v) and v >= 0 for v in out):
        raise ConfigError(f"{where}: current levels must be finite and >= 0, got {list(out)}")
    if any(b <= a for a, b in itertools.pairwise(out)):
        raise ConfigError(f"{where}: current levels must be strictly increasing, got {list(out)}")
    return out


# -- check states -------------------------------------------------------------------------------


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


# -- ONNX export --------------------------------------------------------------------------------


def _ort_session(model_bytes: bytes) -> Any:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    return ort.InferenceSession(model_bytes, sess_options=opts, providers=["CPUExecutionProvider"])


def onnx_logits(onnx_model: bytes | str | Path, obs_raw: F32) -> F32:
    """Logits of ``actor.onnx`` (bytes or a path) under onnxruntime (CPU, one thread)."""
    data = onnx_model if isinstance(onnx_model, bytes) else Path(onnx_model).read_bytes()
    out = _ort_session(data).run(["logits"], {"obs_raw": np.ascontiguousarray(obs_raw, dtype=np.float32)})
    return np.asarray(out[0], dtype=np.float32)


def _to_onnx(module: torch.nn.Module, n_obs: int) -> onnx.ModelProto:
    import tempfile

    import onnx
    import torch

    with tempfile.TemporaryDirectory(prefix="mrd-export-") as tmp, warnings.catch_warnings():
        path = Path(tmp) / ONNX_FILE
        # The TorchScript exporter (dynamo=False) warns that it is the legacy path; it needs no
        # onnxscript and gives the plain Cast/Div/Gemm/Relu/ArgMax graph the converter reads.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (torch.zeros(1, n_obs, dtype=torch.float32),),
            path,
            dynamo=False,
            opset_version=OPSET,
            input_names=["obs_raw"],
            output_names=["logits", "level"],
            dynamic_axes={"obs_raw": {0: "batch"}, "logits": {0: "batch"}, "level": {0: "batch"}},
            do_constant_folding=True,
        )
        return onnx.load_from_string(path.read_bytes())


@dataclass
class _Exported:
    model_bytes: bytes
    states: F32
    sources: dict[str, tuple[int, int]]
    torch_logits: F32
    ort_logits: F32
    check: dict[str, Any]


def _export_onnx(
    model_zip: str | Path,
    out_dir: str | Path,
    levels_a: Sequence[float] | None,
    seed: int,
    fallback_level: int = DEFAULT_FALLBACK_LEVEL,
    control_period_s: float | None = None,
) -> _Exported:
    import onnx
    import torch

    path = _model_path(model_zip)
    cfg = run_env_config(path, levels_a, control_period_s)
    levels = _check_levels(cfg["env"]["current_levels_a"], f"{path.parent / 'config.toml'}: [env] current_levels_a")
    period = check_control_period(
        cfg["sim"]["control_period_s"], f"{path.parent / 'config.toml'}: [sim] control_period_s"
    )
    if isinstance(fallback_level, bool) or not isinstance(fallback_level, int) or not 0 <= fallback_level < len(levels):
        raise ConfigError(
            f"fallback_level: {fallback_level!r} is not one of the {len(levels)} levels "
            f"{list(levels)} A (0..{len(levels) - 1})"
        )
    model = _load_ppo(path)
    layers = actor_layers(model, str(path))
    if layers[-1].weight.shape[0] != len(levels):
        raise ConfigError(
            f"{path}: the actor has {layers[-1].weight.shape[0]} actions but [env] current_levels_a "
            f"{list(levels)} has {len(levels)} levels"
        )
    n_inputs = int(layers[0].weight.shape[1])
    scale = [float(v) for v in OBSERVATION_SCALE[:n_inputs]]
    with _torch_threads(1):
        actor = actor_module(layers, scale)
        proto = _to_onnx(actor, len(scale))
        meta = {
            META_FORMAT: FORMAT_TAG,
            META_OBS_SCALE: json.dumps(scale),
            META_LEVELS: json.dumps(list(levels)),
            META_CONTROL_PERIOD: repr(period),
            META_OBS_NAMES: json.dumps(list(OBSERVATION_NAMES[:n_inputs])),
            META_SOURCE_SHA256: hashlib.sha256(path.read_bytes()).hexdigest(),
        }
        onnx.helper.set_model_props(proto, meta)
        proto.doc_string = (
            f"Actor of an mrd PPO policy: obs_raw [{', '.join(OBSERVATION_NAMES[:n_inputs])}] -> logits over "
            "the current levels (metadata mrd.levels_a, A) and level = argmax (first index of the largest), "
            "one decision per control period (metadata mrd.control_period_s, s)."
        )
        try:
            onnx.checker.check_model(proto, full_check=True)
        except onnx.checker.ValidationError as e:  # pragma: no cover - the exporter's own output
            raise RuntimeError(f"exported ONNX model fails onnx.checker: {e}") from e
        model_bytes = proto.SerializeToString()

        net = actor.get_submodule("net")

        def predict(obs_scaled: F32) -> npt.NDArray[np.int64]:
            with torch.no_grad():
                logits = net(torch.from_numpy(np.ascontiguousarray(obs_scaled, dtype=np.float32)))
            return torch.argmax(logits, dim=1).numpy()

        states, sources = check_states(predict, cfg, seed=seed, n_inputs=n_inputs)
        with torch.no_grad():
            t_logits, t_level = actor(torch.from_numpy(states))
            # The wrapper must decide as SB3 itself does on the same scaled observations.
            scaled = (torch.from_numpy(states).to(torch.float64) / actor.get_buffer("obs_scale")).to(torch.float32)
            sb3_level = model.policy._predict(scaled, deterministic=True)
        torch_logits = t_logits.numpy().astype(np.float32)
        sb3_differ = sb3_level.numpy() != t_level.numpy()
        sb3_agree = float(1.0 - sb3_differ.mean())
        # SB3 computes the same logits in another order of operations, so only at a tie (top
        # two logits within TIE_TOLERANCE) may its pick differ.
        top2 = np.sort(torch_logits, axis=1)[:, -2:]
        sb3_outside_ties = int((sb3_differ & ((top2[:, 1] - top2[:, 0]) >= TIE_TOLERANCE)).sum())
    ort_logits = onnx_logits(model_bytes, states)
    ort_level = _ort_session(model_bytes).run(["level"], {"obs_raw": states})[0]
    level_ok = bool(ort_level.dtype == np.int64 and np.array_equal(ort_level, np.argmax(ort_logits, axis=1)))
    check = compare_decisions(torch_logits, ort_logits)
    check["passed"] = bool(
        check["max_abs_logit_diff"] <= LOGIT_TOLERANCE
        and check["disagreements_outside_ties"] == 0
        and sb3_outside_ties == 0
        and level_ok
    )
    summary: dict[str, Any] = {
        "file": ONNX_FILE,
        "bytes": len(model_bytes),
        "opset": OPSET,
        "input": f"obs_raw float32 (N, {n_inputs}), raw units: " + ", ".join(OBSERVATION_NAMES[:n_inputs]),
        "outputs": "logits float32 (N, n_levels); level int64 (N,)",
        "obs_scale": scale,
        "levels_a": list(levels),
        "control_period_s": period,
        "source_sha256": meta[META_SOURCE_SHA256],
        "state_sources": {k: v[1] - v[0] for k, v in sources.items()},
        "tolerance": {
            "max_abs_logit_diff": LOGIT_TOLERANCE,
            "weights_logit_diff": "within twice the f32 forward error bound (f32_error_bound)",
            "tie_gap": TIE_TOLERANCE,
        },
        "ort_vs_torch": check,
        "ort_level_output_matches_argmax": level_ok,
        "sb3_predict_agreement": sb3_agree,
        "sb3_disagreements_outside_ties": sb3_outside_ties,
    }
    out = Path(out_dir)
    atomic_save(out / ONNX_FILE, _writer(model_bytes))
    return _Exported(model_bytes, states, sources, torch_logits, ort_logits, summary)


def _writer(data: bytes) -> Callable[[str], None]:
    """A writer of ``data`` for :func:`mrd.io.atomic_save`."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    return write


def _versions() -> dict[str, str]:
    import onnx
    import onnxruntime
    import stable_baselines3
    import torch

    return {
        "torch": str(torch.__version__),
        "stable_baselines3": str(stable_baselines3.__version__),
        "onnx": str(onnx.__version__),
        "onnxruntime": str(onnxruntime.__version__),
    }


def _raise_if_failed(check: dict[str, Any], what: str, out: Path) -> None:
    if not check["passed"]:
        raise RuntimeError(f"{what} check failed (figures in {out / CHECK_FILE}): {json.dumps(check)}")


def export_onnx(
    model_zip: str | Path,
    out_dir: str | Path,
    levels_a: Sequence[float] | None = None,
    seed: int = 0,
    control_period_s: float | None = None,
) -> dict[str, Any]:
    """Write ``out_dir/actor.onnx`` and ``out_dir/export_check.json`` from a PPO ``model.zip``
    (or its directory); returns the check figures (``["onnx"]["ort_vs_torch"]``). The level table
    and the control period come from ``config.toml`` beside the model unless ``levels_a`` or
    ``control_period_s`` is given; ``seed`` seeds the random part of the check states. Raises
    ``RuntimeError`` when onnxruntime and torch disagree."""
    out = Path(out_dir)
    exported = _export_onnx(model_zip, out, levels_a, seed, control_period_s=control_period_s)
    result = {"onnx": exported.check, "versions": _versions()}
    atomic_write_text(out / CHECK_FILE, json.dumps(result, indent=2) + "\n")
    _raise_if_failed(exported.check["ort_vs_torch"], "ONNX (onnxruntime vs torch)", out)
    return result


# -- ONNX graph → dense chain -------------------------------------------------------------------


@dataclass(frozen=True)
class ActorGraph:
    """What :func:`read_onnx_actor` found in ``actor.onnx``."""

    obs_scale: tuple[float, ...]
    """f64 divisors of the raw observation."""
    levels_a: tuple[float, ...] | None
    """Current of each level, A (``None`` when the file carries no :data:`META_LEVELS`)."""
    layers: list[DenseLayer]
    control_period_s: float | None = None
    """Control period, s (``None`` when the file carries no :data:`META_CONTROL_PERIOD`)."""


def _load_onnx(path: Path) -> onnx.ModelProto:
    import onnx

    if not path.is_file():
        raise ConfigError(f"{path}: no such ONNX file")
    try:
        model = onnx.load(str(path))
    except Exception as e:  # protobuf DecodeError and friends
        raise ConfigError(f"{path}: not a readable ONNX model ({type(e).__name__}: {e})") from e
    try:
        onnx.checker.check_model(model)
    except Exception as e:
        raise ConfigError(f"{path}: invalid ONNX model: {e}") from e
    return model


def _attrs(node: Any) -> dict[str, Any]:
    import onnx

    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def read_onnx_actor(onnx_path: str | Path) -> ActorGraph:
    """Parse ``actor.onnx``: walk the graph from its input to ``logits`` and return the scaling
    and the dense layers in order. Understood: ``[Cast(double)] → Div(const) → [Cast(float)] →
    [Flatten(axis=1) | Identity] → (Gemm | MatMul → Add) → [Relu] → ... → logits [→ ArgMax]``;
    any other node, a second consumer of an intermediate, or a non-float32 weight is refused
    with a :class:`ConfigError` naming the file and the node."""
    from onnx import TensorProto, numpy_helper

    path = Path(onnx_path)
    model = _load_onnx(path)
    g = model.graph
    where = str(path)

    def fail(msg: str) -> ConfigError:
        return ConfigError(f"{where}: {msg}")

    consts: dict[str, npt.NDArray[Any]] = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    for node in g.node:
        if node.op_type == "Constant":
            attrs = _attrs(node)
            if "value" not in attrs:
                raise fail(f"Constant node {node.name!r} without a tensor value is not supported")
            consts[node.output[0]] = numpy_helper.to_array(attrs["value"])
    inputs = [i for i in g.input if i.name not in consts]
    if len(inputs) != 1:
        raise fail(f"expected one graph input (the raw observation), found {len(inputs)}")
    inp = inputs[0]
    tt = inp.type.tensor_type
    dims = [d.dim_value if d.HasField("dim_value") else None for d in tt.shape.dim]
    if tt.elem_type != TensorProto.FLOAT or len(dims) != 2 or dims[1] is None:
        raise fail(f"input {inp.name!r} must be float32 of shape (N, n_inputs), got type {tt.elem_type} dims {dims}")
    n_inputs = int(dims[1])
    outputs = {o.name for o in g.output}
    consumers: dict[str, list[Any]] = {}
    for node in g.node:
        if node.op_type == "Constant":
            continue
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    visited: set[int] = set()

    def only_consumer(tensor: str) -> Any:
        users = consumers.get(tensor, [])
        if not users:
            raise fail(f"tensor {tensor!r} is not used and is not the logits output")
        if len(users) > 1:
            ops = ", ".join(f"{u.op_type} {u.name!r}" for u in users)
            raise fail(f"tensor {tensor!r} feeds several nodes ({ops}); expected a single chain")
        return users[0]

    def take(node: Any, op: str | tuple[str, ...]) -> None:
        ops = (op,) if isinstance(op, str) else op
        if node.op_type not in ops:
            raise fail(f"node {node.name!r}: expected {' or '.join(ops)}, found {node.op_type}")
        visited.add(id(node))

    def const(name: str, what: str, node: Any) -> npt.NDArray[Any]:
        if name not in consts:
            raise fail(f"node {node.name!r}: {what} {name!r} is not a constant initializer")
        return consts[name]

    cur = inp.name
    node = only_consumer(cur)
    # Scaling: optional Cast to double, Div by a constant, Cast back to float.
    in_double = False
    if node.op_type == "Cast":
        take(node, "Cast")
        if _attrs(node).get("to") != TensorProto.DOUBLE:
            raise fail(f"node {node.name!r}: the input cast must be to double")
        in_double, cur = True, node.output[0]
        node = only_consumer(cur)
    take(node, "Div")
    if node.input[0] != cur:
        raise fail(f"node {node.name!r}: the observation must be the dividend")
    divisor = const(node.input[1], "divisor", node)
    want: type[np.floating[Any]] = np.float64 if in_double else np.float32
    if divisor.dtype != want:
        raise fail(f"node {node.name!r}: divisor is {divisor.dtype}, expected {np.dtype(want)}")
    if divisor.size not in (1, n_inputs) or divisor.ndim > 2:
        raise fail(f"node {node.name!r}: divisor has shape {divisor.shape}, expected ({n_inputs},)")
    divisor = np.broadcast_to(divisor.reshape(-1), (n_inputs,)).astype(want)
    cur = node.output[0]
    if in_double:
        node = only_consumer(cur)
        take(node, "Cast")
        if _attrs(node).get("to") != TensorProto.FLOAT:
            raise fail(f"node {node.name!r}: the scaled observation must be cast back to float")
        cur = node.output[0]
    node = only_consumer(cur)
    if node.op_type in ("Flatten", "Identity"):
        take(node, node.op_type)
        if node.op_type == "Flatten" and _attrs(node).get("axis", 1) != 1:
            raise fail(f"node {node.name!r}: only Flatten(axis=1) is supported")
        cur = node.output[0]

    layers: list[DenseLayer] = []
    width = n_inputs
    while True:
        if len(layers) >= MAX_LAYERS:
            raise fail(f"more than {MAX_LAYERS} dense layers (the weights format's limit)")
        node = only_consumer(cur)
        k = len(layers)
        if node.op_type == "Gemm":
            take(node, "Gemm")
            a = _attrs(node)
            if a.get("alpha", 1.0) != 1.0 or a.get("beta", 1.0) != 1.0 or a.get("transA", 0) != 0:
                raise fail(f"node {node.name!r}: Gemm with alpha/beta != 1 or transA is not supported")
            if node.input[0] != cur or len(node.input) < 3 or not node.input[2]:
                raise fail(f"node {node.name!r}: expected Gemm(x, W, b) on the previous layer's output")
            w = const(node.input[1], "weight", node)
            w = w if a.get("transB", 0) == 1 else w.T
            b = const(node.input[2], "bias", node)
            out = node.output[0]
        elif node.op_type == "MatMul":
            take(node, "MatMul")
            if node.input[0] != cur:
                raise fail(f"node {node.name!r}: expected MatMul(x, W) on the previous layer's output")
            w = const(node.input[1], "weight", node).T
            add = only_consumer(node.output[0])
            take(add, "Add")
            other = [n for n in add.input if n != node.output[0]]
            if len(other) != 1:
                raise fail(f"node {add.name!r}: expected Add(x W, b)")
            b = const(other[0], "bias", add)
            out = add.output[0]
        else:
            raise fail(f"node {node.name!r}: expected a dense layer (Gemm, or MatMul then Add), found {node.op_type}")
        for arr, what in ((w, "weight"), (b, "bias")):
            if arr.dtype != np.float32:
                raise fail(f"layer {k} ({node.name!r}): {what} is {arr.dtype}, expected float32")
        if w.ndim != 2 or w.shape[1] != width:
            raise fail(f"layer {k} ({node.name!r}): weight of shape {w.shape} does not take {width} inputs")
        b = b.reshape(-1)
        if b.size != w.shape[0]:
            raise fail(f"layer {k} ({node.name!r}): bias has {b.size} values for {w.shape[0]} outputs")
        width = int(w.shape[0])
        w32, b32 = np.ascontiguousarray(w, np.float32), np.ascontiguousarray(b, np.float32)
        if out in outputs:
            layers.append(DenseLayer(w32, b32, relu=False))
            cur = out
            break
        relu = only_consumer(out)
        take(relu, "Relu")
        layers.append(DenseLayer(w32, b32, relu=True))
        cur = relu.output[0]
        if cur in outputs:
            raise fail(f"output {cur!r} follows a Relu: the last layer must be linear (it gives the logits)")
    logits = cur
    for user in consumers.get(logits, []):
        take(user, "ArgMax")
        a = _attrs(user)
        if a.get("axis", 0) not in (1, -1) or a.get("keepdims", 1) != 0 or a.get("select_last_index", 0) != 0:
            raise fail(f"node {user.name!r}: ArgMax must take axis 1, keepdims 0, first index")
    extra = [n for n in g.node if n.op_type != "Constant" and id(n) not in visited]
    if extra:
        raise fail(
            "unexpected node(s) " + ", ".join(f"{n.op_type} {n.name!r}" for n in extra) + " outside the actor chain"
        )

    meta = {p.key: p.value for p in model.metadata_props}

    def meta_list(key: str) -> list[float] | None:
        if key not in meta:
            return None
        try:
            values = json.loads(meta[key])
        except json.JSONDecodeError as e:
            raise fail(f"metadata {key}: not JSON: {e}") from e
        if not isinstance(values, list) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in values
        ):
            raise fail(f"metadata {key}: expected a JSON list of numbers, got {meta[key]!r}")
        return [float(v) for v in values]

    scale = meta_list(META_OBS_SCALE)
    if scale is None:
        if not in_double:
            raise fail(
                f"no {META_OBS_SCALE} metadata and the graph divides by float32 constants: the exact f64 "
                "observation scale is unknown"
            )
        scale = [float(v) for v in divisor]
    if len(scale) != n_inputs:
        raise fail(f"metadata {META_OBS_SCALE} has {len(scale)} values for {n_inputs} inputs")
    if not all(math.isfinite(v) and v > 0 for v in scale):
        raise fail(f"metadata {META_OBS_SCALE}: values must be finite and > 0, got {scale}")
    as_graph = np.asarray(scale, dtype=np.float64).astype(want)
    if not np.array_equal(as_graph, divisor):
        raise fail(f"metadata {META_OBS_SCALE} {scale} disagrees with the graph's divisor {divisor.tolist()}")
    levels = meta_list(META_LEVELS)
    if levels is not None and len(levels) != width:
        raise fail(f"metadata {META_LEVELS} has {len(levels)} levels but the logits {width}")
    period: float | None = None
    if META_CONTROL_PERIOD in meta:
        text = meta[META_CONTROL_PERIOD]
        try:
            value = float(text)
        except ValueError:
            raise fail(f"metadata {META_CONTROL_PERIOD}: expected a number of seconds, got {text!r}") from None
        period = check_control_period(value, f"{where}: metadata {META_CONTROL_PERIOD}")
    return ActorGraph(tuple(scale), None if levels is None else tuple(levels), layers, period)


# -- weights format -----------------------------------------------------------------------------


def layer_types(n_layers: int, precision: str, input_layer: str | None = None) -> list[str]:
    """The stored type of each of ``n_layers`` layers at ``precision`` (``f32``, ``int8``,
    ``int16``); ``input_layer`` overrides the type of the first layer (for example int16 in an
    otherwise int8 file)."""
    if precision not in WEIGHT_TYPES:
        raise ConfigError(f"precision: expected one of {', '.join(WEIGHT_TYPES)}, got {precision!r}")
    if input_layer is not None and input_layer not in WEIGHT_TYPES:
        raise ConfigError(f"input_layer: expected one of {', '.join(WEIGHT_TYPES)}, got {input_layer!r}")
    return [input_layer if (k == 0 and input_layer is not None) else precision for k in range(n_layers)]


def encode_weights(
    layers: Sequence[DenseLayer],
    types: Sequence[str],
    obs_scale: Sequence[float],
    obs_limit: Sequence[float],
    levels_a: Sequence[float],
    fallback_level: int,
    control_period_s: float,
) -> bytes:
    """The bytes of a weights file, version 1 (docs/weights-format.md), written by the runner's
    own encoder and quantiser (:func:`mrd._core.encode_weights`, ``policy_runner::encode``) and
    validated by its parser: a file the runner would refuse is an :class:`~mrd.InputError`
    naming the field. ``types`` is :func:`layer_types`."""
    levels = _check_levels(levels_a, "levels_a")
    period = check_control_period(control_period_s, "control_period_s")
    if isinstance(fallback_level, bool) or not isinstance(fallback_level, int) or not 0 <= fallback_level < len(levels):
        raise ConfigError(f"fallback_level: {fallback_level!r} is not a level (0..{len(levels) - 1})")
    if len(types) != len(layers):
        raise ConfigError(f"types: {len(types)} layer types for {len(layers)} layers")
    records = [
        (np.ascontiguousarray(layer.weight, np.float32), np.ascontiguousarray(layer.bias, np.float32), layer.relu, t)
        for layer, t in zip(layers, types, strict=True)
    ]
    return _core.encode_weights(
        records, [float(v) for v in obs_scale], [float(v) for v in obs_limit], list(levels), fallback_level, period
    )


def scale_observations(obs_raw: npt.NDArray[Any], obs_scale: Sequence[float]) -> F32:
    """``(raw / obs_scale)`` in f64, rounded to f32 (``mrd_core::env::observe``)."""
    scaled = np.asarray(obs_raw, dtype=np.float64) / np.asarray(obs_scale, dtype=np.float64)
    return scaled.astype(np.float32)


def f32_error_bound(layers: Sequence[DenseLayer], x: F32) -> npt.NDArray[np.float64]:
    """Per state and logit, a bound on the error of an f32 forward pass of ``layers`` on the
    (exact, f32) inputs ``x``, whatever the order of its sums (Higham, *Accuracy and Stability
    of Numerical Algorithms*, §3.1), to first order: a layer of fan-in ``n`` adds at most
    ``g(n+1)·(|W||h| + |b|)`` (``h`` its exact input) to the error ``|W|·e`` it inherits (ReLU
    does not grow it), ``g(k) = k u / (1 - k u)``."""
    h = np.asarray(x, dtype=np.float64)  # the exact activations (f64 carries them to 1e-16)
    err = np.zeros_like(h)
    for layer in layers:
        w = layer.weight.astype(np.float64)
        b = layer.bias.astype(np.float64)
        n = w.shape[1] + 1
        gamma = n * UNIT_ROUNDOFF_F32 / (1 - n * UNIT_ROUNDOFF_F32)
        err = err @ np.abs(w).T + gamma * (np.abs(h) @ np.abs(w).T + np.abs(b))
        h = h @ w.T + b
        if layer.relu:
            h = np.maximum(h, 0.0)
    return err


def weights_logits(weights: bytes, x: F32) -> F32:
    """Logits of the weights file ``weights`` on scaled inputs ``x`` ``(N, n_inputs)``: the
    runner's own forward pass (:func:`mrd._core.policy_logits`), so a check compares exactly
    what will run."""
    return _core.policy_logits(weights, np.ascontiguousarray(x, dtype=np.float32))


def _obs_limit(obs_limit: Sequence[float] | None, n_inputs: int, where: str) -> tuple[float, ...]:
    limit = tuple(float(v) for v in (DEFAULT_OBS_LIMIT[:n_inputs] if obs_limit is None else obs_limit))
    if len(limit) != n_inputs:
        raise ConfigError(f"{where}: obs_limit has {len(limit)} values but the actor takes {n_inputs} inputs")
    if not all(math.isfinite(v) and v > 0 for v in limit):
        raise ConfigError(f"{where}: obs_limit values must be finite and > 0, got {list(limit)}")
    return limit


def onnx_to_weights(
    onnx_path: str | Path,
    out_path: str | Path,
    precision: str = "f32",
    levels_a: Sequence[float] | None = None,
    fallback_level: int = DEFAULT_FALLBACK_LEVEL,
    obs_limit: Sequence[float] | None = None,
    input_layer: str | None = None,
    control_period_s: float | None = None,
) -> dict[str, Any]:
    """Convert ``actor.onnx`` into a weights file at ``out_path`` (written atomically).

    ``precision`` is ``f32``, ``int8`` or ``int16``; ``input_layer`` overrides the first layer's
    type (``int16`` keeps the 4 → 64 layer finer in an int8 file). The levels and the control
    period come from the ONNX metadata unless ``levels_a`` or ``control_period_s`` is given,
    ``obs_limit`` defaults to :data:`DEFAULT_OBS_LIMIT` (the sensor range, raw units) and
    ``fallback_level`` to 0 A. Returns the layout written."""
    src = Path(onnx_path)
    graph = read_onnx_actor(src)
    levels = graph.levels_a if levels_a is None else tuple(float(v) for v in levels_a)
    if levels is None:
        raise ConfigError(f"{src}: no {META_LEVELS} metadata; give the current-level table (levels_a)")
    if control_period_s is not None:
        period = check_control_period(control_period_s, "control_period_s")
    elif graph.control_period_s is not None:
        period = graph.control_period_s
    else:
        raise ConfigError(f"{src}: no {META_CONTROL_PERIOD} metadata; give the control period (control_period_s)")
    n_levels = graph.layers[-1].weight.shape[0]
    if len(levels) != n_levels:
        raise ConfigError(f"{src}: levels_a has {len(levels)} levels but the actor {n_levels} logits")
    limit = _obs_limit(obs_limit, len(graph.obs_scale), str(src))
    types = layer_types(len(graph.layers), precision, input_layer)
    data = encode_weights(graph.layers, types, graph.obs_scale, limit, levels, fallback_level, period)
    atomic_save(out_path, _writer(data))
    return {
        "file": Path(out_path).name,
        "bytes": len(data),
        "crc32": f"{zlib.crc32(data[:-4]) & 0xFFFFFFFF:08x}",
        "precision": precision,
        "layer_types": types,
        "layers": [f"{w.weight.shape[1]}->{w.weight.shape[0]}{' relu' if w.relu else ''}" for w in graph.layers],
        "obs_scale": list(graph.obs_scale),
        "obs_limit": list(limit),
        "levels_a": list(levels),
        "fallback_level": fallback_level,
        "control_period_s": period,
    }


# -- everything ---------------------------------------------------------------------------------


def export_all(
    model_zip: str | Path,
    out_dir: str | Path,
    precisions: Sequence[str] = ("f32", "int8"),
    fallback_level: int = DEFAULT_FALLBACK_LEVEL,
    input_layer: str = "int8",
    obs_limit: Sequence[float] | None = None,
    levels_a: Sequence[float] | None = None,
    seed: int = 0,
    control_period_s: float | None = None,
    c_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Export ``model_zip`` (or its directory) into ``out_dir``: ``actor.onnx``, one weights file
    per precision (``weights.bin``, ``weights-int8.bin``, ``weights-int16.bin``) converted from
    the ONNX file, and ``export_check.json`` with the figures this returns:

    * ``onnx.ort_vs_torch``: onnxruntime vs torch logits on the check states;
    * ``weights.<precision>``: the file's layout and size, its decisions and logits (computed with
      the format's arithmetic) against onnxruntime, and for quantised files against the f32 file
      and the size ratio to it.

    ``input_layer`` (``int8`` or ``int16``) is the type of the first layer of the int8 file.
    ``int8q`` (implied by ``c_dir``) writes the integer-only v2 file and compares its integer
    decisions with the f32 file's; ``c_dir`` receives ``mrd_policy.h`` and ``mrd_policy.c``.
    The control period (written into ``actor.onnx``'s metadata and every weights file) is the
    ``[sim] control_period_s`` of ``config.toml`` beside the model unless ``control_period_s``
    is given. Raises ``RuntimeError`` when the ONNX or the f32 check fails (the JSON is written first)."""
    if not precisions:
        raise ConfigError("precision: give at least one of " + ", ".join(WEIGHT_TYPES))
    for p in precisions:
        if p not in WEIGHTS_FILES:
            raise ConfigError(f"precision: expected some of {', '.join(WEIGHTS_FILES)}, got {p!r}")
    if input_layer not in ("int8", "int16"):
        raise ConfigError(f"input_layer: expected int8 or int16, got {input_layer!r}")
    if c_dir is not None and "int8q" not in precisions:
        precisions = [*precisions, "int8q"]
    out = Path(out_dir)
    if control_period_s is not None:
        control_period_s = check_control_period(control_period_s, "control_period_s")
    exported = _export_onnx(model_zip, out, levels_a, seed, fallback_level, control_period_s)
    result: dict[str, Any] = {"onnx": exported.check, "weights": {}, "versions": _versions()}
    onnx_file = out / ONNX_FILE
    graph = read_onnx_actor(onnx_file)
    period = exported.check["control_period_s"]
    limit = _obs_limit(obs_limit, len(graph.obs_scale), str(onnx_file))
    x = scale_observations(exported.states, graph.obs_scale)
    levels = tuple(levels_a) if levels_a is not None else (graph.levels_a or ())
    f32_file = encode_weights(
        graph.layers, layer_types(len(graph.layers), "f32"), graph.obs_scale, limit, levels, fallback_level, period
    )
    f32_logits = weights_logits(f32_file, x)
    f32_bytes: int | None = None
    failures: list[str] = []
    if not exported.check["ort_vs_torch"]["passed"]:
        failures.append("ONNX (onnxruntime vs torch)")
    for precision in sorted(set(precisions), key=list(WEIGHTS_FILES).index):
        if precision == "int8q":
            result["weights"][precision] = _write_int8q(out, f32_file, f32_logits, exported, c_dir)
            continue
        first = input_layer if precision == "int8" else None
        info = onnx_to_weights(
            onnx_file,
            out / WEIGHTS_FILES[precision],
            precision,
            levels_a=levels_a,
            fallback_level=fallback_level,
            obs_limit=limit,
            input_layer=first,
        )
        # The file as written is what the runner will load: its logits, by the runner's code.
        logits = weights_logits((out / WEIGHTS_FILES[precision]).read_bytes(), x)
        info["vs_onnxruntime"] = compare_decisions(exported.ort_logits, logits)
        if precision == "f32":
            f32_bytes = info["bytes"]
            check = info["vs_onnxruntime"]
            bound = 2 * f32_error_bound(graph.layers, x)  # both runtimes err by at most the bound
            diff = np.abs(exported.ort_logits.astype(np.float64) - logits.astype(np.float64))
            check["max_diff_over_f32_bound"] = float(np.max(diff / bound))
            check["passed"] = bool(np.all(diff <= bound) and check["disagreements_outside_ties"] == 0)
            if not check["passed"]:
                failures.append("f32 weights (format arithmetic vs onnxruntime)")
        else:
            vs = compare_decisions(f32_logits, logits)
            vs["by_source"] = {
                name: float(np.mean(np.argmax(f32_logits[a:b], 1) == np.argmax(logits[a:b], 1)))
                for name, (a, b) in exported.sources.items()
            }
            info["vs_f32"] = vs
        result["weights"][precision] = info
    if f32_bytes is None:  # the ratio is to the f32 file that would have been written
        f32_bytes = len(f32_file)
    for precision, info in result["weights"].items():
        if precision != "f32":
            info["size_ratio_vs_f32"] = info["bytes"] / f32_bytes
    atomic_write_text(out / CHECK_FILE, json.dumps(result, indent=2) + "\n")
    if failures:
        raise RuntimeError(f"export check failed ({', '.join(failures)}); figures in {out / CHECK_FILE}")
    return result


def _write_int8q(
    out: Path, f32_file: bytes, f32_logits: F32, exported: _Exported, c_dir: str | Path | None
) -> dict[str, Any]:
    """Writes ``weights-int8q.bin`` (and the C into ``c_dir``): the f32 file quantised by the
    runner on the closed-loop check states; returns its figures against the f32 file."""
    states = np.asarray(exported.states, dtype=np.float64)
    rows = [np.arange(*exported.sources[k]) for k in CALIBRATION_SOURCES if k in exported.sources]
    calibration = np.ascontiguousarray(states[np.concatenate(rows)] if rows else states)
    data = _core.quantize_weights(f32_file, calibration)
    atomic_save(out / WEIGHTS_FILES["int8q"], _writer(data))
    levels = _core.int_policy_levels(data, np.ascontiguousarray(states))
    f32_levels = np.argmax(f32_logits, axis=1)
    agree = levels == f32_levels
    info: dict[str, Any] = {
        "file": WEIGHTS_FILES["int8q"],
        "bytes": len(data),
        "crc32": f"{zlib.crc32(data[:-4]) & 0xFFFFFFFF:08x}",
        "precision": "int8q",
        "format_version": 2,
        "layer_types": ["int8q"],
        "calibration_states": int(calibration.shape[0]),
        "vs_f32": {
            "states": int(agree.size),
            "argmax_agree": int(agree.sum()),
            "argmax_agreement": float(agree.mean()),
            "by_source": {name: float(np.mean(agree[a:b])) for name, (a, b) in exported.sources.items()},
        },
    }
    if c_dir is not None:
        header, source = _core.emit_c(data, WEIGHTS_FILES["int8q"])
        cdir = Path(c_dir)
        cdir.mkdir(parents=True, exist_ok=True)
        for name, text in zip(C_FILES, (header, source), strict=True):
            atomic_write_text(cdir / name, text)
        info["c"] = [str(cdir / name) for name in C_FILES]
    return info


#: Alias: the one call that converts a trained model into every deployment file.
convert = export_all
