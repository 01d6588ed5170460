"""Value types of the ``mrd`` command-line options, shared by every subcommand module."""

from __future__ import annotations

import argparse

from mrd.errors import InputError, check_seed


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
