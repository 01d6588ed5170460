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

The modules, one concern each (this package re-exports their public names):

* :mod:`~mrd.export.layers`: :class:`DenseLayer`, the dense layer every stage hands on;
* :mod:`~mrd.export.limits`: what the weights format can hold and the checks of the control period,
  the level table and the sensor range;
* :mod:`~mrd.export.files`: the names of the files an export writes, and their writer;
* :mod:`~mrd.export.actor`: the PPO ``model.zip``, its run's config, its actor's layers and the
  torch module of them;
* :mod:`~mrd.export.states`: the check states and the comparison of two runtimes' logits;
* :mod:`~mrd.export.onnx_io`: writing ``actor.onnx`` and checking onnxruntime against torch;
* :mod:`~mrd.export.onnx_reader`: reading ``actor.onnx`` back into dense layers and metadata;
* :mod:`~mrd.export.weights`: the weights files (encoding, the runner's logits, the f32 error
  bound, the conversion from ``actor.onnx``);
* :mod:`~mrd.export.pipeline`: :func:`export_all`, the whole export with the integer-only file and
  the generated C.

Only the stage that needs them imports torch, stable-baselines3, onnx and onnxruntime (inside its
functions), so importing this package needs none of them.
"""

from __future__ import annotations

from mrd.export.actor import _model_path as _model_path
from mrd.export.actor import actor_layers, actor_module, run_env_config
from mrd.export.files import C_FILES, CHECK_FILE, CONFIG_FILE, ONNX_FILE, WEIGHTS_FILES
from mrd.export.layers import F32, DenseLayer
from mrd.export.limits import (
    DEFAULT_FALLBACK_LEVEL,
    DEFAULT_OBS_LIMIT,
    MAX_CONTROL_PERIOD_S,
    MAX_INPUTS,
    MAX_LAYERS,
    MAX_LEVELS,
    MAX_WIDTH,
    check_control_period,
)
from mrd.export.onnx_io import (
    FORMAT_TAG,
    META_FORMAT,
    META_OBS_NAMES,
    META_SOURCE_SHA256,
    OPSET,
    ORT_TOLERANCE,
    export_onnx,
    onnx_logits,
)
from mrd.export.onnx_reader import META_OBS_SCALE, ActorGraph, read_onnx_actor
from mrd.export.pipeline import CALIBRATION_SOURCES, convert, export_all
from mrd.export.states import (
    CHECK_POLICY_STEPS,
    CHECK_RANDOM_STEPS,
    CHECK_ROADS,
    CHECK_SEEDS,
    CHECK_STATES,
    CHECK_UNIFORM,
    TIE_TOLERANCE,
    UNIFORM_BOX,
    check_states,
    compare_decisions,
)
from mrd.export.weights import (
    UNIT_ROUNDOFF_F32,
    WEIGHT_TYPES,
    encode_weights,
    f32_error_bound,
    layer_types,
    onnx_to_weights,
    scale_observations,
    weights_logits,
)
from mrd.onnx_policy import META_CONTROL_PERIOD, META_LEVELS

__all__ = [
    "CALIBRATION_SOURCES",
    "CHECK_FILE",
    "CHECK_POLICY_STEPS",
    "CHECK_RANDOM_STEPS",
    "CHECK_ROADS",
    "CHECK_SEEDS",
    "CHECK_STATES",
    "CHECK_UNIFORM",
    "CONFIG_FILE",
    "C_FILES",
    "DEFAULT_FALLBACK_LEVEL",
    "DEFAULT_OBS_LIMIT",
    "F32",
    "FORMAT_TAG",
    "MAX_CONTROL_PERIOD_S",
    "MAX_INPUTS",
    "MAX_LAYERS",
    "MAX_LEVELS",
    "MAX_WIDTH",
    "META_CONTROL_PERIOD",
    "META_FORMAT",
    "META_LEVELS",
    "META_OBS_NAMES",
    "META_OBS_SCALE",
    "META_SOURCE_SHA256",
    "ONNX_FILE",
    "OPSET",
    "ORT_TOLERANCE",
    "TIE_TOLERANCE",
    "UNIFORM_BOX",
    "UNIT_ROUNDOFF_F32",
    "WEIGHTS_FILES",
    "WEIGHT_TYPES",
    "ActorGraph",
    "DenseLayer",
    "actor_layers",
    "actor_module",
    "check_control_period",
    "check_states",
    "compare_decisions",
    "convert",
    "encode_weights",
    "export_all",
    "export_onnx",
    "f32_error_bound",
    "layer_types",
    "onnx_logits",
    "onnx_to_weights",
    "read_onnx_actor",
    "run_env_config",
    "scale_observations",
    "weights_logits",
]
