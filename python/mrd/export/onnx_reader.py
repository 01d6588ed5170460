"""Reading ``actor.onnx`` back (initializers, graph and metadata, never the pickle): the dense
chain it holds and the observation scale, level table and control period it carries, checked to
be the chain the weights format can hold. onnx is imported inside the functions."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mrd.errors import ConfigError
from mrd.export.layers import F32, DenseLayer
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
    path = Path(onnx_path)
    model = _load_onnx(path)
    g = model.graph
    where = str(path)
    consts = _constants(g, where)
    inp, n_inputs = _graph_input(g, consts, where)
    walk = _Walk(where, consts, _consumers(g))
    scaling = _read_scaling(walk, inp, n_inputs)
    layers, logits = _read_dense_chain(walk, scaling.output, n_inputs, {o.name for o in g.output})
    _check_argmax(walk, logits)
    _check_no_other_node(walk, g)

    meta = {p.key: p.value for p in model.metadata_props}
    scale = _obs_scale(meta, scaling, n_inputs, where)
    levels = _meta_list(meta, META_LEVELS, where)
    width = int(layers[-1].weight.shape[0])
    if levels is not None and len(levels) != width:
        raise _fail(where, f"metadata {META_LEVELS} has {len(levels)} levels but the logits {width}")
    period = _control_period(meta, where)
    return ActorGraph(tuple(scale), None if levels is None else tuple(levels), layers, period)


def _fail(where: str, msg: str) -> ConfigError:
    return ConfigError(f"{where}: {msg}")


# -- the graph, node by node --------------------------------------------------------------------


def _constants(graph: onnx.GraphProto, where: str) -> dict[str, npt.NDArray[Any]]:
    """The constant tensors of ``graph`` by name: its initializers and its ``Constant`` nodes' values."""
    from onnx import numpy_helper

    consts: dict[str, npt.NDArray[Any]] = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    for node in graph.node:
        if node.op_type == "Constant":
            attrs = _attrs(node)
            if "value" not in attrs:
                raise _fail(where, f"Constant node {node.name!r} without a tensor value is not supported")
            consts[node.output[0]] = numpy_helper.to_array(attrs["value"])
    return consts


def _graph_input(graph: onnx.GraphProto, consts: dict[str, npt.NDArray[Any]], where: str) -> tuple[str, int]:
    """The name and the width ``n_inputs`` of the one graph input that is not a constant, checked
    to be float32 of shape ``(N, n_inputs)``."""
    from onnx import TensorProto

    inputs = [i for i in graph.input if i.name not in consts]
    if len(inputs) != 1:
        raise _fail(where, f"expected one graph input (the raw observation), found {len(inputs)}")
    inp = inputs[0]
    tt = inp.type.tensor_type
    dims = [d.dim_value if d.HasField("dim_value") else None for d in tt.shape.dim]
    if tt.elem_type != TensorProto.FLOAT or len(dims) != 2 or dims[1] is None:
        raise _fail(
            where, f"input {inp.name!r} must be float32 of shape (N, n_inputs), got type {tt.elem_type} dims {dims}"
        )
    return inp.name, int(dims[1])


def _consumers(graph: onnx.GraphProto) -> dict[str, list[Any]]:
    """The nodes (not ``Constant``) that read each tensor, by tensor name."""
    consumers: dict[str, list[Any]] = {}
    for node in graph.node:
        if node.op_type == "Constant":
            continue
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    return consumers


@dataclass
class _Walk:
    """A walk along the chain of one graph: its constants, the consumers of each tensor, and the
    nodes taken so far (every other node is refused at the end)."""

    where: str
    consts: dict[str, npt.NDArray[Any]]
    consumers: dict[str, list[Any]]
    visited: set[int] = field(default_factory=set)

    def fail(self, msg: str) -> ConfigError:
        return _fail(self.where, msg)

    def only_consumer(self, tensor: str) -> Any:
        users = self.consumers.get(tensor, [])
        if not users:
            raise self.fail(f"tensor {tensor!r} is not used and is not the logits output")
        if len(users) > 1:
            ops = ", ".join(f"{u.op_type} {u.name!r}" for u in users)
            raise self.fail(f"tensor {tensor!r} feeds several nodes ({ops}); expected a single chain")
        return users[0]

    def take(self, node: Any, op: str | tuple[str, ...]) -> None:
        ops = (op,) if isinstance(op, str) else op
        if node.op_type not in ops:
            raise self.fail(f"node {node.name!r}: expected {' or '.join(ops)}, found {node.op_type}")
        self.visited.add(id(node))

    def const(self, name: str, what: str, node: Any) -> npt.NDArray[Any]:
        if name not in self.consts:
            raise self.fail(f"node {node.name!r}: {what} {name!r} is not a constant initializer")
        return self.consts[name]


@dataclass(frozen=True)
class _Scaling:
    """The input scaling :func:`_read_scaling` found."""

    output: str
    """The tensor after it: the input of the first dense layer."""
    in_double: bool
    """Whether the division is in f64 (``Cast`` to double before it)."""
    divisor: npt.NDArray[Any]
    """``(n_inputs,)``, of type :attr:`dtype`."""
    dtype: type[np.floating[Any]]


