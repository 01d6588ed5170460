"""What the weights format can hold (docs/weights-format.md) and the checks of the values written
into it: the control period, the current-level table and the sensor range, with their defaults."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

from mrd.errors import ConfigError

#: Largest ``control_period_s`` the weights format holds, s.
MAX_CONTROL_PERIOD_S = 1.0
#: Limits of the weights format.
MAX_INPUTS, MAX_LAYERS, MAX_WIDTH, MAX_LEVELS = 16, 8, 128, 16

#: Sensor range in raw units, in the order of :data:`mrd.env.OBSERVATION_NAMES` (|z̈_s| ≤ 100 m/s²,
#: |ż_s| ≤ 10 m/s, |ż_u| ≤ 20 m/s, |z_s - z_u| ≤ 0.5 m, previous current ≤ 10 A, |z̈_u| ≤ 1000 m/s²,
#: coil current ≤ 10 A): the default ``obs_limit`` of the weights file (its first ``n_inputs``
#: values); a reading outside it takes the fallback level.
DEFAULT_OBS_LIMIT = (100.0, 10.0, 20.0, 0.5, 10.0, 1000.0, 10.0)
#: Default fail-safe level: 0, the lowest current (0 A with the default table). An MR damper whose
#: driver loses power goes to 0 A, its soft passive mode, so commanding it is always safe.
DEFAULT_FALLBACK_LEVEL = 0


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


def _obs_limit(obs_limit: Sequence[float] | None, n_inputs: int, where: str) -> tuple[float, ...]:
    limit = tuple(float(v) for v in (DEFAULT_OBS_LIMIT[:n_inputs] if obs_limit is None else obs_limit))
    if len(limit) != n_inputs:
        raise ConfigError(f"{where}: obs_limit has {len(limit)} values but the actor takes {n_inputs} inputs")
    if not all(math.isfinite(v) and v > 0 for v in limit):
        raise ConfigError(f"{where}: obs_limit values must be finite and > 0, got {list(limit)}")
    return limit
