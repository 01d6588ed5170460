"""Reading ``actor.onnx`` back (initializers, graph and metadata, never the pickle): the dense
chain it holds and the observation scale, level table and control period it carries, checked to
be the chain the weights format can hold. onnx is imported inside the functions."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mrd.errors import ConfigError
from mrd.export.layers import DenseLayer
from mrd.export.limits import MAX_LAYERS, check_control_period
from mrd.onnx_policy import META_CONTROL_PERIOD, META_LEVELS

if TYPE_CHECKING:
    import onnx

#: metadata_props key of ``actor.onnx`` with the f64 observation scale (a JSON list). ``META_LEVELS``
#: and the control period ``META_CONTROL_PERIOD`` are defined with their reader, :mod:`mrd.onnx_policy`.
META_OBS_SCALE = "mrd.obs_scale"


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
