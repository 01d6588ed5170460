"""The weights files (docs/weights-format.md v1): the layer types of a precision, encoding and
decoding through the runner's own code (:mod:`mrd._core`), the f32 error bound the f32 file is
checked against, and the conversion of ``actor.onnx`` into a file."""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mrd import _core
from mrd.errors import ConfigError
from mrd.export.files import _writer
from mrd.export.layers import F32, DenseLayer
from mrd.export.limits import DEFAULT_FALLBACK_LEVEL, _check_levels, _obs_limit, check_control_period
from mrd.export.onnx_reader import read_onnx_actor
from mrd.io import atomic_save
from mrd.onnx_policy import META_CONTROL_PERIOD, META_LEVELS

#: Weight types of a layer record.
WEIGHT_TYPES = {"f32": 0, "int8": 1, "int16": 2}
#: The weights file sums in its own fixed order (not the GEMM order of onnxruntime), so its
#: logits are held to the forward error bound of f32 arithmetic (:func:`f32_error_bound`, for
#: both runtimes: twice the bound), and its decisions to 100 % outside ties.
UNIT_ROUNDOFF_F32 = 2.0**-24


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


#: How two f32 forward passes of the same layers are held to each other (the ONNX export's
#: onnxruntime against torch, the f32 weights file against onnxruntime).
F32_AGREEMENT = "within twice the f32 forward error bound (f32_error_bound)"


def f32_agreement(layers: Sequence[DenseLayer], x: F32, a: F32, b: F32) -> tuple[float, bool]:
    """How far apart the logits ``a`` and ``b`` of two f32 forward passes of ``layers`` on ``x``
    are, as the largest ratio to twice :func:`f32_error_bound` (each pass errs by at most the
    bound, whatever the order of its sums), and whether every logit is within it."""
    bound = 2 * f32_error_bound(layers, x)
    diff = np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))
    return float(np.max(diff / bound)), bool(np.all(diff <= bound))


def weights_logits(weights: bytes, x: F32) -> F32:
    """Logits of the weights file ``weights`` on scaled inputs ``x`` ``(N, n_inputs)``: the
    runner's own forward pass (:func:`mrd._core.policy_logits`), so a check compares exactly
    what will run."""
    return _core.policy_logits(weights, np.ascontiguousarray(x, dtype=np.float32))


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