def _read_scaling(walk: _Walk, inp: str, n_inputs: int) -> _Scaling:
    """``[Cast(double)] → Div(const) → [Cast(float)] → [Flatten(axis=1) | Identity]`` from the graph input."""
    from onnx import TensorProto

    cur = inp
    node = walk.only_consumer(cur)
    # Scaling: optional Cast to double, Div by a constant, Cast back to float.
    in_double = False
    if node.op_type == "Cast":
        walk.take(node, "Cast")
        if _attrs(node).get("to") != TensorProto.DOUBLE:
            raise walk.fail(f"node {node.name!r}: the input cast must be to double")
        in_double, cur = True, node.output[0]
        node = walk.only_consumer(cur)
    walk.take(node, "Div")
    if node.input[0] != cur:
        raise walk.fail(f"node {node.name!r}: the observation must be the dividend")
    divisor = walk.const(node.input[1], "divisor", node)
    want: type[np.floating[Any]] = np.float64 if in_double else np.float32
    if divisor.dtype != want:
        raise walk.fail(f"node {node.name!r}: divisor is {divisor.dtype}, expected {np.dtype(want)}")
    if divisor.size not in (1, n_inputs) or divisor.ndim > 2:
        raise walk.fail(f"node {node.name!r}: divisor has shape {divisor.shape}, expected ({n_inputs},)")
    divisor = np.broadcast_to(divisor.reshape(-1), (n_inputs,)).astype(want)
    cur = node.output[0]
    if in_double:
        node = walk.only_consumer(cur)
        walk.take(node, "Cast")
        if _attrs(node).get("to") != TensorProto.FLOAT:
            raise walk.fail(f"node {node.name!r}: the scaled observation must be cast back to float")
        cur = node.output[0]
    node = walk.only_consumer(cur)
    if node.op_type in ("Flatten", "Identity"):
        walk.take(node, node.op_type)
        if node.op_type == "Flatten" and _attrs(node).get("axis", 1) != 1:
            raise walk.fail(f"node {node.name!r}: only Flatten(axis=1) is supported")
        cur = node.output[0]
    return _Scaling(cur, in_double, divisor, want)


def _read_dense_chain(walk: _Walk, cur: str, n_inputs: int, outputs: set[str]) -> tuple[list[DenseLayer], str]:
    """The dense layers from tensor ``cur`` (``n_inputs`` wide) to the graph output they end at,
    ``(Gemm | MatMul → Add) → Relu → ... → (Gemm | MatMul → Add)``; returns them and that output."""
    layers: list[DenseLayer] = []
    width = n_inputs
    while True:
        if len(layers) >= MAX_LAYERS:
            raise walk.fail(f"more than {MAX_LAYERS} dense layers (the weights format's limit)")
        node = walk.only_consumer(cur)
        k = len(layers)
        if node.op_type == "Gemm":
            w, b, out = _read_gemm(walk, node, cur)
        elif node.op_type == "MatMul":
            w, b, out = _read_matmul_add(walk, node, cur)
        else:
            raise walk.fail(
                f"node {node.name!r}: expected a dense layer (Gemm, or MatMul then Add), found {node.op_type}"
            )
        w32, b32 = _layer_arrays(walk, k, node, w, b, width)
        width = int(w32.shape[0])
        if out in outputs:
            layers.append(DenseLayer(w32, b32, relu=False))
            return layers, out
        relu = walk.only_consumer(out)
        walk.take(relu, "Relu")
        layers.append(DenseLayer(w32, b32, relu=True))
        cur = relu.output[0]
        if cur in outputs:
            raise walk.fail(f"output {cur!r} follows a Relu: the last layer must be linear (it gives the logits)")


def _read_gemm(walk: _Walk, node: Any, cur: str) -> tuple[npt.NDArray[Any], npt.NDArray[Any], str]:
    """``Gemm(cur, W, b)``: its weight ``(n_out, n_in)``, bias and output tensor."""
    walk.take(node, "Gemm")
    a = _attrs(node)
    if a.get("alpha", 1.0) != 1.0 or a.get("beta", 1.0) != 1.0 or a.get("transA", 0) != 0:
        raise walk.fail(f"node {node.name!r}: Gemm with alpha/beta != 1 or transA is not supported")
    if node.input[0] != cur or len(node.input) < 3 or not node.input[2]:
        raise walk.fail(f"node {node.name!r}: expected Gemm(x, W, b) on the previous layer's output")
    w = walk.const(node.input[1], "weight", node)
    w = w if a.get("transB", 0) == 1 else w.T
    b = walk.const(node.input[2], "bias", node)
    return w, b, node.output[0]


