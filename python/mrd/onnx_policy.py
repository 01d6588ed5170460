"""An exported ``actor.onnx`` as a closed-loop policy under onnxruntime (core install: no torch).

``mrd evaluate --model DIR/actor.onnx`` runs it like a ``model.zip``; the file's metadata (the
current-level table and the control period written by ``mrd export``) must match the
evaluation config."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mrd.config import Config
from mrd.errors import ConfigError
from mrd.io import MAX_MODEL_BYTES, check_size

#: metadata_props keys of ``actor.onnx`` (written by :mod:`mrd.export.onnx_io`).
META_LEVELS = "mrd.levels_a"
META_CONTROL_PERIOD = "mrd.control_period_s"


def is_onnx(model_path: str | Path) -> bool:
    """True for an exported ONNX actor (by its ``.onnx`` suffix)."""
    return Path(model_path).suffix.lower() == ".onnx"


class OnnxPolicy:
    """The greedy policy of ``actor.onnx``: its ``level`` output for the *raw* observation
    (``raw_observation``: :func:`mrd.evaluate.run_policy` passes the closed loop's raw
    observables as float32, of which the actor takes the first ``n_inputs`` and scales them in
    the graph as the env does)."""

    raw_observation = True

    def __init__(self, model_path: str | Path, config: Config) -> None:
        import onnxruntime as ort

        path = Path(model_path)
        if not path.is_file():
            raise ConfigError(f"{path}: no such ONNX file")
        check_size(path, "model", MAX_MODEL_BYTES)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self._session: Any = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own types for a file that is not a model
            raise ConfigError(f"{path}: not an ONNX model ({e})") from e
        names = {i.name for i in self._session.get_inputs()}
        outputs = {o.name for o in self._session.get_outputs()}
        if names != {"obs_raw"} or "level" not in outputs:
            raise ConfigError(f"{path}: not an actor exported by mrd export (inputs {sorted(names)})")
        width = self._session.get_inputs()[0].shape[1]
        if not isinstance(width, int):
            raise ConfigError(f"{path}: obs_raw has no fixed width ({width!r})")
        #: The observation components the actor takes (the first ``n_inputs`` observables).
        self.n_inputs = width
        meta = self._session.get_modelmeta().custom_metadata_map
        here = [float(x) for x in config["env"]["current_levels_a"]]
        if META_LEVELS in meta and [float(x) for x in json.loads(meta[META_LEVELS])] != here:
            raise ConfigError(
                f"{path}: exported with current levels {meta[META_LEVELS]}, the evaluation config has {here}; "
                "pass --config with the same levels"
            )
        #: Its action count (the exported level table's length; None for an actor without the
        #: metadata), which :func:`mrd.evaluate.run_policy` checks against its config.
        self.n_actions: int | None = len(json.loads(meta[META_LEVELS])) if META_LEVELS in meta else None
        period = float(config["sim"]["control_period_s"])
        if META_CONTROL_PERIOD in meta and float(meta[META_CONTROL_PERIOD]) != period:
            raise ConfigError(
                f"{path}: exported at control_period_s {meta[META_CONTROL_PERIOD]}, the evaluation uses {period}; "
                "pass --config with [sim] control_period_s of the export"
            )

    def __call__(self, obs_raw: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        x = np.ascontiguousarray(obs_raw[:, : self.n_inputs], dtype=np.float32)
        out = self._session.run(["level"], {"obs_raw": x})
        return np.asarray(out[0], dtype=np.int64)
