"""The package's two exception types and the input checks every layer shares.

:class:`InputError` (a ``ValueError``) and :class:`DivergedError` (a ``RuntimeError``) are
created in Rust (``crates/mrd-py/src/errors.rs``), so an error raised by the native module and
one raised here are the same type; the command line exits 2 on the first and 3 on the second.
``ConfigError`` is the older name of :class:`InputError`, kept as an alias."""

from __future__ import annotations

from typing import Any

from mrd._core import DivergedError, InputError

#: The older name of :class:`InputError` (same class).
ConfigError = InputError

#: Seeds are unsigned 64-bit integers (the Rust side's ``u64``).
SEED_LIMIT = 2**64


def check_seed(seed: Any, name: str = "seed") -> int:
    """``seed`` as an int if it is an integer in ``0..2^64`` (not a bool), else an
    :class:`InputError` naming ``name``. The one check of a seed's range."""
    import numpy as np

    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) < SEED_LIMIT:
        raise InputError(f"{name}: expected an integer in 0..2^64, got {seed!r}")
    return int(seed)


__all__ = ["SEED_LIMIT", "ConfigError", "DivergedError", "InputError", "check_seed"]