def _read_matmul_add(walk: _Walk, node: Any, cur: str) -> tuple[npt.NDArray[Any], npt.NDArray[Any], str]:
    """``MatMul(cur, W) → Add(·, b)``: the weight ``(n_out, n_in)``, bias and the Add's output tensor."""
    walk.take(node, "MatMul")
    if node.input[0] != cur:
        raise walk.fail(f"node {node.name!r}: expected MatMul(x, W) on the previous layer's output")
    w = walk.const(node.input[1], "weight", node).T
    add = walk.only_consumer(node.output[0])
    walk.take(add, "Add")
    other = [n for n in add.input if n != node.output[0]]
    if len(other) != 1:
        raise walk.fail(f"node {add.name!r}: expected Add(x W, b)")
    b = walk.const(other[0], "bias", add)
    return w, b, add.output[0]


def _layer_arrays(
    walk: _Walk, k: int, node: Any, w: npt.NDArray[Any], b: npt.NDArray[Any], width: int
) -> tuple[F32, F32]:
    """Layer ``k``'s weight and bias as contiguous float32, checked to be float32, to take
    ``width`` inputs and to have one bias per output."""
    for arr, what in ((w, "weight"), (b, "bias")):
        if arr.dtype != np.float32:
            raise walk.fail(f"layer {k} ({node.name!r}): {what} is {arr.dtype}, expected float32")
    if w.ndim != 2 or w.shape[1] != width:
        raise walk.fail(f"layer {k} ({node.name!r}): weight of shape {w.shape} does not take {width} inputs")
    b = b.reshape(-1)
    if b.size != w.shape[0]:
        raise walk.fail(f"layer {k} ({node.name!r}): bias has {b.size} values for {w.shape[0]} outputs")
    return np.ascontiguousarray(w, np.float32), np.ascontiguousarray(b, np.float32)


def _check_argmax(walk: _Walk, logits: str) -> None:
    """What reads the logits may only be ``ArgMax(axis=1, keepdims=0)`` taking the first index."""
    for user in walk.consumers.get(logits, []):
        walk.take(user, "ArgMax")
        a = _attrs(user)
        if a.get("axis", 0) not in (1, -1) or a.get("keepdims", 1) != 0 or a.get("select_last_index", 0) != 0:
            raise walk.fail(f"node {user.name!r}: ArgMax must take axis 1, keepdims 0, first index")


def _check_no_other_node(walk: _Walk, graph: onnx.GraphProto) -> None:
    """Every node of ``graph`` but the ``Constant`` ones must be on the chain the walk took."""
    extra = [n for n in graph.node if n.op_type != "Constant" and id(n) not in walk.visited]
    if extra:
        raise walk.fail(
            "unexpected node(s) " + ", ".join(f"{n.op_type} {n.name!r}" for n in extra) + " outside the actor chain"
        )


# -- the metadata -------------------------------------------------------------------------------


def _meta_list(meta: dict[str, str], key: str, where: str) -> list[float] | None:
    """The JSON list of numbers under ``key`` (``None`` when the key is absent)."""
    if key not in meta:
        return None
    try:
        values = json.loads(meta[key])
    except json.JSONDecodeError as e:
        raise _fail(where, f"metadata {key}: not JSON: {e}") from e
    if not isinstance(values, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        raise _fail(where, f"metadata {key}: expected a JSON list of numbers, got {meta[key]!r}")
    return [float(v) for v in values]


def _obs_scale(meta: dict[str, str], scaling: _Scaling, n_inputs: int, where: str) -> list[float]:
    """The f64 observation scale: the :data:`META_OBS_SCALE` metadata (or, without it, the graph's
    f64 divisor), checked to be what the graph divides by."""
    scale = _meta_list(meta, META_OBS_SCALE, where)
    if scale is None:
        if not scaling.in_double:
            raise _fail(
                where,
                f"no {META_OBS_SCALE} metadata and the graph divides by float32 constants: the exact f64 "
                "observation scale is unknown",
            )
        scale = [float(v) for v in scaling.divisor]
    if len(scale) != n_inputs:
        raise _fail(where, f"metadata {META_OBS_SCALE} has {len(scale)} values for {n_inputs} inputs")
    if not all(math.isfinite(v) and v > 0 for v in scale):
        raise _fail(where, f"metadata {META_OBS_SCALE}: values must be finite and > 0, got {scale}")
    as_graph = np.asarray(scale, dtype=np.float64).astype(scaling.dtype)
    if not np.array_equal(as_graph, scaling.divisor):
        raise _fail(
            where, f"metadata {META_OBS_SCALE} {scale} disagrees with the graph's divisor {scaling.divisor.tolist()}"
        )
    return scale


def _control_period(meta: dict[str, str], where: str) -> float | None:
    """The :data:`META_CONTROL_PERIOD` metadata, s (``None`` when absent)."""
    if META_CONTROL_PERIOD not in meta:
        return None
    text = meta[META_CONTROL_PERIOD]
    try:
        value = float(text)
    except ValueError:
        raise _fail(where, f"metadata {META_CONTROL_PERIOD}: expected a number of seconds, got {text!r}") from None
    return check_control_period(value, f"{where}: metadata {META_CONTROL_PERIOD}")
