"""An independent NumPy reader of the policy weights format v1 (docs/weights-format.md), for tests.

Written from the spec alone (it shares no code with :mod:`mrd.export`): it parses the bytes,
refuses every malformed file the spec lists (``ValueError`` naming the field) and evaluates the
actor with the spec's arithmetic, in f32: per output, the sum over the inputs in increasing
order starting from 0.0 (one multiply and one add per term), then the scale times the sum, then
the bias, then the activation. Decisions are the first index of the largest logit, and an input
that is non-finite or outside ``obs_limit`` takes the fallback level.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

MAGIC = b"MRDPOLCY"


@dataclass
class Layer:
    n_in: int
    n_out: int
    relu: bool
    weight_type: int
    scales: np.ndarray | None  # f32 (n_out,)
    weights: np.ndarray  # (n_out, n_in): f32, i8 or i16
    bias: np.ndarray  # f32 (n_out,)


@dataclass
class Policy:
    version: int
    n_inputs: int
    n_levels: int
    fallback_level: int
    control_period_s: float  # s
    obs_scale: np.ndarray  # f64
    obs_limit: np.ndarray  # f64
    levels_a: np.ndarray  # f64
    layers: list[Layer]
    crc32: int


class _Cursor:
    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def take(self, n: int, what: str) -> bytes:
        if self.pos + n > len(self.data):
            raise ValueError(f"{what}: file ends at byte {len(self.data)}, {self.pos + n} needed")
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def u16(self, what: str) -> int:
        return struct.unpack("<H", self.take(2, what))[0]

    def f64(self, what: str) -> float:
        return float(struct.unpack("<d", self.take(8, what))[0])

    def u8(self, what: str) -> int:
        return self.take(1, what)[0]

    def array(self, dtype: str, count: int, what: str) -> np.ndarray:
        size = np.dtype(dtype).itemsize * count
        return np.frombuffer(self.take(size, what), dtype=dtype, count=count).copy()


def _finite(a: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: non-finite value")


def parse(data: bytes) -> Policy:
    """Parse and validate a weights file."""
    c = _Cursor(data)
    if c.take(8, "magic") != MAGIC:
        raise ValueError("magic: not MRDPOLCY")
    version = c.u16("version")
    if version != 1:
        raise ValueError(f"version: {version}, only 1 is known")
    bom = c.take(2, "byte_order")
    if bom == b"\xfe\xff":
        raise ValueError("byte_order: big-endian file")
    if bom != b"\xff\xfe":
        raise ValueError(f"byte_order: {bom.hex()}")
    n_inputs = c.u16("n_inputs")
    n_layers = c.u16("n_layers")
    n_levels = c.u16("n_levels")
    fallback = c.u16("fallback_level")
    control_period_s = c.f64("control_period_s")
    if not 1 <= n_inputs <= 16:
        raise ValueError(f"n_inputs: {n_inputs}")
    if not 1 <= n_layers <= 8:
        raise ValueError(f"n_layers: {n_layers}")
    if not 1 <= n_levels <= 16:
        raise ValueError(f"n_levels: {n_levels}")
    if fallback >= n_levels:
        raise ValueError(f"fallback_level: {fallback} >= n_levels {n_levels}")
    if not (np.isfinite(control_period_s) and 0 < control_period_s <= 1.0):
        raise ValueError(f"control_period_s: {control_period_s!r}, must be finite, > 0 and <= 1")
    obs_scale = c.array("<f8", n_inputs, "obs_scale")
    obs_limit = c.array("<f8", n_inputs, "obs_limit")
    levels = c.array("<f8", n_levels, "levels_a")
    for a, what in ((obs_scale, "obs_scale"), (obs_limit, "obs_limit")):
        _finite(a, what)
        if not np.all(a > 0):
            raise ValueError(f"{what}: must be > 0")
    _finite(levels, "levels_a")
    if not (np.all(levels >= 0) and np.all(np.diff(levels) > 0)):
        raise ValueError("levels_a: must be >= 0 and strictly increasing")
    layers: list[Layer] = []
    width = n_inputs
    for k in range(n_layers):
        n_in = c.u16(f"layer {k} n_in")
        n_out = c.u16(f"layer {k} n_out")
        act = c.u8(f"layer {k} activation")
        wtype = c.u8(f"layer {k} weight_type")
        if not (1 <= n_in <= 128 and 1 <= n_out <= 128):
            raise ValueError(f"layer {k}: dimensions {n_in}x{n_out}")
        if n_in != width:
            raise ValueError(f"layer {k} n_in: {n_in}, layers do not chain ({width} expected)")
        if act not in (0, 1):
            raise ValueError(f"layer {k} activation: {act}")
        if wtype not in (0, 1, 2):
            raise ValueError(f"layer {k} weight_type: {wtype}")
        scales = None
        if wtype in (1, 2):
            scales = c.array("<f4", n_out, f"layer {k} scales")
            _finite(scales, f"layer {k} scales")
            if not np.all(scales > 0):
                raise ValueError(f"layer {k} scales: must be > 0")
        dtype, limit = {0: ("<f4", None), 1: ("<i1", 127), 2: ("<i2", 32767)}[wtype]
        w = c.array(dtype, n_out * n_in, f"layer {k} weights").reshape(n_out, n_in)
        if limit is None:
            _finite(w, f"layer {k} weights")
        elif np.any(np.abs(w.astype(np.int32)) > limit):
            raise ValueError(f"layer {k} weights: value outside -{limit}..={limit}")
        bias = c.array("<f4", n_out, f"layer {k} bias")
        _finite(bias, f"layer {k} bias")
        layers.append(Layer(n_in, n_out, act == 1, wtype, scales, w, bias))
        width = n_out
    if width != n_levels:
        raise ValueError(f"last layer n_out: {width} != n_levels {n_levels}")
    if layers[-1].relu:
        raise ValueError(f"layer {n_layers - 1} activation: the last layer must be 0")
    body_end = c.pos
    crc = struct.unpack("<I", c.take(4, "crc32"))[0]
    if c.pos != len(data):
        raise ValueError(f"crc32: {len(data) - c.pos} bytes follow the checksum")
    if zlib.crc32(data[:body_end]) & 0xFFFFFFFF != crc:
        raise ValueError("crc32: checksum differs")
    return Policy(version, n_inputs, n_levels, fallback, control_period_s, obs_scale, obs_limit, levels, layers, crc)


def logits(policy: Policy, obs_raw: np.ndarray) -> np.ndarray:
    """Logits ``(N, n_levels)`` (float32) of raw observations ``(N, n_inputs)``."""
    x = (np.asarray(obs_raw, dtype=np.float64) / policy.obs_scale).astype(np.float32)
    for layer in policy.layers:
        w = layer.weights.astype(np.float32)  # int8/int16 values are exact in f32
        acc = np.zeros((x.shape[0], layer.n_out), dtype=np.float32)
        for i in range(layer.n_in):
            prod = (x[:, i][:, None] * w[:, i][None, :]).astype(np.float32)
            acc = (acc + prod).astype(np.float32)
        if layer.scales is not None:
            acc = (acc * layer.scales[None, :]).astype(np.float32)
        y = (layer.bias[None, :] + acc).astype(np.float32)
        x = np.where(y > 0, y, np.float32(0.0)).astype(np.float32) if layer.relu else y
    return x


def decide(policy: Policy, obs_raw: np.ndarray) -> np.ndarray:
    """Level of each raw observation (the fallback for a non-finite or out-of-range input)."""
    raw = np.asarray(obs_raw, dtype=np.float64)
    valid = np.all(np.isfinite(raw) & (np.abs(raw) <= policy.obs_limit), axis=1)
    out = np.full(raw.shape[0], policy.fallback_level, dtype=np.int64)
    if valid.any():
        out[valid] = np.argmax(logits(policy, raw[valid]), axis=1)
    return out


def read(path: str) -> Policy:
    with open(path, "rb") as f:
        return parse(f.read())
