"""Value types and shared help texts of the ``mrd`` command-line options, used by every
command module of :mod:`mrd.commands`."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any, TypeVar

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


def add_command(sub: Any, name: str, help: str, description: str, epilog: str | None = None) -> argparse.ArgumentParser:
    """Register the command ``name`` in ``sub`` (the subparsers of ``mrd``): its one-line ``help``,
    and its ``description`` and ``epilog`` laid out by hand (:data:`FORMATTER`)."""
    parser: argparse.ArgumentParser = sub.add_parser(
        name, help=help, formatter_class=FORMATTER, description=description, epilog=epilog
    )
    return parser


#: An option's number type (int or float).
_N = TypeVar("_N", int, float)


def parsed(parse: Callable[[str], _N], text: str, error: str) -> _N:
    """``parse(text)`` (``int`` or ``float``), or the option error ``error`` when ``text`` is not
    such a number."""
    try:
        return parse(text)
    except ValueError:
        raise argparse.ArgumentTypeError(error) from None


def checked(value: _N, ok: bool, error: str) -> _N:
    """``value`` when ``ok``, else the option error ``error``."""
    if not ok:
        raise argparse.ArgumentTypeError(error)
    return value


def positive_float(text: str) -> float:
    v = parsed(float, text, f"not a number: {text!r}")
    return checked(v, v > 0 and v != float("inf"), f"must be a positive finite number, got {text!r}")


def non_negative_int(text: str) -> int:
    v = parsed(int, text, f"not an integer: {text!r}")
    return checked(v, v >= 0, f"must be an integer >= 0, got {text}")


def positive_int(text: str) -> int:
    v = parsed(int, text, f"not an integer: {text!r}")
    return checked(v, v >= 1, f"must be a positive integer, got {text}")


def seed(text: str) -> int:
    v = parsed(int, text, f"not an integer: {text!r}")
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


def at_most(parse: Callable[[str], _N], limit: _N) -> Callable[[str], _N]:
    """``parse`` (a positive-number option type) with an upper bound ``limit``."""

    def bounded(text: str) -> _N:
        v = parse(text)
        return checked(v, v <= limit, f"at most {limit:g}, got {text}")

    return bounded
