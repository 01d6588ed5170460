"""The files of an export directory (their names) and the writer of their bytes."""

from __future__ import annotations

import os
from collections.abc import Callable

#: Output file of each precision (``int8q``: the integer-only format v2).
WEIGHTS_FILES = {
    "f32": "weights.bin",
    "int8": "weights-int8.bin",
    "int16": "weights-int16.bin",
    "int8q": "weights-int8q.bin",
}
#: Files of the generated C (``--c``).
C_FILES = ("mrd_policy.h", "mrd_policy.c")
ONNX_FILE = "actor.onnx"
CHECK_FILE = "export_check.json"
#: The training run's config, copied beside ``actor.onnx`` so that ``mrd evaluate --model
#: DIR/actor.onnx`` runs the exported actor with the physics and level table it was trained
#: with (:func:`mrd.evaluate.run_physics` reads ``config.toml`` beside a model).
CONFIG_FILE = "config.toml"


def _writer(data: bytes) -> Callable[[str], None]:
    """A writer of ``data`` for :func:`mrd.io.atomic_save`."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    return write
