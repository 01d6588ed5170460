"""The dense layer: what every stage of the export hands on (the SB3 actor, ``actor.onnx`` and
the weights file all hold a chain of them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class DenseLayer:
    """One dense layer of the actor: ``y = act(weight @ x + bias)``."""

    weight: F32
    """``(n_out, n_in)``, float32."""
    bias: F32
    """``(n_out,)``, float32."""
    relu: bool
    """ReLU after the layer (the last layer has none: it gives the logits)."""
