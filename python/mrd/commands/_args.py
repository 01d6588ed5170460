"""Value types and shared help texts of the ``mrd`` command-line options, used by every
command module of :mod:`mrd.commands`."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TypeVar

from mrd.errors import InputError, check_seed
from mrd.io import MAX_CONFIG_BYTES

#: Formatter of the commands whose description or epilog is laid out by hand.
FORMATTER = argparse.RawDescriptionHelpFormatter
#: Help of every --runner option.
RUNNER_HELP = (
    "the policy-runner binary (default: policy-runner on PATH, else the same Rust runner built into mrd; "
    "install the binary with `cargo install --path crates/policy-runner --locked`)"
)
#: Help of every --config option: the reader's bound is part of it.
CONFIG_HELP = f"TOML config file (at most {MAX_CONFIG_BYTES >> 20} MiB; a run's config.toml is accepted)"


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return v


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return v


def seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    try:
        return check_seed(v)
    except InputError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def road_class(text: str) -> str:
    if len(text) != 1 or text.upper() not in "ABCDEFGH":
        raise argparse.ArgumentTypeError(f"ISO 8608 class must be one letter A-H, got {text!r}")
    return text.upper()


def roads(text: str) -> str:
    """Distinct ISO 8608 classes such as ``B,C,D`` (or ``BCD``), as one string of letters."""
    letters = "".join(c for c in text.upper() if c not in ", ")
    if not letters or any(c not in "ABCDEFGH" for c in letters) or len(set(letters)) != len(letters):
        raise argparse.ArgumentTypeError(f"expected distinct ISO 8608 classes A-H such as B,C,D, got {text!r}")
    return letters


def int_list(text: str) -> list[int]:
    """Comma-separated positive integers."""
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


#: An option's number type (int or float).
_N = TypeVar("_N", int, float)


def at_most(parse: Callable[[str], _N], limit: _N) -> Callable[[str], _N]:
    """``parse`` (a positive-number option type) with an upper bound ``limit``."""

    def bounded(text: str) -> _N:
        v = parse(text)
        if v > limit:
            raise argparse.ArgumentTypeError(f"at most {limit:g}, got {text}")
        return v

    return bounded
